"""Q6 (15 points): rewards of goal sets and outcomes, and Q-values from reward-labelled states.

Truths: indicator vectors; ``M @ r`` computed from ``gridworlds.exact`` (CONVENTIONS.md: with the exact ratio and
all states weighted by ``m`` the estimator is exact); Monte Carlo with a 5-standard-error tolerance for sampled
states, and for the estimator's standard error the spread of many simulated estimates.
"""

from __future__ import annotations

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb

pytestmark = pytest.mark.question("q6")


@pytest.mark.points(1)
def test_q6_goal_set_rewards(student):
    """goal_set_rewards(S, goals) is the indicator of the goal set, (S,)."""
    shown = "goal_set_rewards(6, [1, 4])"
    got = fb.array(student.call("goal_set_rewards", 6, [1, 4], shown=shown), checked=shown, name="r", shape=(6,))
    fb.close(
        got,
        np.array([0, 1, 0, 0, 1, 0.0]),
        checked=shown,
        name="r",
        labels=("x",),
        atol=0,
        hint="an indicator: 1.0 on every goal state and 0 elsewhere (a reward, not a distribution over the set)",
    )


@pytest.mark.points(0.5)
def test_q6_goal_set_rewards_repeats_and_empty(student):
    """A goal listed twice is still 1 (an indicator, not a count); an empty goal list gives all zeros."""
    for goals, want in (([3, 1, 3], np.array([0, 1, 0, 1, 0.0])), ([], np.zeros(5))):
        shown = f"goal_set_rewards(5, {goals})"
        got = fb.array(student.call("goal_set_rewards", 5, goals, shown=shown), checked=shown, name="r", shape=(5,))
        fb.close(
            got,
            want,
            checked=shown,
            name="r",
            labels=("x",),
            atol=0,
            hint="a goal listed twice is still 1 (set the entries, do not add them up); no goals, no reward",
        )


@pytest.mark.points(0.5)
def test_q6_outcome_rewards_refuse_a_state_both_good_and_bad(student):
    """outcome_rewards with a state that is both good and bad raises a ValueError naming that state."""
    shown = "outcome_rewards(6, good_states=[0, 4], bad_states=[2, 4])"
    try:
        got = student.call("outcome_rewards", 6, [0, 4], [2, 4], shown=shown)
    except fb.Feedback as e:
        text = str(e)
        if "ValueError" in text and "4" in text.split("ValueError", 1)[1]:
            return
        raise fb.fail(
            shown,
            expected="a ValueError whose message names state 4",
            got=text.split("\n", 1)[0],
            hint="check for states that are both good and bad first, and name them in the message",
        ) from None
    raise fb.fail(
        shown,
        expected="a ValueError naming state 4 (both good and bad)",
        got=f"a return value {fb.type_name(got)}",
        hint="a state listed as both good and bad is a contradiction: raise ValueError naming it, before building r",
    )


@pytest.mark.points(1.5)
def test_q6_outcome_rewards(student):
    """outcome_rewards(S, good, bad) is +1 on good states, -1 on bad ones, 0 elsewhere."""
    shown = "outcome_rewards(5, good_states=[0, 3], bad_states=[2])"
    got = fb.array(student.call("outcome_rewards", 5, [0, 3], [2], shown=shown), checked=shown, name="r", shape=(5,))
    fb.close(
        got,
        np.array([1, 0, -1, 1, 0.0]),
        checked=shown,
        name="r",
        labels=("x",),
        atol=0,
        hint="bad outcomes carry reward -1 (not 0)",
    )


EXPONENT_HINT = "Q = sum_k w_k exp(f_k) r_k / sum_k w_k: exponentiate the logit (R = exp f)"


