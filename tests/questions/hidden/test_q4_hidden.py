"""Q4 hidden tests: policy iteration with the student's greedy extraction reaches the optimal goal values."""

from __future__ import annotations

import pytest
from crl_autograder import feedback as fb
from crl_autograder import problems

from gridworlds import exact

pytestmark = [pytest.mark.question("q4"), pytest.mark.hidden]


@pytest.mark.points(2)
def test_q4_ratio_iteration_reaches_optimal_values(student):
    """exact_ratio_iteration (given) with your greedy_policy ends at a policy with the optimal goal values."""
    env, P = problems.grid("maze", None, 0.1)
    gamma = 0.9
    shown = "exact_ratio_iteration(P, gamma=0.9) on the maze layout with slip 0.1"
    out = student.call("exact_ratio_iteration", P, gamma, shown=shown, timeout=30)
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
        hint="greedy_policy must take the argmax over actions (axis 1) of the (S, A, G) ratio",
    )
