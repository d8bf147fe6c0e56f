"""Q5 (15 points): L2 logits, the greedy action in representation space, interpolation and nearest states, and an
exact L2 representation of a given table.

Truths: the formulas computed here, entry by entry, on fixed random representations; planted ties that are exact in
the inputs' decimal values but come out of floating point a few 1e-16 apart (the course's tie rule must pick the
lowest index) and near-ties a real 1e-7 apart (never a tie); for the embedding, the definition of the L2 logit
evaluated on what the student returns and ``np.linalg.matrix_rank`` for the dimension.
"""

from __future__ import annotations

import numpy as np
import pytest

from crl_autograder import feedback as fb
from crl_autograder.sandbox import Torch, tensor

pytestmark = pytest.mark.question("q5")


def _reps(seed: int, B: int = 5, Bp: int = 4, d: int = 3):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(B, d)), rng.normal(size=(Bp, d))


@pytest.mark.points(1.5)
def test_q5_l2_logits_numpy(student):
    """l2_logits(phi, psi, bias)[i, j] = bias - ||phi_i - psi_j||^2 (squared distance), numpy in, numpy out."""
    phi, psi = _reps(61)
    want = 0.7 - ((phi[:, None] - psi[None]) ** 2).sum(-1)
    shown = "l2_logits(phi (5, 3), psi (4, 3), bias=0.7) with normal entries (seed 61)"
    got = fb.array(student.call("l2_logits", phi, psi, 0.7, shown=shown), checked=shown, name="L", shape=(5, 4))
    fb.close(
        got,
        want,
        checked=shown,
        name="L",
        labels=("i", "j"),
        atol=1e-9,
        rtol=1e-9,
        hint="bias - squared distance: ||x - y||^2 = |x|^2 - 2 x.y + |y|^2, no square root",
    )


@pytest.mark.points(1)
def test_q5_l2_logits_torch_is_differentiable(student):
    """With torch inputs l2_logits returns a torch tensor that carries gradients."""
    phi, psi = _reps(62)
    want = -((phi[:, None] - psi[None]) ** 2).sum(-1)
    shown = "l2_logits(phi, psi) with torch float64 tensors (phi requires grad)"
    # the worker's first torch import happens here: on a loaded machine it alone can take well over 20 s
    out = student.call("l2_logits", tensor(phi, grad=True), tensor(psi), shown=shown, timeout=90)
    if not isinstance(out, Torch):
        raise fb.fail(
            shown,
            expected="a torch tensor (the critic trains through it)",
            got=fb.type_name(out),
            hint="use torch operations when the inputs are tensors (no np.asarray)",
        )
    if not out.requires_grad:
        raise fb.fail(shown, expected="a tensor with requires_grad=True", got="a tensor without gradient")
    fb.close(out.array, want, checked=shown, name="L", labels=("i", "j"), atol=1e-9, rtol=1e-9)


@pytest.mark.points(0.5)
def test_q5_l2_logits_never_exceed_the_bias(student):
    """Where phi_i = psi_j the squared distance is 0: no logit may exceed the bias, whatever the rounding."""
    phi = np.round(np.random.default_rng(39).normal(scale=30, size=(6, 4)), 3)
    psi = phi[[2, 0, 5, 1]].copy()  # four goals equal to four of the phi rows
    shown = "l2_logits(phi (6, 4) with entries of size ~30, psi = rows 2, 0, 5, 1 of phi, bias=0.0)"
    got = fb.array(student.call("l2_logits", phi, psi, 0.0, shown=shown), checked=shown, name="L", shape=(6, 4))
    if got.max() > 0.0:
        i, j = np.unravel_index(np.argmax(got), got.shape)
        raise fb.fail(
            shown,
            expected="every entry <= bias = 0 (a squared distance is never negative)",
            got=f"L[{i}, {j}] = {got[i, j]:.3g}",
            hint="|x|^2 - 2 x.y + |y|^2 can round to a tiny negative number when x = y: clamp the squared distance "
            "at 0 before subtracting it from the bias",
        )