def _q_hint(got: np.ndarray, logits: np.ndarray, r: np.ndarray, w: np.ndarray | None, default: str) -> str:
    """A hint naming the real cause when ``got`` matches a known wrong normalisation or a missing exponent."""
    w = np.ones_like(r) if w is None else w
    total = (np.exp(logits) * r * w).sum(-1)
    for name, mask in (("with a positive reward", r > 0), ("with a non-zero reward", r != 0)):
        if mask.any() and np.allclose(got, total / w[mask].sum(), rtol=1e-7, atol=1e-12):
            return (
                f"you divided by the number (or weight) of the samples {name} only: the average runs over all K "
                "labelled samples, whatever their reward (a sample with r = 0 still counts in the denominator)"
            )
    if np.allclose(got, (logits * r * w).sum(-1) / w.sum(), rtol=1e-7, atol=1e-12):
        return "you averaged f(s, a, x) r(x): exponentiate the logit first (R = exp f)"
    return default


def _problem():
    S, A, gamma = 6, 3, 0.8
    P = problems.random_mdp(S, A, seed=71)
    pi = problems.random_policy(S, A, seed=72)
    M = problems.occupancy(P, pi, gamma)
    p_sa = np.full((S, A), 1.0 / (S * A))
    m, R = problems.ratio_by_definition(M, p_sa)
    r = np.random.default_rng(73).normal(size=S)
    return M, m, np.log(R), r


@pytest.mark.points(2)
def test_q6_q_from_all_states_weighted_by_marginal_is_exact(student):
    """q_from_samples(log R, r, weights=m) over all states equals M @ r exactly."""
    M, m, logR, r = _problem()
    want = M @ r
    shown = "q_from_samples(log R (S, A, S), r (S,), weights=m)"
    inputs = "random MDP S=6, A=3 (seed 71), random policy, gamma=0.8, uniform p_sa, r ~ N(0, 1) (seed 73)"
    got = fb.array(
        student.call("q_from_samples", logR, r, m, shown=shown), checked=shown, name="Q", shape=(6, 3), inputs=inputs
    )
    fb.close(
        got,
        want,
        checked=shown,
        name="Q",
        labels=("s", "a"),
        atol=1e-9,
        rtol=1e-7,
        inputs=inputs,
        expected_from="M @ r",
        hint=_q_hint(got, logR, r, m, EXPONENT_HINT),
    )


@pytest.mark.points(1.5)
def test_q6_q_from_sampled_states(student):
    """With K states drawn from m and no weights, q_from_samples is the plain mean of exp(f) r (close to M @ r)."""
    M, m, logR, r = _problem()
    K = 20000
    xs = np.random.default_rng(74).choice(len(m), size=K, p=m)
    shown = f"q_from_samples(log R[:, :, x] (S, A, K={K}), r[x]) for x ~ m (seed 74)"
    got = fb.array(
        student.call("q_from_samples", logR[:, :, xs], r[xs], shown=shown), checked=shown, name="Q", shape=(6, 3)
    )
    terms = np.exp(logR[:, :, xs]) * r[xs]
    fb.close(
        got,
        terms.mean(-1),
        checked=shown,
        name="Q",
        labels=("s", "a"),
        atol=1e-9,
        rtol=1e-7,
        hint=_q_hint(got, logR[:, :, xs], r[xs], None, "the mean over the K samples of exp(f(s, a, x_k)) * r_k"),
    )
    goal_r = np.zeros(len(m))
    goal_r[[1, 4]] = 1.0  # a goal set: most samples carry reward 0 and must still count
    shown_goal = "q_from_samples(log R[:, :, x], r[x]) for x ~ m (seed 74) and r = 1 on the goal set {1, 4}"
    got_goal = fb.array(
        student.call("q_from_samples", logR[:, :, xs], goal_r[xs], shown=shown_goal),
        checked=shown_goal,
        name="Q",
        shape=(6, 3),
    )
    want_goal = (np.exp(logR[:, :, xs]) * goal_r[xs]).mean(-1)
    default = "the mean over all K samples of exp(f(s, a, x_k)) * r_k"
    fb.close(
        got_goal,
        want_goal,
        checked=shown_goal,
        name="Q",
        labels=("s", "a"),
        atol=1e-9,
        rtol=1e-7,
        hint=_q_hint(got_goal, logR[:, :, xs], goal_r[xs], None, default),
    )
    se = terms.std(-1) / np.sqrt(K)
    if np.any(np.abs(got - M @ r) > 5 * se + 1e-12):
        fb.close(got, M @ r, checked=shown, name="Q", labels=("s", "a"), atol=0, rtol=0)


