"""Q6 hidden tests: weights that are not normalised, a goal set as a reward, states the marginal never visits, and
the self-normalised estimate's standard error against the delta method written out term by term."""

from __future__ import annotations

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb

pytestmark = [pytest.mark.question("q6"), pytest.mark.hidden]


def _visible_q6():
    return problems.visible_test_module(__file__, "test_q6_rewards")


def _sn_inputs() -> list[tuple]:
    """The graded inputs of self_normalised_standard_error: (logits, m, rewards, n_samples)."""
    V = _visible_q6()
    M, m, logR, r = V._problem()
    general = (V.critic_logits(logR, seed=79), m, r, 50)
    # a marginal with two unvisited states whose logits are wild (ignored), rewards of both signs, one -inf logit
    S, A = 6, 3
    m0 = m.copy()
    m0[[1, 4]] = 0.0
    m0 /= m0.sum()
    f0 = V.critic_logits(logR, seed=80)
    f0[:, :, 1] = np.inf
    f0[:, :, 4] = 900.0
    f0[0, 0, 2] = -np.inf
    outcome = np.array([1.0, 0.0, -1.0, 1.0, 0.0, -1.0])
    unvisited = (f0, m0, outcome, 7)
    # a goal-set reward and large logits (+600 on every row)
    goal = np.zeros(S)
    goal[[0, 5]] = 1.0
    large = (V.critic_logits(logR, seed=81) + 600.0, m, goal, 1000)
    del A
    return [general, unvisited, large]


#: The graded inputs of the understanding part (positional arguments).
UNDERSTANDING_CASES: dict[str, list[tuple]] = {"self_normalised_standard_error": _sn_inputs()}


@pytest.mark.points(1)
def test_q6_unnormalised_weights_and_goal_set_value(student):
    """weights=3*m gives the same Q as weights=m; with a goal-set reward Q is the occupancy of the set."""
    S, A, gamma = 5, 2, 0.9
    P = problems.random_mdp(S, A, seed=81)
    pi = problems.random_policy(S, A, seed=82)
    M = problems.occupancy(P, pi, gamma)
    p_sa = np.full((S, A), 1.0 / (S * A))
    m, R = problems.ratio_by_definition(M, p_sa)
    r = np.zeros(S)
    r[[1, 3]] = 1.0
    shown = "q_from_samples(log R, r = 1 on {1, 3}, weights=3 * m)"
    got = fb.array(
        student.call("q_from_samples", np.log(R), r, 3 * m, shown=shown), checked=shown, name="Q", shape=(S, A)
    )
    fb.close(
        got,
        M[:, :, 1] + M[:, :, 3],
        checked=shown,
        name="Q",
        labels=("s", "a"),
        atol=1e-9,
        rtol=1e-7,
        expected_from="M[:, :, 1] + M[:, :, 3]",
        hint="divide by the sum of the weights",
    )


@pytest.mark.points(0.5)
def test_q6_q_standard_error_of_a_constant_term(student):
    """A reward that makes every term equal (r[x] = 1 / R[s, a, x], the same for every (s, a)) has standard error 0."""
    S, A, gamma = 5, 2, 0.8
    P = problems.random_mdp(S, A, seed=81)
    M = problems.occupancy(P, problems.random_policy(S, A, seed=82), gamma)
    m, R = problems.ratio_by_definition(M, np.full((S, A), 1.0 / (S * A)))
    logR = np.log(R)
    logR[:, :] = logR[0, 0]  # every (s, a) row equal to the first, so r[x] = 1 / R[0, 0, x] makes each term 1
    r = 1.0 / R[0, 0]
    shown = "q_standard_error(log R with equal rows, m, r[x] = 1 / R[0, 0, x], n_samples=7)"
    got = fb.array(student.call("q_standard_error", logR, m, r, 7, shown=shown), checked=shown, name="se", shape=(S, A))
    fb.close(
        got,
        np.zeros((S, A)),
        checked=shown,
        name="se",
        labels=("s", "a"),
        atol=1e-9,
        rtol=0,
        hint="the variance of a constant term is 0: E[term^2] - E[term]^2 with both moments weighted by m",
    )


