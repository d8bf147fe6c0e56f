# Q7 student file. Fill in every block marked TODO; keep the names, signatures and docstrings.
# ruff: noqa: F401, F841
r"""Question 7 (optional, extra credit): temporal-difference contrastive learning.

The critic of questions 3-4 is a Monte Carlo estimator: its positives are futures of the data's own trajectories, so
it learns the ratio of the *data* policy. The temporal-difference (TD) version bootstraps through the next state
instead (C-learning, Eysenbach, Salakhutdinov and Levine, ICLR 2021; TD InfoNCE, Zheng, Salakhutdinov and
Eysenbach, ICLR 2024). With ``q`` the distribution of the random goals (the negatives), the ratio
``R(s, a, g) = M^pi[s, a, g] / q[g]`` of a *target* policy ``pi`` satisfies (lecture_notes/06_td.md, Eq. TD-1)::

    R(s, a, g) = (1 - gamma) P(g | s, a) / q(g)  +  gamma E_{s' ~ P(. | s, a), a' ~ pi(. | s', g)} R(s', a', g)

The TD classification loss for one transition ``(s, a, s')``, the target's next action ``a'`` and a random goal
``g ~ q`` has three terms, with ``f`` the critic's logit and ``w = exp(f_target(s', a', g))`` (a constant)::

    (1 - gamma) softplus(-f(s, a, s'))  +  gamma w softplus(-f(s, a, g))  +  softplus(f(s, a, g))

Its Bayes-optimal logit is ``log`` of the right-hand side above, so at the fixed point ``exp(f)`` solves the
equation: ``f = log(M^pi / q)``. With ``a'`` greedy for ``g`` the fixed point is the optimal goal-conditioned ratio
``Q*[s, a, g] / q[g]``.

Students write four parts:

* ``next_actions``: the target policy's next action (greedy for the goal, the data's own, or a fixed policy);
* ``td_loss``: the loss above on a batch of transitions, for free ``(S, A, G)`` logit tables;
* ``sr_td_update``: one TD step of the tabular successor representation (an estimate of ``M`` itself, the baseline);
* ``critical_noise_std``: the noise level in the target logits at which the greedy bootstrap over tied actions
  stops contracting.

The training loops that call them are given (``scaffolding.td``: ``train_td``, ``sr_by_td``): they sample the
batches, keep the Polyak-averaged target table and decay the learning rate.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from scipy import integrate, optimize, special
from torch.nn import functional as F

from scaffolding.td import check_batch, check_target


# -- Q7.1 the target policy's next action ----------------------------------------------------------------------------
def next_actions(
    target_logits: Any,
    next_states: Any,
    goals: Any,
    data_actions: Any,
    target: Any = "greedy",
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The next action ``a'`` at which the bootstrap weight ``exp(f_target(s', a', g))`` is read, one per transition.

    Args:
        target_logits: ``(S, A, G)`` logit table of the target critic (numpy or torch).
        next_states: ``(B,)`` integer next states ``s'_i``.
        goals: ``(B,)`` integer goals ``g_i``.
        data_actions: ``(B,)`` integer actions the data took at ``s'_i`` (``a_{t+1}`` of the trajectory).
        target: ``"greedy"`` (the action of ``target_logits[s'_i, :, g_i]`` with the largest logit, ties to the
            lowest index: the optimal-control target), ``"data"`` (the data's own next action: SARSA, which evaluates
            the data policy), or a policy table: ``(S, A)`` (a fixed policy, ``a'_i ~ pi(. | s'_i)``) or
            ``(S, G, A)`` (goal-conditioned, ``a'_i ~ pi(. | s'_i, g_i)``), sampled with ``rng``.
        rng: a ``numpy.random.Generator``; needed only for a policy table.

    Returns:
        int64 ``(B,)`` actions.
    """
    table, (s_next, g, data) = check_batch(
        target_logits, next_states=("s", next_states), goals=("g", goals), data_actions=("a", data_actions), numpy=True
    )
    policy = check_target(target, table.shape, rng)  # None for "greedy" and "data", else an (S, A) / (S, G, A) table
    # TODO (Q7 next_actions): write this block, then delete the raise below.
    # Contract: int64 (B,) in [0, A). "greedy": a'_i is the lowest action index among those whose logit
    #   target_logits[s'_i, a, g_i] equals the row's largest exactly (no tolerance: a logit larger by 1e-12 wins).
    #   "data": data_actions unchanged. A policy table: a'_i has law pi(. | s'_i) for (S, A), or pi(. | s'_i, g_i) for
    #   (S, G, A), drawn with rng independently for each i.
    # Guide: the greedy target is what makes the fixed point the optimal policy's ratio (notes, Sec. 6.4); the data's
    #   action gives SARSA, the data policy's ratio; for a policy table pick the row of each transition (an (S, G, A)
    #   table is indexed by the goal too) and draw from it for all i at once.
    raise NotImplementedError("Q7 next_actions is not implemented yet: see the TODO above")


