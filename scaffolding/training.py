"""Training the contrastive critic (given): the loop ``train_critic``.

Its settings are one ``scaffolding.config.TrainingConfig`` (the presets and their reasons are in that module).

``train_critic(dataset, config, module=..., sampler=...)`` calls the student's code through the critic module passed
as ``module`` (``Critic`` and ``contrastive_step_loss``) and the sampler passed as ``sampler`` (the student's
``sampling.sample_positive_pairs``, or the grader's exact sampler), so the student's functions are what gets trained.
"""

from __future__ import annotations

import math
import time
import types
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from .config import TrainingConfig


def batch_statistics(logits: Any) -> dict[str, float]:
    """Diagnostics of a ``(B, B)`` logit matrix: mean positive (diagonal) and negative (off-diagonal) logit,
    and the class-balanced accuracy ``(frac(diag > 0) + frac(offdiag < 0)) / 2`` of the classifier ``logit > 0``."""
    with torch.no_grad():
        batch = logits.shape[0]
        diagonal = torch.diagonal(logits)
        n_negatives = batch * (batch - 1)
        negative_mean = (logits.sum() - diagonal.sum()) / n_negatives
        negatives_right = _count_below_zero(logits, diagonal)
        return {
            "logit_pos": float(diagonal.mean()),
            "logit_neg": float(negative_mean),
            "accuracy": 0.5 * (float((diagonal > 0).float().mean()) + negatives_right / n_negatives),
        }


def _count_below_zero(logits: Any, diagonal: Any) -> int:
    """The number of off-diagonal entries ``< 0``. Counted as the float sum of ``sign(min(logit, 0))`` (exact: every
    partial sum is an integer below ``2^24``), because a CPU reduction over a boolean tensor costs several float
    passes; the boolean count where that is not exact (``B^2 > 2^24``, or NaN logits, which count as not below 0)."""
    n_below = -float(logits.clamp(max=0.0).sign_().sum())
    if logits.numel() > 2**24 or not math.isfinite(n_below):
        n_below = int((logits < 0).sum())
    return int(n_below) - int((diagonal < 0).sum())


def dataset_sizes(dataset: Any) -> tuple[int, int]:
    """``(S, A)`` of a dataset: its ``n_states``/``n_actions`` attributes, else one more than the largest index."""
    states, actions = np.asarray(dataset.states), np.asarray(dataset.actions)
    n_states = getattr(dataset, "n_states", None) or int(states.max()) + 1
    n_actions = getattr(dataset, "n_actions", None) or int(actions.max()) + 1
    return int(n_states), int(n_actions)


