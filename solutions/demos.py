r"""Demonstrations and metrics used by the tests, the instructor tools and the lecture notes (not a student file).

Each ``*_demo`` function checks one claim of the assignment numerically and returns the numbers, so a test can assert
on them and a notebook can print them. Functions that rely on a student question's code take that piece as an
optional argument (default: the reference in ``solutions``), so a test can inject another implementation.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


# -- metrics ----------------------------------------------------------------------------------------------------------
def weighted_pearson(x: np.ndarray, y: np.ndarray, weights: np.ndarray) -> float:
    """Pearson correlation of ``x`` and ``y`` under the weights ``w`` (``gridworlds.metrics.weighted_pearson``):
    ``cov_w(x, y) / sqrt(var_w(x) var_w(y))`` with ``E_w[z] = sum w z / sum w``; zero-weight entries are ignored."""
    from gridworlds.metrics import weighted_pearson as pearson

    return pearson(x, y, weights)


def evaluate_logits(logits: np.ndarray, M: np.ndarray, p_sa: np.ndarray) -> dict[str, float]:
    """Compare a learned ``(S, A, S)`` logit table with the exact ``log R`` of ``(M, p_sa)``.

    Returns a dict: ``pearson`` (weighted Pearson with weights ``p_sa[s, a] * m[g]`` over all triples),
    ``bce`` (``expected_bce`` of the logits), ``bce_optimal`` (that of ``log R``), ``excess_loss``
    (``bce / bce_optimal - 1``), ``greedy_agreement`` (fraction of ``(s, g)`` whose ``argmax_a`` agrees, weighted
    uniformly; exact near-ties (within 1e-9 of the best ``log R``) count as agreement), ``mean_abs_error``
    (``E_w |logits - log R|``).
    """
    from .bayes import density_ratio, expected_bce, future_marginal

    M, p_sa, logits = np.asarray(M, float), np.asarray(p_sa, float), np.asarray(logits, float)
    m = future_marginal(M, p_sa)
    with np.errstate(divide="ignore"):
        log_ratio = np.log(density_ratio(M, p_sa))
    weights = p_sa[:, :, None] * m[None, None, :]
    bce = expected_bce(logits, M, p_sa)
    bce_optimal = expected_bce(log_ratio, M, p_sa)
    chosen = np.argmax(logits, axis=1)  # (S, G)
    best = log_ratio.max(axis=1)
    value_of_chosen = np.take_along_axis(log_ratio, chosen[:, None, :], axis=1)[:, 0, :]
    keep = weights > 0
    return {
        "pearson": weighted_pearson(logits, log_ratio, weights),
        "bce": bce,
        "bce_optimal": bce_optimal,
        "excess_loss": bce / bce_optimal - 1.0,
        "greedy_agreement": float(np.mean(value_of_chosen >= best - 1e-9)),
        "mean_abs_error": float(np.sum(weights[keep] * np.abs(logits - log_ratio)[keep]) / weights[keep].sum()),
    }


# -- a standard experiment --------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Setup:
    """Everything one experiment needs: the env, its data, and the exact side (see ``make_setup``)."""

    env: Any
    dataset: Any
    P: np.ndarray  # (S, A, S)
    pi: np.ndarray  # (S, A), the data policy
    gamma: float
    M: np.ndarray  # (S, A, S), exact occupancy of pi
    p_sa: np.ndarray  # (S, A), empirical state-action distribution of the dataset


def make_setup(
    layout: Any = "four_rooms",
    *,
    gamma: float = 0.9,
    n_trajectories: int = 2000,
    length: int = 100,
    seed: int = 0,
    pi: np.ndarray | None = None,
    **env_options: Any,
) -> Setup:
    """The reference experiment: uniform data policy (unless ``pi``), uniform starts, ``n_trajectories`` of
    ``length`` steps, exact ``M`` from ``gridworlds.exact.discounted_occupancy`` and ``p_sa`` from
    ``gridworlds.empirical_sa_distribution``."""
    import gridworlds
    from gridworlds import exact

    env = gridworlds.make(layout, **env_options)
    base = env.unwrapped
    S, A = base.n_states, base.n_actions
    pi = gridworlds.uniform_policy(S, A) if pi is None else np.asarray(pi, float)
    dataset = gridworlds.collect_trajectories(env, pi, n_trajectories, length, seed)
    M = exact.discounted_occupancy(base.P, pi, gamma)
    p_sa = gridworlds.empirical_sa_distribution(dataset)
    return Setup(env, dataset, base.P, pi, gamma, M, p_sa)


# -- Q1 ---------------------------------------------------------------------------------------------------------------
def positive_pair_distribution(dataset: Any, gamma: float) -> np.ndarray:
    """The exact law of ``sampling.sample_positive_pairs`` on this dataset: ``Pr(s, a, x)`` as an ``(S, A, S)`` table.

    Enumerates what the sampler randomises: ``Delta = k`` with the geometric probability truncated to ``k <= T``
    (``(1 - gamma) gamma^(k - 1) / (1 - gamma^T)``), a trajectory ``i`` uniform, an anchor ``t`` uniform on
    ``{0, ..., T - k}``. An independent truth for the sampler (it never calls it), exact for any data, stationary or
    not. Cost: ``O(n T^2)``.
    """
    from .sampling import trajectory_arrays

    states, actions = trajectory_arrays(dataset)
    n, T = actions.shape
    S = int(getattr(dataset, "n_states", states.max() + 1))
    A = int(getattr(dataset, "n_actions", actions.max() + 1))
    k = np.arange(1, T + 1)
    p_k = (1.0 - gamma) * gamma ** (k - 1)
    p_k = p_k / p_k.sum()
    joint = np.zeros(S * A * S)
    for offset, weight in zip(k, p_k, strict=True):
        anchors = T - offset + 1
        flat = (states[:, :anchors] * A + actions[:, :anchors]) * S + states[:, offset : offset + anchors]
        joint += weight / (n * anchors) * np.bincount(flat.ravel(), minlength=S * A * S)
    return joint.reshape(S, A, S)


def trajectory_end_bias_demo(P: np.ndarray, pi: np.ndarray, gamma: float, length: int) -> dict[str, float]:
    """How far the positive pairs' law is from ``p_sa M`` because trajectories end, for stationary data, exactly.

    Data: the policy ``pi`` started from a state distribution ``mu`` that it keeps (here: its stationary
    distribution, the uniform one for the uniform policy on a gridworld), so ``(s_t, a_t)`` has the same law
    ``p_sa = mu pi`` at every ``t`` and ``Pr(s_t = s, a_t = a, s_{t+k} = x) = p_sa[s, a] P_k[s, a, x]`` with
    ``P_k = P P_pi^(k - 1)``. Two samplers over trajectories of ``length`` transitions:

    * this package's (offset first, redrawn if ``> T``; anchor uniform on ``{0, ..., T - Delta}``): law
      ``sum_{k <= T} q_k p_sa P_k`` with ``q`` the geometric law truncated to ``k <= T``;
    * clipping (anchor uniform on ``{0, ..., T - 1}``, future index ``min(t + Delta, T)``): the mass of offsets beyond
      the end lands on the last state.

    Returns a dict: ``tv_offset_first`` and ``tv_clipped`` (total variation distance of each law from
    ``p_sa[s, a] M[s, a, x]``), and ``bound`` ``= gamma^T`` (``tv_offset_first <= bound``).
    """
    from gridworlds import exact

    P, pi = np.asarray(P, float), np.asarray(pi, float)
    S, A, _ = P.shape
    P_pi = exact.policy_transition(P, pi)
    eigenvalues, eigenvectors = np.linalg.eig(P_pi.T)
    mu = np.real(eigenvectors[:, np.argmin(np.abs(eigenvalues - 1.0))])
    mu = mu / mu.sum()
    p_sa = mu[:, None] * pi
    target = p_sa[:, :, None] * exact.discounted_occupancy(P, pi, gamma)
    T = int(length)
    k = np.arange(1, T + 1)
    geometric = (1.0 - gamma) * gamma ** (k - 1)
    step_laws = np.empty((T, S, A, S))  # P_k for k = 1..T
    current = P.copy()
    for i in range(T):
        step_laws[i] = current
        current = current @ P_pi
    offset_first = np.einsum("k,ksax->sax", geometric / geometric.sum(), step_laws)
    clipped = np.zeros((S, A, S))
    for t in range(T):
        room = T - t  # offsets 1..room fit; the tail mass gamma^room lands on s_T = s_{t + room}
        clipped += np.einsum("k,ksax->sax", geometric[:room], step_laws[:room]) + gamma**room * step_laws[room - 1]
    clipped /= T
    return {
        "tv_offset_first": float(0.5 * np.abs(p_sa[:, :, None] * offset_first - target).sum()),
        "tv_clipped": float(0.5 * np.abs(p_sa[:, :, None] * clipped - target).sum()),
        "bound": float(gamma**T),
    }


def mc_occupancy_rate_demo(
    P: np.ndarray,
    pi: np.ndarray,
    gamma: float,
    sample_sizes: tuple[int, ...] = (100, 400, 1600),
    seed: int = 0,
    estimator: Any = None,
) -> dict[str, Any]:
    """The Monte Carlo occupancy converges to the exact ``M`` at the ``1 / sqrt(n)`` rate.

    For each ``n`` in ``sample_sizes`` runs ``estimator(P, pi, gamma, n, rng)`` (default
    ``sampling.monte_carlo_occupancy``) and measures the Frobenius error ``||M_hat - M||``. Its predicted value is
    ``sqrt(E ||M_hat - M||^2) = sqrt(sum_{s,a} (1 - sum_x M[s, a, x]^2) / n)`` (multinomial variance), so
    ``ratio = error / predicted`` should be close to 1 for every ``n`` and ``slope`` (least squares of
    ``log error`` on ``log n``) close to ``-1/2``.

    Returns a dict: ``sample_sizes``, ``errors``, ``predicted``, ``ratio`` (arrays) and ``slope`` (float).
    """
    from gridworlds import exact

    if estimator is None:
        from .sampling import monte_carlo_occupancy as estimator
    M = exact.discounted_occupancy(P, pi, gamma)
    rng = np.random.default_rng(seed)
    sizes = np.asarray(sample_sizes, dtype=float)
    errors = np.array([np.linalg.norm(estimator(P, pi, gamma, int(n), rng) - M) for n in sample_sizes])
    predicted = np.sqrt(np.sum(1.0 - np.sum(M**2, axis=2)) / sizes)
    slope = float(np.polyfit(np.log(sizes), np.log(errors), 1)[0])
    return {
        "sample_sizes": sizes,
        "errors": errors,
        "predicted": predicted,
        "ratio": errors / predicted,
        "slope": slope,
    }


# -- Q2 ---------------------------------------------------------------------------------------------------------------
def cstar_minimises_bce_demo(
    M: np.ndarray, p_sa: np.ndarray, n_perturbations: int = 200, scale: float = 0.3, seed: int = 0, loss: Any = None
) -> dict[str, Any]:
    """``logit C* = log R`` minimises ``expected_bce``: every perturbation raises the loss.

    Draws ``n_perturbations`` random directions ``D`` (Gaussian, ``scale`` per entry; half of them dense, half
    touching a single random entry with positive weight) and evaluates ``loss(log R + D)`` (default
    ``bayes.expected_bce``). Also returns the exact gradient at the optimum,
    ``p_sa (M + m) sigmoid(log R) - p_sa M``, which is 0 up to rounding, and the smallest second derivative
    ``p_sa (M + m) C* (1 - C*)`` over the entries with positive weight (> 0: strictly convex there).

    Returns a dict: ``optimal_loss``, ``perturbed_losses`` (array), ``min_increase`` (smallest
    ``perturbed - optimal``; > 0 means every perturbation raised the loss), ``max_abs_gradient``, ``min_curvature``.
    """
    from .bayes import bayes_optimal_classifier, density_ratio, expected_bce, future_marginal

    loss = expected_bce if loss is None else loss
    M, p_sa = np.asarray(M, float), np.asarray(p_sa, float)
    with np.errstate(divide="ignore"):
        log_ratio = np.log(density_ratio(M, p_sa))
    C = bayes_optimal_classifier(M, p_sa)
    m = future_marginal(M, p_sa)
    weight = p_sa[:, :, None] * (M + m[None, None, :])
    positive = weight > 0
    rng = np.random.default_rng(seed)
    optimal = loss(log_ratio, M, p_sa)
    base = np.where(np.isfinite(log_ratio), log_ratio, 0.0)
    candidates = np.argwhere(positive & np.isfinite(log_ratio))
    perturbed = []
    for k in range(n_perturbations):
        if k % 2 == 0:
            direction = scale * rng.standard_normal(M.shape)
        else:
            direction = np.zeros(M.shape)
            direction[tuple(candidates[rng.integers(len(candidates))])] = scale * (1 if rng.random() < 0.5 else -1)
        perturbed.append(loss(np.where(np.isfinite(log_ratio), base + direction, log_ratio), M, p_sa))
    perturbed = np.asarray(perturbed)
    gradient = p_sa[:, :, None] * ((M + m[None, None, :]) * C - M)
    curvature = weight * C * (1.0 - C)
    return {
        "optimal_loss": float(optimal),
        "perturbed_losses": perturbed,
        "min_increase": float(np.min(perturbed - optimal)),
        "max_abs_gradient": float(np.max(np.abs(gradient))),
        "min_curvature": float(np.min(curvature[positive & (M > 0)])),
    }


def ratio_argmax_demo(M: np.ndarray, p_sa: np.ndarray, ratio: Any = None, greedy: Any = None) -> dict[str, float]:
    """Eq. 8: ``argmax_a R[s, a, g] = argmax_a M[s, a, g]`` for every ``(s, g)``.

    Returns a dict: ``agreement`` (fraction of ``(s, g)`` whose greedy actions are identical, with ties within
    ``1e-12`` relative going to the lowest index on both sides), and ``max_value_gap``
    (``max_{s, g} [max_a M - M[s, argmax_a R, g]]``, 0 when the ratio's choice is optimal for ``M`` even among ties).
    """
    if ratio is None:
        from .bayes import density_ratio as ratio
    if greedy is None:
        from .policy import greedy_policy as greedy
    M, p_sa = np.asarray(M, float), np.asarray(p_sa, float)
    R = ratio(M, p_sa)
    scale_R = float(np.max(R[np.isfinite(R)]))
    by_ratio = greedy(R, tie_tolerance=1e-12 * scale_R)
    by_occupancy = greedy(M, tie_tolerance=1e-12)
    chosen = np.take_along_axis(M, by_ratio[:, None, :], axis=1)[:, 0, :]
    return {
        "agreement": float(np.mean(by_ratio == by_occupancy)),
        "max_value_gap": float(np.max(M.max(axis=1) - chosen)),
    }


# -- Q3 ---------------------------------------------------------------------------------------------------------------
def infonce_constant_demo(
    M: np.ndarray, p_sa: np.ndarray, batch_size: int = 256, shift_scale: float = 2.0, seed: int = 0, loss: Any = None
) -> dict[str, float]:
    """InfoNCE alone defines the critic only up to a per-``(s, a)`` constant, which can change the greedy action.

    Takes the exact critic ``f = log R`` and a shifted one ``f + c(s, a)`` with ``c ~ N(0, shift_scale^2)`` per pair.
    On a batch of exact positives (``(s, a) ~ p_sa``, ``g ~ M[s, a]``) both have the same InfoNCE loss (``loss``,
    default ``critic.infonce_loss`` without penalty) to rounding, yet their greedy actions differ on
    ``actions_changed`` of the ``(s, g)`` pairs. With the logsumexp penalty (coefficient 1) the shifted critic's
    loss is higher (``penalised_exact`` < ``penalised_shifted``), and minimising the penalty over ``c`` alone gives
    back a constant close to 0 (``pinned_constant_rms``: RMS over the batch's pairs of
    ``-log mean_j exp f(s_i, a_i, g_j)``, the penalty's minimiser for ``f = log R``; it shrinks as the batch grows).
    """
    import torch

    if loss is None:
        from .critic import infonce_loss as loss
    from .bayes import density_ratio
    from .policy import greedy_policy

    M, p_sa = np.asarray(M, float), np.asarray(p_sa, float)
    S, A, _ = M.shape
    rng = np.random.default_rng(seed)
    with np.errstate(divide="ignore"):
        log_ratio = np.maximum(np.log(density_ratio(M, p_sa)), -50.0)
    shift = shift_scale * rng.standard_normal((S, A))
    pairs = rng.choice(S * A, size=batch_size, p=p_sa.ravel())
    s, a = pairs // A, pairs % A
    cumulative = np.cumsum(M[s, a], axis=1)
    g = np.minimum((cumulative <= rng.random(batch_size)[:, None]).sum(axis=1), S - 1)
    exact_logits = torch.tensor(log_ratio[s[:, None], a[:, None], g[None, :]], dtype=torch.float64)
    shifted_logits = exact_logits + torch.tensor(shift[s, a][:, None], dtype=torch.float64)
    exact_loss, shifted_loss = float(loss(exact_logits)), float(loss(shifted_logits))
    changed = greedy_policy(log_ratio + shift[:, :, None]) != greedy_policy(log_ratio, tie_tolerance=1e-9)
    pinned = -torch.logsumexp(exact_logits, dim=1) + np.log(batch_size)
    return {
        "loss_exact": exact_loss,
        "loss_shifted": shifted_loss,
        "loss_difference": abs(exact_loss - shifted_loss),
        "actions_changed": float(np.mean(changed)),
        "penalised_exact": float(loss(exact_logits, 1.0)),
        "penalised_shifted": float(loss(shifted_logits, 1.0)),
        "pinned_constant_rms": float(torch.sqrt((pinned**2).mean())),
    }


# -- Q4 ---------------------------------------------------------------------------------------------------------------
def exact_loop_demo(P: np.ndarray, gamma: float, **kwargs: Any) -> dict[str, Any]:
    """With exact ratios the outer loop is policy iteration and reaches the optimal goal-reaching policy.

    Runs ``policy.exact_ratio_iteration(P, gamma, **kwargs)`` from the all-``stay`` policy and compares the result
    with ``gridworlds.exact``. Returns a dict: ``n_iterations`` (policy changes until the fixed point),
    ``value_gap`` (``max |V - V*|``), ``actions_match`` (fraction of ``(s, g)`` equal to ``optimal_goal_policy``),
    ``monotone`` (the values never decreased from one iteration to the next, as policy iteration guarantees),
    ``history`` (the action tables).
    """
    from gridworlds import exact

    from .policy import exact_ratio_iteration

    actions, history = exact_ratio_iteration(P, gamma, **kwargs)
    values = [exact.goal_values(P, h, gamma) for h in history]
    monotone = all(np.all(later >= earlier - 1e-12) for earlier, later in zip(values[:-1], values[1:], strict=True))
    return {
        "n_iterations": len(history) - 1,
        "value_gap": float(np.max(np.abs(values[-1] - exact.optimal_goal_values(P, gamma)))),
        "actions_match": float(np.mean(actions == exact.optimal_goal_policy(P, gamma))),
        "monotone": bool(monotone),
        "history": history,
    }


# -- Q5 ---------------------------------------------------------------------------------------------------------------
def representation_greedy_demo(
    critic: Any = None, setup: Setup | None = None, horizon: int = 60, preset: str = "default", seed: int = 0
) -> dict[str, Any]:
    """Greedy steps in representation space get around walls; greedy steps in ``(row, col)`` get stuck.

    Uses an ``l2`` critic (trained on ``setup``, default ``make_setup()`` on ``four_rooms``, if not given). The
    representation policy is ``greedy_action_in_representation(phi(s, a), psi(g))``; the coordinate policy moves to
    the neighbouring cell closest to the goal in ``(row, col)`` (``l2.coordinate_greedy_policy``). Both are evaluated
    exactly: the probability of reaching ``g`` within ``horizon`` steps from every ``s != g``.

    Returns a dict: ``representation_success`` and ``coordinate_success`` (means over ``s != g``),
    ``other_room_representation`` and ``other_room_coordinate`` (the same over pairs whose straight segment crosses a
    wall cell), ``rescued`` (fraction of pairs the coordinate policy fails (< 0.5) that the representation policy
    reaches (> 0.5)), and ``actions_representation`` / ``actions_coordinate`` ``(S, G)``.
    """
    import torch

    from .l2 import coordinate_greedy_policy, greedy_action_in_representation
    from .policy import exact_reaching_probability

    if setup is None:
        setup = make_setup()
    if critic is None:
        from .critic import train_critic

        critic, _ = train_critic(
            setup.dataset, gamma=setup.gamma, parametrisation="l2", preset=preset, seed=seed, progress=False
        )
    base = setup.env.unwrapped
    S, A = base.n_states, base.n_actions
    with torch.no_grad():
        phi = critic.phi(torch.arange(S).repeat_interleave(A), torch.arange(A).repeat(S)).double().numpy()
        psi = critic.psi(torch.arange(S)).double().numpy()
    rep_actions = greedy_action_in_representation(phi.reshape(S, A, -1), psi)
    coord_actions = coordinate_greedy_policy(base.P, base.cells)
    rep = exact_reaching_probability(base.P, rep_actions, horizon)
    coord = exact_reaching_probability(base.P, coord_actions, horizon)
    off = ~np.eye(S, dtype=bool)
    blocked = _segment_crosses_wall(base.cells, base.walls) & off
    fails = off & (coord < 0.5)
    return {
        "representation_success": float(rep[off].mean()),
        "coordinate_success": float(coord[off].mean()),
        "other_room_representation": float(rep[blocked].mean()),
        "other_room_coordinate": float(coord[blocked].mean()),
        "rescued": float(np.mean(rep[fails] > 0.5)) if fails.any() else float("nan"),
        "actions_representation": rep_actions,
        "actions_coordinate": coord_actions,
    }


def _segment_crosses_wall(cells: np.ndarray, walls: np.ndarray, n_points: int = 64) -> np.ndarray:
    """``(S, S)`` bool: the straight segment between the two cells' centres passes through a wall cell."""
    t = np.linspace(0.0, 1.0, n_points)[None, None, :, None]
    points = cells[:, None, None, :] * (1 - t) + cells[None, :, None, :] * t  # (S, S, n, 2)
    rows, cols = np.rint(points[..., 0]).astype(int), np.rint(points[..., 1]).astype(int)
    return walls[rows, cols].any(axis=2)


# -- Q6 ---------------------------------------------------------------------------------------------------------------
def q_estimator_demo(
    M: np.ndarray,
    p_sa: np.ndarray,
    rewards: np.ndarray,
    sample_counts: tuple[int, ...] = (10, 40, 160),
    n_repeats: int = 2000,
    n_pairs: int = 12,
    seed: int = 0,
    estimator: Any = None,
) -> dict[str, Any]:
    """Eq. 16 with the exact ratio: weighted by ``m`` it is ``M @ r``; from ``K`` samples it is unbiased, variance
    ``Var_{x ~ m}[R(s, a, x) r(x)] / K``.

    ``estimator`` is ``rewards.q_from_samples`` by default. For ``n_pairs`` random ``(s, a)`` pairs and every ``K``
    it repeats the ``K``-sample estimate ``n_repeats`` times. Returns a dict: ``weighted_error``
    (``max |q_from_samples(log R, r, weights=m) - M @ r|``), and per ``K`` (arrays over ``sample_counts``):
    ``max_bias_z`` (largest ``|mean - M @ r| / standard error of the mean``, about N(0, 1) per pair), and
    ``variance_ratio`` (mean over pairs of empirical variance / exact ``Var / K``; close to 1), plus ``exact_q``.
    """
    if estimator is None:
        from .rewards import q_from_samples as estimator
    from .bayes import density_ratio, future_marginal

    M, p_sa, rewards = np.asarray(M, float), np.asarray(p_sa, float), np.asarray(rewards, float)
    S, A, _ = M.shape
    m = future_marginal(M, p_sa)
    R = density_ratio(M, p_sa)
    with np.errstate(divide="ignore"):
        log_ratio = np.log(R)
    exact_q = M @ rewards  # (S, A)
    weighted_error = float(np.max(np.abs(estimator(log_ratio, rewards, weights=m) - exact_q)))
    rng = np.random.default_rng(seed)
    chosen = rng.choice(S * A, size=n_pairs, replace=False)
    s, a = chosen // A, chosen % A
    exact_variance = (m * (R[s, a] * rewards) ** 2).sum(axis=1) - exact_q[s, a] ** 2  # (n_pairs,)
    keep = exact_variance > 1e-12
    z_max, variance_ratio = [], []
    for K in sample_counts:
        samples = rng.choice(S, size=(n_repeats, K), p=m)
        logits = log_ratio[s[:, None, None], a[:, None, None], samples[None]]  # (n_pairs, n_repeats, K)
        # One call per repeat: the K sampled states (and so the rewards) differ between repeats.
        estimates = np.stack([estimator(logits[:, r], rewards[samples[r]]) for r in range(n_repeats)], axis=1)
        mean, var = estimates.mean(axis=1), estimates.var(axis=1, ddof=1)
        se = np.sqrt(exact_variance / K / n_repeats)
        z_max.append(float(np.max(np.abs(mean - exact_q[s, a])[keep] / se[keep])))
        variance_ratio.append(float(np.mean(var[keep] / (exact_variance[keep] / K))))
    return {
        "weighted_error": weighted_error,
        "sample_counts": np.asarray(sample_counts),
        "max_bias_z": np.asarray(z_max),
        "variance_ratio": np.asarray(variance_ratio),
        "exact_q": exact_q,
    }


def infonce_training_demo(
    setup: Setup | None = None,
    parametrisation: str = "inner_product",
    penalties: tuple[float, ...] = (0.0, 0.1),
    preset: str = "default",
    seed: int = 0,
) -> dict[float, dict[str, float]]:
    """Train with InfoNCE with and without the logsumexp penalty and compare each critic with ``log R``.

    Without the penalty the per-``(s, a)`` constant is free: the logits drift away from ``log R`` (large
    ``excess_loss`` and ``mean_abs_error``) and the greedy actions agree less often with those of ``log R``. With it
    the critic is pinned to ``log R`` (module ``critic``, ``infonce_loss``). Returns
    ``{penalty: evaluate_logits(...)}`` (see ``evaluate_logits``).
    """
    from .critic import train_critic

    if setup is None:
        setup = make_setup()
    results = {}
    for penalty in penalties:
        critic, _ = train_critic(
            setup.dataset,
            gamma=setup.gamma,
            parametrisation=parametrisation,
            loss="infonce",
            logsumexp_penalty=penalty,
            preset=preset,
            seed=seed,
            progress=False,
        )
        results[penalty] = evaluate_logits(critic.logit_table(), setup.M, setup.p_sa)
    return results
