"""Q2 (15 points): the marginal of futures, the density ratio, the Bayes-optimal classifier, the exact loss, and the
optimum of a batch loss whose negatives are sampled from the batch.

Truths: CONVENTIONS.md's definitions computed here from ``gridworlds.exact.discounted_occupancy`` on small random
MDPs with a non-uniform ``p_sa`` (so a uniform marginal is caught), a construction with a goal no data pair reaches
(``m[g] = 0``, the 0/0 rule), ``2 log 2`` for the zero logit, the optimality of ``log R`` for the exact loss (any
perturbation raises it), and for ``sampled_negatives_optimum`` properties any correct answer has (its exact values
are graded by the hidden tests).
"""

from __future__ import annotations

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb

pytestmark = pytest.mark.question("q2")
INPUTS = "a random MDP with S=6, A=3 (seed 11), a random policy, gamma=0.85, a non-uniform p_sa (seed 12)"


def _problem(seed: int = 11):
    S, A, gamma = 6, 3, 0.85
    P = problems.random_mdp(S, A, seed=seed)
    pi = problems.random_policy(S, A, seed=seed + 1)
    M = problems.occupancy(P, pi, gamma)
    p_sa = np.random.default_rng(seed + 1).dirichlet(np.ones(S * A) * 0.7).reshape(S, A)
    m, R = problems.ratio_by_definition(M, p_sa)
    return M, p_sa, m, R


@pytest.mark.points(2)
def test_q2_future_marginal(student):
    """future_marginal(M, p_sa) is m[g] = sum_{s,a} p_sa[s, a] M[s, a, g]."""
    M, p_sa, m, _ = _problem()
    shown = "future_marginal(M, p_sa)"
    got = fb.array(
        student.call("future_marginal", M, p_sa, shown=shown), checked=shown, name="m", shape=m.shape, inputs=INPUTS
    )
    fb.close(
        got,
        m,
        checked=shown,
        name="m",
        labels=("g",),
        atol=1e-12,
        rtol=1e-9,
        inputs=INPUTS,
        hint="weight every row M[s, a] by p_sa[s, a] (not uniformly) and sum over s and a",
    )


def unreached_goal_problem(seed: int = 31):
    """``(M, p_sa, m, inputs)``: a 5-state MDP whose state 4 only ``(s=3, a=1)`` reaches, with ``p_sa[3, 1] = 0``, so
    ``m[4] = 0`` while ``M[3, 1, 4] > 0`` (and ``M[s, a, 4] = 0`` for every other pair)."""
    S, A, gamma = 5, 2, 0.8
    P = problems.random_mdp(S, A, seed=seed)
    P[:, :, 4] = 0.0
    P[3, 1] = 0.0
    P[3, 1, 4] = 1.0
    P[4] = np.eye(S)[[0, 1]]
    P /= P.sum(-1, keepdims=True)
    pi = np.zeros((S, A))
    pi[:, 0] = 1.0
    M = problems.occupancy(P, pi, gamma)
    M = np.where(M < 1e-13, 0.0, M)  # exact zeros where the linear solve leaves rounding dust
    M /= M.sum(-1, keepdims=True)
    p_sa = np.full((S, A), 1.0)
    p_sa[3, 1] = 0.0
    p_sa[4] = 0.0
    p_sa[0, 0] = 3.0  # not uniform
    p_sa /= p_sa.sum()
    m, _ = problems.ratio_by_definition(M, p_sa)
    assert m[4] == 0.0 and M[3, 1, 4] > 0  # the construction itself (grader-side)
    return M, p_sa, m, "a 5-state MDP whose state 4 only (s=3, a=1) reaches, with p_sa[3, 1] = 0 (so m[4] = 0)"