@pytest.mark.points(1)
def test_q6_q_with_minus_inf_logits(student):
    """Logits of -inf (R = 0) contribute 0, also when the reward is negative; no NaN."""
    logits = np.array([[0.0, -np.inf, np.log(2.0)]])
    r = np.array([1.0, -1.0, 0.5])
    shown = "q_from_samples([[0, -inf, log 2]], r=[1, -1, 0.5])"
    got = fb.array(
        student.call("q_from_samples", logits, r, shown=shown),
        checked=shown,
        name="Q",
        shape=(1,),
        finite=True,
        hint="exp(-inf) = 0 already; do not take the log of rewards or divide by R",
    )
    fb.close(got, np.array([(1.0 + 0.0 + 1.0) / 3]), checked=shown, name="Q", atol=1e-12)


def _estimates(logR: np.ndarray, r: np.ndarray, m: np.ndarray, K: int, repeats: int, seed: int) -> np.ndarray:
    """``repeats`` independent estimates (S, A) of the K-sample estimator, simulated here: (repeats, S, A)."""
    xs = np.random.default_rng(seed).choice(len(m), size=(repeats, K), p=m)
    R_r = np.exp(logR) * r[None, None, :]  # (S, A, S): the term of each state
    return R_r[:, :, xs].mean(-1).transpose(2, 0, 1)


@pytest.mark.points(1.5)
def test_q6_q_standard_error_matches_simulation(student):
    """q_standard_error(log R, m, r, K) is the spread of K-sample estimates (simulated here), falling as 1/sqrt(K)."""
    M, m, logR, r = _problem()
    K, repeats = 10, 20000
    shown = f"q_standard_error(log R, m, r, n_samples={K})"
    inputs = "random MDP S=6, A=3 (seed 71), uniform p_sa, r ~ N(0, 1) (seed 73)"
    got = fb.array(
        student.call("q_standard_error", logR, m, r, K, shown=shown),
        checked=shown,
        name="se",
        shape=(6, 3),
        inputs=inputs,
    )
    est = _estimates(logR, r, m, K, repeats, seed=75)
    spread = est.std(axis=0, ddof=1)
    # the sample standard deviation of `repeats` estimates has a relative standard error of about
    # sqrt((kurtosis - 1) / (4 repeats)); measured here from the simulated estimates themselves
    centred = est - est.mean(axis=0)
    kurt = (centred**4).mean(axis=0) / (centred**2).mean(axis=0) ** 2
    tol = 5 * spread * np.sqrt((kurt - 1) / (4 * repeats))
    bad = np.abs(got - spread) > tol + 1e-12
    if bad.any():
        i = np.unravel_index(np.argmax(np.abs(got - spread) / (tol + 1e-12)), got.shape)
        ratio = float(got[i] / spread[i]) if spread[i] > 0 else float("nan")
        hint = (
            f"your value is about sqrt(K) = {np.sqrt(K):.2f} times the spread: the standard error of a mean of K "
            "terms divides the one-term standard deviation by sqrt(K)"
            if abs(ratio - np.sqrt(K)) < 0.3
            else "one term is exp(f(s, a, x)) r(x) with x ~ m: its variance is E_m[term^2] - (E_m[term])^2, weighted "
            "by m (not uniformly over states)"
        )
        raise fb.fail(
            shown,
            inputs=inputs,
            expected=f"the standard deviation of {repeats} simulated {K}-sample estimates, e.g. {spread[i]:.5f} at "
            f"(s, a) = {tuple(map(int, i))} (+- {tol[i]:.5f})",
            got=f"{got[i]:.5f}",
            hint=hint,
        )
    shown4 = f"q_standard_error(log R, m, r, n_samples={4 * K})"
    got4 = fb.array(
        student.call("q_standard_error", logR, m, r, 4 * K, shown=shown4), checked=shown4, name="se", shape=(6, 3)
    )
    fb.close(
        got4,
        got / 2,
        checked=f"{shown4} against half of {shown} (slope -1/2)",
        name="se",
        labels=("s", "a"),
        atol=1e-12,
        rtol=1e-9,
        hint="the standard error of a K-sample mean falls as 1 / sqrt(K)",
    )


