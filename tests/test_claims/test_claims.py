"""The claims the course makes about its method, each checked against an independent truth (they were the
``solutions/demos.py`` demonstrations, which nothing ran). Package tests of the reference implementation: no points.

Truths come from ``gridworlds.exact`` (exact linear algebra) or are written out here (enumeration, closed forms);
Monte Carlo checks have a tolerance from their standard error at a fixed seed. The one claim that needs a fully
trained critic (greedy steps in representation space get around walls) is ``benchmarks/claims.py``.
"""

from __future__ import annotations

import numpy as np
import problems
import pytest
import torch

import gridworlds
from gridworlds import exact as truth
from solutions import critic, policy, rewards, sampling


@pytest.fixture(scope="module")
def slippery_rooms():
    """four_rooms with slip 0.1 (every ``M`` entry positive), the uniform policy, gamma 0.9, exact side."""
    env = gridworlds.make("four_rooms", slip=0.1)
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    return env, truth.ExactTruth(env.P, pi, 0.9)


# -- Q1 ---------------------------------------------------------------------------------------------------------------
def _pair_law(states: np.ndarray, actions: np.ndarray, S: int, A: int, gamma: float) -> np.ndarray:
    """Exact law ``(S, A, S)`` of offset-first sampling: ``Delta`` geometric truncated to ``<= T``, trajectory
    uniform, anchor uniform on ``{0, ..., T - Delta}`` (enumerated; never calls the sampler)."""
    n, T = actions.shape
    k = np.arange(1, T + 1)
    p_k = (1 - gamma) * gamma ** (k - 1)
    p_k /= p_k.sum()
    law = np.zeros(S * A * S)
    for offset, weight in zip(k, p_k, strict=True):
        room = T - offset + 1
        flat = (states[:, :room] * A + actions[:, :room]) * S + states[:, offset : offset + room]
        law += weight / (n * room) * np.bincount(flat.ravel(), minlength=S * A * S)
    return law.reshape(S, A, S)


def test_positive_pairs_follow_the_enumerated_offset_first_law():
    """Claim: ``sample_positive_pairs`` redraws offsets past a trajectory's end (it never clips them)."""
    env, _ = problems.grid("open", 3, 0.2)
    data = gridworlds.collect_trajectories(env, gridworlds.uniform_policy(9, 5), 6, 8, seed=1)
    S, A, gamma, n = 9, 5, 0.8, 200_000
    law = _pair_law(data.states, data.actions, S, A, gamma)
    s, a, g = sampling.sample_positive_pairs(data, n, gamma, np.random.default_rng(2))
    freq = np.bincount((s * A + a) * S + g, minlength=S * A * S).reshape(S, A, S) / n
    se = np.sqrt(np.maximum(law * (1 - law), 1e-12) / n)
    assert np.max(np.abs(freq - law) / se) < 5.0
    # The clipped sampler's law (future index min(t + Delta, T)) is told apart at this sample size.
    T = data.length
    clipped = np.zeros(S * A * S)
    for t in range(T):
        p_k = (1 - gamma) * gamma ** np.arange(T - t)  # offsets 1 .. T - t; the rest piles on s_T
        p_k[-1] += gamma ** (T - t)
        futures = data.states[:, t + 1 : T + 1]
        flat = ((data.states[:, t] * A + data.actions[:, t])[:, None] * S + futures).ravel()
        clipped += np.bincount(flat, weights=np.tile(p_k, len(data.states)), minlength=S * A * S)
    clipped = clipped.reshape(S, A, S) / clipped.sum()
    assert np.max(np.abs(freq - clipped) / se) > 8.0


def test_redrawn_offsets_are_within_gamma_to_the_T_of_the_occupancy_and_clipping_is_not():
    """Claim: for stationary data the offset-first law is within total variation ``gamma^T`` of ``p_sa M``, while
    clipping offsets at the trajectory's end puts far more mass on the last state."""
    env, P = problems.grid("open", 3, 0.1)
    S, A, gamma, T = 9, 5, 0.9, 20
    pi = gridworlds.uniform_policy(S, A)  # on an open grid the uniform start distribution is stationary
    P_pi = np.einsum("sa,sax->sx", pi, P)
    mu = np.full(S, 1 / S)
    np.testing.assert_allclose(mu @ P_pi, mu, atol=1e-12)
    p_sa = mu[:, None] * pi
    target = p_sa[:, :, None] * truth.discounted_occupancy(P, pi, gamma)
    steps = [P]  # P_k = P P_pi^(k - 1), the law of s_{t + k}
    for _ in range(T - 1):
        steps.append(steps[-1] @ P_pi)
    steps = np.stack(steps)  # (T, S, A, S)
    q = (1 - gamma) * gamma ** np.arange(T)
    offset_first = np.einsum("k,ksax->sax", q / q.sum(), steps)
    clipped = (
        sum(
            np.einsum("k,ksax->sax", q[: T - t], steps[: T - t]) + gamma ** (T - t) * steps[T - t - 1] for t in range(T)
        )
        / T
    )
    tv_first = 0.5 * np.abs(p_sa[:, :, None] * offset_first - target).sum()
    tv_clipped = 0.5 * np.abs(p_sa[:, :, None] * clipped - target).sum()
    assert tv_first <= gamma**T  # measured 0.029 against the bound 0.12
    assert tv_clipped > 2 * tv_first  # measured 0.070


