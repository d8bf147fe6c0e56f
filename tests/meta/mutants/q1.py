"""Q1's catalogued mistakes (``MUTANTS``) and independent correct implementations (``ALTERNATIVES``).

Each entry is a ``Mutant`` (``tests/meta/meta_catalogue.py``): the functions of ``solutions/`` it replaces, or the
text edits it makes to them, and the phrase its failing feedback must contain.
"""

from __future__ import annotations

from mutants import Mutant as M

MUTANTS: list[M] = [
    M(
        "q1-offset-from-zero",
        "q1",
        "sampling",
        "offsets start at 0 (geometric - 1): the future can be the present",
        {
            "sample_future_offsets": """
def sample_future_offsets(gamma, size, rng):
    return rng.geometric(1.0 - gamma, size=size).astype(np.int64) - 1
"""
        },
        cause="do not subtract 1",
    ),
    M(
        "q1-gamma-swapped",
        "q1",
        "sampling",
        "success probability gamma instead of 1 - gamma",
        {
            "sample_future_offsets": """
def sample_future_offsets(gamma, size, rng):
    return rng.geometric(max(gamma, 1e-12), size=size).astype(np.int64)
"""
        },
        cause="gamma and 1 - gamma are swapped",
    ),
    M(
        "q1-clip-at-end",
        "q1",
        "sampling",
        "anchor uniform on 0..T-1 and the future clipped at the last state",
        {
            "sample_positive_pairs": """
def sample_positive_pairs(dataset, batch_size, gamma, rng):
    states, actions = trajectory_arrays(dataset)
    n, T = actions.shape
    offsets = sample_future_offsets(gamma, batch_size, rng)
    i = rng.integers(n, size=batch_size)
    t = rng.integers(T, size=batch_size)
    return states[i, t], actions[i, t], states[i, np.minimum(t + offsets, T)]
"""
        },
        cause="clipping t + Delta at T piles mass on the last state",
    ),
    M(
        "q1-next-state-only",
        "q1",
        "sampling",
        "the future is always the next state (Delta = 1)",
        {
            "sample_positive_pairs": """
def sample_positive_pairs(dataset, batch_size, gamma, rng):
    states, actions = trajectory_arrays(dataset)
    n, T = actions.shape
    i = rng.integers(n, size=batch_size)
    t = rng.integers(T, size=batch_size)
    return states[i, t], actions[i, t], states[i, t + 1]
"""
        },
        cause="Delta >= 1 geometric",
    ),
    M(
        "q1-mc-one-step-too-many",
        "q1",
        "sampling",
        "Monte Carlo occupancy runs Delta + 1 steps",
        {
            "monte_carlo_occupancy": """
def monte_carlo_occupancy(P, pi, gamma, n_samples, rng):
    P = np.asarray(P, dtype=np.float64)
    S, A, _ = P.shape
    pair = np.repeat(np.arange(S * A), n_samples)
    remaining = sample_future_offsets(gamma, pair.size, rng)
    P_pi = np.einsum("sa,sax->sx", pi, P)
    cdf_first = np.cumsum(P.reshape(S * A, S), axis=1)
    cdf_later = np.cumsum(P_pi, axis=1)
    current = np.minimum((rng.random(pair.size)[:, None] > cdf_first[pair]).sum(1), S - 1)
    active = np.flatnonzero(remaining >= 1)
    while active.size:
        u = rng.random(active.size)[:, None]
        current[active] = np.minimum((u > cdf_later[current[active]]).sum(1), S - 1)
        remaining[active] -= 1
        active = active[remaining[active] >= 1]
    counts = np.bincount(pair * S + current, minlength=S * A * S).reshape(S, A, S)
    return counts / n_samples
"""
        },
        cause="not Delta + 1",
    ),
    M(
        "q1-global-rng",
        "q1",
        "sampling",
        "offsets drawn from numpy's global RNG instead of the rng argument",
        {
            "sample_future_offsets": """
def sample_future_offsets(gamma, size, rng):
    return np.random.geometric(1.0 - gamma, size=size).astype(np.int64)
"""
        },
        cause="from the rng argument",
    ),
    M(
        "q1-occupancy-over-all-pairs",
        "q1",
        "sampling",
        "occupancy_from_pairs divides the counts by the number of all triples, not per (s, a)",
        {
            "occupancy_from_pairs": """
def occupancy_from_pairs(states, actions, futures, n_states, n_actions):
    flat = (states * n_actions + actions) * n_states + futures
    table = np.bincount(flat, minlength=n_states * n_actions * n_states).reshape(n_states, n_actions, n_states)
    return table / len(states), table.sum(axis=2).astype(np.int64)
"""
        },
        cause="divide each (s, a) row by its count",
    ),
    M(
        "q1-end-bias-tail-off-by-one",
        "q1",
        "sampling",
        "trajectory_end_bias counts Delta >= T - t as overshooting (the tail one step too long)",
        {
            "trajectory_end_bias": """
def trajectory_end_bias(gamma, horizon):
    clipped = (1.0 - gamma**horizon) / ((1.0 - gamma) * horizon)
    return float(clipped), float(gamma**horizon)
"""
        },
        cause="Pr(Delta > T - t)",
    ),
]

ALTERNATIVES: list[M] = [
    M(
        "q1-alt-truncated-geometric-by-inversion",
        "q1",
        "sampling",
        "offsets drawn from the geometric law conditioned on Delta <= T by inverting its CDF (no redraw loop)",
        {
            "sample_positive_pairs": """
def sample_positive_pairs(dataset, batch_size, gamma, rng):
    states, actions = trajectory_arrays(dataset)
    n, T = actions.shape
    u = rng.random(batch_size)
    if gamma == 0.0:
        offsets = np.ones(batch_size, dtype=np.int64)
    else:  # smallest k with (1 - gamma^k) / (1 - gamma^T) >= u
        offsets = np.ceil(np.log1p(-u * (1.0 - gamma**T)) / np.log(gamma)).astype(np.int64)
        offsets = np.clip(offsets, 1, T)
    i = rng.integers(n, size=batch_size)
    t = np.floor(rng.random(batch_size) * (T - offsets + 1)).astype(np.int64)
    return states[i, t], actions[i, t], states[i, t + offsets]
"""
        },
    ),
    M(
        "q1-alt-occupancy-add-at",
        "q1",
        "sampling",
        "occupancy_from_pairs with np.add.at on an (S, A, S) table",
        {
            "occupancy_from_pairs": """
def occupancy_from_pairs(states, actions, futures, n_states, n_actions):
    table = np.zeros((n_states, n_actions, n_states))
    np.add.at(table, (states, actions, futures), 1.0)
    counts = table.sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        M_hat = np.where(counts[..., None] > 0, table / counts[..., None], 0.0)
    return M_hat, counts.astype(np.int64)
"""
        },
    ),
]