def train_critic(
    dataset: Any,
    config: TrainingConfig,
    *,
    module: types.ModuleType,
    sampler: Callable,
    progress: bool = True,
) -> tuple[Any, dict[str, list]]:
    """Fit the student's ``module.Critic`` to a dataset of trajectories by contrastive learning.

    The student's functions it calls (``B = config.batch_size``; index tensors are int64):

    * ``module.Critic(S, A, parametrisation, repr_dim, hidden, n_hidden)``: a ``CriticBase`` (``logit_table()``
      ``(S, A, S)``);
    * ``module.contrastive_step_loss(critic, states, actions, futures, loss, config)`` with ``(B,)`` tensors:
      ``(loss (), logits (B, B))``;
    * ``sampler(dataset, batch_size, gamma, rng)``: ``(states, actions, futures)``, each ``(B,)`` integers.

    Each step draws ``config.batch_size`` positive triples with ``sampler``, computes
    ``module.contrastive_step_loss`` (the ``(B, B)`` logits and the loss on them) and takes an Adam step. The learning
    rate decays linearly from ``lr`` to ``lr * final_lr_fraction``, which lowers the noise of the final logits.

    Determinism: batches come from ``numpy.random.default_rng(seed)`` and the initial weights from
    ``torch.manual_seed(seed)`` inside ``torch.random.fork_rng`` (the caller's torch RNG state is untouched); torch
    runs on ``n_threads`` threads, restored afterwards. Same dataset and config -> the same critic, bit for bit.

    Returns:
        ``(critic, log)``: the trained critic (eval mode) and a dict of equal-length lists, one entry per step:
        ``"step"``, ``"loss"``, ``"logit_pos"``, ``"logit_neg"``, ``"accuracy"`` (``batch_statistics``). The critic
        also carries ``training_seconds`` (wall time) and ``training_config`` (``config``).
    """
    if not isinstance(config, TrainingConfig):
        raise TypeError(f"config must be a TrainingConfig (see resolve_config), got {type(config).__name__}")
    if not callable(sampler):
        raise TypeError(f"sampler must be a function (dataset, batch_size, gamma, rng), got {type(sampler).__name__}")
    n_states, n_actions = dataset_sizes(dataset)
    rng = np.random.default_rng(config.seed)
    previous_threads = torch.get_num_threads()
    if config.n_threads is not None:
        torch.set_num_threads(config.n_threads)
    log: dict[str, list] = {"step": [], "loss": [], "logit_pos": [], "logit_neg": [], "accuracy": []}
    start = time.perf_counter()
    try:
        critic, optimiser, rate = _new_critic(module, config, n_states, n_actions)
        # disable=None: tqdm stays quiet when stderr is not a terminal (CI logs).
        steps = tqdm(
            range(config.n_steps), disable=None if progress else True, desc=f"critic ({config.parametrisation})"
        )
        for step in steps:
            batch = sampler(dataset, config.batch_size, config.gamma, rng)
            s, a, g = (torch.from_numpy(np.asarray(x, dtype=np.int64)) for x in batch)
            value, logits = module.contrastive_step_loss(critic, s, a, g, config.loss, config)
            optimiser.zero_grad(set_to_none=True)
            value.backward()
            optimiser.step()
            for group in optimiser.param_groups:
                group["lr"] = rate(step + 1)
            _append(log, step, value, batch_statistics(logits))
    finally:
        if config.n_threads is not None:
            torch.set_num_threads(previous_threads)
    critic.eval()
    critic.training_seconds = time.perf_counter() - start
    critic.training_config = config
    return critic, log


def _new_critic(module: types.ModuleType, config: TrainingConfig, n_states: int, n_actions: int) -> tuple:
    """``(critic, optimiser, rate)``: the student's ``Critic`` with weights seeded by ``config.seed`` (without
    touching the caller's torch RNG), Adam, and ``rate(k)``, the learning rate of step ``k``: the linear decay from
    ``lr`` to ``lr * final_lr_fraction`` (the value ``LambdaLR`` would set, ``lr * (1 - (1 - fraction) k / last)``,
    written into the optimiser's groups by the loop, without the scheduler's per-step bookkeeping)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        critic = module.Critic(
            n_states, n_actions, config.parametrisation, config.repr_dim, config.hidden, config.n_hidden
        )
    optimiser = _adam(critic.parameters(), config.lr)
    fraction, last = config.final_lr_fraction, max(1, config.n_steps - 1)
    base = float(config.lr)

    def rate(k: int) -> float:
        return base * (1.0 - (1.0 - fraction) * k / last)

    critic.train()
    return critic, optimiser, rate


def _adam(parameters: Any, lr: float) -> torch.optim.Adam:
    """Adam, fused into one kernel per step where this torch has the CPU kernel (2.4 and later; the same update, one
    call instead of a dozen per parameter tensor), else the plain implementation."""
    parameters = list(parameters)
    try:
        return torch.optim.Adam(parameters, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(parameters, lr=lr)


def _append(log: dict[str, list], step: int, value: Any, stats: dict[str, float]) -> None:
    log["step"].append(step)
    log["loss"].append(float(value.detach()))
    for key in ("logit_pos", "logit_neg", "accuracy"):
        log[key].append(stats[key])
