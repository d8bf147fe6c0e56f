r"""The TD comparison of ``crl-compare --method td``: the student's Q7 critic against the target policy's exact ratio.

The given loops that call the student's functions (``train_td``) and ``TDConfig`` are ``scaffolding.td`` and
``scaffolding.config``; the exact side is ``gridworlds.exact.target_log_ratio``:

    target table      pi_g = target_policy[:, g]                  (S, G, A); a fixed policy is repeated over G
    exact ratio       M^{pi_g}[s, a, g] / q[g]                     (gridworlds.exact.goal_q over q)
    q                 the distribution of the random goals: the empirical law of next states in the data

Here: ``parse_target`` (the ``--target`` option), the Monte Carlo baseline on the same data (``train_mc``, a free-table
binary NCE critic), the metrics and ``compare_td``. ``tables.npz`` alone recomputes every figure (``P``, ``gamma``,
``target_policy``, ``goal_distribution``).
"""

from __future__ import annotations

import dataclasses
import time
from types import ModuleType
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

import gridworlds
from gridworlds import exact
from gridworlds.metrics import weighted_pearson, weighted_spearman
from scaffolding.config import TD, TDConfig
from scaffolding.td import TARGETS, TableAdam, goal_distribution, sa_distribution, train_td


# -- the Monte Carlo baseline ---------------------------------------------------------------------------------------
def train_mc(dataset: Any, gamma: float, config: TDConfig = TD) -> np.ndarray:
    """The Monte Carlo baseline on the same data: a free ``(S, A, S)`` table trained with binary NCE (Q3's loss) on
    ``(s_t, a_t, s_{t+Delta})``, ``Delta`` geometric and the anchor drawn so that the future lies in the trajectory;
    the other pairs' futures are the negatives. Its optimum is the data policy's ``log(M / m)``."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed + 1)
    states, actions = np.asarray(dataset.states), np.asarray(dataset.actions)
    n_traj, T = actions.shape
    S, A, B = int(dataset.n_states), int(dataset.n_actions), config.batch_size
    table = torch.zeros((S, A, S), dtype=torch.float64, requires_grad=True)
    opt = TableAdam(table, config)
    flat = table.view(-1)
    for _ in range(config.n_steps):
        delta = np.minimum(rng.geometric(1.0 - gamma, size=B), T)
        i = rng.integers(n_traj, size=B)
        t = (rng.random(B) * (T - delta + 1)).astype(np.int64)
        # L[i, j] = f(s_i, a_i, g_j) by one gather from the flat table (torch.take: the values of flat[index] and,
        # backward, the same accumulation in index order, a little faster than advanced indexing)
        rows = (states[i, t] * A + actions[i, t]) * S
        logits = torch.take(flat, torch.from_numpy(rows[:, None] + states[i, t + delta][None, :]))  # (B, B)
        diagonal = torch.diagonal(logits)
        negatives = F.softplus(logits).sum() - F.softplus(diagonal).sum()
        loss = F.softplus(-diagonal).mean() + negatives / (B * (B - 1))
        table.grad = None
        loss.backward()
        opt.step()
    return table.detach().numpy().copy()


def parse_target(text: str, n_states: int, n_actions: int) -> Any:
    """``--target``: ``greedy`` (optimal control), ``data`` (SARSA: the data policy), ``uniform``, a direction
    (``up``, ``right``, ``down``, ``left``, ``stay``: that move with probability 0.6, the others 0.1 each), or the path
    of a ``.npy`` file holding an ``(S, A)`` or ``(S, G, A)`` policy table."""
    if text in TARGETS:
        return text
    if text == "uniform":
        return gridworlds.uniform_policy(n_states, n_actions)
    names = [name.lower() for name in gridworlds.ACTION_NAMES]
    if text.lower() in names:
        pi = np.full((n_states, n_actions), 0.4 / (n_actions - 1))
        pi[:, names.index(text.lower())] = 0.6
        return pi
    if text.endswith(".npy"):
        return np.load(text)
    raise ValueError(f"--target must be greedy, data, uniform, one of {names} or a .npy policy table, got {text!r}")


# -- the comparison --------------------------------------------------------------------------------------------------
def compare_td(
    dataset: Any,
    P: np.ndarray,
    gamma: float,
    data_policy: np.ndarray,
    *,
    target: Any = "greedy",
    td_module: ModuleType,
    config: TDConfig = TD,
    horizon: int = 100,
    with_mc: bool = True,
    target_name: str | None = None,
) -> dict[str, Any]:
    """Train the TD critic (and the Monte Carlo table on the same data), compare both with the target's exact ratio.

    Returns ``{"metrics": {...}, "tables": {...}, "log": {...}}``; ``tables`` holds ``logits`` ``(S, A, S)``,
    ``log_ratio`` (the target's exact ``log(M^{pi_g} / q)``), ``target_policy`` ``(S, G, A)``,
    ``goal_distribution`` ``(S,)``, ``P``, ``gamma``, ``p_sa``, ``mc_logits``, ``mc_log_ratio`` (the data policy's
    ``log(M / m)``, what the Monte Carlo table estimates), ``optimal_policy`` and ``loss_curve``.
    """
    t0 = time.perf_counter()
    logits, log = train_td(dataset, gamma, module=td_module, target=target, config=config)
    train_seconds = time.perf_counter() - t0
    q, p_sa = goal_distribution(dataset), sa_distribution(dataset)
    policy = exact.target_policy_table(target, P, gamma, data_policy)
    exact_log_ratio = exact.target_log_ratio(P, policy, q, gamma)
    weights = p_sa[:, :, None] * q[None, None, :]
    optimal = exact.optimal_goal_policy(P, gamma)
    finite = np.where(np.isfinite(exact_log_ratio), exact_log_ratio, -50.0)
    metrics: dict[str, Any] = {
        "method": "td",
        "target": target_name or (target if isinstance(target, str) else "policy"),
        "pearson": weighted_pearson(logits, finite, weights),
        "spearman": weighted_spearman(logits, finite, weights),
        "reach_rate_learned": exact.reach_rate(P, exact.greedy_actions(logits), horizon),
        "reach_rate_target": exact.reach_rate(P, policy, horizon),  # the target policy itself (stochastic or not)
        "reach_rate_optimal": exact.reach_rate(P, optimal, horizon),
        "mean_abs_error": weighted_abs_error(logits, exact_log_ratio, weights),
        "train_seconds": train_seconds,
    }
    tables = {
        "logits": logits,
        "log_ratio": exact_log_ratio,
        "target_policy": policy,
        "goal_distribution": q,
        "P": np.asarray(P),
        "gamma": np.float64(gamma),
        "p_sa": p_sa,
        "optimal_policy": optimal,
        "loss_curve": np.asarray(log["loss"]),
    }
    if with_mc:
        _add_monte_carlo(tables, metrics, dataset, data_policy, config, horizon, finite, weights)
    metrics["total_seconds"] = time.perf_counter() - t0
    return {"metrics": metrics, "tables": tables, "log": log}


def _add_monte_carlo(
    tables: dict,
    metrics: dict,
    dataset: Any,
    data_policy: np.ndarray,
    config: TDConfig,
    horizon: int,
    finite_truth: np.ndarray,
    weights: np.ndarray,
) -> None:
    """The Monte Carlo table on the same data, beside the TD critic: ``mc_logits``, ``mc_log_ratio`` (the data
    policy's ``log(M / m)``, what it estimates), its Pearson with the target's ratio and its greedy reach rate."""
    P, gamma, p_sa = tables["P"], float(tables["gamma"]), tables["p_sa"]
    # The MC table's (B, B) logit matrix costs B^2: 256 anchors (65 280 negatives) a step keeps it near 10 s.
    # Its error floor is set by the data, not the steps: 3000 steps suffice (and keep the run short).
    mc_config = dataclasses.replace(config, batch_size=min(config.batch_size, 256), n_steps=min(config.n_steps, 3000))
    mc = train_mc(dataset, gamma, mc_config)
    M_data = exact.discounted_occupancy(P, data_policy, gamma)
    tables["mc_logits"] = mc
    tables["mc_log_ratio"] = exact.log_ratio(M_data, exact_p_sa(p_sa))
    metrics["mc_pearson_vs_target"] = weighted_pearson(mc, finite_truth, weights)
    metrics["mc_reach_rate"] = exact.reach_rate(P, exact.greedy_actions(mc), horizon)


def weighted_abs_error(logits: np.ndarray, exact_log_ratio: np.ndarray, weights: np.ndarray) -> float:
    """``sum w |f - log R| / sum w`` over the entries with weight ``w = p_sa q > 0`` and a finite truth: the error in
    nats that Pearson does not see (a constant or a stretch of the logits leaves Pearson at 1)."""
    mask = (weights > 0) & np.isfinite(exact_log_ratio)
    return float(np.sum(weights[mask] * np.abs(logits[mask] - exact_log_ratio[mask])) / np.sum(weights[mask]))


def exact_p_sa(p_sa: np.ndarray) -> np.ndarray:
    """``p_sa`` renormalised (guards the exact marginal against rounding in the empirical counts)."""
    return p_sa / p_sa.sum()
