"""Q5's catalogued mistakes (``MUTANTS``) and independent correct implementations (``ALTERNATIVES``).

Each entry is a ``Mutant`` (``tests/meta/meta_catalogue.py``): the functions of ``solutions/`` it replaces, or the
text edits it makes to them, and the phrase its failing feedback must contain.
"""

from __future__ import annotations

from mutants import Mutant as M

MUTANTS: list[M] = [
    M(
        "q5-distance-not-squared",
        "q5",
        "l2",
        "l2_logits uses the distance instead of the squared distance",
        {
            "l2_logits": """
def l2_logits(phi, psi, bias=0.0):
    _check_pair(phi, psi)
    squared = (phi**2).sum(1)[:, None] - 2.0 * (phi @ psi.T) + (psi**2).sum(1)[None, :]
    if _is_torch(squared):
        return bias - squared.clamp_min(0.0).sqrt()
    return bias - np.sqrt(np.maximum(squared, 0.0))
"""
        },
        cause="no square root",
    ),
    M(
        "q5-greedy-argmax-distance",
        "q5",
        "l2",
        "greedy action maximises the distance",
        {
            "greedy_action_in_representation": """
def greedy_action_in_representation(phi_sa, psi_g):
    phi_np, psi_np = np.asarray(phi_sa, dtype=np.float64), np.asarray(psi_g, dtype=np.float64)
    single = phi_np.ndim == 2 and psi_np.ndim == 1
    if single:
        phi_np, psi_np = phi_np[None], psi_np[None]
    d2 = ((phi_np[:, :, None, :] - psi_np[None, None]) ** 2).sum(-1)
    actions = np.argmax(d2, axis=1).astype(np.int64)
    return int(actions[0, 0]) if single else actions
"""
        },
        cause="closest representation",
    ),
    M(
        "q5-interpolate-excludes-goal",
        "q5",
        "l2",
        "alpha_k = k / n: the last waypoint stops short of the goal",
        {
            "interpolate": """
def interpolate(psi_start, psi_goal, n_waypoints):
    start, goal = np.asarray(psi_start, dtype=np.float64), np.asarray(psi_goal, dtype=np.float64)
    alpha = (np.arange(n_waypoints) / n_waypoints)[:, None]
    return (1.0 - alpha) * start[None, :] + alpha * goal[None, :]
"""
        },
        cause="the last psi_goal",
    ),
    M(
        "q5-numpy-only",
        "q5",
        "l2",
        "l2_logits converts torch inputs to numpy (no gradient)",
        {
            "l2_logits": """
def l2_logits(phi, psi, bias=0.0):
    phi = phi.detach().numpy() if _is_torch(phi) else np.asarray(phi)
    psi = psi.detach().numpy() if _is_torch(psi) else np.asarray(psi)
    return bias - ((phi[:, None, :] - psi[None, :, :]) ** 2).sum(-1)
"""
        },
        cause="use torch operations",
    ),
    M(
        "q5-inner-product-missing-factor-two",
        "q5",
        "l2",
        "l2_as_inner_product forgets the factor 2 of the cross term",
        {
            "l2_as_inner_product": """
def l2_as_inner_product(phi, psi, bias):
    phi, psi = np.asarray(phi, dtype=np.float64), np.asarray(psi, dtype=np.float64)
    one_phi, one_psi = np.ones((len(phi), 1)), np.ones((len(psi), 1))
    phi_plus = np.concatenate([phi, bias - (phi**2).sum(1, keepdims=True), one_phi], axis=1)
    psi_plus = np.concatenate([psi, one_psi, -(psi**2).sum(1, keepdims=True)], axis=1)
    return phi_plus, psi_plus
"""
        },
        cause="2 phi.psi",
    ),
    M(
        "q5-nearest-farthest",
        "q5",
        "l2",
        "nearest_states takes the argmax of the logits' negation (the farthest state)",
        {
            "nearest_states": """
def nearest_states(points, psi_all):
    points, psi_all = np.asarray(points, dtype=np.float64), np.asarray(psi_all, dtype=np.float64)
    return np.argmax(-l2_logits(points, psi_all), axis=1).astype(np.int64)
"""
        },
        cause="argmin over states",
    ),
]

ALTERNATIVES: list[M] = []