def check_ratio(student, M, p_sa, R, inputs):
    """``density_ratio(M, p_sa)`` against the definitions' ``R`` (``inf`` entries compared as such)."""
    shown = "density_ratio(M, p_sa)"
    got = fb.array(
        student.call("density_ratio", M, p_sa, shown=shown), checked=shown, name="R", shape=R.shape, inputs=inputs,
        finite=False,
    )  # fmt: skip
    if np.any(np.isnan(got)):
        bad = tuple(int(i) for i in np.argwhere(np.isnan(got))[0])
        raise fb.fail(
            shown,
            inputs=inputs,
            expected="no NaN: R = 0 where M = 0 and m = 0, inf where M > 0 = m",
            got=f"NaN at {bad}",
            hint="0 / 0 is NaN in numpy: divide only where m > 0 and set the other entries by the rule",
        )
    if not np.array_equal(np.isinf(got), np.isinf(R)):
        bad = tuple(int(i) for i in np.argwhere(np.isinf(got) != np.isinf(R))[0])
        raise fb.fail(
            shown,
            inputs=inputs,
            expected=f"R{bad} = {R[bad]:g} (inf exactly where M > 0 = m; R = 0 where M = 0, also where m = 0)",
            got=f"R{bad} = {got[bad]:g}",
        )
    fin = np.isfinite(R)
    fb.close(
        got[fin],
        R[fin],
        checked=shown,
        name="R (finite entries)",
        atol=1e-10,
        rtol=1e-8,
        inputs=inputs,
        hint="R[s, a, g] = M[s, a, g] / m[g] with m the p_sa-weighted marginal of future states",
    )


@pytest.mark.points(2)
def test_q2_density_ratio(student):
    """density_ratio(M, p_sa) is R = M / m, (S, A, S); where m[g] = 0 it is 0 if M = 0 and inf if M > 0."""
    M, p_sa, _, R = _problem()
    check_ratio(student, M, p_sa, R, INPUTS)
    M, p_sa, _, inputs = unreached_goal_problem()
    check_ratio(student, M, p_sa, problems.ratio_by_definition(M, p_sa)[1], inputs)


def check_classifier(student, M, p_sa, m, inputs):
    """``bayes_optimal_classifier(M, p_sa)`` against ``M / (M + m)`` (0 where ``M + m = 0``)."""
    total = M + m[None, None, :]
    want = np.divide(M, total, out=np.zeros_like(M), where=total > 0)
    shown = "bayes_optimal_classifier(M, p_sa)"
    got = fb.array(
        student.call("bayes_optimal_classifier", M, p_sa, shown=shown),
        checked=shown,
        name="C",
        shape=want.shape,
        inputs=inputs,
        hint="C* is 1 where m = 0 < M and 0 where M + m = 0: never NaN",
    )
    fb.close(
        got,
        want,
        checked=shown,
        name="C",
        labels=("s", "a", "g"),
        atol=1e-10,
        rtol=1e-8,
        inputs=inputs,
        hint="C* / (1 - C*) = R: the classifier gives the probability of 'positive', which grows with R; it is 1 "
        "where m = 0 < M and 0 where M + m = 0",
    )


@pytest.mark.points(2)
def test_q2_bayes_optimal_classifier(student):
    """bayes_optimal_classifier(M, p_sa) is C* = R / (1 + R) = M / (M + m), in [0, 1], also where m = 0."""
    M, p_sa, m, _ = _problem()
    check_classifier(student, M, p_sa, m, INPUTS)
    M, p_sa, m, inputs = unreached_goal_problem()
    check_classifier(student, M, p_sa, m, inputs)


def bce_truth(f: np.ndarray, M: np.ndarray, p_sa: np.ndarray, m: np.ndarray) -> float:
    """The exact loss by its definition; entries of zero weight are left out (0 times an infinite loss is 0)."""
    w_pos = p_sa[:, :, None] * M
    w_neg = np.broadcast_to(p_sa[:, :, None] * m[None, None, :], M.shape)
    pos, neg = w_pos > 0, w_neg > 0
    return float(np.sum(w_pos[pos] * np.logaddexp(0, -f[pos])) + np.sum(w_neg[neg] * np.logaddexp(0, f[neg])))


