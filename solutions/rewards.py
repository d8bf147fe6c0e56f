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


def _numpy(x: Any, name: str) -> np.ndarray:
    if type(x).__module__.split(".")[0] == "torch":
        x = x.detach().cpu().numpy()
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a numeric array, got {type(x).__name__}") from None


def _state_list(states: Any, n_states: int, name: str) -> np.ndarray:
    states = np.atleast_1d(np.asarray(states))
    if states.size and (not np.issubdtype(states.dtype, np.integer) or states.min() < 0 or states.max() >= n_states):
        raise ValueError(f"{name} must be integer states in [0, {n_states}), got {states.tolist()}")
    return states.astype(np.int64)


# -- Q6.1 rewards ---------------------------------------------------------------------------------------------------
def goal_set_rewards(n_states: int, goal_states: Any) -> np.ndarray:
    """Indicator reward of a set of goal states: ``r[x] = 1`` if ``x`` is in ``goal_states``, else 0; ``(S,)``."""
    goal_states = _state_list(goal_states, n_states, "goal_states")
    # BEGIN SOLUTION
    # hint: Sec. 4, a collection of good states: np.zeros(n_states) with 1.0 at the goal states.
    r = np.zeros(n_states)
    r[goal_states] = 1.0
    return r
    # END SOLUTION


def outcome_rewards(n_states: int, good_states: Any, bad_states: Any) -> np.ndarray:
    """Good and bad outcomes: ``r[x] = +1`` on ``good_states``, ``-1`` on ``bad_states``, 0 elsewhere; ``(S,)``.

    A state listed as both good and bad is a ``ValueError``.
    """
    good = _state_list(good_states, n_states, "good_states")
    bad = _state_list(bad_states, n_states, "bad_states")
    both = np.intersect1d(good, bad)
    if both.size:
        raise ValueError(f"states {both.tolist()} are listed as both good and bad")
    # BEGIN SOLUTION
    # hint: Sec. 4, good (r = +1) and bad (r = -1) states: start from zeros, put +1.0 at the good states and -1.0 at the
    # hint: bad ones.
    r = np.zeros(n_states)
    r[good] = 1.0
    r[bad] = -1.0
    return r
    # END SOLUTION


# -- Q6.2 Q-values from reward-labelled states -----------------------------------------------------------------------
def q_from_samples(logits: Any, rewards: Any, weights: Any = None) -> np.ndarray:
    """Q-values from reward-labelled states (lecture Eq. 16 with the exponentiated logit).

        Q[..., ] = (1 / K) sum_k exp(logits[..., k]) * rewards[k]                       (weights None)
        Q[..., ] = sum_k weights[k] exp(logits[..., k]) rewards[k] / sum_k weights[k]    (weights given)

    ``logits[..., k] = f(s, a, x_k)`` for ``K`` states ``x_k`` drawn from the marginal ``m`` (then ``weights=None``),
    or for every state with ``weights = m`` (then, with the exact ``log R``, the result is ``M @ r`` exactly).

    Args:
        logits: ``(..., K)``, e.g. ``(S, A, K)`` from ``critic.logit_table()[:, :, x]``. ``-inf`` allowed (``R = 0``).
        rewards: ``(K,)``, the reward ``r_k`` of each state.
        weights: optional ``(K,)`` non-negative weights with a positive sum.

    Returns:
        float64 ``(...)``, e.g. ``(S, A)``.
    """
    logits, rewards = _numpy(logits, "logits"), _numpy(rewards, "rewards")
    if rewards.ndim != 1 or logits.ndim < 1 or logits.shape[-1] != rewards.shape[0]:
        raise ValueError(
            f"logits must be (..., K) and rewards (K,) with the same K, got {logits.shape} and {rewards.shape}"
        )
    if weights is not None:
        weights = _numpy(weights, "weights")
        if weights.shape != rewards.shape or np.any(weights < 0) or weights.sum() <= 0:
            raise ValueError(f"weights must be (K,) = {rewards.shape}, non-negative with a positive sum")
    # BEGIN SOLUTION
    # hint: Eq. 16: exp(logits) estimates the ratio R(s, a, x_k) (Eq. 15); multiply by rewards (broadcast over the last
    # hint: axis)
    # hint: and average over k: a plain mean when weights is None, else sum_k w_k (...) / sum_k w_k.
    terms = np.exp(logits) * rewards
    if weights is None:
        return terms.mean(axis=-1)
    return (terms * weights).sum(axis=-1) / weights.sum()
    # END SOLUTION


def sample_reward_states(m: Any, n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """``n_samples`` states drawn i.i.d. from the marginal ``m`` (``(S,)``), as an int64 array (given)."""
    m = _numpy(m, "m")
    if m.ndim != 1 or np.any(m < 0) or abs(m.sum() - 1.0) > 1e-8:
        raise ValueError(f"m must be a distribution over states (S,), got shape {m.shape} summing to {m.sum():.6g}")
    return rng.choice(m.shape[0], size=n_samples, p=m / m.sum()).astype(np.int64)
