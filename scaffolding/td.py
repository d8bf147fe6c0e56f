r"""Question 7's given code: the input checks of the student's TD functions and the training loops that call them.

The loops call the student's functions through the module passed as ``module=`` (``assignment.td`` or a student's
``td.py``), so the student's versions are what runs; the grader runs its own copy of this file. Their
settings are ``scaffolding.config.TDConfig`` (the ``td`` preset).

==================  ================================================================  ===========================
student function    signature                                                         returns
==================  ================================================================  ===========================
``next_actions``    ``(target_logits (S, A, G), next_states (B,), goals (B,),          int64 ``(B,)`` actions
                    data_actions (B,), target, rng)``
``td_loss``         ``(logits (S, A, G), target_logits (S, A, G), states (B,),        scalar torch tensor
                    actions (B,), next_states (B,), next_acts (B,), goals (B,),
                    gamma)``
``sr_td_update``    ``(M (S, A, S), states (B,), actions (B,), next_states (B,),      float64 ``(S, A, S)``
                    next_acts (B,), gamma, lr)``
==================  ================================================================  ===========================

``train_td`` calls ``next_actions`` and ``td_loss``; ``sr_by_td`` calls ``sr_td_update``. ``count_occupancy`` is the
count-based Monte Carlo baseline on the same data (no student code). The exact side the loops are compared with
(the target policy's ratio) is ``gridworlds.exact.target_log_ratio``.

Why a free table with a decaying step size: the bootstrap weight ``exp(f_target)`` turns zero-mean noise of standard
deviation ``sigma`` in the logits into a bias of factor ``exp(sigma^2 / 2)`` in the target; once that exceeds
``1 / gamma`` the recursion expands instead of contracting (lecture_notes/06_td.md, Sec. 7). Adam's step noise is
proportional to its learning rate, so the rate decays linearly to 0: the noise dies out and the table settles.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np
import torch

from .config import TD, TDConfig

#: Named targets of ``next_actions`` besides an explicit policy table.
TARGETS = ("greedy", "data")


# -- given input checks of the Q7 student functions (assignment/td.py) ------------------------------------------------
def check_batch(
    table: Any, *, gamma: Any = None, lr: Any = None, same_shape: Any = None, numpy: bool = False, **arrays: tuple
) -> tuple:
    """Validate an ``(S, A, G)`` table and the ``(B,)`` integer arrays of a batch; returns ``(table, arrays)``.

    ``table`` comes back as float64 numpy unless it is a torch tensor and ``numpy`` is false (then unchanged); with
    ``same_shape`` (a second table) both must be torch tensors of one shape. Each keyword is ``name=(kind, values)``
    with ``kind`` ``"s"`` (a state, ``< S``), ``"a"`` (an action, ``< A``) or ``"g"`` (a goal, ``< G``); all arrays
    must have one length ``B >= 1``. ``gamma`` must lie in ``[0, 1)``, ``lr`` in ``(0, 1]``.
    """
    if numpy and isinstance(table, torch.Tensor):
        table = table.detach().cpu().numpy()
    is_torch = isinstance(table, torch.Tensor)
    shape = tuple(table.shape) if is_torch else np.shape(table)
    if len(shape) != 3:
        raise ValueError(f"the table must be (S, A, G), got shape {shape}")
    if same_shape is not None and not (is_torch and isinstance(same_shape, torch.Tensor)):
        raise TypeError("logits and target_logits must be torch tensors of shape (S, A, G)")
    if same_shape is not None and tuple(same_shape.shape) != shape:
        raise ValueError(f"the two tables must have one shape, got {shape} and {tuple(same_shape.shape)}")
    upper = {"s": shape[0], "a": shape[1], "g": shape[2]}
    out = []
    for name, (kind, values) in arrays.items():
        if isinstance(values, torch.Tensor):
            values = values.detach().cpu().numpy()
        arr = np.asarray(values)
        if arr.ndim != 1 or arr.dtype.kind not in "iu":  # kind "i" / "u": np.issubdtype(dtype, np.integer)
            raise ValueError(f"{name} must be a 1-D integer array, got shape {arr.shape} and dtype {arr.dtype}")
        checked = arr.astype(np.int64)
        # one pass for both bounds: a negative value is >= 2**63 as uint64 (as is a uint64 beyond int64's range)
        if arr.size and checked.view(np.uint64).max() >= upper[kind]:
            raise ValueError(f"{name} must lie in [0, {upper[kind]}), got values in [{arr.min()}, {arr.max()}]")
        out.append(checked)
    if len({len(x) for x in out}) > 1 or not out or len(out[0]) == 0:
        raise ValueError(f"{', '.join(arrays)} must be (B,) arrays of one length B >= 1, got {[len(x) for x in out]}")
    if gamma is not None and not 0.0 <= float(gamma) < 1.0:
        raise ValueError(f"gamma must be in [0, 1), got {gamma}")
    if lr is not None and not 0.0 < float(lr) <= 1.0:
        raise ValueError(f"lr must be in (0, 1], got {lr}")
    return (table if is_torch else np.asarray(table, dtype=np.float64)), tuple(out)


def check_target(target: Any, shape: tuple, rng: Any) -> np.ndarray | None:
    """``None`` for ``"greedy"`` / ``"data"``; a policy table ``(S, A)`` or ``(S, G, A)`` checked against ``shape``
    ``(S, A, G)`` (and ``rng`` must then be a ``numpy.random.Generator``)."""
    if isinstance(target, str):
        if target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS} or a policy table, got {target!r}")
        return None
    S, A, G = shape
    arr = np.asarray(target, dtype=np.float64)
    if arr.shape not in ((S, A), (S, G, A)):
        raise ValueError(f"a policy target must be (S, A) = ({S}, {A}) or (S, G, A) = ({S}, {G}, {A}), got {arr.shape}")
    if np.any(arr < 0) or np.any(np.abs(arr.sum(axis=-1) - 1.0) > 1e-8):
        raise ValueError("a policy target must hold probabilities that sum to 1 over actions")
    if not isinstance(rng, np.random.Generator):
        raise ValueError("a policy target needs rng (a numpy.random.Generator) to sample the next actions")
    return arr


# -- data ------------------------------------------------------------------------------------------------------------
def transitions(dataset: Any) -> dict[str, np.ndarray]:
    """Every usable transition ``(s_t, a_t, s_{t+1}, a_{t+1})`` (``t <= T - 2``: the data's next action exists)."""
    states, actions = np.asarray(dataset.states), np.asarray(dataset.actions)
    if actions.shape[1] < 2:
        raise ValueError(f"TD training needs trajectories of at least 2 transitions, got length {actions.shape[1]}")
    return {
        "s": states[:, :-2].ravel(),
        "a": actions[:, :-1].ravel(),
        "s_next": states[:, 1:-1].ravel(),
        "a_next": actions[:, 1:].ravel(),
    }


def goal_distribution(dataset: Any) -> np.ndarray:
    """``q`` ``(S,)``: the law of a random goal, the next state of a uniformly drawn usable transition."""
    s_next = transitions(dataset)["s_next"]
    return np.bincount(s_next, minlength=int(dataset.n_states)) / len(s_next)


def sa_distribution(dataset: Any) -> np.ndarray:
    """``p_sa`` ``(S, A)`` of the usable transitions (the ``(s, a)`` the TD loss trains)."""
    tr = transitions(dataset)
    S, A = int(dataset.n_states), int(dataset.n_actions)
    return np.bincount(tr["s"] * A + tr["a"], minlength=S * A).reshape(S, A) / len(tr["s"])


# -- the given loops ------------------------------------------------------------------------------------------------
class TableAdam:
    """Adam on one free table, its rate decayed linearly to 0 over ``config.n_steps`` (constant if not ``decay``).

    The arithmetic of ``torch.optim.Adam``'s single-tensor CPU update (default betas and eps, no weight decay) with
    ``LambdaLR``'s rate ``lr * max(0, 1 - k / n_steps)`` at step ``k``, op for op, so the tables are bit-identical
    to that optimizer's (tests/test_scaffolding/test_td_adam.py checks it against ``torch.optim.Adam``); without the
    optimizer's per-step dispatch, the scheduler, and the import of ``torch._dynamo`` that ``Adam()`` triggers (1.5 s
    of a run). The table of the TD loop is dense, so each step is a handful of passes over it in preallocated buffers.
    """

    BETA1, BETA2, EPS = 0.9, 0.999, 1e-8

    def __init__(self, table: torch.Tensor, config: TDConfig) -> None:
        self.table, self.lr, self.decay = table, float(config.lr), bool(config.decay)
        self.n = max(1, config.n_steps)
        self.k = 0  # steps taken
        self.exp_avg = torch.zeros_like(table, memory_format=torch.preserve_format)
        self.exp_avg_sq = torch.zeros_like(table, memory_format=torch.preserve_format)
        self._denom = torch.empty_like(table)

    def rate(self) -> float:
        """The learning rate of the next step (``LambdaLR``: ``lr * lambda(k)``)."""
        return self.lr * (max(0.0, 1.0 - self.k / self.n) if self.decay else 1.0)

    @torch.no_grad()
    def step(self) -> None:
        """One Adam step with ``table.grad``, which is then cleared (``zero_grad(set_to_none=True)``)."""
        grad = self.table.grad
        lr = self.rate()
        self.k += 1
        step = float(self.k)
        self.exp_avg.lerp_(grad, 1 - self.BETA1)
        self.exp_avg_sq.mul_(self.BETA2).addcmul_(grad, grad, value=1 - self.BETA2)
        step_size = lr / (1 - self.BETA1**step)
        denom = torch.sqrt(self.exp_avg_sq, out=self._denom)
        denom.div_((1 - self.BETA2**step) ** 0.5).add_(self.EPS)
        self.table.addcdiv_(self.exp_avg, denom, value=-step_size)
        self.table.grad = None


def polyak_(target: torch.Tensor, table: torch.Tensor, tau: float, buffer: torch.Tensor) -> None:
    """``target <- (1 - tau) target + tau table`` in place (``buffer``: scratch of the same shape)."""
    with torch.no_grad():
        torch.mul(table, tau, out=buffer)
        target.mul_(1.0 - tau).add_(buffer)


def train_td(
    dataset: Any,
    gamma: float,
    *,
    module: ModuleType,
    target: Any = "greedy",
    config: TDConfig = TD,
) -> tuple[np.ndarray, dict[str, list[float]]]:
    """Train a free ``(S, A, S)`` logit table with the student's ``module.td_loss`` and ``module.next_actions``.

    Each step draws ``batch_size`` usable transitions uniformly (each repeated ``goals_per_transition`` times), a
    random goal per copy (the next state of
    another uniformly drawn transition, so ``g ~ q``), the next action from the Polyak-averaged target table, and takes
    one Adam step; the target table then moves ``tau`` of the way to the trained one. Returns ``(logits, log)`` with
    ``log["loss"]`` per step.
    """
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    tr = transitions(dataset)
    S, A, n = int(dataset.n_states), int(dataset.n_actions), len(tr["s"])
    table = torch.zeros((S, A, S), dtype=torch.float64, requires_grad=True)
    target_table = torch.zeros((S, A, S), dtype=torch.float64)
    opt = TableAdam(table, config)
    scratch = torch.empty_like(target_table)
    losses = []
    K = max(1, int(config.goals_per_transition))
    for _ in range(config.n_steps):
        i = np.repeat(rng.integers(n, size=config.batch_size), K)
        g = tr["s_next"][rng.integers(n, size=len(i))]
        a_next = module.next_actions(target_table, tr["s_next"][i], g, tr["a_next"][i], target=target, rng=rng)
        loss = module.td_loss(table, target_table, tr["s"][i], tr["a"][i], tr["s_next"][i], a_next, g, gamma)
        table.grad = None
        loss.backward()
        opt.step()
        polyak_(target_table, table, config.tau, scratch)
        losses.append(loss.item())
    return table.detach().numpy().copy(), {"loss": losses}


def sr_by_td(
    dataset: Any,
    gamma: float,
    *,
    module: ModuleType,
    n_steps: int = 3000,
    batch_size: int = 1024,
    lr: float = 0.5,
    seed: int = 0,
) -> np.ndarray:
    """The tabular successor representation of the data policy by TD: the student's ``module.sr_td_update`` on
    batches of usable transitions with the data's next action (SARSA), the step size decaying linearly from ``lr``
    to 0."""
    rng = np.random.default_rng(seed)
    tr = transitions(dataset)
    S, A, n = int(dataset.n_states), int(dataset.n_actions), len(tr["s"])
    M = np.full((S, A, S), 1.0 / S)
    for k in range(n_steps):
        i = rng.integers(n, size=batch_size)
        step = lr * (1.0 - k / n_steps)
        M = module.sr_td_update(M, tr["s"][i], tr["a"][i], tr["s_next"][i], tr["a_next"][i], gamma, step)
    return M


def count_occupancy(dataset: Any, gamma: float) -> np.ndarray:
    """The count-based Monte Carlo estimate of the data policy's ``M`` ``(S, A, S)``: each ``(s_t, a_t)`` spreads
    weight ``(1 - gamma) gamma^(k - 1)`` on ``s_{t+k}`` for the ``k`` inside its trajectory; rows are normalised by
    the weight they received (so a truncated tail is renormalised, not lost). Unvisited rows are uniform."""
    states, actions = np.asarray(dataset.states), np.asarray(dataset.actions)
    n_traj, T = actions.shape
    S, A = int(dataset.n_states), int(dataset.n_actions)
    num = np.zeros(S * A * S)
    den = np.zeros(S * A)
    for k in range(1, T + 1):
        w = (1.0 - gamma) * gamma ** (k - 1)
        sa = (states[:, : T - k + 1] * A + actions[:, : T - k + 1]).ravel()
        x = states[:, k:].ravel()
        num += w * np.bincount(sa * S + x, minlength=S * A * S)
        den += w * np.bincount(sa, minlength=S * A)
    M = num.reshape(S, A, S)
    visited = den.reshape(S, A) > 0
    M[visited] /= den.reshape(S, A)[visited][:, None]
    M[~visited] = 1.0 / S
    return M
