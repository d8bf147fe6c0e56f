"""Q7's catalogued mistakes (``MUTANTS``) and independent correct implementations (``ALTERNATIVES``).

Each entry is a ``Mutant`` (``tests/meta/meta_catalogue.py``): the functions of ``solutions/`` it replaces, or the
text edits it makes to them, and the phrase its failing feedback must contain.
"""

from __future__ import annotations

from mutants import Mutant as M

MUTANTS: list[M] = [
    M(
        "q7-no-one-minus-gamma",
        "q7",
        "td",
        "the next state's positive term without its 1 - gamma weight (the fixed point is R / (1 - gamma))",
        {
            "td_loss": """
def td_loss(logits, target_logits, states, actions, next_states, next_acts, goals, gamma):
    _, (s, a, sn, an, g) = check_batch(logits, states=("s", states), actions=("a", actions),
        next_states=("g", next_states), next_acts=("a", next_acts), goals=("g", goals), gamma=gamma,
        same_shape=target_logits)
    w = torch.exp(target_logits.detach()[sn, an, g])
    f_goal = logits[s, a, g]
    return (F.softplus(-logits[s, a, sn]) + gamma * w * F.softplus(-f_goal) + F.softplus(f_goal)).mean()
"""
        },
        cause="1 - gamma",
    ),
    M(
        "q7-bootstrap-not-detached",
        "q7",
        "td",
        "the bootstrap weight exp(f_target) is not detached: the gradient flows into the target table",
        {
            "td_loss": """
def td_loss(logits, target_logits, states, actions, next_states, next_acts, goals, gamma):
    _, (s, a, sn, an, g) = check_batch(logits, states=("s", states), actions=("a", actions),
        next_states=("g", next_states), next_acts=("a", next_acts), goals=("g", goals), gamma=gamma,
        same_shape=target_logits)
    w = torch.exp(target_logits[sn, an, g])
    f_goal = logits[s, a, g]
    return ((1 - gamma) * F.softplus(-logits[s, a, sn]) + gamma * w * F.softplus(-f_goal)
            + F.softplus(f_goal)).mean()
"""
        },
        cause="must be detached",
    ),
    M(
        "q7-weight-is-the-classifier",
        "q7",
        "td",
        "bootstrap weight C = sigmoid(f_target) instead of w = C / (1 - C) = exp(f_target)",
        {
            "td_loss": """
def td_loss(logits, target_logits, states, actions, next_states, next_acts, goals, gamma):
    _, (s, a, sn, an, g) = check_batch(logits, states=("s", states), actions=("a", actions),
        next_states=("g", next_states), next_acts=("a", next_acts), goals=("g", goals), gamma=gamma,
        same_shape=target_logits)
    w = torch.sigmoid(target_logits.detach()[sn, an, g])
    f_goal = logits[s, a, g]
    return ((1 - gamma) * F.softplus(-logits[s, a, sn]) + gamma * w * F.softplus(-f_goal)
            + F.softplus(f_goal)).mean()
"""
        },
        cause="w = exp(f_target",
    ),
    M(
        "q7-next-action-from-data",
        "q7",
        "td",
        "the next action is always the data's a_{t+1} (SARSA), whatever the target policy",
        {
            "next_actions": """
def next_actions(target_logits, next_states, goals, data_actions, target="greedy", rng=None):
    return np.asarray(data_actions, dtype=np.int64)
"""
        },
        cause="not the data's",
    ),
    M(
        "q7-sr-repeats-dropped",
        "q7",
        "td",
        "sr_td_update with indexed += : a pair repeated in the batch keeps one of its TD errors",
        {
            "sr_td_update": """
def sr_td_update(M, states, actions, next_states, next_acts, gamma, lr):
    M, (s, a, sn, an) = check_batch(M, states=("s", states), actions=("a", actions), next_states=("s", next_states),
        next_acts=("a", next_acts), gamma=gamma, lr=lr)
    S = M.shape[0]
    out = M.copy()
    out[s, a] += lr * ((1 - gamma) * np.eye(S)[sn] + gamma * M[sn, an] - M[s, a])
    return out
"""
        },
        cause="keeps only one",
    ),
    M(
        "q7-noise-mgf-without-half",
        "q7",
        "td",
        "critical noise from E[exp(eps)] = exp(sigma^2) (the 1/2 of the Gaussian's moment generating function lost)",
        {
            "critical_noise_std": """
def critical_noise_std(gamma):
    return float(np.sqrt(np.log(1.0 / float(gamma))))
"""
        },
        cause="exp(sigma^2 / 2)",
    ),
]

ALTERNATIVES: list[M] = []
