"""The outer loops of Q4 (given): goal-conditioned tables, evaluation, dataset merging, exact policy iteration and
the data-driven contrastive RL loop.

The loops take the student's ``policy`` module as ``module=`` and call its functions, so the student's versions are
what runs (``goal_reaching_rate`` takes the student's rollout as a callable):

* ``module.greedy_policy(values (S, A, G), tie_tolerance=...)``: ``(S, G)`` int actions;
* ``module.ratio_step(P (S, A, S), actions (S, G), gamma)``: ``R (S, A, G)``, each goal's ratio under its policy;
* ``module.collect_with_extracted_policy(env, actions (S, G), n_trajectories, length, epsilon, seed)``: a
  ``gridworlds.Dataset``;
* ``rollout(P, actions (S, G), starts (N,), goals (N,), horizon, rng)``: ``(N,)`` bool, reached within the horizon.
"""

from __future__ import annotations

import types
from typing import Any

import numpy as np

import gridworlds
from gridworlds import exact
from gridworlds.exact import RATIO_TIE_TOLERANCE

from .config import DEFAULT_PARAMETRISATION


def goal_conditioned_table(actions: np.ndarray, n_actions: int, epsilon: float = 0.0) -> np.ndarray:
    """An ``(S, G, A)`` probability table from an ``(S, G)`` action table with ``epsilon``-uniform exploration:
    ``(1 - epsilon) onehot(actions[s, g]) + epsilon / A``."""
    actions = np.asarray(actions)
    if actions.ndim != 2 or not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(f"actions must be an (S, G) integer array, got {actions.dtype} {actions.shape}")
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
    return (1.0 - epsilon) * np.eye(n_actions)[actions] + epsilon / n_actions


def evaluate_policy_exact(P: np.ndarray, actions: np.ndarray, gamma: float) -> np.ndarray:
    """Exact goal-reaching values ``V[s, g] = (1 - gamma) sum_t gamma^t Pr(s_{t+1} = g | s_0 = s, pi_g)`` of an
    ``(S, G)`` action table (``gridworlds.exact.goal_values``). Returns ``(S, G)``."""
    return exact.goal_values(P, np.asarray(actions, dtype=np.int64), gamma)


def exact_reaching_probability(P: np.ndarray, actions: np.ndarray, horizon: int) -> np.ndarray:
    """``Pr(s_t = g for some 1 <= t <= horizon | s_0 = s)`` under the action table, exactly, ``(S, G)``
    (``gridworlds.exact.reach_probability``): the independent truth for ``rollout_goal_reaching``."""
    return exact.reach_probability(P, np.asarray(actions, dtype=np.int64), int(horizon))


def goal_reaching_rate(
    rollout: Any, P: np.ndarray, actions: np.ndarray, horizon: int, n_rollouts: int = 1, seed: int = 0
) -> float:
    """Fraction of rollouts (``rollout``: ``policy.rollout_goal_reaching``) reaching their goal within ``horizon``
    steps, over every ``(start, goal)`` pair with ``start != goal``, ``n_rollouts`` rollouts each."""
    S = np.shape(P)[0]
    starts, goals = np.meshgrid(np.arange(S), np.arange(S), indexing="ij")
    keep = starts != goals
    starts, goals = np.repeat(starts[keep], n_rollouts), np.repeat(goals[keep], n_rollouts)
    return float(rollout(P, actions, starts, goals, horizon, np.random.default_rng(seed)).mean())


def merge_datasets(first: Any, second: Any) -> Any:
    """All trajectories of two datasets of equal trajectory length, as one ``gridworlds.Dataset`` without commanded
    goals (hindsight relabelling ignores them)."""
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


