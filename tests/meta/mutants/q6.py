"""Q6's catalogued mistakes (``MUTANTS``) and independent correct implementations (``ALTERNATIVES``).

Each entry is a ``Mutant`` (``tests/meta/meta_catalogue.py``): the functions of ``solutions/`` it replaces, or the
text edits it makes to them, and the phrase its failing feedback must contain.
"""

from __future__ import annotations

from mutants import Mutant as M

MUTANTS: list[M] = [
    M(
        "q6-missing-exponent",
        "q6",
        "rewards",
        "uses the logit f instead of R = exp(f)",
        {
            "q_from_samples": """
def q_from_samples(logits, rewards, weights=None):
    logits, rewards = _numpy(logits, "logits"), _numpy(rewards, "rewards")
    terms = logits * rewards
    if weights is None:
        return terms.mean(axis=-1)
    weights = _numpy(weights, "weights")
    return (terms * weights).sum(axis=-1) / weights.sum()
"""
        },
        cause="exponentiate the logit",
    ),
    M(
        "q6-weights-not-normalised",
        "q6",
        "rewards",
        "weighted sum not divided by the sum of the weights",
        {
            "q_from_samples": """
def q_from_samples(logits, rewards, weights=None):
    logits, rewards = _numpy(logits, "logits"), _numpy(rewards, "rewards")
    terms = np.exp(logits) * rewards
    if weights is None:
        return terms.mean(axis=-1)
    return (terms * _numpy(weights, "weights")).sum(axis=-1)
"""
        },
        cause="divide by the sum of the weights",
    ),
    M(
        "q6-bad-outcomes-zero",
        "q6",
        "rewards",
        "bad outcomes get reward 0 instead of -1",
        {
            "outcome_rewards": """
def outcome_rewards(n_states, good_states, bad_states):
    r = np.zeros(n_states)
    r[np.asarray(good_states, dtype=np.int64)] = 1.0
    return r
"""
        },
        cause="reward -1",
    ),
    M(
        "q6-sum-not-mean",
        "q6",
        "rewards",
        "sums over the K samples instead of averaging",
        {
            "q_from_samples": """
def q_from_samples(logits, rewards, weights=None):
    logits, rewards = _numpy(logits, "logits"), _numpy(rewards, "rewards")
    terms = np.exp(logits) * rewards
    if weights is None:
        return terms.sum(axis=-1)
    weights = _numpy(weights, "weights")
    return (terms * weights).sum(axis=-1) / weights.sum()
"""
        },
        cause="the mean over",
    ),
    M(
        "q6-goal-set-normalised",
        "q6",
        "rewards",
        "goal_set_rewards spreads 1 over the goal set (1 / |G| each)",
        {
            "goal_set_rewards": """
def goal_set_rewards(n_states, goal_states):
    goal_states = np.atleast_1d(np.asarray(goal_states, dtype=np.int64))
    r = np.zeros(n_states)
    r[goal_states] = 1.0 / len(goal_states)
    return r
"""
        },
        cause="not a distribution",
    ),
    M(
        "q6-divide-by-good-samples",
        "q6",
        "rewards",
        "the sum of exp(f) r is divided by the number (or weight) of the samples with a positive reward",
        {
            "q_from_samples": """
def q_from_samples(logits, rewards, weights=None):
    logits, rewards = _numpy(logits, "logits"), _numpy(rewards, "rewards")
    w = np.ones_like(rewards) if weights is None else _numpy(weights, "weights")
    return (np.exp(logits) * rewards * w).sum(axis=-1) / w[rewards > 0].sum()
"""
        },
        cause="samples with a positive reward only",
    ),
    M(
        "q6-se-not-over-sqrt-k",
        "q6",
        "rewards",
        "q_standard_error returns the one-term standard deviation (not divided by sqrt(K))",
        {
            "q_standard_error": """
def q_standard_error(log_ratio, m, rewards, n_samples):
    terms = np.where(m > 0, np.exp(log_ratio) * rewards, 0.0)
    mean, second = terms @ m, (terms**2) @ m
    return np.sqrt(np.maximum(second - mean**2, 0.0))
"""
        },
        cause="divides the one-term standard deviation by sqrt(K)",
    ),
]

ALTERNATIVES: list[M] = [
    M(
        "q6-alt-einsum",
        "q6",
        "rewards",
        "q_from_samples as one einsum over the last axis",
        {
            "q_from_samples": """
def q_from_samples(logits, rewards, weights=None):
    logits, rewards = _numpy(logits, "logits"), _numpy(rewards, "rewards")
    w = np.ones_like(rewards) if weights is None else _numpy(weights, "weights")
    return np.einsum("...k,k->...", np.exp(logits), rewards * w) / w.sum()
"""
        },
    ),
]
