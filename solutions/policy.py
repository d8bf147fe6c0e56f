r"""Question 4: policy extraction and the outer loop.

Step 3 of the lecture's algorithm (Sec. 3.1) extracts a goal-conditioned policy from the critic,

    pi(s, g) = argmax_a f(s, a, g),                                  ties -> the lowest action index

and by Eq. 8 the argmax of the ratio ``R = M / m`` is that of the occupancy ``M[s, a, g]`` itself, which is the
action value of the goal-reaching reward ``r_g(s, a) = (1 - gamma) P[s, a, g]`` (Eq. 4):
``M^pi[s, a, g] = Q^pi_g(s, a)``. So "fit the ratio of the current policy, act greedily, repeat" (step 4) is policy
iteration, goal by goal, when the ratio is exact; ``exact_ratio_iteration`` runs it and reaches
``gridworlds.exact.optimal_goal_policy``.

With data the loop (``contrastive_rl_loop``) is approximate in two ways: the critic is learned, and hindsight
relabelling pairs every ``(s, a)`` with the futures of whatever goal its trajectory was commanded to reach. The critic
therefore estimates the ratio of the *mixture* of the goal-conditioned policies (over the commanded goals), not
``M^{pi_g}`` for each ``g``. The loop still improves the policy in practice, but it is not exact policy iteration.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _to_numpy(values: Any, name: str) -> np.ndarray:
    if type(values).__module__.split(".")[0] == "torch":
        values = values.detach().cpu().numpy()
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a numeric array, got {type(values).__name__}") from None


# -- Q4.1 -----------------------------------------------------------------------------------------------------------
def greedy_policy(values: np.ndarray, tie_tolerance: float = 0.0) -> np.ndarray:
    """Greedy goal-conditioned policy: ``actions[s, g] = argmax_a values[s, a, g]``.

    Ties go to the lowest action index: every action within ``tie_tolerance`` of the best value counts as tied
    (``0`` means exact ties only; use about ``1e-9`` for exact ratios, whose equal entries can differ by rounding).

    Args:
        values: ``(S, A, G)`` table, e.g. logits ``f(s, a, g)``, ratios ``R`` or occupancies ``M`` (numpy or torch).
        tie_tolerance: ``>= 0``.

    Returns:
        int64 array ``(S, G)`` of actions.
    """
    values = _to_numpy(values, "values")
    if values.ndim != 3:
        raise ValueError(f"values must have shape (S, A, G), got {values.shape}")
    if np.any(np.isnan(values)):
        raise ValueError("values contain NaN")
    if tie_tolerance < 0:
        raise ValueError(f"tie_tolerance must be >= 0, got {tie_tolerance}")
    # BEGIN SOLUTION
    # hint: step 3 of Sec. 3.1 (Eq. 8: any table with the same argmax works). The best value per (s, g) is
    # hint: values.max(axis=1, keepdims=True); the answer is the first action whose value
    # hint: is >= best - tie_tolerance. np.argmax of a boolean array returns the first True. Shape (S, G), int64.
    best = values.max(axis=1, keepdims=True)
    return np.argmax(values >= best - tie_tolerance, axis=1).astype(np.int64)
    # END SOLUTION


def goal_conditioned_table(actions: np.ndarray, n_actions: int, epsilon: float = 0.0) -> np.ndarray:
    """An ``(S, G, A)`` probability table from an ``(S, G)`` action table with ``epsilon``-uniform exploration:
    ``(1 - epsilon) onehot(actions[s, g]) + epsilon / A`` (given)."""
    actions = np.asarray(actions)
    if actions.ndim != 2 or not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(f"actions must be an (S, G) integer array, got {actions.dtype} {actions.shape}")
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
    return (1.0 - epsilon) * np.eye(n_actions)[actions] + epsilon / n_actions


# -- Q4.2 evaluation ------------------------------------------------------------------------------------------------
def evaluate_policy_exact(P: np.ndarray, actions: np.ndarray, gamma: float) -> np.ndarray:
    """Exact goal-reaching values ``V[s, g] = (1 - gamma) sum_t gamma^t Pr(s_{t+1} = g | s_0 = s, pi_g)`` of an
    ``(S, G)`` action table (given: ``gridworlds.exact.goal_values``). Returns ``(S, G)``."""
    from gridworlds import exact

    return exact.goal_values(P, np.asarray(actions, dtype=np.int64), gamma)


def rollout_goal_reaching(
    P: np.ndarray,
    actions: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    horizon: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Roll out a goal-conditioned action table and report which rollouts reach their goal within ``horizon`` steps.

    Rollout ``b`` starts at ``starts[b]`` with goal ``goals[b]``; at each step it takes ``a = actions[s, g]`` and moves
    to ``x ~ P[s, a]``. It succeeds when ``s_t = g`` for some ``1 <= t <= horizon`` (the occupancy counts the *next*
    states, so starting at the goal is not yet a success). All rollouts advance together (a loop over time only).

    Args:
        P: ``(S, A, S)`` transitions.
        actions: ``(S, G)`` int action table.
        starts, goals: int arrays ``(N,)``.
        horizon: number of steps, ``>= 1``.
        rng: ``numpy.random.Generator``.

    Returns:
        bool array ``(N,)``.
    """
    P = np.asarray(P, dtype=np.float64)
    actions = np.asarray(actions)
    starts, goals = np.asarray(starts, dtype=np.int64), np.asarray(goals, dtype=np.int64)
    S = P.shape[0]
    if actions.shape != (S, S):
        raise ValueError(f"actions must have shape (S, G) = ({S}, {S}), got {actions.shape}")
    if starts.shape != goals.shape or starts.ndim != 1:
        raise ValueError(f"starts and goals must be 1-d arrays of one length, got {starts.shape} and {goals.shape}")
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    # BEGIN SOLUTION
    # hint: keep the current states (N,) and a success flag (N,). Each of the horizon steps: a = actions[s, goals];
    # hint: sample x ~ P[s, a] for all rollouts at once (compare one uniform per rollout with np.cumsum(P[s, a], 1));
    # hint: set success |= (x == goals). Return the flags.
    current = starts.copy()
    reached = np.zeros(starts.shape, dtype=bool)
    for _ in range(horizon):
        cumulative = np.cumsum(P[current, actions[current, goals]], axis=1)  # (N, S)
        u = rng.random(current.size)[:, None] * cumulative[:, -1:]
        current = np.minimum((cumulative <= u).sum(axis=1), S - 1)
        reached |= current == goals
    return reached
    # END SOLUTION