# -- Q6.4 understanding: the self-normalised estimate's error -------------------------------------------------------
def critic_logits(logR: np.ndarray, seed: int = 76) -> np.ndarray:
    """A stand-in for a learned critic: log R plus a per-(s, a) offset (an InfoNCE constant, up to about +-1.5) and
    noise, so E_m[exp f] is not 1."""
    rng = np.random.default_rng(seed)
    S, A, _ = logR.shape
    return logR + rng.normal(scale=0.7, size=(S, A, 1)) + rng.normal(scale=0.3, size=logR.shape)


def sn_hint(got: np.ndarray, f: np.ndarray, m: np.ndarray, r: np.ndarray, K: int) -> str:
    """A hint naming the cause when ``got`` matches a known wrong formula (computed on moderate logits)."""
    w = np.where(m > 0, np.exp(np.where(m > 0, f, 0.0)), 0.0)
    num, den = (w * r) @ m, w @ m
    plain = np.sqrt(np.maximum((w**2 * r**2) @ m - num**2, 0.0) / K)
    unnormalised = np.sqrt((w**2 * (r - num[..., None]) ** 2) @ m / K)
    theta = num / den
    no_den = np.sqrt((w**2 * (r - theta[..., None]) ** 2) @ m / K)
    numerator_centred = np.sqrt((w**2 * (r - num[..., None]) ** 2) @ m / K) / den

    def near(x: np.ndarray) -> bool:
        return bool(np.allclose(got, x, rtol=1e-3, atol=1e-12))

    if near(plain):
        return (
            "that is the plain estimator's standard error (a mean of exp(f) r over K): here the denominator is the "
            "random sum of the weights, whose fluctuations are correlated with the numerator's"
        )
    if near(unnormalised) or near(no_den):
        return "E_m[exp f] is not 1 for these logits (a critic is not normalised): keep the denominator's mean"
    if near(numerator_centred):
        return "centre the term at the ratio's limit theta = E_m[exp(f) r] / E_m[exp f], not at E_m[exp(f) r]"
    return (
        "the estimate is a ratio of two correlated means; linearise it around their means (the delta method) and take "
        "the variance under m of the one term it reduces to, divided by K"
    )