@pytest.mark.points(0.5)
def test_q5_l2_logits_fit_in_memory(student):
    """l2_logits(phi (2048, 128), psi (1024, 128)) runs within the worker's 2 GB memory limit: no (B, B', d)
    temporary (that alone would take 2 GiB)."""
    rng = np.random.default_rng(65)
    phi, psi = rng.normal(size=(2048, 128)), rng.normal(size=(1024, 128))
    shown = "l2_logits(phi (2048, 128), psi (1024, 128)) in a worker limited to 2 GB"
    try:
        got = student.call("l2_logits", phi, psi, shown=shown, timeout=30)
    except fb.Feedback as e:
        raise fb.fail(
            shown,
            got=str(e),
            hint="phi[:, None, :] - psi[None, :, :] is a (B, B', d) array (2 GiB here); expand the squared distance "
            "so that only (B, B') arrays appear",
        ) from None
    got = fb.array(got, checked=shown, name="L", shape=(2048, 1024))
    want = -((phi[:5, None, :] - psi[None, :7, :]) ** 2).sum(-1)
    fb.close(got[:5, :7], want, checked=shown + ": the first 5 x 7 entries", name="L", labels=("i", "j"), atol=1e-9)


def _greedy_truth(phi_sa: np.ndarray, psi_g: np.ndarray) -> np.ndarray:
    d2 = ((phi_sa[:, :, None, :] - psi_g[None, None]) ** 2).sum(-1)  # (S, A, G)
    return d2.argmin(axis=1)


@pytest.mark.points(1.5)
def test_q5_greedy_action_in_representation_batch(student):
    """greedy_action_in_representation(phi_sa (S, A, d), psi_g (G, d)) = argmin_a ||phi(s, a) - psi(g)||^2, (S, G)."""
    rng = np.random.default_rng(63)
    phi_sa, psi_g = rng.normal(size=(4, 5, 3)), rng.normal(size=(6, 3))
    shown = "greedy_action_in_representation(phi_sa (4, 5, 3), psi_g (6, 3)) (seed 63)"
    got = fb.array(
        student.call("greedy_action_in_representation", phi_sa, psi_g, shown=shown),
        checked=shown,
        name="actions",
        shape=(4, 6),
        kind="i",
    )
    fb.equal(
        got,
        _greedy_truth(phi_sa, psi_g),
        checked=shown,
        name="actions",
        labels=("s", "g"),
        hint="the best action is the CLOSEST representation (argmin of the distance, argmax of the logit)",
    )


@pytest.mark.points(0.5)
def test_q5_greedy_action_in_representation_single(student):
    """For one state (A, d) and one goal (d,), greedy_action_in_representation returns one int."""
    phi = np.array([[0.0, 0.0], [1.0, 1.0], [0.9, 1.2], [3.0, 3.0]])
    goal = np.array([1.0, 1.1])
    shown = "greedy_action_in_representation(phi (4, 2), psi_g=[1.0, 1.1])"
    got = student.call("greedy_action_in_representation", phi, goal, shown=shown)
    if isinstance(got, np.ndarray) and got.size == 1:
        got = got.item()
    if not isinstance(got, int) or got != 1:
        raise fb.fail(
            shown, inputs="phi rows [0,0], [1,1], [0.9,1.2], [3,3]", expected="1 (an int)", got=fb.type_name(got)
        )


#: Equidistant pairs (goal, phi_0, phi_1): ||phi_0 - psi|| = ||phi_1 - psi|| for the decimal values, but in floating
#: point phi_1 comes out a few 1e-16 closer, by the expansion |x|^2 - 2 x.y + |y|^2 and by the direct difference alike.
ROUNDING_TIES = (
    ((-1.1, -0.1, 2.3), (0.6, -0.7, 2.6), (-2.8, 0.2, 1.7)),
    ((2.5, -2.7, 1.9), (2.2, -1.4, -0.1), (2.8, -0.7, 0.6)),
    ((1.4, -2.5, -0.6), (2.9, -2.6, 1.1), (1.3, -0.8, -2.1)),
    ((-2.6, -2.6, 2.2), (-2.1, -2.6, 0.9), (-2.1, -1.3, 2.2)),
)
TIE_HINT = (
    "the tie rule: actions (states) within 1e-10 of the smallest squared distance are tied and the lowest index "
    "wins; a plain argmin lets rounding choose between equidistant ones, and a relative tolerance (np.isclose) calls "
    "a real 1e-7 difference a tie"
)


