# Q4 student file. Fill in every block marked TODO; keep the names, signatures and docstrings.
# ruff: noqa: F401, F841
r"""Question 4: policy extraction and the outer loop.

Step 3 of the lecture's algorithm (lecture Sec. 3.1) extracts a goal-conditioned policy from the critic,

    pi(s, g) = argmax_a f(s, a, g),                                  ties -> the lowest action index

and by Eq. 8 the argmax of the ratio ``R = M / m`` is that of the occupancy ``M[s, a, g]`` itself, which is the
action value of the goal-reaching reward ``r_g(s, a) = (1 - gamma) P[s, a, g]`` (Eq. 4):
``M^pi[s, a, g] = Q^pi_g(s, a)``. So "fit the ratio of the current policy, act greedily, repeat" (step 4) is policy
iteration, goal by goal, when the ratio is exact; ``exact_ratio_iteration`` runs it (with your ``ratio_step``
and ``greedy_policy``) and reaches optimal goal-reaching values; its actions equal
``gridworlds.exact.optimal_goal_policy``'s except where two actions' values differ by less than the tie tolerance
(CONVENTIONS.md), where the lowest index wins in both.

With data the loop (``contrastive_rl_loop``) is approximate in two ways: the critic is learned, and hindsight
relabelling pairs every ``(s, a)`` with the futures of whatever goal its trajectory was commanded to reach. The critic
therefore estimates the ratio of the *mixture* of the goal-conditioned policies (over the commanded goals), not
``M^{pi_g}`` for each ``g``. The loop still improves the policy in practice, but it is not exact policy iteration.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from scaffolding import loops
from scaffolding.checks import check_action_table, check_gamma, check_rollouts, check_value_table
from scaffolding.loops import goal_conditioned_table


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
    values = check_value_table(values, tie_tolerance)
    # TODO (Q4 greedy_policy): write this block, then delete the raise below.
    # Contract: int64 (S, G); the action axis is axis 1 of values; among the actions within tie_tolerance of the best
    #   one, the lowest index wins; +-inf entries allowed.
    # Guide: step 3 of lecture Sec. 3.1 (by Eq. 8 any table with the same argmax works). Find the best value of each (s,
    #   g), mark the actions close enough to it, and pick the first marked one.
    raise NotImplementedError("Q4 greedy_policy is not implemented yet: see the TODO above")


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
    states, so starting at the goal is not yet a success).

    Args:
        P: ``(S, A, S)`` transitions.
        actions: ``(S, G)`` int action table.
        starts, goals: int arrays ``(N,)``.
        horizon: number of steps, ``>= 1``.
        rng: ``numpy.random.Generator``.

    Returns:
        bool array ``(N,)``.
    """
    P, actions, starts, goals = check_rollouts(P, actions, starts, goals, horizon)
    # TODO (Q4 rollout_goal_reaching): write this block, then delete the raise below.
    # Contract: bool (N,); success rates within a few standard errors of exact_reaching_probability; exactly horizon
    #   steps; all rollouts advance together (a loop over time only); deterministic in rng.
    # Guide: keep every rollout's current state and whether it has arrived. At each step look up the action each rollout
    #   takes for its own goal and sample all next states at once from their rows of P (inverse transform sampling with
    #   one uniform per rollout). A rollout that arrived stays a success.
    raise NotImplementedError("Q4 rollout_goal_reaching is not implemented yet: see the TODO above")


def goal_reaching_rate(P: np.ndarray, actions: np.ndarray, horizon: int, n_rollouts: int = 1, seed: int = 0) -> float:
    """Fraction of rollouts reaching their goal within ``horizon`` steps over every ``(start, goal)`` pair with
    ``start != goal`` (given: ``scaffolding.loops.goal_reaching_rate`` with your ``rollout_goal_reaching``)."""
    return loops.goal_reaching_rate(rollout_goal_reaching, P, actions, horizon, n_rollouts, seed)


