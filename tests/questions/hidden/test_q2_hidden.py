"""Q2 hidden tests: another goal the data never reaches (m[g] = 0), and the exact optimum of the batch loss with
negatives sampled from the batch (the understanding part: notes 02 section 2.4 derives the plain mean over B^2
logits and the optimum for fixed class weights with negatives from the marginal, not negatives drawn from the batch
itself)."""

from __future__ import annotations

import itertools

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb

pytestmark = [pytest.mark.question("q2"), pytest.mark.hidden]


def _visible():
    return problems.visible_test_module(__file__, "test_q2_bayes")


def _random_problem(S: int, A: int, gamma: float, seed: int):
    P = problems.random_mdp(S, A, seed=seed, zeros=0.4)
    M = problems.occupancy(P, problems.random_policy(S, A, seed=seed + 1), gamma)
    p_sa = np.random.default_rng(seed + 2).dirichlet(np.ones(S * A) * 0.5).reshape(S, A)
    return M, p_sa


_M6, _P6 = _random_problem(6, 3, 0.85, seed=71)
_M5, _P5 = _visible().unreached_goal_problem(seed=41)[:2]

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
    visible = _visible()
    M, p_sa, m, inputs = visible.unreached_goal_problem(seed=41)
    visible.check_ratio(student, M, p_sa, problems.ratio_by_definition(M, p_sa)[1], inputs + " (seed 41)")
    visible.check_classifier(student, M, p_sa, m, inputs + " (seed 41)")


@pytest.mark.points(2)
def test_q2_sampled_negatives_optimum_values(student):
    """sampled_negatives_optimum on the graded inputs: the exact minimiser (relative error 1e-9)."""
    for M, p_sa, B, k, lam in UNDERSTANDING_CASES["sampled_negatives_optimum"]:
        inputs = f"an MDP with S={M.shape[0]}, A={M.shape[1]}; B={B}, k={k}, lambda={lam}"
        got = _visible()._negatives_optimum(student, M, p_sa, B, k, lam, inputs)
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
        got = _visible()._negatives_optimum(student, M, p_sa, B, k, lam, inputs)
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