def _loss(student, logits, M, p_sa, shown: str, inputs: str) -> float:
    """The student's ``expected_bce`` as a float, or the failure saying what came."""
    got = student.call("expected_bce", logits, M, p_sa, shown=shown)
    if not isinstance(got, (float, int)) or isinstance(got, bool):
        got = fb.array(got, checked=shown, name="loss", shape=(), inputs=inputs, finite=False)
    got = float(got)
    if not np.isfinite(got):
        raise fb.fail(
            shown,
            inputs=inputs,
            expected="a finite loss",
            got=f"{got}",
            hint="write both log-sigmoids so that they neither overflow nor underflow (np.logaddexp(0, -f) for "
            "softplus(-f)), and leave out the entries whose weight is 0: 0 times an infinite loss counts as 0",
        )
    return got


@pytest.mark.points(2)
def test_q2_expected_bce_value(student):
    """expected_bce gives 2 log 2 at logits 0 and the equally weighted two-class loss at random logits, also at
    logits of +-1e4 (finite: no overflow)."""
    M, p_sa, m, _ = _problem()
    got0 = _loss(student, np.zeros_like(M), M, p_sa, "expected_bce(zeros (S, A, S), M, p_sa)", INPUTS)
    if abs(got0 - 2 * np.log(2)) > 1e-9:
        raise fb.fail(
            "expected_bce(zeros (S, A, S), M, p_sa)",
            inputs=INPUTS,
            expected=f"2 log 2 = {2 * np.log(2):.6f} (each class costs log 2 at C = 1/2)",
            got=f"{got0:.6f}",
            hint="the positive and negative expectations are weighted equally and each sums its weights to 1",
        )
    rng = np.random.default_rng(13)
    for f, what in (
        (rng.normal(0, 2, size=M.shape), "f ~ N(0, 2^2) (seed 13)"),
        (1e4 * rng.choice([-1.0, 1.0], size=M.shape), "f = +-1e4 with random signs (seed 13)"),
    ):
        shown = f"expected_bce(f, M, p_sa) with {what}"
        want, got = bce_truth(f, M, p_sa, m), _loss(student, f, M, p_sa, shown, INPUTS)
        if abs(got - want) > 1e-9 * max(1, abs(want)):
            raise fb.fail(
                shown,
                inputs=INPUTS,
                expected=f"{want:.8f}",
                got=f"{got:.8f}",
                hint="sum p_sa[s,a] (M[s,a,g] softplus(-f) + m[g] softplus(f)): positives weighted by M, negatives by "
                "the marginal m (weighted by p_sa, not uniform)",
            )


@pytest.mark.points(2)
def test_q2_expected_bce_minimised_by_log_ratio(student):
    """expected_bce is smallest at logits = log R (every perturbation raises it), and it is finite at log R where
    that is -inf (M = 0) or +inf (m = 0 < M, a pair the data never visits): those entries carry no weight."""
    M, p_sa, m, R = _problem(seed=21)
    logR = np.log(R)
    shown = "expected_bce(log R + eps, M, p_sa)"
    base = _loss(student, logR, M, p_sa, "expected_bce(log R, M, p_sa)", INPUTS)
    rng = np.random.default_rng(22)
    for k in range(4):
        eps = rng.normal(0, 0.3, size=M.shape)
        val = _loss(student, logR + eps, M, p_sa, shown, INPUTS)
        if not val > base:
            raise fb.fail(
                "that log R minimises expected_bce",
                inputs=INPUTS + f"; perturbation {k} ~ N(0, 0.3^2) (seed 22)",
                expected=f"expected_bce(log R + eps) > expected_bce(log R) = {base:.6f}",
                got=f"{val:.6f}",
                hint="with equally weighted classes the optimal logit is log R; check the weights of the two terms",
            )
    M, p_sa, m, inputs = unreached_goal_problem()
    with np.errstate(divide="ignore"):
        logR = np.log(problems.ratio_by_definition(M, p_sa)[1])
    shown = "expected_bce(log R, M, p_sa) with log R = -inf where M = 0 and +inf at (3, 1, 4)"
    want, got = bce_truth(logR, M, p_sa, m), _loss(student, logR, M, p_sa, shown, inputs)
    if abs(got - want) > 1e-9 * max(1, abs(want)):
        raise fb.fail(
            shown,
            inputs=inputs,
            expected=f"{want:.8f} (the infinite logits sit where their class has no weight)",
            got=f"{got:.8f}",
            hint="an entry whose class weight p_sa M (positives) or p_sa m (negatives) is 0 contributes nothing",
        )


