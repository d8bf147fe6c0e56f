r"""Question 1: future states.

The occupancy measure (lecture Eq. 5, CONVENTIONS.md's next-state convention) is a distribution over *future* states:

    M[s, a, x] = (1 - gamma) * sum_{t >= 0} gamma^t Pr(s_{t+1} = x | s_0 = s, a_0 = a, pi).

Read it as a recipe: draw an offset ``Delta >= 1`` with ``Pr(Delta = k) = (1 - gamma) gamma^(k - 1)`` (a geometric
random variable), run the chain ``Delta`` steps from ``(s, a)`` and look where you are. ``s_{t + Delta}`` is then
distributed as ``M[s_t, a_t]``. Positive pairs for the classifier of Eq. 9 are exactly such ``(s_t, a_t, s_{t+Delta})``
triples, taken from a dataset of trajectories.

Shapes: ``dataset.states`` is ``(n, T + 1)`` and ``dataset.actions`` is ``(n, T)``, integer arrays
(``gridworlds.collect_trajectories`` makes them); ``T`` is the number of transitions per trajectory.

**Trajectory ends.** A trajectory stops after ``T`` steps, but a geometric offset can be any length. The sampler
here draws the offset *first* and then an anchor time that leaves room for it (``t`` uniform on
``{0, ..., T - Delta}``); offsets longer than ``T`` are redrawn. Because the chain is Markov and time-homogeneous,
``s_{t + Delta}`` given ``(s_t, a_t, Delta)`` has exactly the ``Delta``-step distribution, whatever ``t`` is. So for
stationary data (the uniform policy with uniform starts) the positives follow ``p_sa[s, a] M[s, a, x]`` up to the
small bias of never drawing an offset above ``T``; clipping ``t + Delta`` at ``T`` instead would pile pairs onto the
last state of every trajectory (``trajectory_end_bias`` asks how many, for trajectories of unequal lengths). With
non-stationary data (a fixed start state) the law this sampler follows can still be computed exactly by enumerating
every ``(i, t, Delta)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from scaffolding.checks import check_count, check_gamma, check_model, check_rng, check_triples, trajectory_arrays


# -- Q1.1 -----------------------------------------------------------------------------------------------------------
def sample_future_offsets(gamma: float, size: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``size`` future offsets ``Delta >= 1`` with ``Pr(Delta = k) = (1 - gamma) gamma^(k - 1)``.

    Args:
        gamma: discount factor in ``[0, 1)``.
        size: number of offsets, a positive integer.
        rng: a ``numpy.random.Generator``; the only source of randomness.

    Returns:
        int64 array of shape ``(size,)``, every entry ``>= 1``.
    """
    gamma, size, rng = check_gamma(gamma), check_count(size, "size"), check_rng(rng)
    # BEGIN SOLUTION
    # contract: integers (size,), every entry >= 1, following Pr(Delta = k) = (1 - gamma) gamma^(k - 1) (mean
    # contract: 1 / (1 - gamma)); gamma = 0 gives all ones; the same rng seed gives the same offsets, another seed
    # contract: others.
    # guided: Eq. 5 read as a sampling recipe: the offset counts the steps until the first "success" of a coin that
    # guided: lands with probability 1 - gamma. Check which support your sampler uses (0 or 1 first).
    # full: rng.geometric(1.0 - gamma, size=size).astype(np.int64).
    return rng.geometric(1.0 - gamma, size=size).astype(np.int64)
    # END SOLUTION