# -- Q4.2 the ratio step and the exact outer loop ------------------------------------------------------------------
def ratio_step(P: np.ndarray, actions: np.ndarray, gamma: float) -> np.ndarray:
    """The ratio step of goal-conditioned policy iteration: ``R[s, a, g] = M^{pi_g}[s, a, g] / m^{pi_g}[g]``.

    ``pi_g`` is the deterministic policy ``actions[:, g]`` (it commands goal ``g``); ``M^{pi_g}`` is its occupancy
    (first action ``a``, then ``pi_g``) and ``m^{pi_g} = sum_{s, a} p_sa M^{pi_g}[s, a]`` with ``p_sa`` uniform. Only
    the ``g``-th goal column of each goal's occupancy is needed: one goal-conditioned policy evaluation gives them all.

    Args:
        P: ``(S, A, S)``; actions: ``(S, G)`` int table; gamma: in ``[0, 1)``.

    Returns:
        float64 ``(S, A, G)``.
    """
    (P, actions), gamma = check_action_table(P, actions), check_gamma(gamma)
    # TODO (Q4 ratio_step): write this block, then delete the raise below.
    # Contract: float64 (S, A, G) equal (to 1e-9) to M^{pi_g}[s, a, g] / m^{pi_g}[g] for every goal; its argmax over a
    #   is that of M^{pi_g}. Where m^{pi_g}[g] = 0 (no state-action pair ever reaches g, so M^{pi_g} is 0 in that
    #   column) R[:, :, g] is 0 by the 0 / 0 rule of CONVENTIONS.md, never nan: every action ties there and
    #   greedy_policy picks action 0. Of gridworlds.exact only goal_values may be called (others are refused).
    # Guide: by Eq. 4, M^{pi_g}[s, a, g] is an action value of a goal-reaching reward. gridworlds.exact.goal_values
    #   evaluates goal-conditioned policies; what turns state values into action values, and what is the marginal of Eq.
    #   7 under uniform p_sa? One occupancy per goal would cost S times more.
    raise NotImplementedError("Q4 ratio_step is not implemented yet: see the TODO above")


def exact_ratio_iteration(P: np.ndarray, gamma: float, **options: Any) -> tuple[np.ndarray, list[np.ndarray]]:
    """Policy iteration goal by goal with exact ratios (given: ``scaffolding.loops.exact_ratio_iteration`` with your
    ``ratio_step`` and ``greedy_policy``). Options: ``initial_actions``, ``max_iterations``, ``tie_tolerance``,
    ``greedy``, ``ratio``. Returns ``(actions (S, G), history)``."""
    return loops.exact_ratio_iteration(P, gamma, module=sys.modules[__name__], **options)


# -- Q4.3 the data-driven loop --------------------------------------------------------------------------------------
def collect_with_extracted_policy(
    env: Any, actions: np.ndarray, n_trajectories: int, length: int, epsilon: float, seed: int
) -> Any:
    """Step 4 of lecture Sec. 3.1: collect ``n_trajectories`` trajectories of ``length`` steps with the extracted policy
    plus exploration. In every step of a trajectory commanded goal ``g`` the action is ``actions[s, g]`` with
    probability ``1 - epsilon`` and uniform over all ``A`` actions otherwise; each trajectory is commanded a goal
    uniformly at random, independently.

    Args:
        env: a gridworld (``gridworlds.make(...)``).
        actions: ``(S, G)`` int table from ``greedy_policy``.
        n_trajectories, length: sizes; epsilon: exploration in ``[0, 1]``; seed: the collection's seed.

    Returns:
        a ``gridworlds.Dataset`` (``states`` ``(n, length + 1)``, ``actions`` ``(n, length)``) whose ``goals``
        ``(n,)`` are the commanded goals; the same seed gives the same dataset.
    """
    import gridworlds

    # TODO (Q4 collect_with_extracted_policy): write this block, then delete the raise below.
    # Contract: a gridworlds.Dataset with the shapes above; per (state, commanded goal) the action frequencies follow (1
    #   - epsilon) onehot(actions[s, g]) + epsilon / A; the commanded goals are uniform; seeded.
    # Guide: build the goal-conditioned (S, G, A) probability table of the exploring policy (scaffolding.loops has a
    #   helper for it, imported at the top of this file) and let gridworlds' data collection command the goals.
    raise NotImplementedError("Q4 collect_with_extracted_policy is not implemented yet: see the TODO above")


