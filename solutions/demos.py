r"""Demonstrations and metrics used by the tests, the instructor tools and the lecture notes (not a student file).

Each ``*_demo`` function checks one claim of the assignment numerically and returns the numbers, so a test can assert
on them and a notebook can print them. Functions that rely on a student question's code take that piece as an
optional argument (default: the reference in ``solutions``), so a test can inject another implementation.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


# -- metrics ----------------------------------------------------------------------------------------------------------
def weighted_pearson(x: np.ndarray, y: np.ndarray, weights: np.ndarray) -> float:
    """Pearson correlation of ``x`` and ``y`` under the weights ``w`` (any shape, broadcast together, ``w >= 0``).

    ``corr = cov_w(x, y) / sqrt(var_w(x) var_w(y))`` with ``E_w[z] = sum w z / sum w``. Entries of zero weight are
    ignored (even if ``x`` or ``y`` is infinite there).
    """
    x, y, w = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(weights, float))
    keep = w > 0
    x, y, w = x[keep], y[keep], w[keep] / w[keep].sum()
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("x and y must be finite wherever the weight is positive")
    dx, dy = x - np.sum(w * x), y - np.sum(w * y)
    return float(np.sum(w * dx * dy) / np.sqrt(np.sum(w * dx**2) * np.sum(w * dy**2)))


def evaluate_logits(logits: np.ndarray, M: np.ndarray, p_sa: np.ndarray) -> dict[str, float]:
    """Compare a learned ``(S, A, S)`` logit table with the exact ``log R`` of ``(M, p_sa)``.

    Returns a dict: ``pearson`` (weighted Pearson with weights ``p_sa[s, a] * m[g]`` over all triples),
    ``bce`` (``expected_bce`` of the logits), ``bce_optimal`` (that of ``log R``), ``excess_loss``
    (``bce / bce_optimal - 1``), ``greedy_agreement`` (fraction of ``(s, g)`` whose ``argmax_a`` agrees, weighted
    uniformly; exact near-ties (within 1e-9 of the best ``log R``) count as agreement), ``mean_abs_error``
    (``E_w |logits - log R|``).
    """
    from .bayes import density_ratio, expected_bce, future_marginal

    M, p_sa, logits = np.asarray(M, float), np.asarray(p_sa, float), np.asarray(logits, float)
    m = future_marginal(M, p_sa)
    with np.errstate(divide="ignore"):
        log_ratio = np.log(density_ratio(M, p_sa))
    weights = p_sa[:, :, None] * m[None, None, :]
    bce = expected_bce(logits, M, p_sa)
    bce_optimal = expected_bce(log_ratio, M, p_sa)
    chosen = np.argmax(logits, axis=1)  # (S, G)
    best = log_ratio.max(axis=1)
    value_of_chosen = np.take_along_axis(log_ratio, chosen[:, None, :], axis=1)[:, 0, :]
    keep = weights > 0
    return {
        "pearson": weighted_pearson(logits, log_ratio, weights),
        "bce": bce,
        "bce_optimal": bce_optimal,
        "excess_loss": bce / bce_optimal - 1.0,
        "greedy_agreement": float(np.mean(value_of_chosen >= best - 1e-9)),
        "mean_abs_error": float(np.sum(weights[keep] * np.abs(logits - log_ratio)[keep]) / weights[keep].sum()),
    }


# -- a standard experiment --------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Setup:
    """Everything one experiment needs: the env, its data, and the exact side (see ``make_setup``)."""

    env: Any
    dataset: Any
    P: np.ndarray  # (S, A, S)
    pi: np.ndarray  # (S, A), the data policy
    gamma: float
    M: np.ndarray  # (S, A, S), exact occupancy of pi
    p_sa: np.ndarray  # (S, A), empirical state-action distribution of the dataset


def make_setup(
    layout: Any = "four_rooms",
    *,
    gamma: float = 0.9,
    n_trajectories: int = 1000,
    length: int = 100,
    seed: int = 0,
    pi: np.ndarray | None = None,
    **env_options: Any,
) -> Setup:
    """The reference experiment: uniform data policy (unless ``pi``), uniform starts, ``n_trajectories`` of
    ``length`` steps, exact ``M`` from ``gridworlds.exact.discounted_occupancy`` and ``p_sa`` from
    ``gridworlds.empirical_sa_distribution``."""
    import gridworlds
    from gridworlds import exact

    env = gridworlds.make(layout, **env_options)
    base = env.unwrapped
    S, A = base.n_states, base.n_actions
    pi = gridworlds.uniform_policy(S, A) if pi is None else np.asarray(pi, float)
    dataset = gridworlds.collect_trajectories(env, pi, n_trajectories, length, seed)
    M = exact.discounted_occupancy(base.P, pi, gamma)
    p_sa = gridworlds.empirical_sa_distribution(dataset)
    return Setup(env, dataset, base.P, pi, gamma, M, p_sa)
