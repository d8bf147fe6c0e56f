"""Q6 hidden tests: weights that are not normalised, and a goal set as a reward."""

from __future__ import annotations

import numpy as np
import pytest
from crl_autograder import feedback as fb
from crl_autograder import problems

pytestmark = [pytest.mark.question("q6"), pytest.mark.hidden]


@pytest.mark.points(2)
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