def contrastive_rl_loop(env: Any, *, train: Any = None, **options: Any) -> list[dict[str, Any]]:
    """The lecture's algorithm with data (given: ``scaffolding.loops.contrastive_rl_loop`` with your
    ``collect_with_extracted_policy`` and ``greedy_policy``; ``train`` defaults to ``critic.train_critic``).
    Options: ``gamma``, ``n_iterations``, ``n_trajectories``, ``length``, ``epsilon``, ``seed``, ``parametrisation``,
    ``greedy``, ``train_kwargs``, ``horizon``. Returns one dict of metrics per iteration."""
    if train is None:
        from .critic import train_critic as train
    return loops.contrastive_rl_loop(env, module=sys.modules[__name__], train=train, **options)


# -- Q4.4 a closed form ---------------------------------------------------------------------------------------------
def deterministic_goal_values(distances: np.ndarray, gamma: float) -> np.ndarray:
    """The optimal goal values ``V*[s, g]`` of a *deterministic* gridworld (slip 0, a ``stay`` action) from its
    shortest-path distances ``distances[s, g]`` (number of moves, ``inf`` when ``g`` cannot be reached), ``(S, G)``.

    ``V*`` is what ``gridworlds.exact.optimal_goal_values`` computes, with the next-state convention of the
    occupancy (``V[s, g] = (1 - gamma) sum_t gamma^t Pr(s_{t+1} = g)``).
    """
    distances, gamma = np.asarray(distances, dtype=np.float64), check_gamma(gamma)
    if distances.ndim != 2 or np.any(distances < 0):
        raise ValueError(f"distances must be a non-negative (S, G) array, got shape {distances.shape}")
    # TODO (Q4 deterministic_goal_values): write this block, then delete the raise below.
    # Contract: float64 (S, G) in [0, 1], equal to the exact optimal values to 1e-9; 0 where the goal is unreachable.
    # Guide: walk a shortest path, then stay at the goal forever: add up the discounted visits of the goal that this
    #   gives, with the next-state convention (the start itself never counts). Mind the case s = g.
    raise NotImplementedError("Q4 deterministic_goal_values is not implemented yet: see the TODO above")


# -- Q4.5 understanding: a construction ------------------------------------------------------------------------------
def two_step_mdp() -> tuple[np.ndarray, float]:
    """An MDP ``(P, gamma)`` on which goal-conditioned policy iteration from the uniform policy needs two steps.

    The first improvement step is greedy, goal by goal, on the uniform policy's occupancy: ``pi_1[s, g] = argmax_a
    M^u[s, a, g]`` with ``M^u`` the occupancy of the uniform policy over the ``A`` actions. The second is greedy on the
    occupancy of each goal's own policy: ``pi_2[s, g] = argmax_a M^{pi_1,g}[s, a, g]`` (what ``ratio_step`` and
    ``greedy_policy`` compute; the argmax of the ratio is that of the occupancy). Both break ties to the lowest action
    among those within ``gridworlds.exact.TIE_TOLERANCE`` of the best. Return an MDP on which ``pi_1`` misses the
    optimum by more than 0.2 somewhere but ``pi_2`` is optimal (values as ``gridworlds.exact.goal_values``, the
    optimum ``optimal_goal_values``).

    Returns:
        ``(P, gamma)``: ``P`` float ``(S, A, S)`` with ``2 <= S <= 10`` and ``A >= 2``, each ``P[s, a]`` a
        distribution; ``gamma`` a float in ``(0, 1)``.
    """
    # TODO (Q4 two_step_mdp): write this block, then delete the raise below.
    # Contract: P is float (S, A, S) with 2 <= S <= 10, A >= 2, every P[s, a] non-negative and summing to 1 (to 1e-9);
    #   gamma is a float in (0, 1). pi_1 is far from optimal: V^{pi_1}[s, g] < V*[s, g] - 0.2 for at least one (s, g).
    #   pi_2 is optimal: V^{pi_2}[s, g] >= V*[s, g] - 1e-9 for every (s, g). Build it by hand (or find it offline): a
    #   graded part may not call gridworlds.exact while it runs.
    # Guide: the first step judges each action by what follows it under the uniform policy, not under good play. Where
    #   can a step judged under the uniform policy choose wrongly, and what must pi_1 already have changed elsewhere for
    #   pi_2 to choose rightly? Check both steps exactly, offline, before you return it.
    raise NotImplementedError("Q4 two_step_mdp is not implemented yet: see the TODO above")