def exact_ratio_iteration(
    P: np.ndarray,
    gamma: float,
    *,
    module: types.ModuleType,
    initial_actions: np.ndarray | None = None,
    max_iterations: int = 200,
    tie_tolerance: float = RATIO_TIE_TOLERANCE,
    greedy: Any = None,
    ratio: Any = None,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Policy iteration goal by goal with exact ratios: ``R = ratio_step(P, actions, gamma)``, then
    ``actions = greedy(R)``, until the policy no longer changes (a fixed point of policy iteration is optimal).

    ``ratio`` (``bayes.density_ratio``), when given, replaces ``ratio_step``: the full occupancy of each goal's
    policy is built with ``gridworlds.exact.discounted_occupancy`` and passed to it with ``p_sa`` uniform (slower).
    Returns ``(actions, history)``: the final ``(S, G)`` table and the tables from the initial one to the final.
    """
    greedy = greedy or module.greedy_policy
    P = np.asarray(P, dtype=np.float64)
    S, A, _ = P.shape
    actions = np.full((S, S), A - 1, dtype=np.int64) if initial_actions is None else np.asarray(initial_actions)
    p_sa = np.full((S, A), 1.0 / (S * A))
    history = [actions.copy()]
    for _ in range(max_iterations):
        if ratio is None:
            R = np.asarray(module.ratio_step(P, actions, gamma), dtype=np.float64)
        else:
            R = np.empty((S, A, S))
            for g in range(S):
                occupancy = exact.discounted_occupancy(P, np.eye(A)[actions[:, g]], gamma)
                R[:, :, g] = ratio(occupancy, p_sa)[:, :, g]
        new_actions = np.asarray(greedy(R, tie_tolerance=tie_tolerance), dtype=np.int64)
        if np.array_equal(new_actions, actions):
            return actions, history
        actions = new_actions
        history.append(actions.copy())
    raise RuntimeError(f"exact_ratio_iteration did not converge in {max_iterations} iterations")


def contrastive_rl_loop(
    env: Any,
    *,
    module: types.ModuleType,
    train: Any,
    gamma: float = 0.9,
    n_iterations: int = 3,
    n_trajectories: int = 500,
    length: int = 100,
    epsilon: float = 0.2,
    seed: int = 0,
    parametrisation: str = DEFAULT_PARAMETRISATION,
    greedy: Any = None,
    train_kwargs: dict | None = None,
    horizon: int = 50,
) -> list[dict[str, Any]]:
    """The lecture's algorithm with data (Sec. 3.1, steps 1-4): collect, fit the critic, extract, repeat.

    Iteration 0 collects ``n_trajectories`` with the uniform policy. Every iteration fits a critic (``train``, e.g.
    ``critic.train_critic``) on all data so far, extracts ``actions = greedy(logit_table)``, and collects
    ``n_trajectories`` more with ``module.collect_with_extracted_policy``. Returns one dict per iteration:
    ``actions``, ``values`` (exact goal values), ``value_fraction`` (mean over ``s != g`` of ``V / V*``),
    ``success_rate`` (exact probability of reaching the goal within ``horizon`` steps, mean over ``s != g``),
    ``n_transitions``.
    """

    greedy = greedy or module.greedy_policy
    base = env.unwrapped
    P, S, A = base.P, base.n_states, base.n_actions
    V_star, off_diagonal = exact.optimal_goal_values(P, gamma), ~np.eye(S, dtype=bool)
    data = gridworlds.collect_trajectories(env, gridworlds.uniform_policy(S, A), n_trajectories, length, seed)
    results = []
    for iteration in range(n_iterations):
        kwargs = {"gamma": gamma, "parametrisation": parametrisation, "seed": seed + iteration, "progress": False}
        critic, _ = train(data, **kwargs, **(train_kwargs or {}))
        actions = np.asarray(greedy(critic.logit_table()), dtype=np.int64)
        V = exact.goal_values(P, actions, gamma)
        reach = exact_reaching_probability(P, actions, horizon)
        results.append(
            {
                "actions": actions,
                "values": V,
                "value_fraction": float(np.mean((V / V_star)[off_diagonal])),
                "success_rate": float(np.mean(reach[off_diagonal])),
                "n_transitions": int(data.actions.size),
            }
        )
        if iteration + 1 < n_iterations:
            fresh = module.collect_with_extracted_policy(
                env, actions, n_trajectories, length, epsilon, seed + 1000 * (iteration + 1)
            )
            data = merge_datasets(data, fresh)
    return results