NEGATIVES = "B positives per batch, k negatives per row with indices drawn uniformly from the batch, weight lambda"


def _negatives_optimum(student, M, p_sa, B: int, k: int, lam: float, inputs: str) -> np.ndarray:
    shown = f"sampled_negatives_optimum(M, p_sa, batch_size={B}, n_negatives={k}, negative_weight={lam})"
    out = student.call("sampled_negatives_optimum", M, p_sa, B, k, lam, shown=shown)
    got = fb.array(out, checked=shown, name="logits", shape=M.shape, inputs=inputs, finite=False)
    if np.any(np.isnan(got)):
        bad = tuple(int(i) for i in np.argwhere(np.isnan(got))[0])
        raise fb.fail(
            shown,
            inputs=inputs,
            expected="no NaN: -inf where M = 0 (also where m = 0), a finite logit wherever M > 0",
            got=f"NaN at (s, a, g) = {bad} (M there: {M[bad]:.3g})",
            hint="-inf where M = 0; a difference of two infinite logs is NaN",
        )
    return got


@pytest.mark.points(1)
def test_q2_sampled_negatives_optimum_properties(student):
    """sampled_negatives_optimum: -inf exactly where M = 0 and finite wherever M > 0 (m = 0 included); raising the
    negatives' weight or their number by a factor c lowers every finite logit by log c; for a huge batch the optimum
    approaches log R - log(lambda k) (the weighted form of notes 02 section 2.4)."""
    unreached = unreached_goal_problem()
    for M, p_sa, inputs in ((*_problem(seed=31)[:2], INPUTS), (unreached[0], unreached[1], unreached[3])):
        got = _negatives_optimum(student, M, p_sa, 8, 3, 0.5, inputs)
        wrong = np.isneginf(got) != (M == 0)
        if wrong.any() or not np.all(np.isfinite(got[M > 0])):
            bad = tuple(int(i) for i in np.argwhere(wrong | ((M > 0) & ~np.isfinite(got)))[0])
            raise fb.fail(
                "sampled_negatives_optimum(M, p_sa, batch_size=8, n_negatives=3, negative_weight=0.5)",
                inputs=inputs,
                expected="-inf exactly where M = 0, a finite logit wherever M > 0 (also where m = 0 < M)",
                got=f"{got[bad]:g} at (s, a, g) = {bad}, where M = {M[bad]:.3g}",
                hint="the docstring asks for a finite logit wherever M > 0: check what your expression does at goals "
                "with m = 0 and at entries with M = 0",
            )
    M, p_sa, _, _ = _problem(seed=31)
    base = _negatives_optimum(student, M, p_sa, 8, 3, 0.5, INPUTS)
    live = M > 0
    for B, k, lam, shift in ((8, 6, 0.5, np.log(2)), (8, 3, 2.0, np.log(4))):
        got = _negatives_optimum(student, M, p_sa, B, k, lam, INPUTS)
        if not np.allclose(got[live], base[live] - shift, atol=1e-9, rtol=1e-9):
            raise fb.fail(
                f"sampled_negatives_optimum(M, p_sa, batch_size={B}, n_negatives={k}, negative_weight={lam}) against "
                "n_negatives=3, negative_weight=0.5",
                inputs=INPUTS,
                expected=f"every finite logit lower by {shift:.6f}: the negative term's total weight lambda k grew "
                f"{np.exp(shift):g} times",
                got=f"a change of {np.max(np.abs(got[live] - base[live] + shift)):.3g} more than that somewhere",
                hint="the optimum moves with the ratio of the two classes' weights (notes 02 section 2.4)",
            )
    big = _negatives_optimum(student, M, p_sa, 10**9, 3, 0.5, INPUTS)
    with np.errstate(divide="ignore"):
        limit = np.log(problems.ratio_by_definition(M, p_sa)[1]) - np.log(1.5)
    if not np.allclose(big[live], limit[live], atol=1e-6, rtol=0):
        raise fb.fail(
            "sampled_negatives_optimum(M, p_sa, batch_size=10**9, n_negatives=3, negative_weight=0.5)",
            inputs=INPUTS,
            expected="close to log R - log(lambda k) = log R - log 1.5 (within 1e-6): in a huge batch a negative is "
            "almost never the row's own future",
            got=f"a difference of {np.max(np.abs(big[live] - limit[live])):.3g}",
            hint="with every negative drawn from the marginal m, the optimum is the weighted form of Eq. 10",
        )


