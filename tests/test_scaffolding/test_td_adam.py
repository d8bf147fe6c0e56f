"""``scaffolding.td.TableAdam`` is ``torch.optim.Adam`` with ``LambdaLR``'s linear decay, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from scaffolding.config import TDConfig
from scaffolding.td import TableAdam, polyak_


def _reference(config: TDConfig, grads: list[torch.Tensor]) -> torch.Tensor:
    table = torch.zeros(grads[0].shape, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Adam([table], lr=config.lr)
    n = max(1, config.n_steps)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: max(0.0, 1.0 - k / n) if config.decay else 1.0)
    for grad in grads:
        opt.zero_grad(set_to_none=True)
        table.grad = grad.clone()
        opt.step()
        sched.step()
    return table.detach()


@pytest.mark.parametrize("decay", [True, False])
def test_table_adam_is_torch_adam_bit_for_bit(decay: bool) -> None:
    rng = np.random.default_rng(0)
    config = TDConfig(n_steps=40, lr=0.05, decay=decay)
    # sparse gradients, as the TD loss gives: most entries are zero at each step
    grads = [torch.from_numpy(rng.normal(size=(6, 3, 6)) * (rng.random((6, 3, 6)) < 0.2)) for _ in range(40)]
    table = torch.zeros((6, 3, 6), dtype=torch.float64, requires_grad=True)
    opt = TableAdam(table, config)
    for grad in grads:
        table.grad = grad.clone()
        opt.step()
        assert table.grad is None
    reference = _reference(config, grads)
    assert torch.equal(table.detach(), reference)
    assert not torch.equal(reference, torch.zeros_like(reference))


def test_polyak_in_place() -> None:
    rng = np.random.default_rng(1)
    target, table = torch.from_numpy(rng.normal(size=(4, 2, 4))), torch.from_numpy(rng.normal(size=(4, 2, 4)))
    expected = target.clone().mul_(1.0 - 0.01).add_(0.01 * table)
    polyak_(target, table, 0.01, torch.empty_like(target))
    assert torch.equal(target, expected)
