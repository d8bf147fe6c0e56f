"""Q4 hidden tests: policy iteration with the student's greedy extraction reaches the optimal goal values."""

from __future__ import annotations

import problems
import pytest

from crl_autograder import feedback as fb
from gridworlds import exact

pytestmark = [pytest.mark.question("q4"), pytest.mark.hidden]

#: The graded inputs of Q4's understanding part (positional arguments): a construction takes none; the visible test
#: ``test_q4_two_step_mdp_needs_exactly_two_improvement_steps`` checks what it returns exactly.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {"two_step_mdp": []}


@pytest.mark.points(1)
def test_q4_ratio_iteration_reaches_optimal_values(student):
    """exact_ratio_iteration (given) with your ratio_step and greedy_policy ends at the optimal goal values."""
    env, P = problems.grid("maze", None, 0.1)
    gamma = 0.9
    shown = "exact_ratio_iteration(P, gamma=0.9) (the given loop with your ratio_step and greedy_policy) on the maze"
    shown += " layout with slip 0.1"
    out = student.probe(
        "given",
        shown=shown,
        timeout=30,
        target="loops.exact_ratio_iteration",
        module_arg="module",
        args=[P, gamma],
    )
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise fb.fail(shown, expected="(actions, history)", got=fb.type_name(out))
    S = P.shape[0]
    actions = fb.array(out[0], checked=shown, name="actions", shape=(S, S), kind="i")
    if actions.min() < 0 or actions.max() >= P.shape[1]:
        raise fb.fail(shown, expected="actions in [0, 5)", got=f"values in [{actions.min()}, {actions.max()}]")
    V = exact.goal_values(P, actions, gamma)
    V_star = exact.optimal_goal_values(P, gamma)
    fb.close(
        V,
        V_star,
        checked=f"goal values of the policy from {shown}",
        name="V",
        labels=("s", "g"),
        atol=1e-6,
        rtol=1e-6,
        expected_from="gridworlds.exact.optimal_goal_values",
        hint="ratio_step must give each goal's own occupancy ratio and greedy_policy its argmax over actions (axis 1)",
    )


@pytest.mark.points(1)
def test_q4_collect_without_exploration_is_greedy(student):
    """With epsilon = 0 every collected action is the greedy action of the trajectory's commanded goal."""
    import importlib.util
    import os
    import sys

    import numpy as np

    if "test_q4_policy" not in sys.modules:  # the visible module's helper, also when only hidden tests run
        path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "test_q4_policy.py")
        spec = importlib.util.spec_from_file_location("test_q4_policy", path)
        sys.modules["test_q4_policy"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules["test_q4_policy"])
    _collect = sys.modules["test_q4_policy"]._collect
    actions = np.random.default_rng(92).integers(5, size=(9, 9))
    shown, states, acts, goals = _collect(student, actions, 0.0, seed=4, n=50, length=20)
    wrong = acts != actions[states[:, :-1], goals[:, None]]
    if wrong.any():
        i, t = np.argwhere(wrong)[0]
        raise fb.fail(
            shown,
            expected="only greedy actions when epsilon = 0",
            got=f"{int(wrong.sum())} other actions, e.g. trajectory {i}, step {t}: action {acts[i, t]} in state "
            f"{states[i, t]} with goal {goals[i]} (greedy: {actions[states[i, t], goals[i]]})",
            hint="the policy table is (S, G, A) indexed [s, g, a]: the commanded goal selects the column",
        )


@pytest.mark.points(1)
def test_q4_rollouts_advance_together(student):
    """All rollouts advance together: the sampling calls grow with the horizon, not with the number of rollouts."""
    import numpy as np

    _, P = problems.grid("open", 3, 0.3)
    S, N, horizon = P.shape[0], 3000, 4
    actions = np.random.default_rng(58).integers(0, 5, size=(S, S))
    rows = np.random.default_rng(59)
    starts, goals = rows.integers(S, size=N), rows.integers(S, size=N)
    shown = f"rollout_goal_reaching(P, actions, starts, goals, horizon={horizon}, rng) with N={N} rollouts"
    out = student.probe(
        "rollout_draws", shown=shown, P=P, actions=actions, starts=starts, goals=goals, horizon=horizon, seed=60
    )
    fb.array(out["reached"], checked=shown, name="reached", shape=(N,), kind="b")
    allowed = 4 * horizon + 4
    if out["draw_calls"] > allowed:
        raise fb.fail(
            shown,
            inputs="3x3 open grid with slip 0.3, a random action table (seed 58); rng counts its sampling calls",
            expected=f"at most {allowed} calls to rng's sampling methods (a few per time step: all rollouts advance "
            "together, a loop over time only)",
            got=f"{out['draw_calls']} calls (about {out['draw_calls'] / N:.1f} per rollout)",
            hint="draw the next states of all N rollouts in one call per step (one uniform each, inverse transform "
            "on the cumulative rows of P), not one rollout at a time",
        )


#: How a correct submission's chance failures are bounded (``problems.FalseNegativeDesign``; read by
#: ``benchmarks/false_negative_design.py``, not by grading).
FALSE_NEGATIVE_DESIGNS = [
    problems.exact_design(
        "test_q4_rollouts_advance_together", "rollouts advance together (a deterministic construction)"
    ),
    problems.exact_design("test_q4_collect_without_exploration_is_greedy", "with epsilon = 0 every action is greedy"),
]
