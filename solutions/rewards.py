r"""Question 6: beyond one goal, Q-values for any reward from the same critic.

For a reward that depends on the state only, the action value under the data policy's occupancy is (lecture
Eq. 13-16, corrected):

    Q(s, a) = E_{x ~ M[s, a]}[ r(x) ]  =  E_{x ~ m}[ R(s, a, x) r(x) ]          (importance weighting by R = M / m)
            ~  (1 / K) sum_k exp(f(s, a, x_k)) r_k,        x_k ~ m,           (Eq. 16 with the exponentiated logit)

because the critic's logit estimates ``log R``. Special cases: one goal, ``r = 1[x = g]``; a goal set,
``r = 1[x in G]``; good and bad outcomes, ``r = +1`` on good and ``-1`` on bad states. With the exact ratio and every
state weighted by ``m`` instead of sampled, ``sum_x m[x] R[s, a, x] r[x] = sum_x M[s, a, x] r[x]``, i.e. ``M @ r``.
With ``K`` states sampled from ``m`` the estimate is unbiased, and its variance is
``Var_{x ~ m}[R(s, a, x) r(x)] / K``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from scaffolding.checks import check_count, check_labelled, check_reward_table, state_list, to_numpy


# -- Q6.1 rewards ---------------------------------------------------------------------------------------------------
def goal_set_rewards(n_states: int, goal_states: Any) -> np.ndarray:
    """Indicator reward of a set of goal states: ``r[x] = 1`` if ``x`` is in ``goal_states``, else 0; ``(S,)``."""
    goal_states = state_list(goal_states, n_states, "goal_states")
    # BEGIN SOLUTION
    # contract: float64 (S,) of 0s and 1s.
    # contract: A goal listed twice is still 1; an empty list gives all zeros.
    # guided: lecture Sec. 4, a collection of good states: the reward is the indicator of the set.
    # full: r = np.zeros(n_states); r[goal_states] = 1.0.
    r = np.zeros(n_states)
    r[goal_states] = 1.0
    return r
    # END SOLUTION


def outcome_rewards(n_states: int, good_states: Any, bad_states: Any) -> np.ndarray:
    """Good and bad outcomes: ``r[x] = +1`` on ``good_states``, ``-1`` on ``bad_states``, 0 elsewhere; ``(S,)``.

    A state listed as both good and bad is a ``ValueError``.
    """
    good = state_list(good_states, n_states, "good_states")
    bad = state_list(bad_states, n_states, "bad_states")
    # BEGIN SOLUTION
    # contract: float64 (S,) in {-1, 0, 1}.
    # contract: A state both good and bad raises a ValueError naming it (before any reward is built).
    # guided: lecture Sec. 4, good (+1) and bad (-1) outcomes; refuse the contradictory input before building the
    # guided: reward.
    # full: both = np.intersect1d(good, bad); raise ValueError if both.size; r = zeros; r[good] = 1; r[bad] = -1.
    both = np.intersect1d(good, bad)
    if both.size:
        raise ValueError(f"states {both.tolist()} are listed as both good and bad")
    r = np.zeros(n_states)
    r[good] = 1.0
    r[bad] = -1.0
    return r
    # END SOLUTION


# -- Q6.2 Q-values from reward-labelled states -----------------------------------------------------------------------
def q_from_samples(logits: Any, rewards: Any, weights: Any = None) -> np.ndarray:
    """Q-values from reward-labelled states (lecture Eq. 16 with the exponentiated logit).

        Q[...] = (1 / K) sum_k exp(logits[..., k]) * rewards[k]                       (weights None)
        Q[...] = sum_k weights[k] exp(logits[..., k]) rewards[k] / sum_k weights[k]    (weights given)

    ``logits[..., k] = f(s, a, x_k)`` for ``K`` states ``x_k`` drawn from the marginal ``m`` (then ``weights=None``),
    or for every state with ``weights = m`` (then, with the exact ``log R``, the result is ``M @ r`` exactly).

    Args:
        logits: ``(..., K)``, e.g. ``(S, A, K)`` from ``critic.logit_table()[:, :, x]``. ``-inf`` allowed (``R = 0``).
        rewards: ``(K,)``, the reward ``r_k`` of each state.
        weights: optional ``(K,)`` non-negative weights with a positive sum.

    Returns:
        float64 ``(...)``, e.g. ``(S, A)``.
    """
    logits, rewards, weights = check_labelled(logits, rewards, weights)
    # BEGIN SOLUTION
    # contract: float64 of shape logits.shape[:-1]; -inf logits contribute 0; with weights, scaling all weights by a
    # contract: constant changes nothing; unbiased for Q = M @ r when the logits are log R and x_k ~ m.
    # guided: Eq. 16, corrected: the exponentiated logit estimates the ratio (Eq. 15), which re-weights a sample from
    # guided: m into a sample from M[s, a]. Average the weighted rewards over all K labelled states (every sample
    # guided: counts in the denominator, whatever its reward), or take the weighted average when weights are given.
    # full: terms = np.exp(logits) * rewards; terms.mean(-1), or (terms * weights).sum(-1) / weights.sum().
    terms = np.exp(logits) * rewards
    if weights is None:
        return terms.mean(axis=-1)
    return (terms * weights).sum(axis=-1) / weights.sum()
    # END SOLUTION


def sample_reward_states(m: Any, n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """``n_samples`` states drawn i.i.d. from the marginal ``m`` (``(S,)``), as an int64 array (given)."""
    m = to_numpy(m, "m")
    if m.ndim != 1 or np.any(m < 0) or abs(m.sum() - 1.0) > 1e-8:
        raise ValueError(f"m must be a distribution over states (S,), got shape {m.shape} summing to {m.sum():.6g}")
    return rng.choice(m.shape[0], size=n_samples, p=m / m.sum()).astype(np.int64)


# -- Q6.3 understanding: the estimator's error --------------------------------------------------------------------
def q_standard_error(log_ratio: np.ndarray, m: np.ndarray, rewards: np.ndarray, n_samples: int) -> np.ndarray:
    """The exact standard error of ``q_from_samples(log_ratio[..., x], rewards[x])`` with ``n_samples`` states
    ``x ~ m`` drawn i.i.d., for every ``(s, a)``: ``(S, A)`` from ``log_ratio`` ``(S, A, S)``, ``m`` ``(S,)`` and
    ``rewards`` ``(S,)``. (On a log-log plot of the error against ``K`` this gives the Monte Carlo slope.)"""
    log_ratio, m, rewards = check_reward_table(log_ratio, m, rewards)
    n_samples = check_count(n_samples, "n_samples")
    # BEGIN SOLUTION
    # contract: float64 (S, A), exact (no sampling); scales as 1 / sqrt(n_samples); 0 where the estimate cannot vary.
    # guided: the estimate is a mean of K i.i.d. terms, one per labelled state drawn from m. What is the variance
    # guided: of one term (an expectation over m you can compute exactly), and of a mean of K of them? Mind states
    # guided: with m = 0 and rounding that could make a variance negative.
    # full: terms = exp(log_ratio) * rewards (0 where m = 0); mean = terms @ m; second = terms**2 @ m;
    # full: sqrt(max(second - mean**2, 0) / K).
    with np.errstate(invalid="ignore", over="ignore"):
        terms = np.where(m > 0, np.exp(log_ratio) * rewards, 0.0)
    mean, second = terms @ m, (terms**2) @ m
    return np.sqrt(np.maximum(second - mean**2, 0.0) / n_samples)
    # END SOLUTION


# -- Q6.4 understanding: the self-normalised estimate's error -------------------------------------------------------
def self_normalised_standard_error(logits: Any, m: Any, rewards: Any, n_samples: int) -> np.ndarray:
    """The standard error, to first order in ``1 / n_samples`` (the delta method), of the *self-normalised* estimate

        Q_sn(s, a) = sum_k exp(f(s, a, x_k)) r(x_k) / sum_k exp(f(s, a, x_k)),      x_1, ..., x_K ~ m i.i.d.,

    for every ``(s, a)``: ``(S, A)`` from ``logits`` ``(S, A, S)`` (``f``, e.g. a learned critic's table; nothing
    makes ``E_m[exp f]`` equal 1), ``m`` ``(S,)`` and ``rewards`` ``(S,)``, with ``K = n_samples``. Dividing by the
    sum of the weights instead of ``K`` makes the estimate blind to a constant added to a row of ``f`` (an InfoNCE
    critic's ``c(s, a)``) at the price of a bias of order ``1 / K``; the standard error here is its leading term, the
    one that falls as ``1 / sqrt(K)``.

    Entries of ``logits`` at states with ``m = 0`` are never sampled and are ignored (any value but NaN). At states with
    ``m > 0`` a logit may be ``-inf`` (weight 0), but every ``(s, a)`` needs a finite one.
    """
    logits, m, rewards = check_reward_table(logits, m, rewards)
    n_samples = check_count(n_samples, "n_samples")
    sampled = m > 0
    if np.any(np.isnan(logits)) or np.any(logits[..., sampled] == np.inf):
        raise ValueError("logits must not be NaN, nor +inf at a state with m > 0")
    if not np.all(np.isfinite(logits[..., sampled]).any(axis=-1)):
        raise ValueError("every (s, a) needs a finite logit at some state with m > 0 (else the estimate is 0 / 0)")
    # BEGIN SOLUTION
    # contract: float64 (S, A), exact (no sampling): the delta method's standard error, which falls as 1 / sqrt(K).
    # contract: Valid for any logits: E_m[exp f] need not be 1 (the critic is not normalised).
    # contract: Adding a constant c(s, a) to a row of logits changes nothing; finite for logits as large as +-1000.
    # contract: States with m = 0 play no part, whatever their logit.
    # guided: the estimate is a ratio N / D of two means of K i.i.d. terms (exp(f) r and exp(f)), so it is not a
    # guided: plain mean and the plain estimator's formula does not apply. Linearise the ratio around the means of N
    # guided: and D (the delta method): which single i.i.d. term's mean does N / D then behave like, and what is its
    # guided: variance under m? Keep the denominator's mean, and think about what overflows at f = 1000.
    safe = np.where(sampled, logits, -np.inf)
    top = safe.max(axis=-1, keepdims=True)  # finite by the check above
    with np.errstate(invalid="ignore"):
        w = np.where(sampled, np.exp(safe - top), 0.0)  # the weights, rescaled per row (the estimate cannot tell)
    mean_weight = w @ m
    theta = (w * rewards) @ m / mean_weight  # where the estimate converges
    centred = w * (rewards - theta[..., None])  # the linearised term: w (r - theta) / E[w]
    return np.sqrt((centred**2) @ m / n_samples) / mean_weight
    # END SOLUTION