# ==================== BEGIN HIDDEN TESTS ====================
# Q2 hidden tests: another goal the data never reaches (m[g] = 0), and the exact optimum of the batch loss with
# negatives sampled from the batch (the understanding part: notes 02 section 2.4 derives the plain mean over B^2
# logits and the optimum for fixed class weights with negatives from the marginal, not negatives drawn from the batch
# itself).

import itertools  # noqa: E402 (the hidden tests' import: the student's copy, cut above, has no use for it)


def _random_problem(S: int, A: int, gamma: float, seed: int):
    P = problems.random_mdp(S, A, seed=seed, zeros=0.4)
    M = problems.occupancy(P, problems.random_policy(S, A, seed=seed + 1), gamma)
    p_sa = np.random.default_rng(seed + 2).dirichlet(np.ones(S * A) * 0.5).reshape(S, A)
    return M, p_sa


_M6, _P6 = _random_problem(6, 3, 0.85, seed=71)
_M5, _P5 = unreached_goal_problem(seed=41)[:2]

#: The graded inputs of the understanding part (positional arguments); the leak test looks for their reference
#: values in every shipped text.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {
    "sampled_negatives_optimum": [
        (_M6, _P6, 16, 4, 0.25),
        (_M6, _P6, 2, 1, 1.0),
        (_M6, _P6, 256, 255, 1.0),
        (_M5, _P5, 5, 2, 3.0),
    ]
}


def negatives_optimum_by_weights(M, p_sa, B: int, k: int, lam: float) -> np.ndarray:
    """The minimiser of the expected batch loss per entry: ``sigmoid(f) = w_pos / (w_pos + w_neg)`` with the weights
    the batch gives the entry: ``w_pos = p_sa M`` and ``w_neg = p_sa lambda k (M / B + (B - 1) / B m)`` (a negative's
    index is the row's own with probability 1 / B). Returned as the logit ``log w_pos - log w_neg``."""
    m = np.einsum("sa,sag->g", p_sa, M)
    own = 1.0 / B
    w_neg = lam * k * (own * M + (1.0 - own) * m[None, None, :])
    f = np.full(M.shape, -np.inf)
    live = M > 0
    f[live] = np.log(M[live]) - np.log(w_neg[live])
    return f


@pytest.mark.points(1)
def test_q2_ratio_and_classifier_where_marginal_is_zero(student):
    """Another MDP with a goal no data pair reaches (m[g] = 0): R is 0 where M is 0 and inf where M > 0; C* is 1 and
    0 there, never NaN."""
    M, p_sa, m, inputs = unreached_goal_problem(seed=41)
    check_ratio(student, M, p_sa, problems.ratio_by_definition(M, p_sa)[1], inputs + " (seed 41)")
    check_classifier(student, M, p_sa, m, inputs + " (seed 41)")


