"""Q1's positive-pair law, drawn by the grader: the earlier question a later one builds on, without the student's Q1.

Q8's ``sample_pairs_avoiding`` reuses the student's own ``sampling.sample_positive_pairs``. While Q8 is graded, the
worker puts this module in that place (``registry.Question.given_siblings``), so a wrong or missing Q1 costs Q1's
points only, as Q3's training gets futures from the exact occupancy instead of the student's sampler.

The law (``assignment/sampling.py``, ``sample_positive_pairs``): ``Delta`` geometric on ``{1, 2, ...}`` with
``P(Delta = k) = (1 - gamma) gamma^(k - 1)``, conditioned on ``Delta <= T``; the trajectory ``i`` uniform; given
``Delta``, the anchor ``t`` uniform on ``{0, ..., T - Delta}``. Drawn here by inverse transform on the truncated law,
so it consumes the generator differently from a student's rejection scheme: the graded Q8 tests check laws, not
draws. Only Q1's two samplers are here (what a Q8 answer reuses). Part of the truth for the delegation guard: a
student's Q1 may not call it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from scaffolding.checks import check_count, check_gamma, check_rng, trajectory_arrays


def sample_future_offsets(gamma: float, size: int, rng: np.random.Generator) -> np.ndarray:
    """``size`` offsets with ``P(Delta = k) = (1 - gamma) gamma^(k - 1)``, ``k >= 1``: int64 ``(size,)``."""
    gamma, size, rng = check_gamma(gamma), check_count(size, "size"), check_rng(rng)
    return rng.geometric(1.0 - gamma, size=size).astype(np.int64)


def sample_positive_pairs(
    dataset: Any, batch_size: int, gamma: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``batch_size`` triples ``(s_t, a_t, s_{t + Delta})`` of Q1's law: three int64 arrays ``(batch_size,)``."""
    states, actions = trajectory_arrays(dataset)
    batch_size, gamma, rng = check_count(batch_size, "batch_size"), check_gamma(gamma), check_rng(rng)
    n_trajectories, horizon = actions.shape
    k = np.arange(1, horizon + 1)
    weights = gamma ** (k - 1.0)  # gamma = 0: only Delta = 1 (0.0 ** 0 = 1)
    offsets = rng.choice(k, size=batch_size, p=weights / weights.sum())
    i = rng.integers(n_trajectories, size=batch_size)
    t = rng.integers(0, horizon - offsets + 1)
    return (
        states[i, t].astype(np.int64),
        actions[i, t].astype(np.int64),
        states[i, t + offsets].astype(np.int64),
    )
