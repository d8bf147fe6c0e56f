"""gridworlds.exact's ratio side against independent truths: brute-force definitions, power series, planted ties,
and the one 0/0 rule pinned."""

from __future__ import annotations

import numpy as np
import problems
import pytest

import gridworlds
from gridworlds import exact


@pytest.fixture(scope="module")
def small():
    P = problems.random_mdp(6, 3, seed=5, zeros=0.4)
    pi = problems.random_policy(6, 3, seed=6)
    p_sa = np.random.default_rng(7).dirichlet(np.ones(18)).reshape(6, 3)
    return exact.ExactTruth(P, pi, 0.8, p_sa)


def test_occupancy_matches_power_series_and_marginal_matches_loops(small):
    np.testing.assert_allclose(small.M, problems.occupancy_by_power_series(small.P, small.pi, 0.8), atol=1e-12)
    S, A, _ = small.M.shape
    m = np.zeros(S)
    for s in range(S):
        for a in range(A):
            m += small.p_sa[s, a] * small.M[s, a]
    np.testing.assert_allclose(small.m, m, atol=1e-15)
    np.testing.assert_allclose(np.exp(small.log_R), small.M / m, rtol=1e-12)
    np.testing.assert_allclose(small.C, small.R / (1 + small.R), atol=1e-15)


def test_log_ratio_minimises_the_expected_loss_and_matches_a_loop(small):
    f = np.random.default_rng(0).normal(size=small.M.shape)
    brute = 0.0
    for idx in np.ndindex(*f.shape):
        s, a, g = idx
        w = small.p_sa[s, a]
        brute += w * (small.M[idx] * np.log1p(np.exp(-f[idx])) + small.m[g] * np.log1p(np.exp(f[idx])))
    assert small.expected_loss(f) == pytest.approx(brute, rel=1e-12)
    assert small.excess_loss(small.log_R) == 0.0
    assert small.excess_loss(np.where(np.isfinite(small.log_R), small.log_R + 0.01, -np.inf)) > 0
    assert exact.expected_loss(np.zeros_like(f), small.M, small.p_sa) == pytest.approx(2 * np.log(2), rel=1e-12)


def test_unreached_goal_is_minus_infinity_never_nan():
    P = np.zeros((2, 1, 2))
    P[:, 0, 0] = 1.0  # state 1 is never a future
    pi = np.ones((2, 1))
    T = exact.ExactTruth(P, pi, 0.5)
    assert T.m[1] == 0 and np.all(T.log_R[:, :, 1] == -np.inf) and not np.isnan(T.log_R).any()
    assert np.all(T.R[:, :, 1] == 0) and np.all(T.C[:, :, 1] == 0)


def test_greedy_ties_go_to_the_lowest_index_within_the_tolerance():
    values = np.zeros((2, 3, 2))
    values[0, :, 0] = [1.0, 1.0 + 1e-12, 0.5]  # a rounding tie: action 0
    values[0, :, 1] = [0.2, 0.9, 0.9 + 1e-6]  # a real difference: action 2
    values[1, :, 0] = [-np.inf, -np.inf, -np.inf]  # nothing reachable: action 0
    values[1, :, 1] = [-1.0, -1.0 + 1e-11, -1.0 + 2 * exact.TIE_TOLERANCE]
    np.testing.assert_array_equal(exact.greedy_actions(values), [[0, 2], [0, 2]])
    with pytest.raises(ValueError, match="NaN"):
        exact.greedy_actions(np.full((1, 2, 1), np.nan))


def test_reach_rate_is_the_off_diagonal_mean_and_optimal_reaches_every_goal():
    env = gridworlds.make("open", size=3)
    P = env.unwrapped.P
    actions = exact.optimal_goal_policy(P, 0.9)
    assert exact.reach_rate(P, actions, 4) == 1.0  # the open 3x3 grid: every goal within 4 moves
    stay = np.full((9, 9), gridworlds.STAY)
    assert exact.reach_rate(P, stay, 10) == 0.0


def _zero_over_zero_problem():
    """Two states, two actions: action 1 of state 1 is the only way to state 1, and the data never takes it, so
    ``m[1] = 0`` with ``M[1, 1, 1] > 0`` (``M > 0 = m``) and ``M[s, 0, 1] = 0`` (``0 / 0``)."""
    P = np.zeros((2, 2, 2))
    P[:, 0, 0] = 1.0  # action 0: go to (or stay in) state 0
    P[0, 1, 0] = 1.0
    P[1, 1, 1] = 1.0  # action 1 in state 1: stay there
    pi = np.array([[1.0, 0.0], [1.0, 0.0]])
    p_sa = np.array([[0.5, 0.0], [0.5, 0.0]])
    return P, pi, p_sa, exact.discounted_occupancy(P, pi, 0.5)


def test_the_zero_over_zero_rule_is_one_rule_everywhere():
    """M = 0 means never (R = 0, log R = -inf, C* = 0) even where m = 0 too; M > 0 = m gives +inf (C* = 1); no NaN
    anywhere, and the TD target side and the tests' own cross-check follow the same rule."""
    P, pi, p_sa, M = _zero_over_zero_problem()
    m = exact.marginal(M, p_sa)
    assert m[1] == 0 and M[1, 1, 1] > 0 and M[0, 0, 1] == 0 and M[1, 0, 1] == 0
    R, log_R, C = exact.ratio(M, p_sa), exact.log_ratio(M, p_sa), exact.bayes_classifier(M, p_sa)
    for table in (R, log_R, C):
        assert not np.isnan(table).any()
    assert R[0, 0, 1] == 0 and R[1, 0, 1] == 0 and R[1, 1, 1] == np.inf
    assert log_R[0, 0, 1] == -np.inf and log_R[1, 0, 1] == -np.inf and log_R[1, 1, 1] == np.inf
    assert C[0, 0, 1] == 0 and C[1, 1, 1] == 1
    np.testing.assert_array_equal(problems.ratio_by_definition(M, p_sa)[1], R)
    # the TD target side: q[1] = 0 as well; the data policy's goal column is M's column for the goal
    target = exact.target_log_ratio(P, exact.target_policy_table("data", P, 0.5, pi), m, 0.5)
    np.testing.assert_array_equal(target[:, :, 1], log_R[:, :, 1])
    assert exact.expected_loss(log_R, M, p_sa) == pytest.approx(exact.ExactTruth(P, pi, 0.5, p_sa).bayes_loss)


def test_goal_q_is_the_goal_column_of_each_goals_occupancy():
    """goal_q(P, policy, gamma)[s, a, g] = M^{pi_g}[s, a, g], with M^{pi_g} from the full occupancy of pi_g."""
    P = problems.random_mdp(5, 3, seed=21, zeros=0.3)
    policy = np.stack([problems.random_policy(5, 3, seed=30 + g) for g in range(5)], axis=1)  # (S, G, A)
    want = np.stack([exact.discounted_occupancy(P, policy[:, g], 0.7)[:, :, g] for g in range(5)], axis=-1)
    np.testing.assert_allclose(exact.goal_q(P, policy, 0.7), want, atol=1e-13)