def test_monte_carlo_occupancy_error_shrinks_at_the_one_over_root_n_rate():
    """Claim: ``monte_carlo_occupancy``'s Frobenius error is ``sqrt(sum_sa (1 - sum_x M^2) / n)`` (multinomial)."""
    env, P = problems.grid("open", 3, 0.2)
    pi, gamma = problems.random_policy(9, 5, seed=3), 0.8
    M = truth.discounted_occupancy(P, pi, gamma)
    rng = np.random.default_rng(0)
    sizes = np.array([100, 400, 1600])
    errors = np.array([np.linalg.norm(sampling.monte_carlo_occupancy(P, pi, gamma, int(n), rng) - M) for n in sizes])
    predicted = np.sqrt(np.sum(1 - np.sum(M**2, axis=2)) / sizes)
    # Measured 1.02, 1.00, 1.03 and slope -0.496 at this seed; the band is several standard errors wide.
    assert np.all(np.abs(errors / predicted - 1) < 0.2), errors / predicted
    assert abs(np.polyfit(np.log(sizes), np.log(errors), 1)[0] + 0.5) < 0.1


# -- Q2 ---------------------------------------------------------------------------------------------------------------
def test_log_ratio_is_the_unique_minimiser_of_the_expected_loss(slippery_rooms):
    """Claim (Eq. 10): ``logit C* = log R`` minimises the expected loss: gradient 0, curvature > 0, and every
    perturbation, dense or of one entry, raises it."""
    _, T = slippery_rooms
    positive, negative = truth.loss_weights(T.M, T.p_sa)
    gradient = (positive + negative) * T.C - positive  # d loss / d f at f = log R
    assert np.abs(gradient).max() < 1e-15
    assert ((positive + negative) * T.C * (1 - T.C)).min() > 0
    rng = np.random.default_rng(0)
    for k in range(40):
        direction = 0.3 * rng.standard_normal(T.M.shape) if k % 2 else np.zeros(T.M.shape)
        if not k % 2:
            direction[tuple(rng.integers(T.M.shape))] = 0.3 * rng.choice([-1, 1])
        assert T.excess_loss(T.log_R + direction) > 0


def test_argmax_of_the_ratio_is_the_argmax_of_the_occupancy(slippery_rooms):
    """Claim (Eq. 8): dividing by ``m[g]`` does not change ``argmax_a``, even on a map full of exact ties."""
    env, _ = problems.grid("four_rooms", None, 0.0)  # deterministic moves: many tied actions
    tied = truth.ExactTruth(env.P, gridworlds.uniform_policy(env.n_states, env.n_actions), 0.9)
    for T in (slippery_rooms[1], tied):
        by_ratio, by_occupancy = truth.greedy_actions(T.R), truth.greedy_actions(T.M)
        np.testing.assert_array_equal(by_ratio, by_occupancy)
        chosen = np.take_along_axis(T.M, by_ratio[:, None, :], axis=1)[:, 0, :]
        assert np.max(T.M.max(axis=1) - chosen) <= truth.TIE_TOLERANCE


# -- Q3 ---------------------------------------------------------------------------------------------------------------
def test_infonce_cannot_see_a_per_pair_constant_and_the_penalty_pins_it(slippery_rooms):
    """Claim: InfoNCE gives ``log R`` and ``log R + c(s, a)`` the same loss although their greedy actions differ;
    the logsumexp penalty prefers the unshifted critic and pins the constant near 0."""
    env, T = slippery_rooms
    S, A = env.n_states, env.n_actions
    rng = np.random.default_rng(0)
    shift = 2.0 * rng.standard_normal((S, A))
    batch = 256
    pairs = rng.choice(S * A, size=batch, p=T.p_sa.ravel())
    s, a = pairs // A, pairs % A
    g = np.array([rng.choice(S, p=T.M[i, j]) for i, j in zip(s, a, strict=True)])  # exact positives
    exact_logits = torch.tensor(T.log_R[s[:, None], a[:, None], g[None, :]])
    shifted = exact_logits + torch.tensor(shift[s, a])[:, None]
    assert float(critic.infonce_loss(exact_logits)) == pytest.approx(float(critic.infonce_loss(shifted)), abs=1e-10)
    changed = np.mean(truth.greedy_actions(T.log_R + shift[:, :, None]) != truth.greedy_actions(T.log_R))
    assert changed > 0.2, changed
    assert float(critic.infonce_loss(exact_logits, 1.0)) < float(critic.infonce_loss(shifted, 1.0))
    pinned = -torch.logsumexp(exact_logits, dim=1) + np.log(batch)  # the penalty's best constant for f = log R
    assert float(torch.sqrt((pinned**2).mean())) < 0.5


