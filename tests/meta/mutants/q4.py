"""Q4's catalogued mistakes (``MUTANTS``) and independent correct implementations (``ALTERNATIVES``).

Each entry is a ``Mutant`` (``tests/meta/meta_catalogue.py``): the functions of ``solutions/`` it replaces, or the
text edits it makes to them, and the phrase its failing feedback must contain.
"""

from __future__ import annotations

from mutants import Mutant as M

MUTANTS: list[M] = [
    M(
        "q4-argmin",
        "q4",
        "policy",
        "argmin instead of argmax",
        {
            "greedy_policy": """
def greedy_policy(values, tie_tolerance=0.0):
    values = _to_numpy(values, "values")
    return np.argmin(values, axis=1).astype(np.int64)
"""
        },
        cause="argmax, not argmin",
    ),
    M(
        "q4-ties-to-highest",
        "q4",
        "policy",
        "ties go to the highest action index",
        {
            "greedy_policy": """
def greedy_policy(values, tie_tolerance=0.0):
    values = _to_numpy(values, "values")
    A = values.shape[1]
    return (A - 1 - np.argmax(values[:, ::-1, :], axis=1)).astype(np.int64)
"""
        },
        cause="lowest action index",
    ),
    M(
        "q4-start-counts-as-success",
        "q4",
        "policy",
        "a rollout starting on its goal counts as a success",
        {
            "rollout_goal_reaching": """
def rollout_goal_reaching(P, actions, starts, goals, horizon, rng):
    P = np.asarray(P, dtype=np.float64)
    actions = np.asarray(actions)
    current = np.asarray(starts, dtype=np.int64).copy()
    goals = np.asarray(goals, dtype=np.int64)
    S = P.shape[0]
    reached = current == goals
    for _ in range(horizon):
        cumulative = np.cumsum(P[current, actions[current, goals]], axis=1)
        u = rng.random(current.size)[:, None] * cumulative[:, -1:]
        current = np.minimum((cumulative <= u).sum(axis=1), S - 1)
        reached |= current == goals
    return reached
"""
        },
        cause="starting on the goal does not count",
    ),
    M(
        "q4-max-over-goals",
        "q4",
        "policy",
        "maximises over the goal axis instead of the action axis",
        {
            "greedy_policy": """
def greedy_policy(values, tie_tolerance=0.0):
    values = _to_numpy(values, "values")
    return np.argmax(values, axis=2).astype(np.int64)
"""
        },
        cause="maximise over axis 1",
    ),
    M(
        "q4-horizon-plus-one",
        "q4",
        "policy",
        "rollouts take horizon + 1 steps",
        {
            "rollout_goal_reaching": """
def rollout_goal_reaching(P, actions, starts, goals, horizon, rng):
    P = np.asarray(P, dtype=np.float64)
    actions = np.asarray(actions)
    current = np.asarray(starts, dtype=np.int64).copy()
    goals = np.asarray(goals, dtype=np.int64)
    S = P.shape[0]
    reached = np.zeros(current.shape, dtype=bool)
    for _ in range(horizon + 1):
        cumulative = np.cumsum(P[current, actions[current, goals]], axis=1)
        u = rng.random(current.size)[:, None] * cumulative[:, -1:]
        current = np.minimum((cumulative <= u).sum(axis=1), S - 1)
        reached |= current == goals
    return reached
"""
        },
        cause="exactly horizon steps",
    ),
    M(
        "q4-ratio-step-not-divided",
        "q4",
        "policy",
        "ratio_step returns the occupancy M^{pi_g}[s, a, g] without dividing by the marginal",
        {
            "ratio_step": """
def ratio_step(P, actions, gamma):
    from gridworlds import exact

    P = np.asarray(P, dtype=np.float64)
    V = exact.goal_values(P, np.asarray(actions, dtype=np.int64), gamma)
    return (1.0 - gamma) * P + gamma * np.einsum("sax,xg->sag", P, V)
"""
        },
        cause="divided by their mean over (s, a)",
    ),
    M(
        "q4-collect-no-exploration",
        "q4",
        "policy",
        "collect_with_extracted_policy ignores epsilon (always greedy)",
        {
            "collect_with_extracted_policy": """
def collect_with_extracted_policy(env, actions, n_trajectories, length, epsilon, seed):
    import gridworlds

    table = goal_conditioned_table(actions, env.unwrapped.n_actions, 0.0)
    return gridworlds.collect_trajectories(env, table, n_trajectories, length, seed)
"""
        },
        cause="epsilon-uniform exploration",
    ),
    M(
        "q4-goal-values-start-counts",
        "q4",
        "policy",
        "deterministic_goal_values uses gamma^d (the start counted as a visit)",
        {
            "deterministic_goal_values": """
def deterministic_goal_values(distances, gamma):
    distances = np.asarray(distances, dtype=np.float64)
    return np.where(np.isfinite(distances), gamma ** np.where(np.isfinite(distances), distances, 0.0), 0.0)
"""
        },
        cause="next states from t = 1",
    ),
]

ALTERNATIVES: list[M] = [
    M(
        "q4-alt-greedy-and-full-occupancy-ratio",
        "q4",
        "policy",
        "greedy by the smallest tied index; the ratio step from each goal's full occupancy (slower, same values)",
        {
            "greedy_policy": """
def greedy_policy(values, tie_tolerance=0.0):
    values = _to_numpy(values, "values")
    close = values >= values.max(axis=1, keepdims=True) - tie_tolerance
    A = values.shape[1]
    return np.where(close, np.arange(A)[None, :, None], A).min(axis=1).astype(np.int64)
""",
            "ratio_step": """
def ratio_step(P, actions, gamma):
    from gridworlds import exact

    P, actions = np.asarray(P, dtype=np.float64), np.asarray(actions, dtype=np.int64)
    S, A, _ = P.shape
    R = np.empty((S, A, S))
    for g in range(S):
        M = exact.discounted_occupancy(P, np.eye(A)[actions[:, g]], gamma)
        R[:, :, g] = M[:, :, g] / M[:, :, g].mean()
    return R
""",
        },
    ),
]
