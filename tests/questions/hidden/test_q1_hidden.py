"""Q1 hidden tests: trajectories much shorter than the typical offset, and the trajectory-end bias of a dataset whose
trajectories have unequal lengths (the understanding part: notes 01 section 1.3 derives equal lengths only)."""

from __future__ import annotations

import numpy as np
import problems
import pytest

import gridworlds
from crl_autograder import feedback as fb
from crl_autograder.sandbox import dataset, rng

pytestmark = [pytest.mark.question("q1"), pytest.mark.hidden]


@pytest.mark.points(1)
def test_q1_pairs_on_short_trajectories(student):
    """With T = 3 and gamma = 0.95 most offsets exceed T: every future must still lie 1..T steps later."""
    env, P = problems.grid("open", 4, 0.0)
    S, A = P.shape[:2]
    ds = gridworlds.collect_trajectories(env, gridworlds.uniform_policy(S, A), 5, 3, seed=9)
    shown = (
        "sample_positive_pairs(dataset of 5 trajectories of 3 steps, batch_size=400, gamma=0.95, rng=default_rng(10))"
    )
    out = student.call("sample_positive_pairs", dataset(ds), 400, 0.95, rng(10), shown=shown)
    if not isinstance(out, (tuple, list)) or len(out) != 3:
        raise fb.fail(shown, expected="(states, actions, futures)", got=fb.type_name(out))
    s, a, x = (fb.array(v, checked=shown, name=nm, shape=(400,), kind="i") for v, nm in zip(out, "sax", strict=False))
    valid = {
        (int(ds.states[i, t]), int(ds.actions[i, t]), int(ds.states[i, t2]))
        for i in range(5)
        for t in range(3)
        for t2 in range(t + 1, 4)
    }
    bad = [b for b in range(400) if (int(s[b]), int(a[b]), int(x[b])) not in valid]
    if bad:
        raise fb.fail(
            shown,
            expected="futures 1 to T steps after their anchor on the same trajectory",
            got=f"{len(bad)} triples that no trajectory contains",
            hint="redraw offsets longer than T, and choose t in 0..T - Delta",
        )
    if not np.all(np.isin(s, ds.states[:, :-1])):
        raise fb.fail(shown, expected="anchors s_t with t < T", got="an anchor taken at the last state")


#: The graded inputs of the understanding part (positional arguments); the leak test looks for their reference
#: values in every shipped text.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {
    "trajectory_end_bias": [
        (0.9, (5, 10, 40)),
        (0.5, (1, 2, 3)),
        (0.95, (3, 3, 50, 7)),
        (0.8, (30, 2)),
        (0.99, (10, 100, 1000, 20, 20)),
    ]
}


def end_bias_by_enumeration(gamma: float, horizons) -> tuple[float, float]:
    """Both numbers by enumeration, with no closed form and no ``1 - gamma^T`` (sums of positive terms only).

    Clipping: the anchor with ``j = T_i - t`` steps left overshoots with ``Pr(Delta > j) = gamma^j``; average over all
    anchors. Redrawing: the batch's offset law ``q(k) = mean_i [k <= T_i] g(k) / Pr(Delta <= T_i)`` with
    ``Pr(Delta <= T) = (1 - gamma) sum_{j < T} gamma^j``; the distance ``(1/2) sum_k |q(k) - g(k)|``, where the
    ``k > max T_i`` give ``(1/2) gamma^max T``.
    """
    T = np.asarray(horizons, dtype=np.int64)
    k = np.arange(1, T.max() + 1)
    clipped = sum(float(np.sum(gamma ** np.arange(1, t + 1))) for t in T) / T.sum()
    geometric = (1 - gamma) * gamma ** (k - 1)
    batch = np.zeros(k.size)
    for t in T:
        batch[:t] += gamma ** (k[:t] - 1) / np.sum(gamma ** np.arange(t)) / T.size
    return clipped, 0.5 * float(np.abs(batch - geometric).sum()) + 0.5 * gamma ** int(T.max())


def _visible():
    return problems.visible_test_module(__file__, "test_q1_sampling")


@pytest.mark.points(2)
def test_q1_trajectory_end_bias_unequal_lengths(student):
    """trajectory_end_bias(gamma, horizons) with trajectories of unequal lengths, exactly (relative error 1e-9)."""
    for gamma, horizons in UNDERSTANDING_CASES["trajectory_end_bias"]:
        got = _visible()._end_bias(student, gamma, list(horizons))
        want = np.array(end_bias_by_enumeration(gamma, horizons))
        if np.allclose(got, want, rtol=1e-9, atol=1e-15):
            continue
        wrong = [name for name, g, w in zip(("clipped_fraction", "redraw_bias"), got, want, strict=True)
                 if not np.isclose(g, w, rtol=1e-9, atol=1e-15)]  # fmt: skip
        hints = {
            "clipped_fraction": "clipping draws the anchor uniformly among all transitions of the dataset, so a "
            "long trajectory holds more anchors than a short one",
            "redraw_bias": "redrawing draws the trajectory first (uniformly), so the offsets of the whole batch follow "
            "an average over trajectories of the geometric law conditioned on fitting that trajectory; measure the "
            "total-variation distance of that average itself (not the average of each trajectory's distance)",
        }
        raise fb.fail(
            f"trajectory_end_bias(gamma={gamma}, horizons={list(horizons)})",
            inputs=f"{len(horizons)} trajectories of unequal lengths",
            expected="both numbers exactly (not estimated by sampling; relative error below 1e-9)",
            got=f"({got[0]:.10g}, {got[1]:.10g}); wrong: {', '.join(wrong)}",
            hint="; ".join(hints[name] for name in wrong),
        )


@pytest.mark.points(1)
def test_q1_trajectory_end_bias_edge_cases(student):
    """gamma = 0 (every offset is 1: nothing is clipped or redrawn), T = 1 (every offset above 1 overshoots), and
    gamma within 1e-9 of 1 (1 - gamma^T must not lose its digits)."""
    cases = (
        (0.0, [5, 1, 3], "gamma = 0: every offset is 1"),
        (0.6, [1], "one trajectory of one step: only Delta = 1 fits"),
        (1 - 1e-10, [2, 3], "gamma within 1e-9 of 1"),
        (1 - 1e-9, [4, 1, 7], "gamma within 1e-9 of 1"),
    )
    for gamma, horizons, what in cases:
        got = _visible()._end_bias(student, gamma, horizons)
        want = np.array(end_bias_by_enumeration(gamma, horizons))
        if not np.allclose(got, want, rtol=1e-9, atol=1e-15):
            raise fb.fail(
                f"trajectory_end_bias(gamma={gamma!r}, horizons={horizons})",
                inputs=what,
                expected=f"({want[0]:.12g}, {want[1]:.12g}) (relative error below 1e-9)",
                got=f"({got[0]:.12g}, {got[1]:.12g})",
                hint="with gamma close to 1, 1 - gamma**T cancels almost every digit; compute it without the "
                "subtraction (np.expm1 and np.log, or a sum of powers)"
                if gamma > 0.99
                else "check the edge cases: with gamma = 0 the offset is always 1; with T = 1 only Delta = 1 fits",
            )


#: How a correct submission's chance failures are bounded (``problems.FalseNegativeDesign``; read by
#: ``benchmarks/false_negative_design.py``, not by grading).
FALSE_NEGATIVE_DESIGNS = [
    problems.exact_design("test_q1_pairs_on_short_trajectories", "support of the triples on trajectories of 3 steps"),
]