# -- Q7.2 the TD loss --------------------------------------------------------------------------------------------
def td_loss(
    logits: torch.Tensor,
    target_logits: torch.Tensor,
    states: Any,
    actions: Any,
    next_states: Any,
    next_acts: Any,
    goals: Any,
    gamma: float,
) -> torch.Tensor:
    """The C-learning TD loss on a batch of ``B`` transitions, one random goal each (notes Eq. TD-3).

        loss = mean_i [ (1 - gamma) softplus(-f(s_i, a_i, s'_i))
                        + gamma w_i softplus(-f(s_i, a_i, g_i))  +  softplus(f(s_i, a_i, g_i)) ],
        w_i  = exp(f_target(s'_i, a'_i, g_i))      (a constant: no gradient flows through it)

    Args:
        logits: ``(S, A, G)`` float torch tensor, the critic's table ``f`` (trained, ``requires_grad``).
        target_logits: ``(S, A, G)`` float torch tensor, the target table ``f_target`` (a Polyak average of ``f``,
            or ``f`` itself).
        states, actions, next_states: ``(B,)`` integer transitions ``(s_i, a_i, s'_i)``.
        next_acts: ``(B,)`` integer next actions ``a'_i`` (from ``next_actions``).
        goals: ``(B,)`` integer random goals ``g_i ~ q``.
        gamma: discount in ``[0, 1)``.

    Returns:
        scalar torch tensor that backpropagates into ``logits`` only.
    """
    _, (s, a, s_next, a_next, g) = check_batch(
        logits,
        states=("s", states),
        actions=("a", actions),
        next_states=("g", next_states),
        next_acts=("a", next_acts),
        goals=("g", goals),
        gamma=gamma,
        same_shape=target_logits,
    )
    # TODO (Q7 td_loss): write this block, then delete the raise below.
    # Contract: a scalar torch tensor equal to the formula in the docstring (the mean over the B transitions); Its
    #   gradient reaches logits only: target_logits.grad stays None even if target_logits requires grad. Finite and
    #   equal to the formula for logits as large as +-1000 (target logits up to 5).
    # Guide: three classification terms per transition (notes Eq. TD-3): the next state is a positive of weight 1 -
    #   gamma; the random goal is a positive of weight gamma w and a negative of weight 1. The weight w reads the target
    #   table at (s', a', g) and is exponentiated; treat it as a constant (a label), or the loss is no longer the
    #   classification whose optimum is Eq. TD-1. Use the stable form of -log sigmoid.
    raise NotImplementedError("Q7 td_loss is not implemented yet: see the TODO above")