def goal_reaching_rate(P: np.ndarray, actions: np.ndarray, horizon: int, n_rollouts: int = 1, seed: int = 0) -> float:
    """Fraction of rollouts reaching their goal within ``horizon`` steps, over every ``(start, goal)`` pair with
    ``start != goal``, ``n_rollouts`` rollouts each (given; uses ``rollout_goal_reaching``)."""
    S = np.shape(P)[0]
    starts, goals = np.meshgrid(np.arange(S), np.arange(S), indexing="ij")
    keep = starts != goals
    starts = np.repeat(starts[keep], n_rollouts)
    goals = np.repeat(goals[keep], n_rollouts)
    return float(rollout_goal_reaching(P, actions, starts, goals, horizon, np.random.default_rng(seed)).mean())


def exact_reaching_probability(P: np.ndarray, actions: np.ndarray, horizon: int) -> np.ndarray:
    """``Pr(s_t = g for some 1 <= t <= horizon | s_0 = s)`` under the action table, exactly, ``(S, G)`` (given).

    The goal is made absorbing after arrival and the arrival probability propagated ``horizon`` steps
    (``gridworlds.exact.reach_probability``). The independent truth for ``rollout_goal_reaching``.
    """
    from gridworlds import exact

    return exact.reach_probability(P, np.asarray(actions, dtype=np.int64), int(horizon))