# -- Q1.2 -----------------------------------------------------------------------------------------------------------
def sample_positive_pairs(
    dataset: Any, batch_size: int, gamma: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample ``batch_size`` positive triples ``(s_t, a_t, s_{t + Delta})`` from a dataset, vectorised.

    The law the triples must follow (the tests compute it exactly by enumerating every ``(i, t, Delta)``): triple
    ``b`` is ``(states[i, t], actions[i, t], states[i, t + Delta])`` where, independently for each ``b``,

    * ``Delta`` follows the geometric law of ``sample_future_offsets`` conditioned on ``Delta <= T`` (offsets that
      do not fit in a trajectory are redrawn, never clipped: module docstring);
    * ``i`` is uniform on ``{0, ..., n - 1}``;
    * given ``Delta``, ``t`` is uniform on ``{0, ..., T - Delta}`` (every anchor that leaves room for the offset).

    Any vectorised scheme with this law is correct.

    Args:
        dataset: trajectories with ``states`` ``(n, T + 1)`` and ``actions`` ``(n, T)`` (``gridworlds.Dataset``).
        batch_size: number of triples, a positive integer.
        gamma: discount factor in ``[0, 1)``.
        rng: a ``numpy.random.Generator``, the only source of randomness.

    Returns:
        ``(states, actions, futures)``: three int64 arrays of shape ``(batch_size,)``. For stationary data
        ``futures[b]`` is distributed as ``M[states[b], actions[b]]``.
    """
    states, actions = trajectory_arrays(dataset)
    batch_size, gamma, rng = check_count(batch_size, "batch_size"), check_gamma(gamma), check_rng(rng)
    n_trajectories, horizon = actions.shape
    # BEGIN SOLUTION
    # contract: three integer (batch_size,) arrays following the law of the docstring exactly (trajectory, offset
    # contract: and anchor as stated); the same rng seed gives the same triples, another seed others.
    # guided: these are Eq. 9's positives. Draw the offsets first (with sample_future_offsets), deal with the ones
    # guided: that do not fit in a trajectory of T steps by redrawing them, and only then choose the trajectory and an
    # guided: anchor time that leaves room for each offset. Think about why clipping t + Delta at T would be wrong.
    # guided: Vectorise: no Python loop over the batch (a loop over redraw rounds is fine).
    # full: offsets = sample_future_offsets(gamma, batch_size, rng); while (offsets > T).any(): redraw those entries;
    # full: i = rng.integers(n, size=batch_size); t = rng.integers(0, T - offsets + 1); return states[i, t],
    # full: actions[i, t], states[i, t + offsets].
    offsets = sample_future_offsets(gamma, batch_size, rng)
    too_long = offsets > horizon
    while too_long.any():  # each round redraws a fraction gamma^T of what is left
        offsets[too_long] = sample_future_offsets(gamma, int(too_long.sum()), rng)
        too_long = offsets > horizon
    trajectory = rng.integers(n_trajectories, size=batch_size)
    anchor = rng.integers(0, horizon - offsets + 1)
    return states[trajectory, anchor], actions[trajectory, anchor], states[trajectory, anchor + offsets]
    # END SOLUTION


def occupancy_from_pairs(
    states: np.ndarray, actions: np.ndarray, futures: np.ndarray, n_states: int, n_actions: int
) -> tuple[np.ndarray, np.ndarray]:
    """Empirical occupancy from sampled triples: ``M_hat[s, a, x]`` = fraction of the triples with ``(s, a)`` whose
    future is ``x``.

    Args:
        states, actions, futures: integer arrays of shape ``(N,)`` (e.g. from ``sample_positive_pairs``).
        n_states, n_actions: ``S`` and ``A``.

    Returns:
        ``(M_hat, counts)``: ``M_hat`` float64 ``(S, A, S)``, each row with at least one triple summing to 1 and rows
        without any triple all zero; ``counts`` int64 ``(S, A)``, the number of triples per ``(s, a)``.
    """
    states, actions, futures = check_triples(states, actions, futures)
    # BEGIN SOLUTION
    # contract: M_hat (S, A, S) float and counts (S, A) integer as in the docstring, each row with triples divided
    # contract: by its own count; rows without triples are all 0 (no division by zero, no nan).
    # guided: count the triples per (s, a, x) in one table, get the per-(s, a) counts from it, and normalise only the
    # guided: rows that have data. A flat index of the three integers lets one counting call do the whole table.
    # full: flat = (s * A + a) * S + x; table = np.bincount(flat, minlength=S * A * S).reshape(S, A, S); counts =
    # full: table.sum(2); M_hat = np.divide(table, counts[..., None], out=zeros, where=counts[..., None] > 0).
    flat = (states * n_actions + actions) * n_states + futures
    table = np.bincount(flat, minlength=n_states * n_actions * n_states).reshape(n_states, n_actions, n_states)
    counts = table.sum(axis=2)
    M_hat = np.divide(table, counts[..., None], out=np.zeros(table.shape), where=counts[..., None] > 0)
    return M_hat, counts.astype(np.int64)
    # END SOLUTION


# -- Q1.3 -----------------------------------------------------------------------------------------------------------
def monte_carlo_occupancy(
    P: np.ndarray, pi: np.ndarray, gamma: float, n_samples: int, rng: np.random.Generator
) -> np.ndarray:
    """Monte Carlo estimate of the occupancy ``M`` (CONVENTIONS.md: next-state convention) by simulating the chain.

    For every ``(s, a)`` draw ``n_samples`` futures: an offset ``Delta`` from ``sample_future_offsets``, the first
    step ``s_1 ~ P[s, a]``, then ``Delta - 1`` steps in which ``a_k ~ pi[s_k]`` and ``s_{k+1} ~ P[s_k, a_k]``; the
    future is ``s_Delta``. The estimate is the fraction of futures equal to each ``x``.

    Args:
        P: transitions ``(S, A, S)``.
        pi: the policy after the first step, ``(S, A)``.
        gamma: discount factor in ``[0, 1)``.
        n_samples: futures per ``(s, a)`` pair.
        rng: a ``numpy.random.Generator``.

    Returns:
        float64 ``(S, A, S)``, each ``[s, a]`` row summing to 1.
    """
    P, pi = check_model(P, pi)
    gamma, n_samples, rng = check_gamma(gamma), check_count(n_samples, "n_samples"), check_rng(rng)
    S, A, _ = P.shape
    # BEGIN SOLUTION
    # contract: float (S, A, S), rows summing to 1: an estimate by simulation, not the exact M. The n_samples futures
    # contract: of each (s, a) are independent draws from M[s, a], so with n_samples = 1 every row is one-hot and,
    # contract: across seeds, each entry spreads with variance M (1 - M) / n around the exact M. The same rng seed
    # contract: gives the same estimate, another seed another.
    # guided: Eq. 5 by simulation: run S * A * n_samples chains side by side, each with its own offset. The first
    # guided: step follows the chosen action, the later ones the policy's state-to-state kernel. Advance only the
    # guided: chains whose offset is not used up, then count where the chains ended per (s, a). A loop over time
    # guided: steps is fine, one over samples is not.
    # full: pair = np.repeat(np.arange(S * A), n); remaining = sample_future_offsets(gamma, pair.size, rng); sample
    # full: each next state by comparing one rng.random() per chain with the cumulative sums of its row (P[s, a]
    # full: first, then P_pi = einsum("sa,sax->sx", pi, P)); finally np.bincount(pair * S + current) / n.
    pair = np.repeat(np.arange(S * A), n_samples)  # flat (s, a) index of each chain
    remaining = sample_future_offsets(gamma, pair.size, rng)
    # Row r of a transition matrix becomes the increasing run r + cumsum(row): one searchsorted on the flattened
    # runs then samples every chain's next state from its own row without an (N, S) temporary.
    first_runs = (np.cumsum(P.reshape(S * A, S), axis=1) + np.arange(S * A)[:, None]).ravel()
    later_runs = (np.cumsum(np.einsum("sa,sax->sx", pi, P), axis=1) + np.arange(S)[:, None]).ravel()

    def draw(runs: np.ndarray, rows: np.ndarray) -> np.ndarray:
        index = np.searchsorted(runs, rows + rng.random(rows.size), side="right") - rows * S
        return np.clip(index, 0, S - 1)

    current = draw(first_runs, pair)
    remaining -= 1
    active = np.flatnonzero(remaining > 0)
    while active.size:
        current[active] = draw(later_runs, current[active])
        remaining[active] -= 1
        active = active[remaining[active] > 0]
    return np.bincount(pair * S + current, minlength=S * A * S).reshape(S, A, S) / n_samples
    # END SOLUTION


# -- Q1.4 understanding: trajectory ends of unequal lengths --------------------------------------------------------
def _check_horizons(horizons: Any) -> np.ndarray:
    """``horizons`` as a 1-D int64 array of positive integers (a copy); a ``ValueError`` saying what came otherwise."""
    values = np.asarray(horizons)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"horizons must be a non-empty 1-D sequence of trajectory lengths, got shape {values.shape}")
    if values.dtype == bool or not np.issubdtype(values.dtype, np.integer):
        raise ValueError(f"horizons must hold integers (numbers of transitions), got dtype {values.dtype}")
    if values.min() < 1:
        raise ValueError(f"every horizon must be >= 1 transition, got {int(values.min())}")
    return values.astype(np.int64)


def trajectory_end_bias(gamma: float, horizons: Any) -> tuple[float, float]:
    """What trajectory ends do to positive pairs, exactly, for a dataset of ``n`` trajectories of unequal lengths:
    trajectory ``i`` has ``T_i = horizons[i] >= 1`` transitions (states ``0..T_i``). ``Delta`` is geometric as in
    ``sample_future_offsets``. Two ways of handling an offset that does not fit:

    * **clipping**: the anchor ``(i, t)`` is uniform over all ``sum_i T_i`` transitions of the dataset, and the future
      is ``states[i, min(t + Delta, T_i)]``. Return the probability that a pair is clipped (``t + Delta > T_i``):
      those pairs all land on their trajectory's last state whatever their offset.
    * **redrawing** (``sample_positive_pairs``'s scheme): ``i`` is uniform on ``{0, ..., n - 1}``, ``Delta`` is
      redrawn until ``Delta <= T_i``, then ``t`` is uniform on ``{0, ..., T_i - Delta}``. Return the total-variation
      distance between the law of ``Delta`` over the whole batch and the geometric law.

    With equal lengths both reduce to the case lecture notes 01 section 1.3 derives.

    Args:
        gamma: discount factor in ``[0, 1)``.
        horizons: the trajectory lengths ``T_i``, a non-empty 1-D sequence of positive integers (any order).

    Returns:
        ``(clipped_fraction, redraw_bias)``, two floats in ``[0, 1]``.
    """
    gamma, horizons = check_gamma(gamma), _check_horizons(horizons)
    # BEGIN SOLUTION
    # contract: two Python floats in [0, 1], exact (not estimated by sampling, relative error below 1e-9) for any
    # contract: gamma in [0, 1), gamma within 1e-9 of 1 included (no cancellation in 1 - gamma^T), and any lengths;
    # contract: they depend on the multiset of lengths only (not on their order); gamma = 0 gives (0.0, 0.0).
    # guided: both numbers come from the tail Pr(Delta > k). For clipping, ask which anchors of one trajectory can
    # guided: overshoot, and how many anchors each trajectory holds. For redrawing, write the batch's offset law as a
    # guided: combination of what each trajectory does to it, and compare it with the geometric law offset by offset
    # guided: (total variation: the mass the geometric law has in excess). Where is the batch law below it?
    if gamma == 0.0:  # every offset is 1: nothing overshoots, nothing is redrawn
        return 0.0, 0.0
    log_gamma = np.log(gamma)

    def tail_complement(k: np.ndarray) -> np.ndarray:  # 1 - gamma^k = Pr(Delta <= k), without cancellation
        return -np.expm1(k * log_gamma)

    # Clipping: an anchor with T_i - t = j steps left overshoots with Pr(Delta > j) = gamma^j; trajectory i holds
    # one anchor for each j = 1..T_i, a geometric series gamma (1 - gamma^T_i) / (1 - gamma).
    clipped = gamma * tail_complement(horizons).sum() / ((1.0 - gamma) * horizons.sum())
    # Redrawing: q(k) = (1/n) sum_{i: T_i >= k} g(k) / (1 - gamma^T_i) = g(k) w(k); on the interval
    # (lengths[j - 1], lengths[j]] of consecutive distinct lengths w is constant, and beyond the longest it is 0.
    lengths, copies = np.unique(horizons, return_counts=True)
    w = np.cumsum((copies / tail_complement(lengths))[::-1])[::-1] / horizons.size
    previous = np.concatenate(([0], lengths[:-1]))
    interval_mass = gamma**previous * tail_complement(lengths - previous)  # Pr(previous < Delta <= length)
    redraw_bias = np.sum(np.maximum(0.0, 1.0 - w) * interval_mass) + gamma ** lengths[-1]
    return float(min(clipped, 1.0)), float(min(redraw_bias, 1.0))
    # END SOLUTION