# -- Q7.3 the successor representation by TD -------------------------------------------------------------------------
def sr_td_update(
    M: Any,
    states: Any,
    actions: Any,
    next_states: Any,
    next_acts: Any,
    gamma: float,
    lr: float,
) -> np.ndarray:
    """One TD(0) step of the tabular successor representation on a batch of transitions (notes Eq. TD-5).

    For each transition ``i`` the TD error is computed from the *input* table::

        delta_i = (1 - gamma) onehot(s'_i) + gamma M[s'_i, a'_i] - M[s_i, a_i]          (a row of length S)

    and every visited ``(s, a)`` moves by ``lr`` times the *mean* of the ``delta_i`` of its transitions (a pair
    that occurs twice in the batch is not moved twice as far). Rows of unvisited pairs are unchanged.

    Args:
        M: ``(S, A, S)`` current estimate (not modified).
        states, actions, next_states, next_acts: ``(B,)`` integer ``s_i, a_i, s'_i, a'_i``.
        gamma: discount in ``[0, 1)``; lr: step size in ``(0, 1]``.

    Returns:
        float64 ``(S, A, S)``, the new estimate. If every row of ``M`` sums to 1 so does every row of the result.
    """
    M, (s, a, s_next, a_next) = check_batch(
        M,
        states=("s", states),
        actions=("a", actions),
        next_states=("s", next_states),
        next_acts=("a", next_acts),
        gamma=gamma,
        lr=lr,
    )
    S, A = M.shape[:2]
    # TODO (Q7 sr_td_update): write this block, then delete the raise below.
    # Contract: float64 (S, A, S); the input M is not modified; the TD errors all use the input table; a pair seen k
    #   times moves by lr times the mean of its k errors; unvisited rows are unchanged.
    # Guide: the SR is the occupancy itself: Eq. TD-1 multiplied through by q, i.e. the Bellman equation of M with the
    #   one-hot of the next state as the "reward". Accumulate the errors per (s, a) pair and count the pairs: indexed
    #   assignment with repeated indices keeps only one of them.
    raise NotImplementedError("Q7 sr_td_update is not implemented yet: see the TODO above")


# -- Q7.4 understanding: when does the bootstrap stop contracting? ---------------------------------------------------
def critical_noise_std(gamma: float, n_ties: int = 1) -> float:
    """The noise level at which the greedy TD recursion stops contracting (notes Sec. 6.7).

    Take a goal whose next state ``s'`` has ``n_ties`` actions with exactly the same noise-free target logit ``f``,
    and suppose the target table's logits carry independent zero-mean Gaussian noise of standard deviation ``sigma``
    (one independent draw per action). The greedy target reads the bootstrap weight ``exp(f_target(s', a', g))`` at
    the action with the largest *noisy* logit, so on average the weight is ``kappa(sigma)`` times its noise-free
    value ``exp(f)``, and the recursion (Eq. TD-1) behaves as if its discount were ``gamma * kappa(sigma)``. Return
    the ``sigma > 0`` at which ``gamma * kappa(sigma) = 1``. With ``n_ties = 1`` there is no choice to make and this
    is the single-action case of the notes.

    Args:
        gamma: discount in ``(0, 1)``.
        n_ties: the number of tied actions, an integer ``>= 1``.

    Returns:
        float ``sigma > 0``.
    """
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.floating)) or not 0.0 < float(gamma) < 1.0:
        raise ValueError(f"gamma must be a number in (0, 1), got {gamma!r}")
    if isinstance(n_ties, bool) or not isinstance(n_ties, (int, np.integer)) or n_ties < 1:
        raise ValueError(f"n_ties must be an integer >= 1 (the number of tied actions), got {n_ties!r}")
    gamma, n_ties = float(gamma), int(n_ties)
    # TODO (Q7 critical_noise_std): write this block, then delete the raise below.
    # Contract: a Python float > 0 with gamma * kappa(sigma) = 1 to a relative 1e-6 in sigma, for every gamma in (0, 1)
    #   and n_ties from 1 to 10 (not a first-order or Monte Carlo approximation). n_ties = 1 gives the single-action
    #   value of the notes.
    # Guide: kappa(sigma) is the mean of exp(sigma Y), where Y is the largest of n_ties independent standard normals.
    #   What is the law of Y (write its CDF first)? The mean has no closed form for most n_ties: compute it by numerical
    #   integration, accurately (a Monte Carlo mean is far too noisy for 1e-6), then solve gamma * kappa(sigma) = 1 for
    #   sigma with a bracketing root finder. Where is gamma * kappa below 1, and what value of sigma is surely large
    #   enough (compare Y with a single normal)?
    raise NotImplementedError("Q7 critical_noise_std is not implemented yet: see the TODO above")