@pytest.mark.slow  # trains two critics
def test_infonce_without_the_penalty_drifts_from_log_ratio(slippery_rooms):
    """Claim: trained with InfoNCE alone the critic's per-pair constant is free, so its logits are far from
    ``log R`` as a classifier; the penalty (0.1) brings the excess loss and the error down. Fast preset, ~5 s each;
    measured excess 122% vs 4%, weighted mean |f - log R| 3.2 vs 1.1."""
    env, _ = slippery_rooms
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    data = gridworlds.collect_trajectories(env, pi, 2000, 100, seed=0)
    T = truth.ExactTruth(env.P, pi, 0.9, gridworlds.empirical_sa_distribution(data))
    scores = {}
    for penalty in (0.0, 0.1):
        trained, _ = critic.train_critic(
            data, parametrisation="inner_product", loss="infonce", logsumexp_penalty=penalty, preset="fast",
            seed=0, progress=False,
        )  # fmt: skip
        f = trained.logit_table()
        scores[penalty] = (T.excess_loss(f), np.sum(T.weights * np.abs(f - T.log_R)) / T.weights.sum())
    assert scores[0.0][0] > 5 * scores[0.1][0] and scores[0.1][0] < 0.15, scores
    assert scores[0.0][1] > 2 * scores[0.1][1], scores


# -- Q4 ---------------------------------------------------------------------------------------------------------------
def test_exact_ratio_iteration_is_policy_iteration(slippery_rooms):
    """Claim: with exact ratios the outer loop improves every value monotonically and ends optimal."""
    env, _ = slippery_rooms
    actions, history = policy.exact_ratio_iteration(env.P, 0.9)
    values = [gridworlds.exact.goal_values(env.P, h, 0.9) for h in history]
    for earlier, later in zip(values[:-1], values[1:], strict=True):
        assert np.all(later >= earlier - 1e-12)
    best = gridworlds.exact.optimal_goal_values(env.P, 0.9)
    assert np.abs(values[-1] - best).max() < 1e-9
    assert np.abs(gridworlds.exact.goal_values(env.P, actions, 0.9) - best).max() < 1e-9
    assert 1 <= len(history) - 1 < 20


# -- Q6 ---------------------------------------------------------------------------------------------------------------
def test_reward_estimator_is_exact_with_weights_and_unbiased_from_samples(slippery_rooms):
    """Claim (Eq. 16): with the exact ratio, weighting every state by ``m`` gives ``M @ r`` exactly; ``K`` states
    drawn from ``m`` give an unbiased estimate with variance ``Var_{x ~ m}[R(s, a, x) r(x)] / K``."""
    env, T = slippery_rooms
    S, A = env.n_states, env.n_actions
    r = np.random.default_rng(1).normal(size=S)
    exact_q = T.M @ r
    np.testing.assert_allclose(rewards.q_from_samples(T.log_R, r, weights=T.m), exact_q, atol=1e-12)
    rng = np.random.default_rng(0)
    chosen = rng.choice(S * A, size=12, replace=False)
    s, a = chosen // A, chosen % A
    variance = (T.m * (T.R[s, a] * r) ** 2).sum(axis=1) - exact_q[s, a] ** 2  # (12,)
    repeats = 2000
    for K in (10, 40, 160):
        samples = rng.choice(S, size=(repeats, K), p=T.m)
        estimates = np.stack(
            [rewards.q_from_samples(T.log_R[s, a][:, samples[i]], r[samples[i]]) for i in range(repeats)], axis=1
        )  # (12, repeats): one call per repeat, since the sampled states differ
        z = np.abs(estimates.mean(axis=1) - exact_q[s, a]) / np.sqrt(variance / K / repeats)
        assert z.max() < 4.0, (K, z.max())
        ratio = estimates.var(axis=1, ddof=1) / (variance / K)
        assert np.all(np.abs(ratio - 1) < 0.25), (K, ratio)  # chi-square with 1999 dof, heavy-tailed R r: wide band