@pytest.mark.points(1)
def test_q5_greedy_ties_follow_the_tie_rule(student):
    """Equidistant actions (equal up to rounding) go to the lowest index; actions 1e-7 apart are not tied."""
    goals = np.array([t[0] for t in ROUNDING_TIES] + [(0.5, 0.5, 0.5)])
    phi_sa = np.zeros((5, 3, 3))
    for s, (_, first, second) in enumerate(ROUNDING_TIES):
        phi_sa[s] = [first, second, (9.0, 9.0, 9.0)]
    v = np.array([1.0, -2.0, 0.5])
    phi_sa[4] = [goals[4] + v, goals[4] + (1 - 1e-7) * v, goals[4] + 2 * v]  # action 1 is 1e-7 closer: no tie
    shown = "greedy_action_in_representation(phi_sa (5, 3, 3), psi_g (5, 3)): equidistant actions and a near-tie"
    got = fb.array(
        student.call("greedy_action_in_representation", phi_sa, goals, shown=shown),
        checked=shown,
        name="actions",
        shape=(5, 5),
        kind="i",
    )
    fb.equal(
        np.diag(got),
        np.array([0, 0, 0, 0, 1]),
        checked=shown + ": the action of state s for goal s",
        name="actions",
        labels=("s",),
        inputs="states 0-3: actions 0 and 1 equidistant from goal s (decimal inputs); state 4: action 1 closer by "
        "a relative 1e-7",
        hint=TIE_HINT,
    )


@pytest.mark.points(0.5)
def test_q5_greedy_action_in_representation_is_vectorised(student):
    """S = G = 1000, A = 5, d = 8 (a million (s, g) pairs) within 10 s: no Python loop over pairs."""
    rng = np.random.default_rng(66)
    phi_sa, psi_g = rng.normal(size=(1000, 5, 8)), rng.normal(size=(1000, 8))
    shown = "greedy_action_in_representation(phi_sa (1000, 5, 8), psi_g (1000, 8)) within 10 s"
    try:
        got = student.call("greedy_action_in_representation", phi_sa, psi_g, shown=shown, timeout=10)
    except fb.Feedback as e:
        raise fb.fail(
            shown,
            got=str(e),
            hint="compute the (S * A, G) squared distances with array operations and take the best action along one "
            "axis (no Python loop over (s, g) pairs)",
        ) from None
    got = fb.array(got, checked=shown, name="actions", shape=(1000, 1000), kind="i")
    fb.equal(got[:20, :20], _greedy_truth(phi_sa[:20], psi_g[:20]), checked=shown, name="actions", labels=("s", "g"))


@pytest.mark.points(1.5)
def test_q5_interpolate_includes_both_ends(student):
    """interpolate(a, b, n) gives n evenly spaced points from a to b, both endpoints included."""
    a, b = np.array([0.0, 2.0, -1.0]), np.array([3.0, -1.0, 1.0])
    alpha = np.linspace(0, 1, 4)[:, None]
    want = (1 - alpha) * a + alpha * b
    shown = "interpolate(psi_start=[0, 2, -1], psi_goal=[3, -1, 1], n_waypoints=4)"
    got = fb.array(student.call("interpolate", a, b, 4, shown=shown), checked=shown, name="points", shape=(4, 3))
    fb.close(
        got,
        want,
        checked=shown,
        name="points",
        labels=("k", "dim"),
        atol=1e-12,
        hint="alpha_k = k / (n - 1) for k = 0, ..., n - 1: the first point is psi_start, the last psi_goal",
    )


@pytest.mark.points(1.5)
def test_q5_nearest_states(student):
    """nearest_states(points, psi_all) is the index of the nearest psi (L2) for each point."""
    rng = np.random.default_rng(64)
    psi_all, points = rng.normal(size=(7, 2)), rng.normal(size=(9, 2))
    want = ((points[:, None] - psi_all[None]) ** 2).sum(-1).argmin(1)
    shown = "nearest_states(points (9, 2), psi_all (7, 2)) (seed 64)"
    got = fb.array(
        student.call("nearest_states", points, psi_all, shown=shown), checked=shown, name="states", shape=(9,), kind="i"
    )
    fb.equal(got, want, checked=shown, name="states", labels=("point",), hint="argmin over states of the distance")