# -- Q4.3 the outer loop --------------------------------------------------------------------------------------------
def exact_ratio_iteration(
    P: np.ndarray,
    gamma: float,
    *,
    initial_actions: np.ndarray | None = None,
    max_iterations: int = 200,
    tie_tolerance: float = 1e-9,
    greedy: Any = None,
    ratio: Any = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The lecture's outer loop with exact ratios: evaluate, take the greedy action of the ratio, repeat.

    Each iteration computes, for every goal ``g``, the occupancy of the current policy ``pi_g`` and its ratio
    ``R^{pi_g}[s, a, g] = M^{pi_g}[s, a, g] / m^{pi_g}[g]`` with ``p_sa`` uniform, then ``greedy_policy`` of ``R``.
    ``M^{pi_g}[s, a, g]`` is computed without the full ``(S, A, S)`` occupancy, as the action value of ``r_g``:
    ``(1 - gamma) P[s, a, g] + gamma sum_x P[s, a, x] V^{pi_g}[x, g]`` with ``V`` from ``gridworlds.exact.goal_values``.
    When ``ratio`` (``bayes.density_ratio``) is given, the full ``M^{pi_g}`` of each goal is built with
    ``gridworlds.exact.discounted_occupancy`` and passed to it instead (slower: one occupancy per goal).

    Stops when the policy no longer changes (a fixed point of policy iteration is optimal).

    Args:
        P: ``(S, A, S)``; gamma: in ``[0, 1)``.
        initial_actions: ``(S, G)`` int table to start from (default: always ``stay``, the last action).
        max_iterations: cap on the number of improvements.
        tie_tolerance: passed to ``greedy``.
        greedy: the policy extraction (default ``greedy_policy``).
        ratio: optional density-ratio function ``(M, p_sa) -> R``.

    Returns:
        ``(actions, history)``: the final ``(S, G)`` table and the list of tables from the initial one to the final.
    """
    from gridworlds import exact

    if greedy is None:
        greedy = greedy_policy
    P = np.asarray(P, dtype=np.float64)
    S, A, _ = P.shape
    actions = np.full((S, S), A - 1, dtype=np.int64) if initial_actions is None else np.asarray(initial_actions)
    p_sa = np.full((S, A), 1.0 / (S * A))
    history = [actions.copy()]
    for _ in range(max_iterations):
        if ratio is None:
            # BEGIN SOLUTION
            # hint: evaluate: V = exact.goal_values(P, actions, gamma) is (S, G). Then M^{pi_g}[s, a, g] is the action
            # hint: value of r_g (Eq. 4): Q[s, a, g] = (1 - gamma) P[s, a, g] + gamma sum_x P[s, a, x] V[x, g] (einsum).
            # hint: Its marginal m[g] = sum_{s,a} p_sa[s, a] Q[s, a, g], and the ratio (Eq. 7) R = Q / m[None, None, :].
            V = exact.goal_values(P, actions, gamma)  # (S, G)
            Q = (1.0 - gamma) * P + gamma * np.einsum("sax,xg->sag", P, V)  # Q[s, a, g] = M^{pi_g}[s, a, g]
            m = np.einsum("sa,sag->g", p_sa, Q)  # m^{pi_g}[g]
            R = Q / m[None, None, :]
            # END SOLUTION
        else:
            R = np.empty((S, A, S))
            for g in range(S):
                pi_g = np.eye(A)[actions[:, g]]
                R[:, :, g] = ratio(exact.discounted_occupancy(P, pi_g, gamma), p_sa)[:, :, g]
        new_actions = np.asarray(greedy(R, tie_tolerance=tie_tolerance), dtype=np.int64)
        if np.array_equal(new_actions, actions):
            return actions, history
        actions = new_actions
        history.append(actions.copy())
    raise RuntimeError(f"exact_ratio_iteration did not converge in {max_iterations} iterations")


def contrastive_rl_loop(
    env: Any,
    *,
    gamma: float = 0.9,
    n_iterations: int = 3,
    n_trajectories: int = 500,
    length: int = 100,
    epsilon: float = 0.2,
    seed: int = 0,
    parametrisation: str = "l2",
    train: Any = None,
    greedy: Any = None,
    train_kwargs: dict | None = None,
    horizon: int = 50,
) -> list[dict[str, Any]]:
    """The lecture's algorithm with data (Sec. 3.1, steps 1-4): collect, fit the critic, extract, repeat.

    Iteration 0 collects ``n_trajectories`` with the uniform policy. Every iteration fits a critic (``train``,
    default ``critic.train_critic``) on all data collected so far, extracts ``actions = greedy(logit_table)``, and
    collects ``n_trajectories`` more with the goal-conditioned policy ``(1 - epsilon) greedy + epsilon uniform``
    (each trajectory commanded a uniformly random goal). See the module docstring for what the critic estimates
    under hindsight relabelling.

    Returns:
        one dict per iteration: ``actions`` ``(S, G)``, ``values`` (exact ``goal_values`` of the greedy policy,
        ``(S, G)``), ``value_fraction`` (mean over ``s != g`` of ``V / V*``), ``success_rate`` (exact probability of
        reaching the goal within ``horizon`` steps, averaged over ``s != g``), ``n_transitions``.
    """
    import gridworlds
    from gridworlds import exact

    if train is None:
        from .critic import train_critic as train
    if greedy is None:
        greedy = greedy_policy
    base = env.unwrapped
    P, S, A = base.P, base.n_states, base.n_actions
    V_star = exact.optimal_goal_values(P, gamma)
    off_diagonal = ~np.eye(S, dtype=bool)
    data = gridworlds.collect_trajectories(env, gridworlds.uniform_policy(S, A), n_trajectories, length, seed)
    results = []
    for iteration in range(n_iterations):
        critic, _ = train(
            data,
            gamma=gamma,
            parametrisation=parametrisation,
            seed=seed + iteration,
            progress=False,
            **(train_kwargs or {}),
        )
        actions = np.asarray(greedy(critic.logit_table()), dtype=np.int64)
        V = exact.goal_values(P, actions, gamma)
        results.append(
            {
                "actions": actions,
                "values": V,
                "value_fraction": float(np.mean((V / V_star)[off_diagonal])),
                "success_rate": float(np.mean(exact_reaching_probability(P, actions, horizon)[off_diagonal])),
                "n_transitions": int(data.actions.size),
            }
        )
        if iteration + 1 < n_iterations:
            fresh = collect_with_extracted_policy(
                env, actions, n_trajectories, length, epsilon, seed + 1000 * (iteration + 1)
            )
            data = merge_datasets(data, fresh)
    return results


def collect_with_extracted_policy(
    env: Any, actions: np.ndarray, n_trajectories: int, length: int, epsilon: float, seed: int
) -> Any:
    """Step 4 of Sec. 3.1: collect ``n_trajectories`` trajectories of ``length`` steps with the extracted policy plus
    exploration, ``(1 - epsilon) * greedy + epsilon * uniform`` (``goal_conditioned_table``), each trajectory
    commanded a goal uniformly at random (``gridworlds.collect_trajectories`` with an ``(S, G, A)`` table does that).

    Args:
        env: a gridworld (``gridworlds.make(...)``).
        actions: ``(S, G)`` int table from ``greedy_policy``.
        n_trajectories, length: sizes; epsilon: exploration in ``[0, 1]``; seed: the collection's seed.

    Returns:
        a ``gridworlds.Dataset`` whose ``goals`` are the commanded goals.
    """
    import gridworlds

    # BEGIN SOLUTION
    # hint: table = goal_conditioned_table(actions, n_actions, epsilon) is the (S, G, A) policy; pass it to
    # hint: gridworlds.collect_trajectories(env, table, n_trajectories, length, seed) and return the dataset.
    table = goal_conditioned_table(actions, env.unwrapped.n_actions, epsilon)
    return gridworlds.collect_trajectories(env, table, n_trajectories, length, seed)
    # END SOLUTION


def merge_datasets(first: Any, second: Any) -> Any:
    """All trajectories of two datasets of equal trajectory length, as one ``gridworlds.Dataset`` without commanded
    goals (hindsight relabelling ignores them) (given)."""
    import gridworlds

    if first.actions.shape[1] != second.actions.shape[1]:
        raise ValueError(
            f"datasets must have equal trajectory lengths, got {first.actions.shape[1]} and {second.actions.shape[1]}"
        )
    return gridworlds.Dataset(
        states=np.concatenate([first.states, second.states]),
        actions=np.concatenate([first.actions, second.actions]),
        n_states=first.n_states,
        n_actions=first.n_actions,
    )