# -- the benchmark's claims -------------------------------------------------------------------------------------------
def test_the_benchmark_says_when_a_claim_fails():
    """``benchmarks/claims.py`` (the trained-critic claim) exits 1 on numbers that contradict it."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "claims.py"
    spec = importlib.util.spec_from_file_location("benchmark_claims", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    measured = {
        "representation_success": 0.82,
        "coordinate_success": 0.60,
        "other_room_representation": 0.7,
        "other_room_coordinate": 0.3,
        "rescued": 0.72,
    }
    assert module.failed_claims(measured) == []
    swapped = {**measured, "representation_success": 0.5, "other_room_representation": 0.2, "rescued": 0.1}
    assert len(module.failed_claims(swapped)) == 3
    walls = np.zeros((3, 3), dtype=bool)
    walls[1, 1] = True
    cells = np.array([[0, 0], [2, 2], [0, 2]])
    np.testing.assert_array_equal(module.segment_crosses_wall(cells, walls)[0], [False, True, False])


# -- notes 4.1: the L2 dimension threshold min(rank + 2, S) ------------------------------------------------------
# The notes state the threshold and leave the construction to Q5; the two constructions are checked here (staff side,
# not shipped), so that the threshold the notes print is backed by an exact computation.
def _l2_embedding_rank_plus_two(L: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(phi, psi, b)`` in dimension ``rank(L) + 2``: factor ``L = X Y^T`` and pad two norm-equalising coordinates."""
    U, sing, Vt = np.linalg.svd(L, full_matrices=False)
    r = int(np.sum(sing > sing[0] * 1e-12))
    x, y = U[:, :r] * sing[:r], 0.5 * Vt[:r].T  # 2 x_i . y_j = L_ij
    nx, ny = (x**2).sum(1), (y**2).sum(1)
    phi = np.hstack([x, np.sqrt(nx.max() - nx)[:, None], np.zeros((len(x), 1))])
    psi = np.hstack([y, np.zeros((len(y), 1)), np.sqrt(ny.max() - ny)[:, None]])
    return phi, psi, float(nx.max() + ny.max())


def _l2_embedding_one_axis_per_goal(L: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(phi, psi, b)`` in dimension ``S`` (the number of goals): ``psi_j = e_j``, ``phi_ij = (L_ij + t_i) / 2`` with
    ``t_i`` a root of the quadratic that makes ``||phi_i||^2 = t_i + b - 1``, and ``b`` large enough for real roots."""
    S = L.shape[1]
    s1, s2 = L.sum(1), (L**2).sum(1)
    # S t^2 + (2 s1 - 4) t + (s2 - 4 b + 4) = 0 has real roots iff b >= (4 S (s2 + 4) - (2 s1 - 4)^2) / (16 S)
    b = float(((4 * S * (s2 + 4) - (2 * s1 - 4) ** 2) / (16 * S)).max() + 1.0)
    t = (-(2 * s1 - 4) + np.sqrt((2 * s1 - 4) ** 2 - 4 * S * (s2 - 4 * b + 4))) / (2 * S)
    return (L + t[:, None]) / 2, np.eye(S), b


@pytest.mark.parametrize("construction", [_l2_embedding_rank_plus_two, _l2_embedding_one_axis_per_goal])
def test_l2_logits_represent_any_table_in_dimension_min_rank_plus_two_and_s(construction):
    """Claim (notes 4.1): an L2 critic is exact in dimension min(rank(L) + 2, S): d = S = 104 for four_rooms'
    full-rank log R (rank + 2 = 106), d = rank + 2 for a low-rank table."""
    from gridworlds import exact

    env = gridworlds.make("four_rooms", slip=0.1).unwrapped
    S, A = env.n_states, env.n_actions
    M = exact.discounted_occupancy(env.P, gridworlds.uniform_policy(S, A), 0.9)
    rng = np.random.default_rng(0)
    tables = {
        "four_rooms log R": np.log(M / exact.marginal(M, np.full((S, A), 1 / (S * A)))).reshape(S * A, S),
        "rank 3": rng.normal(size=(40, 3)) @ rng.normal(size=(3, 30)),
    }
    for name, L in tables.items():
        phi, psi, b = construction(L)
        logits = b - ((phi[:, None, :] - psi[None, :, :]) ** 2).sum(-1)
        assert np.abs(logits - L).max() < 1e-8 * max(1.0, abs(b)), f"{construction.__name__} is not exact on {name}"
        want = np.linalg.matrix_rank(L) + 2 if construction is _l2_embedding_rank_plus_two else L.shape[1]
        assert phi.shape[1] == psi.shape[1] == want, f"{construction.__name__}: dimension {phi.shape[1]} on {name}"