@pytest.mark.points(0.5)
def test_q5_nearest_states_ties(student):
    """Equidistant states (equal up to rounding) go to the lowest index; states 1e-7 apart are not tied."""
    for point, first, second in ROUNDING_TIES:
        psi_all = np.array([(9.0, 9.0, 9.0), first, second])
        shown = f"nearest_states(points=[{point}], psi_all=[(9, 9, 9), {first}, {second}])"
        got = fb.array(
            student.call("nearest_states", np.array([point]), psi_all, shown=shown),
            checked=shown,
            name="states",
            shape=(1,),
            kind="i",
        )
        fb.equal(got, np.array([1]), checked=shown, name="states", labels=("point",), hint=TIE_HINT)
    point, v = np.array([0.5, 0.5, 0.5]), np.array([1.0, -2.0, 0.5])
    psi_all = np.array([point + v, point + (1 - 1e-7) * v])
    shown = "nearest_states(points=[[0.5, 0.5, 0.5]], psi_all=[p + v, p + (1 - 1e-7) v])"
    got = fb.array(
        student.call("nearest_states", point[None], psi_all, shown=shown),
        checked=shown,
        name="states",
        shape=(1,),
        kind="i",
    )
    fb.equal(got, np.array([1]), checked=shown, name="states", labels=("point",), hint=TIE_HINT)


def check_lift(student, phi: np.ndarray, psi: np.ndarray, bias: float, shown: str, checked: str, hint: str):
    """``l2_as_inner_product(phi, psi, bias)`` returns a pair ``(B, d + 2)``, ``(B', d + 2)`` whose inner products are
    ``bias - ||phi_i - psi_j||^2`` for every pair (by definition); returns ``phi_plus``."""
    out = student.call("l2_as_inner_product", phi, psi, bias, shown=shown)
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise fb.fail(shown, expected="a pair (phi_plus, psi_plus)", got=fb.type_name(out))
    width = phi.shape[1] + 2
    phi_plus = fb.array(out[0], checked=shown, name="phi_plus", shape=(len(phi), width))
    psi_plus = fb.array(out[1], checked=shown, name="psi_plus", shape=(len(psi), width))
    brute = bias - ((phi[:, None, :] - psi[None, :, :]) ** 2).sum(-1)  # every pair, by definition
    fb.close(
        phi_plus @ psi_plus.T, brute, checked=checked, name="inner products", labels=("i", "j"), atol=1e-9,
        rtol=1e-9, hint=hint,
    )  # fmt: skip
    return phi_plus


@pytest.mark.points(1)
def test_q5_l2_as_inner_product(student):
    """l2_as_inner_product(phi, psi, b): phi_plus @ psi_plus.T equals b - ||phi_i - psi_j||^2, each side on its own."""
    phi, psi = _reps(101, B=5, Bp=4, d=3)
    bias = 0.3
    shown = "l2_as_inner_product(phi (5, 3), psi (4, 3), bias=0.3) with phi, psi ~ N(0, 1) (seed 101)"
    hint = (
        "b - |phi|^2 + 2 phi.psi - |psi|^2: put the phi-only terms in one coordinate (paired with 1 on the psi "
        "side) and the psi-only term in another (paired with 1 on the phi side)"
    )
    phi_plus = check_lift(student, phi, psi, bias, shown, shown + ": phi_plus @ psi_plus.T", hint)
    part = student.call("l2_as_inner_product", phi[:2], psi[:1], bias, shown=shown.replace("(5, 3)", "(2, 3)"))
    if not (isinstance(part, (tuple, list)) and np.allclose(np.asarray(part[0]), phi_plus[:2], atol=1e-12)):
        raise fb.fail(
            shown + " and again with only the first two rows of phi",
            expected="phi_plus rows that depend on their own phi row and the bias only",
            got="rows that change with the other inputs",
            hint="phi_plus[i] may use phi[i] and b, never psi or other rows",
        )


