"""Q5 hidden tests: ties in representation space, the lift in high dimension, and exact L2 representations of
tables of every kind (wide and tall, a wide singular spectrum, large entries, an exact log-ratio table, 1 x 1)."""

from __future__ import annotations

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb

pytestmark = [pytest.mark.question("q5"), pytest.mark.hidden]

#: The understanding part is a construction: it is graded by its law on the tables below, not by a reference value.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {"l2_embedding": []}


def _visible_q5():
    return problems.visible_test_module(__file__, "test_q5_l2")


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
    out = student.call("l2_as_inner_product", phi, psi, bias, shown=shown)
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise fb.fail(shown, expected="a pair (phi_plus, psi_plus)", got=fb.type_name(out))
    phi_plus = fb.array(out[0], checked=shown, name="phi_plus", shape=(7, 18))
    psi_plus = fb.array(out[1], checked=shown, name="psi_plus", shape=(3, 18))
    brute = bias - ((phi[:, None, :] - psi[None, :, :]) ** 2).sum(-1)
    fb.close(
        phi_plus @ psi_plus.T,
        brute,
        checked=shown,
        name="inner products",
        labels=("i", "j"),
        atol=1e-9,
        rtol=1e-9,
        hint="the bias belongs to the phi-only coordinate, whatever its sign",
    )


@pytest.mark.points(1)
def test_q5_l2_embedding_of_every_kind_of_table(student):
    """l2_embedding on tall and wide low-rank tables, a singular spectrum from 100 to 1e-3, entries of size 1e4, the
    exact log R of a small MDP (reshaped to (S * A, S)) and a 1 x 1 table."""
    V = _visible_q5()
    S, A = 5, 2
    M = problems.occupancy(problems.random_mdp(S, A, seed=91), problems.random_policy(S, A, seed=92), 0.8)
    _, R = problems.ratio_by_definition(M, np.full((S, A), 1.0 / (S * A)))
    cases = [
        (V.low_rank_table(93, 12, 9, (2.0, 1.0, 0.5)), "F (12, 9) of rank 3 (seed 93)"),
        (V.low_rank_table(94, 5, 11, (4.0, 3.0, 2.0, 1.0)), "F (5, 11) of rank 4, wider than tall (seed 94)"),
        (V.low_rank_table(95, 10, 8, (100.0, 1.0, 1e-3)), "F (10, 8) with singular values 100, 1, 1e-3 (seed 95)"),
        (1e4 * V.low_rank_table(96, 7, 6, (1.0, 0.7)), "F (7, 6) of rank 2 with entries of size 1e4 (seed 96)"),
        (np.log(R).reshape(S * A, S), "the exact log R (10, 5) of a random MDP (S=5, A=2, seeds 91, 92, gamma 0.8)"),
        (np.array([[-2.5]]), "F = [[-2.5]]"),
    ]
    for F, inputs in cases:
        V.check_embedding(student, F, f"l2_embedding(F {F.shape})", inputs)
