"""Q5 hidden tests: ties in representation space."""

from __future__ import annotations

import numpy as np
import pytest
from crl_autograder import feedback as fb

pytestmark = [pytest.mark.question("q5"), pytest.mark.hidden]


@pytest.mark.points(1)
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