# -- Q5.3 understanding: an exact L2 representation of a given table ------------------------------------------------
def check_embedding(student, F: np.ndarray, shown: str, inputs: str) -> None:
    """The construction's law: b - ||phi_i - psi_j||^2 = F[i, j] (the squared norm of the difference, here), in a
    dimension d <= rank(F) + 2, numpy float arrays and a float b."""
    B, Bp = F.shape
    out = student.call("l2_embedding", F, shown=shown)
    if not isinstance(out, (tuple, list)) or len(out) != 3:
        raise fb.fail(shown, inputs=inputs, expected="a triple (phi, psi, b)", got=fb.type_name(out))
    phi = fb.array(out[0], checked=shown, name="phi", inputs=inputs, finite=True)
    psi = fb.array(out[1], checked=shown, name="psi", inputs=inputs, finite=True)
    b = out[2]
    if isinstance(b, bool) or not isinstance(b, (int, float)) or not np.isfinite(b):
        raise fb.fail(shown, inputs=inputs, expected="b a finite Python float", got=fb.type_name(b))
    rank = int(np.linalg.matrix_rank(F))
    if phi.ndim != 2 or psi.ndim != 2 or phi.shape[0] != B or psi.shape[0] != Bp or phi.shape[1] != psi.shape[1]:
        raise fb.fail(
            shown,
            inputs=inputs,
            expected=f"phi ({B}, d) and psi ({Bp}, d) with one d",
            got=f"phi {phi.shape}, psi {psi.shape}",
        )
    d = phi.shape[1]
    if d > rank + 2:
        raise fb.fail(
            shown,
            inputs=inputs,
            expected=f"a dimension d <= rank(F) + 2 = {rank + 2} (rank(F) = {rank} by np.linalg.matrix_rank)",
            got=f"d = {d}",
            hint="factor F at its rank: only r = rank(F) coordinates carry the cross term; two more are enough for "
            "the norms",
        )
    got = b - ((phi[:, None, :] - psi[None, :, :]) ** 2).sum(-1)
    scale = 1.0 + float(np.abs(F).max())
    err = np.abs(got - F)
    if err.max() > 1e-8 * scale:
        i, j = np.unravel_index(np.argmax(err), err.shape)
        hint = (
            "expand b - ||phi_i - psi_j||^2 = b - |phi_i|^2 - |psi_j|^2 + 2 phi_i.psi_j: the cross term needs the "
            "factor 2, and the norm terms must be one constant (the same |phi_i|^2 for every i and |psi_j|^2 for "
            "every j) so that b absorbs them"
        )
        if d < rank + 2 and rank > 0:
            hint = (
                f"d = {d} < rank(F) + 2 = {rank + 2}: a direction of F was dropped; keep every singular value above "
                "np.linalg.matrix_rank's tolerance (rank(F) coordinates for the cross term)"
            )
        if abs(b) > 1e6 * scale:
            hint = f"b = {b:.3g} is far larger than F: rounding of that size swamps the entries; balance the factors"
        raise fb.fail(
            shown + ": b - ||phi_i - psi_j||^2 (squared norm of the difference) against F",
            inputs=inputs,
            expected=f"F[i, j] within 1e-8 (1 + max |F|) = {1e-8 * scale:.3g} for every pair",
            got=f"{got[i, j]:.10g} at (i, j) = ({i}, {j}) where F = {F[i, j]:.10g} (largest error {err.max():.3g})",
            hint=hint,
        )


def low_rank_table(seed: int, B: int, Bp: int, singular: tuple[float, ...]) -> np.ndarray:
    """A (B, B') table with the given nonzero singular values (random orthonormal factors)."""
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.normal(size=(B, len(singular))))[0]
    V = np.linalg.qr(rng.normal(size=(Bp, len(singular))))[0]
    return (U * np.array(singular)) @ V.T


