"""Q8 hidden tests: pairs when most futures are held out (and when none is), and the held-out optimum at the edges:
the 0/0 rule (goals a region never reaches, an (s, a) whose every future is held out) and masses within 1e-13 of 1,
where ``1 - M[s, a, H]`` by subtraction loses its digits."""

from __future__ import annotations

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb

pytestmark = [pytest.mark.question("q8"), pytest.mark.hidden]

#: The graded inputs of Q8's understanding part: a construction takes none; the visible test
#: ``test_q8_misleading_map_misleads_the_coordinates`` checks what it returns exactly.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {"misleading_map": []}


def _visible():
    return problems.visible_test_module(__file__, "test_q8_generalisation")


@pytest.mark.points(1)
def test_q8_avoiding_pairs_when_most_futures_are_held_out_or_none(student):
    """With 7 of 9 states held out (about 2 futures in 9 accepted) the triples still follow the conditioned law,
    and with nothing held out they follow Q1's law itself."""
    visible = _visible()
    gamma, n_traj, length = 0.7, 200, 6
    ds = visible._uniform_data(n_traj, length, seed=31)
    for held_out, batch, seed in (([0, 1, 2, 3, 5, 6, 8], 60_000, 32), ([], 200_000, 33)):
        where = (
            f"{n_traj} trajectories of {length} steps, uniform policy on a 3x3 open grid, gamma={gamma}, "
            f"held-out goals {held_out or 'none'}"
        )
        shown, (s, a, x) = visible.call_avoiding(student, ds, batch, gamma, seed, held_out, where)
        law = visible.conditioned_pair_law(ds.states, ds.actions, gamma, 9, 5, held_out)
        visible.check_law(s, a, x, law, shown, where)


def _edge_problem():
    """``(M, p_sa)`` on 3 states and 2 actions: state 2 absorbs (held out), state 1 absorbs (seen), and from state 0
    action ``a`` leads to state 1 with probability ``eps_a`` (1e-13 and 3e-13) and to state 2 otherwise. The data
    visits state 0 only, so ``m(H)`` and ``M[0, a, H]`` lie within 4e-13 of 1, and every future of state 2 is held
    out."""
    eps = np.array([1e-13, 3e-13])
    M = np.zeros((3, 2, 3))
    M[0, :, 1], M[0, :, 2] = eps, 1.0 - eps
    M[1, :, 1] = 1.0
    M[2, :, 2] = 1.0
    p_sa = np.zeros((3, 2))
    p_sa[0] = 0.5
    return M, p_sa, eps


def _edge_reference(eps: np.ndarray) -> np.ndarray:
    """The table of ``_edge_problem`` with H = {2}, written out: ``m = (0, mean eps, 1 - mean eps)``, the seen mass
    ``1 - m(H) = mean eps``, ``1 - M[0, a, H] = eps_a``, ``1 - M[1, a, H] = 1``, ``1 - M[2, a, H] = 0``."""
    mean = eps.mean()
    want = np.full((3, 2, 3), -np.inf)
    want[0, :, 1] = 0.0  # log(eps_a / mean) + log(mean) - log(eps_a)
    want[0, :, 2] = np.log((1.0 - eps) / (1.0 - mean)) + np.log(mean) - np.log(eps)
    want[1, :, 1] = 0.0  # log(1 / mean) + log(mean) - log(1)
    want[2, :, 2] = np.inf  # M = 1 > 0 over a kept mass of 0
    return want


@pytest.mark.points(1)
def test_q8_held_out_log_ratio_at_the_edges(student):
    """The 0/0 rule (-inf where M = 0, +inf at a held-out goal of an (s, a) whose every future is held out, never
    NaN), digits kept when M[s, a, H] and m(H) lie within 1e-13 of 1, and a ValueError when m(H) = 1."""
    visible = _visible()
    M, p_sa, eps = _edge_problem()
    where = (
        "3 states, 2 actions: from state 0 the future is state 1 with probability 1e-13 or 3e-13 (by action) and "
        "state 2 otherwise; states 1 and 2 absorb; p_sa on state 0 only; held-out goal 2"
    )
    shown, got = visible.call_ratio(student, M, p_sa, [2], where)
    want = _edge_reference(eps)
    if np.isnan(got).any():
        idx = tuple(int(i) for i in np.argwhere(np.isnan(got))[0])
        raise fb.fail(
            shown,
            inputs=where,
            expected="no NaN (the 0/0 rule of gridworlds.exact)",
            got=f"NaN at (s, a, g) = {idx} ({int(np.isnan(got).sum())} NaN entries)",
            hint="a numerator of 0 (M = 0) gives -inf whatever the denominator; a positive numerator over a "
            "denominator of 0 gives +inf",
        )
    infinite = np.isinf(want)
    if not np.array_equal(got[infinite], want[infinite]):
        idx = next(tuple(int(i) for i in j) for j in np.argwhere(infinite) if got[tuple(j)] != want[tuple(j)])
        raise fb.fail(
            shown,
            inputs=where,
            expected=f"{want[idx]} at (s, a, g) = {idx}",
            got=f"{got[idx]}",
            hint="M = 0 gives -inf; at state 2 every future is held out, so the kept mass 1 - M[2, a, H] is 0 and "
            "its held-out goal gets +inf (gridworlds.exact's 0/0 rule)",
        )
    fb.close(
        got[~infinite],
        want[~infinite],
        checked=f"{shown}, the finite entries",
        name="logits",
        atol=1e-9,
        rtol=0.0,
        inputs=where,
        expected_from="the masses summed over the seen goals, written out in the test",
        hint="1 - M[s, a, H] and 1 - m(H) computed as 1 minus a number within 1e-13 of 1 keep only about 3 digits; "
        "sum the mass over the goals that are not held out instead",
    )
    M_all = np.zeros((2, 1, 2))
    M_all[:, 0, 1] = 1.0  # every future is state 1
    shown = "held_out_log_ratio(M, p_sa, held_out=np.array([1]))"
    try:
        got = student.call("held_out_log_ratio", M_all, np.full((2, 1), 0.5), np.array([1]), shown=shown)
    except fb.Feedback as e:
        if " raised ValueError" in str(e).split("\n", 1)[0]:
            return
        raise fb.fail(
            shown,
            inputs="2 states, 1 action, every future is state 1 (m(H) = 1)",
            expected="a ValueError: no positive pair avoids the held-out goal",
            got=str(e).split("\n", 1)[0],
        ) from None
    raise fb.fail(
        shown,
        inputs="2 states, 1 action, every future is state 1 (m(H) = 1)",
        expected="a ValueError: no positive pair avoids the held-out goal",
        got=f"a return value: {fb.type_name(got)}",
        hint="when the data leaves no mass outside H (1 - m(H) = 0) there is no critic to speak of: raise ValueError",
    )


#: How a correct submission's chance failures are bounded (``problems.FalseNegativeDesign``; read by
#: ``benchmarks/false_negative_design.py``, not by grading).
FALSE_NEGATIVE_DESIGNS = [
    problems.FalseNegativeDesign(
        "test_q8_avoiding_pairs_when_most_futures_are_held_out_or_none",
        lambda: _visible().design_conditioned_law(
            [(200, 6, 31, 0.7, [0, 1, 2, 3, 5, 6, 8], 60_000), (200, 6, 31, 0.7, [], 200_000)]
        ),
    ),
]
