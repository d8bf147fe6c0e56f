"""reach_probability against closed forms and episodes through the env's goal mode; weighted correlations vs scipy."""

from __future__ import annotations

import numpy as np
import pytest

import gridworlds
from gridworlds import exact
from gridworlds.metrics import pearson, weighted_pearson, weighted_spearman


def test_reach_probability_is_shortest_path_indicator_on_a_deterministic_grid():
    env = gridworlds.make("open", size=5)
    policy = exact.optimal_goal_policy(env.P, 0.9)
    d = np.abs(env.cells[:, None, :] - env.cells[None, :, :]).sum(-1)
    for horizon in (1, 3, 8):
        H = exact.reach_probability(env.P, policy, horizon)
        # From the goal itself the optimal policy stays: it "arrives" at step 1.
        expected = ((d <= horizon) & (d >= 1)) | (d == 0)
        np.testing.assert_array_equal(H, expected.astype(float))


def test_reach_probability_matches_goal_mode_episodes():
    layout = ["....", ".#..", "...."]
    env = gridworlds.make(layout, slip=0.3)
    table = np.random.default_rng(0).integers(env.n_actions, size=(env.n_states, env.n_states))
    horizon, n = 6, 2000
    H = exact.reach_probability(env.P, table, horizon)
    rng = np.random.default_rng(1)
    for s, g in [(0, 10), (3, 5), (8, 0)]:
        episode_env = gridworlds.make(layout, slip=0.3, goal=g, start=s, max_episode_steps=horizon)
        episode_env.reset(seed=int(rng.integers(1 << 30)))
        successes = 0
        for _ in range(n):
            state, _ = episode_env.reset()
            while True:
                state, reward, terminated, truncated, _ = episode_env.step(int(table[state, g]))
                if terminated or truncated:
                    successes += int(reward == 1.0)
                    break
        p = H[s, g]
        se = np.sqrt(max(p * (1 - p), 1e-12) / n)
        assert abs(successes / n - p) < 4.5 * se + 1e-12, (s, g, successes / n, p)


def test_reach_probability_is_monotone_in_horizon_and_bad_horizon_errors():
    env = gridworlds.make("four_rooms", slip=0.2)
    table = np.full((env.n_states, env.n_states, env.n_actions), 1 / env.n_actions)
    h10, h30 = (exact.reach_probability(env.P, table, h) for h in (10, 30))
    assert np.all(h30 >= h10 - 1e-15) and h30.max() <= 1 + 1e-12
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        exact.reach_probability(env.P, table, 0)


def test_weighted_correlations_match_scipy_with_integer_weights():
    from scipy import stats  # here, not at the top: each xdist worker would import it while collecting

    rng = np.random.default_rng(0)
    x = rng.normal(size=60)
    y = x + rng.normal(size=60)
    w = rng.integers(1, 4, size=60)
    # Integer weights are repetitions: the weighted statistic equals scipy's on the repeated sample.
    xr, yr = np.repeat(x, w), np.repeat(y, w)
    assert weighted_pearson(x, y, w) == pytest.approx(stats.pearsonr(xr, yr)[0], abs=1e-12)
    assert weighted_spearman(x, y, w) == pytest.approx(stats.spearmanr(xr, yr)[0], abs=1e-12)
    assert weighted_pearson(x, -y, w) == pytest.approx(-weighted_pearson(x, y, w))
    with pytest.raises(ValueError, match="non-negative"):
        weighted_pearson(x, y, -w)


def test_unweighted_pearson_is_scipy_and_differs_from_the_weighted_one():
    from scipy import stats  # here, not at the top: each xdist worker would import it while collecting

    rng = np.random.default_rng(1)
    x = rng.normal(size=(4, 5))
    y = x + rng.normal(size=(4, 5))
    assert pearson(x, y) == pytest.approx(stats.pearsonr(x.ravel(), y.ravel())[0], abs=1e-12)
    w = rng.integers(1, 4, size=(4, 5))
    assert pearson(x, y) != pytest.approx(weighted_pearson(x, y, w), abs=1e-3)
    with pytest.raises(ValueError, match="same shape"):
        pearson(x, y.T)