@pytest.mark.points(1)
def test_q6_self_normalised_standard_error_matches_simulation(student):
    """self_normalised_standard_error(f, m, r, K) is the spread of simulated self-normalised estimates (K = 200, 8000
    repeats, seed 78; 5 standard errors of a sample standard deviation plus 2/K for the first-order formula)."""
    M, m, logR, r = _problem()
    f = critic_logits(logR)
    K, repeats = 200, 8000
    shown = f"self_normalised_standard_error(f, m, r, n_samples={K})"
    inputs = "random MDP S=6, A=3 (seed 71), f = log R + a per-(s, a) offset + noise (seed 76), r ~ N(0, 1) (seed 73)"
    got = fb.array(
        student.call("self_normalised_standard_error", f, m, r, K, shown=shown),
        checked=shown,
        name="se",
        shape=(6, 3),
        inputs=inputs,
        finite=True,
    )
    rng = np.random.default_rng(78)
    weights = np.exp(f)
    chunks = []
    for _ in range(8):
        xs = rng.choice(len(m), size=(repeats // 8, K), p=m)
        w = weights[:, :, xs]  # (S, A, repeats / 8, K)
        chunks.append((w * r[xs]).sum(-1) / w.sum(-1))
    est = np.concatenate(chunks, axis=-1)  # (S, A, repeats)
    spread = est.std(axis=-1, ddof=1)
    centred = est - est.mean(axis=-1, keepdims=True)
    kurt = (centred**4).mean(axis=-1) / (centred**2).mean(axis=-1) ** 2
    tol = spread * (5 * np.sqrt((kurt - 1) / (4 * repeats)) + 2.0 / K)
    bad = np.abs(got - spread) > tol
    if bad.any():
        i = np.unravel_index(np.argmax(np.abs(got - spread) / tol), got.shape)
        raise fb.fail(
            shown,
            inputs=inputs,
            expected=f"the standard deviation of {repeats} simulated {K}-sample self-normalised estimates, e.g. "
            f"{spread[i]:.5f} at (s, a) = {tuple(map(int, i))} (+- {tol[i]:.5f})",
            got=f"{got[i]:.5f}",
            hint=sn_hint(got, f, m, r, K),
        )


@pytest.mark.points(0.5)
def test_q6_self_normalised_standard_error_ignores_row_constants(student):
    """Adding a constant c(s, a) to each row of the logits (here from -800 to +1000) changes nothing, and no entry
    overflows."""
    M, m, logR, r = _problem()
    f = critic_logits(logR)
    shift = np.linspace(-800.0, 1000.0, f.shape[0] * f.shape[1]).reshape(f.shape[0], f.shape[1], 1)
    shown = "self_normalised_standard_error(f, m, r, 50)"
    base = fb.array(student.call("self_normalised_standard_error", f, m, r, 50, shown=shown), checked=shown, name="se")
    shown_shift = "self_normalised_standard_error(f + c(s, a), m, r, 50) with c from -800 to 1000"
    got = fb.array(
        student.call("self_normalised_standard_error", f + shift, m, r, 50, shown=shown_shift),
        checked=shown_shift,
        name="se",
        shape=base.shape,
        finite=True,
        hint="exp(1000) overflows and exp(-800) underflows to 0: the estimate cannot see a constant added to a row "
        "of f, so subtract each (s, a) row's own largest logit before exponentiating",
    )
    fb.close(
        got,
        base,
        checked=f"{shown_shift} against {shown}",
        name="se",
        labels=("s", "a"),
        atol=1e-12,
        rtol=1e-9,
        hint="a constant added to a row of f cancels between numerator and denominator: shift each (s, a) row by its "
        "own largest logit (not one global maximum) before exponentiating",
    )


# ==================== BEGIN HIDDEN TESTS ====================
# Q6 hidden tests: weights that are not normalised, a goal set as a reward, states the marginal never visits, and
# the self-normalised estimate's standard error against the delta method written out term by term.


def _sn_inputs() -> list[tuple]:
    """The graded inputs of self_normalised_standard_error: (logits, m, rewards, n_samples)."""
    M, m, logR, r = _problem()
    general = (critic_logits(logR, seed=79), m, r, 50)
    # a marginal with two unvisited states whose logits are wild (ignored), rewards of both signs, one -inf logit
    S, A = 6, 3
    m0 = m.copy()
    m0[[1, 4]] = 0.0
    m0 /= m0.sum()
    f0 = critic_logits(logR, seed=80)
    f0[:, :, 1] = np.inf
    f0[:, :, 4] = 900.0
    f0[0, 0, 2] = -np.inf
    outcome = np.array([1.0, 0.0, -1.0, 1.0, 0.0, -1.0])
    unvisited = (f0, m0, outcome, 7)
    # a goal-set reward and large logits (+600 on every row)
    goal = np.zeros(S)
    goal[[0, 5]] = 1.0
    large = (critic_logits(logR, seed=81) + 600.0, m, goal, 1000)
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
    M, m, logR, r = _problem()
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
                hint=sn_hint(got, moderate, m, r, K),
            )


# ==================== END HIDDEN TESTS ======================