@pytest.mark.points(0.5)
def test_q6_q_standard_error_ignores_unvisited_states(student):
    """States with m = 0 are never sampled: their log-ratio (here +inf and -inf) plays no part; no NaN."""
    V = _visible_q6()
    M, m, logR, r = V._problem()
    m0 = m.copy()
    m0[[2, 5]] = 0.0
    m0 /= m0.sum()
    wild = logR.copy()
    wild[:, :, 2], wild[:, :, 5] = np.inf, -np.inf
    tame = logR.copy()
    tame[:, :, 2] = tame[:, :, 5] = 0.0
    shown = "q_standard_error(log R with +inf / -inf at the states 2 and 5 where m = 0, m, r, 10)"
    got = fb.array(
        student.call("q_standard_error", wild, m0, r, 10, shown=shown),
        checked=shown,
        name="se",
        shape=(6, 3),
        finite=True,
        hint="a state with m = 0 is never drawn: leave it out (exp(+inf) * 0 is NaN)",
    )
    terms = np.exp(tame) * r  # the unvisited states carry weight m = 0 below
    want = np.sqrt(np.maximum((terms**2) @ m0 - (terms @ m0) ** 2, 0.0) / 10)
    fb.close(
        got, want, checked=shown, name="se", labels=("s", "a"), atol=1e-12, rtol=1e-9, hint="m = 0 states play no part"
    )


def _delta_method(f: np.ndarray, m: np.ndarray, r: np.ndarray, K: int) -> np.ndarray:
    """Var(N / D) to first order, N and D the sample means of exp(f) r and exp(f) under m: the gradient of N / D at
    the means, (1 / mu_D, -mu_N / mu_D^2), against the covariance of (exp(f) r, exp(f)) divided by K. The logits are
    shifted by their row maximum over the states with m > 0 first (the ratio does not change)."""
    seen = m > 0
    g = np.where(seen, f, -np.inf)
    g = g - g.max(axis=-1, keepdims=True)
    w = np.where(seen, np.exp(g), 0.0)
    mu_n, mu_d = (w * r) @ m, w @ m
    var_n = (w**2 * r**2) @ m - mu_n**2
    var_d = (w**2) @ m - mu_d**2
    cov = (w**2 * r) @ m - mu_n * mu_d
    var = (var_n / mu_d**2 - 2 * mu_n * cov / mu_d**3 + mu_n**2 * var_d / mu_d**4) / K
    return np.sqrt(np.maximum(var, 0.0))


@pytest.mark.points(2)
def test_q6_self_normalised_standard_error_exact(student):
    """self_normalised_standard_error on the graded inputs: general critic logits, unvisited states with wild logits
    and rewards of both signs, a goal-set reward with logits of +600; against the delta method term by term."""
    V = _visible_q6()
    names = ("general logits, K = 50", "m = 0 at states 1 and 4 (logits +inf and 900 there), outcomes, K = 7",
             "a goal-set reward {0, 5}, logits + 600, K = 1000")  # fmt: skip
    for (f, m, r, K), name in zip(UNDERSTANDING_CASES["self_normalised_standard_error"], names, strict=True):
        shown = f"self_normalised_standard_error(f, m, r, n_samples={K}) ({name})"
        got = fb.array(
            student.call("self_normalised_standard_error", f, m, r, K, shown=shown),
            checked=shown,
            name="se",
            shape=f.shape[:2],
            finite=True,
            hint="states with m = 0 play no part, whatever their logit; shift each row by its largest logit over the "
            "states with m > 0",
        )
        want = _delta_method(f, m, r, K)
        err = np.abs(got - want)
        if np.any(err > 1e-9 + 1e-7 * want):
            i = np.unravel_index(np.argmax(err / (1e-9 + 1e-7 * want)), err.shape)
            seen = m > 0
            moderate = np.where(seen, f, 0.0)
            if np.abs(moderate).max() > 50:  # the hint's formulas need no shift on moderate logits only
                moderate = np.where(seen, moderate - moderate.max(axis=-1, keepdims=True), 0.0)
            raise fb.fail(
                shown + ": against the delta method written out term by term (relative tolerance 1e-7)",
                got=f"{got[i]:.6g} at (s, a) = {tuple(map(int, i))}, not the first-order standard error",
                hint=V.sn_hint(got, moderate, m, r, K),
            )