@pytest.mark.points(1.5)
def test_q5_l2_embedding(student):
    """l2_embedding(F) returns (phi, psi, b) with b - ||phi_i - psi_j||^2 = F[i, j] in dimension <= rank(F) + 2: on a
    rank-2 table (so d <= 4 < B') and on the all-zero table (d <= 2)."""
    F = low_rank_table(67, 8, 6, (3.0, 1.5))
    check_embedding(
        student, F, "l2_embedding(F (8, 6) of rank 2)", "F = U diag(3, 1.5) V^T, random orthonormal U, V (seed 67)"
    )
    check_embedding(student, np.zeros((3, 4)), "l2_embedding(np.zeros((3, 4)))", "the all-zero table, rank 0")


# ==================== BEGIN HIDDEN TESTS ====================
# Q5 hidden tests: ties in representation space, the lift in high dimension, and exact L2 representations of
# tables of every kind (wide and tall, a wide singular spectrum, large entries, an exact log-ratio table, 1 x 1).

import problems  # noqa: E402 (the hidden tests' import: the student's copy, cut above, has no use for it)

#: The understanding part is a construction: it is graded by its law on the tables below, not by a reference value.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {"l2_embedding": []}


@pytest.mark.points(0.5)
def test_q5_greedy_ties_go_to_lowest_action(student):
    """Equidistant actions: the lowest index wins."""
    phi_sa = np.array([[[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, 0.0]]])  # (1, 4, 2)
    psi_g = np.array([[0.0, 0.0], [0.0, 3.0], [5.0, 5.0]])
    want = np.array([[3, 1, 0]])
    shown = "greedy_action_in_representation(phi_sa (1, 4, 2), psi_g (3, 2)) with equidistant actions"
    got = fb.array(
        student.call("greedy_action_in_representation", phi_sa, psi_g, shown=shown),
        checked=shown,
        name="actions",
        shape=(1, 3),
        kind="i",
    )
    fb.equal(
        got,
        want,
        checked=shown,
        name="actions",
        labels=("s", "g"),
        inputs="phi(s, .) = [1,0], [0,1], [-1,0], [0,0]; goals [0,0], [0,3], [5,5]",
        hint="np.argmin returns the first minimum, i.e. the lowest action index",
    )


@pytest.mark.points(0.5)
def test_q5_l2_as_inner_product_negative_bias_high_dimension(student):
    """The same identity with d = 16 and a negative bias."""
    rng = np.random.default_rng(102)
    phi, psi, bias = rng.normal(size=(7, 16)), rng.normal(size=(3, 16)), -2.0
    shown = "l2_as_inner_product(phi (7, 16), psi (3, 16), bias=-2.0) (seed 102)"
    check_lift(student, phi, psi, bias, shown, shown, "the bias belongs to the phi-only coordinate, whatever its sign")


@pytest.mark.points(1)
def test_q5_l2_embedding_of_every_kind_of_table(student):
    """l2_embedding on tall and wide low-rank tables, a singular spectrum from 100 to 1e-3, entries of size 1e4, the
    exact log R of a small MDP (reshaped to (S * A, S)) and a 1 x 1 table."""
    S, A = 5, 2
    M = problems.occupancy(problems.random_mdp(S, A, seed=91), problems.random_policy(S, A, seed=92), 0.8)
    _, R = problems.ratio_by_definition(M, np.full((S, A), 1.0 / (S * A)))
    cases = [
        (low_rank_table(93, 12, 9, (2.0, 1.0, 0.5)), "F (12, 9) of rank 3 (seed 93)"),
        (low_rank_table(94, 5, 11, (4.0, 3.0, 2.0, 1.0)), "F (5, 11) of rank 4, wider than tall (seed 94)"),
        (low_rank_table(95, 10, 8, (100.0, 1.0, 1e-3)), "F (10, 8) with singular values 100, 1, 1e-3 (seed 95)"),
        (1e4 * low_rank_table(96, 7, 6, (1.0, 0.7)), "F (7, 6) of rank 2 with entries of size 1e4 (seed 96)"),
        (np.log(R).reshape(S * A, S), "the exact log R (10, 5) of a random MDP (S=5, A=2, seeds 91, 92, gamma 0.8)"),
        (np.array([[-2.5]]), "F = [[-2.5]]"),
    ]
    for F, inputs in cases:
        check_embedding(student, F, f"l2_embedding(F {F.shape})", inputs)


# ==================== END HIDDEN TESTS ======================