@pytest.mark.points(2)
def test_q2_sampled_negatives_optimum_values(student):
    """sampled_negatives_optimum on the graded inputs: the exact minimiser (relative error 1e-9)."""
    for M, p_sa, B, k, lam in UNDERSTANDING_CASES["sampled_negatives_optimum"]:
        inputs = f"an MDP with S={M.shape[0]}, A={M.shape[1]}; B={B}, k={k}, lambda={lam}"
        got = _negatives_optimum(student, M, p_sa, B, k, lam, inputs)
        want = negatives_optimum_by_weights(M, p_sa, B, k, lam)
        if not np.array_equal(np.isneginf(got), np.isneginf(want)):
            raise fb.fail(
                f"sampled_negatives_optimum(M, p_sa, {B}, {k}, {lam})",
                inputs=inputs,
                expected="-inf exactly where M = 0",
                got=f"{int(np.sum(np.isneginf(got) != np.isneginf(want)))} entries that disagree",
            )
        live = np.isfinite(want)
        if not np.allclose(got[live], want[live], rtol=1e-9, atol=1e-9):
            with np.errstate(divide="ignore"):
                marginal_only = np.log(problems.ratio_by_definition(M, p_sa)[1]) - np.log(lam * k)
            fin = live & np.isfinite(marginal_only)
            hint = (
                "you returned the optimum for negatives drawn from the marginal m; here each negative's index is drawn "
                "from the whole batch: what law does that negative's future follow, given the row's (s, a)?"
                if np.allclose(got[fin], marginal_only[fin], rtol=1e-9, atol=1e-9)
                else "write the expected loss of one entry as (weight of the positives) softplus(-f) + (weight of the "
                "negatives) softplus(f), with the weights this batch gives them, and set its derivative to zero"
            )
            fb.close(
                got[live],
                want[live],
                checked=f"sampled_negatives_optimum(M, p_sa, {B}, {k}, {lam}) (entries with M > 0)",
                name="logits",
                atol=1e-9,
                rtol=1e-9,
                inputs=inputs,
                hint=hint,
                expected_from="the minimiser of the expected batch loss, entry by entry",
            )


def brute_force_gradient(logits, M, p_sa, B: int, k: int, lam: float) -> np.ndarray:
    """The gradient of the expected batch loss by enumerating every batch of positives and every choice of negative
    indices (no formula for the negatives' law): feasible for a 2-state, 1-action problem and B, k <= 2."""
    joint = (p_sa[:, :, None] * M).ravel()
    outcome = [np.unravel_index(o, M.shape) for o in range(joint.size)]
    sig = 1.0 / (1.0 + np.exp(-logits))
    grad = np.zeros_like(M)
    for batch in itertools.product(range(joint.size), repeat=B):
        p_batch = float(np.prod(joint[list(batch)]))
        if p_batch == 0.0:
            continue
        for J in itertools.product(range(B), repeat=B * k):
            p = p_batch / B ** (B * k)
            for i in range(B):
                s, a, x = outcome[batch[i]]
                grad[s, a, x] -= p * (1 - sig[s, a, x]) / B
                for j in J[i * k : (i + 1) * k]:
                    g = outcome[batch[j]][2]
                    grad[s, a, g] += p * lam * sig[s, a, g] / B
    return grad


@pytest.mark.points(1)
def test_q2_sampled_negatives_optimum_by_enumeration(student):
    """On a 2-state, 1-action problem the gradient of the expected batch loss, by enumerating every batch and every
    choice of negatives, vanishes at the student's logits."""
    M = np.array([[[0.7, 0.3]], [[0.4, 0.6]]])
    p_sa = np.array([[0.3], [0.7]])
    inputs = "S=2, A=1, M = [[0.7, 0.3]], [[0.4, 0.6]]], p_sa = [0.3, 0.7]"
    for B, k, lam in ((2, 1, 1.0), (2, 2, 0.5), (3, 1, 2.0)):
        got = _negatives_optimum(student, M, p_sa, B, k, lam, inputs)
        if not np.all(np.isfinite(got)):
            raise fb.fail(
                f"sampled_negatives_optimum(M, p_sa, {B}, {k}, {lam})",
                inputs=inputs,
                expected="finite logits (M > 0 everywhere)",
                got=str(np.round(got, 4).ravel().tolist()),
            )
        grad = brute_force_gradient(got, M, p_sa, B, k, lam)
        if np.abs(grad).max() > 1e-10:
            raise fb.fail(
                f"sampled_negatives_optimum(M, p_sa, {B}, {k}, {lam})",
                inputs=inputs,
                expected="logits at which the expected batch loss (every batch and every choice of negatives "
                "enumerated) has zero gradient",
                got=f"a gradient of size {np.abs(grad).max():.3g}",
                hint="a negative's index is drawn from all B rows of the batch, the row's own included",
            )


# ==================== END HIDDEN TESTS ======================
