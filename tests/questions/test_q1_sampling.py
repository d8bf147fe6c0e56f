"""Q1 (15 points): future offsets, positive pairs from trajectories, the occupancy from samples, Monte Carlo M,
and what trajectory ends do to the pairs.

Truths: the geometric law of the offset (CONVENTIONS.md), the exact law of the positive pairs of a dataset (every
``(i, t, Delta)`` enumerated), ``gridworlds.exact.discounted_occupancy`` and Monte Carlo tolerances of ``Z`` standard
errors at fixed seeds (a correct implementation fails each check with probability under 1e-4, designed and measured in
tests/GRADER_NOTES.md; the seeds are fixed, so grading is deterministic). The estimators are graded by their law, so
the exact answer in place of a simulation fails.
"""

from __future__ import annotations

import numpy as np
import problems
import pytest

import gridworlds
from crl_autograder import feedback as fb
from crl_autograder.sandbox import dataset, rng

pytestmark = pytest.mark.question("q1")
Z = 6.0  # standard errors allowed in Monte Carlo checks (tests/GRADER_NOTES.md: the false-negative design)


@pytest.mark.points(1)
def test_q1_offsets_shape_dtype_support(student):
    """sample_future_offsets returns (size,) integers >= 1; gamma = 0 gives the next state only."""
    shown = "sample_future_offsets(gamma=0.9, size=1000, rng=np.random.default_rng(0))"
    out = fb.array(
        student.call("sample_future_offsets", 0.9, 1000, rng(0), shown=shown),
        checked=shown,
        name="offsets",
        shape=(1000,),
        kind="i",
    )
    if out.min() < 1:
        raise fb.fail(
            shown,
            expected="every offset >= 1 (Delta counts steps into the future, the next state is 1)",
            got=f"minimum {out.min()} ({int((out < 1).sum())} entries below 1); first entries {out[:8].tolist()}",
            hint="numpy's geometric sampler already starts at 1; do not subtract 1",
        )
    again = student.call("sample_future_offsets", 0.9, 1000, rng(0), shown=shown)
    other = student.call("sample_future_offsets", 0.9, 1000, rng(5), shown=shown.replace("(0)", "(5)"))
    if not (isinstance(again, np.ndarray) and np.array_equal(again, out)) or (
        isinstance(other, np.ndarray) and np.array_equal(other, out)
    ):
        raise fb.fail(
            f"{shown} called twice, and once with default_rng(5)",
            expected="the same offsets for the same rng seed, different ones for another seed",
            got="offsets that do not depend on the rng passed in",
            hint="draw from the rng argument (rng.geometric), not from np.random's global state",
        )
    shown0 = "sample_future_offsets(gamma=0.0, size=50, rng=np.random.default_rng(1))"
    out0 = fb.array(
        student.call("sample_future_offsets", 0.0, 50, rng(1), shown=shown0),
        checked=shown0,
        name="offsets",
        shape=(50,),
        kind="i",
    )
    if not np.all(out0 == 1):
        raise fb.fail(
            shown0,
            expected="all offsets equal to 1 (with gamma = 0 only the next state counts)",
            got=f"{out0[:10].tolist()} ...",
            hint="Pr(Delta = k) = (1 - gamma) gamma^(k - 1)",
        )


@pytest.mark.points(1)
def test_q1_offsets_follow_geometric_law(student):
    """The offsets' frequencies and mean match Pr(Delta = k) = (1 - gamma) gamma^(k - 1)."""
    n, gamma = 200_000, 0.8
    shown = f"sample_future_offsets(gamma={gamma}, size={n}, rng=np.random.default_rng(2))"
    out = fb.array(
        student.call("sample_future_offsets", gamma, n, rng(2), shown=shown),
        checked=shown,
        name="offsets",
        shape=(n,),
        kind="i",
    )
    mean, want_mean = out.mean(), 1.0 / (1.0 - gamma)
    sd = np.sqrt(gamma) / (1.0 - gamma)
    if abs(mean - want_mean) > Z * sd / np.sqrt(n):
        raise fb.fail(
            f"the mean of the offsets from {shown}",
            expected=f"{want_mean:.4f} = 1 / (1 - gamma) (within {Z * sd / np.sqrt(n):.3f})",
            got=f"{mean:.4f}",
            hint="mean 1/(1-gamma) - 1 means offsets start at 0; mean 1/gamma means gamma and 1 - gamma are swapped",
        )
    k = np.arange(1, 11)
    want = (1 - gamma) * gamma ** (k - 1)
    got = np.array([(out == kk).mean() for kk in k])
    se = np.sqrt(want * (1 - want) / n)
    bad = np.abs(got - want) > Z * se
    if bad.any():
        rows = "\n".join(
            f"  Pr(Delta={kk}): expected {w:.4f}, got {g:.4f}"
            for kk, w, g in zip(k[bad], want[bad], got[bad], strict=False)
        )
        raise fb.fail(
            f"the frequencies of the offsets from {shown}",
            details=rows,
            hint="Delta is geometric on {1, 2, ...} with success probability 1 - gamma",
        )


def _uniform_data(n_traj: int, length: int, seed: int, size: int = 3, slip: float = 0.0):
    env, P = problems.grid("open", size, slip)
    S, A = P.shape[:2]
    pi = gridworlds.uniform_policy(S, A)
    return gridworlds.collect_trajectories(env, pi, n_traj, length, seed=seed), P, pi


def _pairs(student, ds, batch, gamma, seed):
    shown = f"sample_positive_pairs(dataset, batch_size={batch}, gamma={gamma}, rng=np.random.default_rng({seed}))"
    out = student.call("sample_positive_pairs", dataset(ds), batch, gamma, rng(seed), shown=shown)
    if not isinstance(out, (tuple, list)) or len(out) != 3:
        raise fb.fail(shown, expected="a tuple (states, actions, futures)", got=fb.type_name(out))
    names = ("states", "actions", "futures")
    arrs = [fb.array(x, checked=shown, name=nm, shape=(batch,), kind="i") for x, nm in zip(out, names, strict=False)]
    return shown, arrs


@pytest.mark.points(1)
def test_q1_pairs_come_from_the_data(student):
    """Every positive (s_t, a_t) is a state-action pair of the dataset and the future lies later on its trajectory;
    the same rng seed gives the same triples, another seed others."""
    ds, P, pi = _uniform_data(4, 6, seed=3, size=4)
    shown, (s, a, x) = _pairs(student, ds, 500, 0.7, 4)
    valid = set()
    for i in range(ds.states.shape[0]):
        for t in range(ds.actions.shape[1]):
            for t2 in range(t + 1, ds.states.shape[1]):
                valid.add((int(ds.states[i, t]), int(ds.actions[i, t]), int(ds.states[i, t2])))
    bad = [b for b in range(len(s)) if (int(s[b]), int(a[b]), int(x[b])) not in valid]
    if bad:
        rows = ", ".join(f"#{b}: (s={s[b]}, a={a[b]}, future={x[b]})" for b in bad[:4])
        raise fb.fail(
            shown,
            inputs="4 trajectories of 6 steps on a 4x4 open grid",
            expected="triples (states[i, t], actions[i, t], states[i, t + Delta]) with 1 <= Delta and t + Delta <= T",
            got=f"{len(bad)} of {len(s)} triples that no trajectory contains, e.g. {rows}",
            hint="take the future from the same trajectory i, Delta >= 1 steps after t, never past the end",
        )
    _, again = _pairs(student, ds, 500, 0.7, 4)
    _, other = _pairs(student, ds, 500, 0.7, 5)
    same = all(np.array_equal(u, v) for u, v in zip((s, a, x), again, strict=True))
    differs = any(not np.array_equal(u, v) for u, v in zip((s, a, x), other, strict=True))
    if not (same and differs):
        raise fb.fail(
            f"{shown} called twice, and once with default_rng(5)",
            inputs="4 trajectories of 6 steps on a 4x4 open grid",
            expected="the same triples for the same rng seed, other triples for another seed",
            got="triples that differ between two calls with the same seed" if not same else "the same triples",
            hint="draw every random choice (offsets, trajectories, anchors) from the rng argument, not from np.random",
        )


def pair_law(states: np.ndarray, actions: np.ndarray, gamma: float, n_states: int, n_actions: int) -> np.ndarray:
    """The exact law ``(S, A, S)`` of one positive triple of ``sample_positive_pairs``'s docstring, by enumerating
    every ``(i, t, Delta)``: ``i`` uniform, ``Delta`` geometric given ``Delta <= T``, ``t`` uniform on
    ``0..T - Delta``."""
    n, T = actions.shape
    k = np.arange(1, T + 1)
    offset_law = (1 - gamma) * gamma ** (k - 1)
    offset_law /= offset_law.sum()
    law = np.zeros(n_states * n_actions * n_states)
    for delta, p_delta in zip(k, offset_law, strict=True):
        t = np.arange(T - delta + 1)
        flat = (states[:, t] * n_actions + actions[:, t]) * n_states + states[:, t + delta]
        law += np.bincount(flat.ravel(), minlength=law.size) * p_delta / (n * t.size)
    return law.reshape(n_states, n_actions, n_states)


@pytest.mark.points(2)
def test_q1_pairs_follow_their_exact_law(student):
    """The triples follow their exact law on a dataset of short trajectories (every (i, t, Delta) enumerated)."""
    gamma, batch, n_traj, length = 0.8, 200_000, 300, 5
    ds, P, pi = _uniform_data(n_traj, length, seed=5)
    shown, (s, a, x) = _pairs(student, ds, batch, gamma, 6)
    S, A = P.shape[:2]
    law = pair_law(ds.states, ds.actions, gamma, S, A)
    got = np.bincount((s * A + a) * S + x, minlength=S * A * S).reshape(S, A, S) / batch
    tol = Z * np.sqrt(law * (1 - law) / batch) + 1e-12
    bad = np.abs(got - law) > tol
    if bad.any():
        idx = np.argwhere(bad)
        order = np.argsort(-np.abs(got - law)[bad])[:5]
        rows = "\n".join(
            f"  (s={i[0]}, a={i[1]}, future={i[2]}): exact {law[tuple(i)]:.5f}, your pairs {got[tuple(i)]:.5f}"
            for i in idx[order]
        )
        last = np.bincount(ds.states[:, -1], minlength=S) / n_traj
        raise fb.fail(
            shown,
            inputs=f"{n_traj} trajectories of {length} steps, uniform policy on a 3x3 open grid, gamma={gamma}",
            details=f"the frequencies of the triples differ from their exact law (every (i, t, Delta) enumerated) at "
            f"{int(bad.sum())} of {bad.size} entries (tolerance {Z:g} standard errors):\n{rows}\n(the trajectories' "
            f"last states: {np.round(last, 3).tolist()})",
            hint="draw i uniformly and independently for every pair, Delta >= 1 geometric with offsets above T "
            "redrawn, and t uniform on 0..T - Delta; clipping t + Delta at the last step piles mass on the final "
            "state, and reusing one trajectory or one anchor for the whole batch changes the law",
        )


class _Clock:
    """Trajectories whose state is the time step, ``states[i, t] = t``: a pair's future minus its state is its
    offset."""

    def __init__(self, n: int, T: int, seed: int) -> None:
        self.states = np.tile(np.arange(T + 1, dtype=np.int64), (n, 1))
        self.actions = np.random.default_rng(seed).integers(0, 5, size=(n, T))
        self.n_states, self.n_actions, self.goals = T + 1, 5, None


@pytest.mark.points(1)
def test_q1_pairs_offsets_and_anchors_on_a_clock(student):
    """On clock trajectories (state = time) the pairs follow their exact law: the offsets the geometric law given
    Delta <= T, and for every offset the anchor t uniform on 0..T - Delta (nothing piles up on the last state)."""
    n, T, gamma, batch = 50, 8, 0.8, 100_000
    clock = _Clock(n, T, seed=15)
    shown, (s, a, x) = _pairs(student, clock, batch, gamma, 16)
    inputs = f"{n} trajectories of {T} steps whose state is the time step (states[i, t] = t)"
    delta = x - s
    if delta.min() < 1 or delta.max() > T:
        raise fb.fail(
            shown,
            inputs=inputs,
            expected=f"offsets future - state in 1..{T}",
            got=f"offsets in {delta.min()}..{delta.max()}",
        )
    k = np.arange(1, T + 1)
    want = (1 - gamma) * gamma ** (k - 1)
    want /= want.sum()
    got = np.bincount(delta, minlength=T + 1)[1:] / batch
    se = np.sqrt(want * (1 - want) / batch)
    bad = np.abs(got - want) > Z * se
    if bad.any():
        rows = "\n".join(
            f"  Pr(Delta={kk}): expected {w:.4f}, got {g:.4f}"
            for kk, w, g in zip(k[bad], want[bad], got[bad], strict=False)
        )
        raise fb.fail(
            shown,
            inputs=inputs,
            details=f"offsets (future - anchor) do not follow the geometric law restricted to Delta <= T:\n{rows}",
            hint="draw Delta first (redraw any Delta > T), then t uniform on 0..T - Delta; clipping t + Delta at T "
            "piles mass on the last state, and drawing t first then rejecting t + Delta > T favours short offsets",
        )
    for kk in k:  # every cell of the joint law of (Delta, t): the anchors given each offset
        anchors = s[delta == kk]
        counts = np.bincount(anchors, minlength=T - kk + 1)[: T - kk + 1]
        p = 1.0 / (T - kk + 1)
        se_t = np.sqrt(p * (1 - p) / max(len(anchors), 1))
        if np.any(np.abs(counts / max(len(anchors), 1) - p) > Z * se_t):
            raise fb.fail(
                shown,
                inputs=inputs,
                expected=f"anchors t uniform on 0..{T - kk} for pairs with Delta = {kk}",
                got=f"anchor frequencies {np.round(counts / max(len(anchors), 1), 3).tolist()}",
                hint="draw t uniformly among the times that leave room for the offset: 0..T - Delta",
            )


@pytest.mark.points(1)
def test_q1_occupancy_from_pairs_counts(student):
    """occupancy_from_pairs normalises the counts of each (s, a) and leaves unseen rows at zero."""
    s = np.array([0, 0, 0, 1, 2, 2], dtype=np.int64)
    a = np.array([1, 1, 0, 0, 1, 1], dtype=np.int64)
    x = np.array([2, 1, 2, 0, 2, 2], dtype=np.int64)
    shown = (
        "occupancy_from_pairs(states=[0,0,0,1,2,2], actions=[1,1,0,0,1,1], futures=[2,1,2,0,2,2], "
        "n_states=3, n_actions=2)"
    )
    out = student.call("occupancy_from_pairs", s, a, x, 3, 2, shown=shown)
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise fb.fail(shown, expected="a tuple (M_hat, counts)", got=fb.type_name(out))
    M_hat = fb.array(
        out[0], checked=shown, name="M_hat", shape=(3, 2, 3), hint="rows with no triple stay 0 (no division by zero)"
    )
    counts = fb.array(out[1], checked=shown, name="counts", shape=(3, 2), kind="i")
    want = np.zeros((3, 2, 3))
    want[0, 1] = [0, 0.5, 0.5]
    want[0, 0] = [0, 0, 1]
    want[1, 0] = [1, 0, 0]
    want[2, 1] = [0, 0, 1]
    fb.equal(counts, np.array([[1, 2], [1, 0], [0, 2]]), checked=shown, name="counts", labels=("s", "a"))
    fb.close(
        M_hat,
        want,
        checked=shown,
        name="M_hat",
        labels=("s", "a", "x"),
        atol=1e-12,
        hint="divide each (s, a) row by its count; rows with no triple stay 0 (no division by zero)",
    )


@pytest.mark.points(1)
def test_q1_monte_carlo_occupancy_matches_exact(student):
    """monte_carlo_occupancy agrees with the exact M within Z standard errors, and its rows sum to 1."""
    gamma, n = 0.8, 3000
    env, P = problems.grid("open", 3, 0.2)
    S, A = P.shape[:2]
    pi = problems.random_policy(S, A, seed=7)
    shown = f"monte_carlo_occupancy(P, pi, gamma={gamma}, n_samples={n}, rng=np.random.default_rng(8))"
    inputs = "3x3 open grid with slip 0.2, a random policy (seed 7)"
    M_mc = fb.array(
        student.call("monte_carlo_occupancy", P, pi, gamma, n, rng(8), shown=shown),
        checked=shown,
        name="M",
        shape=(S, A, S),
        inputs=inputs,
    )
    sums = M_mc.sum(-1)
    fb.close(
        sums,
        np.ones((S, A)),
        checked=f"rows of {shown} sum to 1",
        name="M.sum(-1)",
        labels=("s", "a"),
        atol=1e-9,
        inputs=inputs,
    )
    M = problems.occupancy(P, pi, gamma)
    tol = Z * np.sqrt(M * (1 - M) / n) + 1.0 / n
    fb.close(
        M_mc,
        M,
        checked=shown,
        name="M",
        labels=("s", "a", "x"),
        atol=0.0,
        rtol=0.0,
        inputs=inputs,
        expected_from="gridworlds.exact.discounted_occupancy",
        hint="the first step uses P[s, a], the next Delta - 1 steps follow pi; the future is the state after "
        "Delta steps (not Delta - 1, not Delta + 1)",
    ) if np.any(np.abs(M_mc - M) > tol) else None


def _mc_problem():
    env, P = problems.grid("open", 3, 0.2)
    S, A = P.shape[:2]
    return P, problems.random_policy(S, A, seed=7), "3x3 open grid with slip 0.2, a random policy (seed 7)"


@pytest.mark.points(1)
def test_q1_monte_carlo_occupancy_is_a_simulation(student):
    """With one future per (s, a) every row of the estimate is one-hot (a draw, not the exact M); the same rng seed
    gives the same estimate, another seed another."""
    P, pi, inputs = _mc_problem()
    S, A = P.shape[:2]
    gamma = 0.8
    shown = f"monte_carlo_occupancy(P, pi, gamma={gamma}, n_samples=1, rng=np.random.default_rng(21))"
    first = fb.array(
        student.call("monte_carlo_occupancy", P, pi, gamma, 1, rng(21), shown=shown),
        checked=shown,
        name="M",
        shape=(S, A, S),
        inputs=inputs,
    )
    one_hot = np.all((first == 0) | (first == 1), axis=-1) & (first.sum(-1) == 1)
    if not one_hot.all():
        s_a = tuple(int(i) for i in np.argwhere(~one_hot)[0])
        raise fb.fail(
            shown,
            inputs=inputs,
            expected="every row M[s, a] one-hot: one simulated future per (s, a), counted",
            got=f"row {s_a} = {np.round(first[s_a], 4).tolist()} ({int((~one_hot).sum())} of {S * A} rows not one-hot)",
            hint="simulate the chain and count where the futures land; with n_samples = 1 the estimate is one draw "
            "per (s, a), not the exact occupancy",
        )
    again = student.call("monte_carlo_occupancy", P, pi, gamma, 1, rng(21), shown=shown)
    other = student.call("monte_carlo_occupancy", P, pi, gamma, 1, rng(22), shown=shown.replace("(21)", "(22)"))
    same = isinstance(again, np.ndarray) and np.array_equal(again, first)
    if not same or (isinstance(other, np.ndarray) and np.array_equal(other, first)):
        raise fb.fail(
            f"{shown} called twice, and once with default_rng(22)",
            inputs=inputs,
            expected="the same estimate for the same rng seed, another estimate for another seed",
            got="estimates that differ for the same seed" if not same else "the same estimate for both seeds",
            hint="draw every random number from the rng argument (offsets and steps), not from np.random",
        )


@pytest.mark.points(1)
def test_q1_monte_carlo_occupancy_spread_across_seeds(student):
    """Across seeds each entry spreads with variance M (1 - M) / n: the n futures of a pair are independent draws."""
    P, pi, inputs = _mc_problem()
    S, A = P.shape[:2]
    gamma, n, seeds = 0.8, 8, range(100, 140)
    M = problems.occupancy(P, pi, gamma)
    shown = f"monte_carlo_occupancy(P, pi, gamma={gamma}, n_samples={n}, rng=np.random.default_rng(seed))"
    ratios = []
    for seed in seeds:
        est = fb.array(
            student.call("monte_carlo_occupancy", P, pi, gamma, n, rng(seed), shown=shown.replace("seed)", f"{seed})")),
            checked=shown,
            name="M",
            shape=(S, A, S),
            inputs=inputs,
        )
        ratios.append(np.mean((est - M) ** 2) / np.mean(M * (1 - M) / n))
    ratios = np.array(ratios)  # one independent value per seed, each of expectation 1 for a correct estimator
    spread, se = ratios.mean(), ratios.std(ddof=1) / np.sqrt(ratios.size)
    if not abs(spread - 1.0) <= Z * se:
        raise fb.fail(
            f"{shown} for {len(seeds)} seeds {seeds.start}..{seeds.stop - 1}",
            inputs=inputs,
            expected="a mean squared error around the exact M equal to M (1 - M) / n on average (ratio 1, within "
            f"{Z:g} standard errors = {Z * se:.3f})",
            got=f"ratio {spread:.3f}",
            hint="a ratio near 0 means the estimate is (close to) the exact M rather than a simulation; a ratio near "
            "n means the n futures of a pair are not independent (one chain or one random number reused)",
        )


@pytest.mark.points(1)
def test_q1_trajectory_end_bias_equal_lengths(student):
    """trajectory_end_bias(gamma, horizons) with equal lengths gives the notes' numbers (section 1.3), and it depends
    on the multiset of lengths only: reordering or duplicating the trajectories changes nothing."""
    for gamma, horizons in ((0.9, [100, 100, 100]), (0.5, [3]), (0.95, [20, 20])):
        T = horizons[0]
        want = np.array([gamma * (1 - gamma**T) / ((1 - gamma) * T), gamma**T])  # notes 01, section 1.3
        got = _end_bias(student, gamma, horizons)
        if not np.allclose(got, want, rtol=1e-9, atol=1e-15):
            raise fb.fail(
                f"trajectory_end_bias(gamma={gamma}, horizons={horizons})",
                expected=f"({want[0]:.10g}, {want[1]:.10g}): trajectories of equal length, the notes' case",
                got=f"({got[0]:.10g}, {got[1]:.10g})",
                hint="with equal lengths the clipped fraction and the redraw bias are the ones lecture notes 01 "
                "section 1.3 derives; check the swap of the two numbers and the tail Pr(Delta > k) (Delta >= 1)",
            )
    gamma, horizons = 0.9, [5, 40, 10]
    base = _end_bias(student, gamma, horizons)
    for variant in ([40, 10, 5], [5, 40, 10, 10, 5, 40]):
        got = _end_bias(student, gamma, variant)
        if not np.allclose(got, base, rtol=1e-12, atol=1e-15):
            raise fb.fail(
                f"trajectory_end_bias(gamma={gamma}, horizons={variant}) against horizons={horizons}",
                expected="the same pair: the same trajectories in another order, or each one twice, give the same "
                "law of the pairs",
                got=f"({got[0]:.10g}, {got[1]:.10g}) against ({base[0]:.10g}, {base[1]:.10g})",
                hint="both numbers are probabilities over the whole dataset; they cannot depend on the order of the "
                "trajectories or on how many copies of the dataset there are",
            )


def _end_bias(student, gamma: float, horizons) -> np.ndarray:
    """The student's pair ``(clipped_fraction, redraw_bias)`` as a float array, or the failure saying what came."""
    shown = f"trajectory_end_bias(gamma={gamma}, horizons={list(horizons)})"
    out = student.call("trajectory_end_bias", gamma, horizons, shown=shown)
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise fb.fail(shown, expected="a pair (clipped_fraction, redraw_bias)", got=fb.type_name(out))
    if not all(isinstance(v, float) for v in out):
        raise fb.fail(
            shown,
            expected="two Python floats",
            got=", ".join(fb.type_name(v) for v in out),
            hint="return float(...) of each number",
        )
    got = np.array(out, dtype=float)
    if not np.all((got >= 0) & (got <= 1)):
        raise fb.fail(shown, expected="two probabilities in [0, 1]", got=f"({got[0]:.10g}, {got[1]:.10g})")
    return got


# -- false-negative designs (read by benchmarks/false_negative_design.py, not by grading) -----------------------------
def _design_offsets_law() -> tuple[str, str, float]:
    n, gamma = 200_000, 0.8
    k = np.arange(1, 11)
    want = (1 - gamma) * gamma ** (k - 1)
    cells = problems.binomial_outside(n, want, Z * np.sqrt(want * (1 - want) / n)).sum()
    from scipy import stats

    return (
        f"the mean of n = {n} geometric offsets (CLT normal) and the frequencies of Delta = 1..10 (Binomial(n, p_k))",
        f"{Z:g} standard errors, two-sided, each of the 11",
        float(cells + 2 * stats.norm.sf(Z)),
    )


def _design_pairs_exact_law() -> tuple[str, str, float]:
    gamma, batch = 0.8, 200_000
    ds, P, _ = _uniform_data(300, 5, seed=5)
    S, A = P.shape[:2]
    law = pair_law(ds.states, ds.actions, gamma, S, A)
    rate = problems.binomial_outside(batch, law, Z * np.sqrt(law * (1 - law) / batch) + 1e-12).sum()
    cells = int((law > 0).sum())
    return (
        f"the count of each (s, a, future) among {batch} pairs: Binomial({batch}, exact law of the pair), "
        f"{cells} cells with mass",
        f"{Z:g} standard errors per cell",
        float(rate),
    )


def _design_clock() -> tuple[str, str, float]:
    T, gamma, batch = 8, 0.8, 100_000  # 50 clock trajectories: the law does not depend on their number
    k = np.arange(1, T + 1)
    want = (1 - gamma) * gamma ** (k - 1)
    want /= want.sum()
    rate = problems.binomial_outside(batch, want, Z * np.sqrt(want * (1 - want) / batch)).sum()
    for kk, w in zip(k, want, strict=True):  # anchors given the offset, at the expected number of such pairs
        N = int(round(batch * w))
        p = 1.0 / (T - kk + 1)
        rate += (T - kk + 1) * float(problems.binomial_outside(N, p, Z * np.sqrt(p * (1 - p) / N)))
    return (
        f"offset frequencies (8 cells, Binomial({batch}, truncated geometric)) and, per offset, the anchor "
        "frequencies (36 cells, Binomial(N_k, 1/(T - k + 1)) at N_k = its expectation)",
        f"{Z:g} standard errors per cell",
        float(rate),
    )


def _design_mc_exact() -> tuple[str, str, float]:
    gamma, n = 0.8, 3000
    P, pi, _ = _mc_problem()
    M = problems.occupancy(P, pi, gamma)
    rate = problems.binomial_outside(n, M, Z * np.sqrt(M * (1 - M) / n) + 1.0 / n).sum()
    return (
        f"each entry of the estimate: Binomial({n}, M[s, a, x]) / {n}, {M.size} cells",
        f"{Z:g} standard errors + 1/n per cell",
        float(rate),
    )


def _design_mc_spread() -> tuple[str, str, float]:
    from scipy import stats

    seeds = 40
    return (
        f"the mean of {seeds} per-seed ratios mean((M_hat - M)^2) / mean(M (1 - M) / n) (each of expectation 1, "
        f"an average over 405 cells, near normal): a t statistic with {seeds - 1} degrees of freedom",
        f"|mean - 1| <= {Z:g} standard errors (estimated from the 40 ratios)",
        float(2 * stats.t.sf(Z, seeds - 1)),
    )


FALSE_NEGATIVE_DESIGNS = [
    problems.collision_design(
        "test_q1_offsets_shape_dtype_support", "shape, support >= 1, same seed same draws, gamma = 0 ones"
    ),
    problems.FalseNegativeDesign("test_q1_offsets_follow_geometric_law", _design_offsets_law),
    problems.exact_design(
        "test_q1_pairs_come_from_the_data", "every triple lies on a trajectory, 1 <= Delta <= T (support)"
    ),
    problems.FalseNegativeDesign("test_q1_pairs_follow_their_exact_law", _design_pairs_exact_law),
    problems.FalseNegativeDesign("test_q1_pairs_offsets_and_anchors_on_a_clock", _design_clock),
    problems.FalseNegativeDesign("test_q1_monte_carlo_occupancy_matches_exact", _design_mc_exact),
    problems.collision_design(
        "test_q1_monte_carlo_occupancy_is_a_simulation", "one-hot rows with n = 1; seeds give other draws"
    ),
    problems.FalseNegativeDesign("test_q1_monte_carlo_occupancy_spread_across_seeds", _design_mc_spread),
]


# ==================== BEGIN HIDDEN TESTS ====================
# Q1 hidden tests: trajectories much shorter than the typical offset, and the trajectory-end bias of a dataset whose
# trajectories have unequal lengths (the understanding part: notes 01 section 1.3 derives equal lengths only).


@pytest.mark.points(1)
def test_q1_pairs_on_short_trajectories(student):
    """With T = 3 and gamma = 0.95 most offsets exceed T: every future must still lie 1..T steps later."""
    env, P = problems.grid("open", 4, 0.0)
    S, A = P.shape[:2]
    ds = gridworlds.collect_trajectories(env, gridworlds.uniform_policy(S, A), 5, 3, seed=9)
    shown = (
        "sample_positive_pairs(dataset of 5 trajectories of 3 steps, batch_size=400, gamma=0.95, rng=default_rng(10))"
    )
    out = student.call("sample_positive_pairs", dataset(ds), 400, 0.95, rng(10), shown=shown)
    if not isinstance(out, (tuple, list)) or len(out) != 3:
        raise fb.fail(shown, expected="(states, actions, futures)", got=fb.type_name(out))
    s, a, x = (fb.array(v, checked=shown, name=nm, shape=(400,), kind="i") for v, nm in zip(out, "sax", strict=False))
    valid = {
        (int(ds.states[i, t]), int(ds.actions[i, t]), int(ds.states[i, t2]))
        for i in range(5)
        for t in range(3)
        for t2 in range(t + 1, 4)
    }
    bad = [b for b in range(400) if (int(s[b]), int(a[b]), int(x[b])) not in valid]
    if bad:
        raise fb.fail(
            shown,
            expected="futures 1 to T steps after their anchor on the same trajectory",
            got=f"{len(bad)} triples that no trajectory contains",
            hint="redraw offsets longer than T, and choose t in 0..T - Delta",
        )
    if not np.all(np.isin(s, ds.states[:, :-1])):
        raise fb.fail(shown, expected="anchors s_t with t < T", got="an anchor taken at the last state")


#: The graded inputs of the understanding part (positional arguments); the leak test looks for their reference
#: values in every shipped text.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {
    "trajectory_end_bias": [
        (0.9, (5, 10, 40)),
        (0.5, (1, 2, 3)),
        (0.95, (3, 3, 50, 7)),
        (0.8, (30, 2)),
        (0.99, (10, 100, 1000, 20, 20)),
    ]
}


def end_bias_by_enumeration(gamma: float, horizons) -> tuple[float, float]:
    """Both numbers by enumeration, with no closed form and no ``1 - gamma^T`` (sums of positive terms only).

    Clipping: the anchor with ``j = T_i - t`` steps left overshoots with ``Pr(Delta > j) = gamma^j``; average over all
    anchors. Redrawing: the batch's offset law ``q(k) = mean_i [k <= T_i] g(k) / Pr(Delta <= T_i)`` with
    ``Pr(Delta <= T) = (1 - gamma) sum_{j < T} gamma^j``; the distance ``(1/2) sum_k |q(k) - g(k)|``, where the
    ``k > max T_i`` give ``(1/2) gamma^max T``.
    """
    T = np.asarray(horizons, dtype=np.int64)
    k = np.arange(1, T.max() + 1)
    clipped = sum(float(np.sum(gamma ** np.arange(1, t + 1))) for t in T) / T.sum()
    geometric = (1 - gamma) * gamma ** (k - 1)
    batch = np.zeros(k.size)
    for t in T:
        batch[:t] += gamma ** (k[:t] - 1) / np.sum(gamma ** np.arange(t)) / T.size
    return clipped, 0.5 * float(np.abs(batch - geometric).sum()) + 0.5 * gamma ** int(T.max())


@pytest.mark.points(2)
def test_q1_trajectory_end_bias_unequal_lengths(student):
    """trajectory_end_bias(gamma, horizons) with trajectories of unequal lengths, exactly (relative error 1e-9)."""
    for gamma, horizons in UNDERSTANDING_CASES["trajectory_end_bias"]:
        got = _end_bias(student, gamma, list(horizons))
        want = np.array(end_bias_by_enumeration(gamma, horizons))
        if np.allclose(got, want, rtol=1e-9, atol=1e-15):
            continue
        wrong = [name for name, g, w in zip(("clipped_fraction", "redraw_bias"), got, want, strict=True)
                 if not np.isclose(g, w, rtol=1e-9, atol=1e-15)]  # fmt: skip
        hints = {
            "clipped_fraction": "clipping draws the anchor uniformly among all transitions of the dataset, so a "
            "long trajectory holds more anchors than a short one",
            "redraw_bias": "redrawing draws the trajectory first (uniformly), so the offsets of the whole batch follow "
            "an average over trajectories of the geometric law conditioned on fitting that trajectory; measure the "
            "total-variation distance of that average itself (not the average of each trajectory's distance)",
        }
        raise fb.fail(
            f"trajectory_end_bias(gamma={gamma}, horizons={list(horizons)})",
            inputs=f"{len(horizons)} trajectories of unequal lengths",
            expected="both numbers exactly (not estimated by sampling; relative error below 1e-9)",
            got=f"({got[0]:.10g}, {got[1]:.10g}); wrong: {', '.join(wrong)}",
            hint="; ".join(hints[name] for name in wrong),
        )


@pytest.mark.points(1)
def test_q1_trajectory_end_bias_edge_cases(student):
    """gamma = 0 (every offset is 1: nothing is clipped or redrawn), T = 1 (every offset above 1 overshoots), and
    gamma within 1e-9 of 1 (1 - gamma^T must not lose its digits)."""
    cases = (
        (0.0, [5, 1, 3], "gamma = 0: every offset is 1"),
        (0.6, [1], "one trajectory of one step: only Delta = 1 fits"),
        (1 - 1e-10, [2, 3], "gamma within 1e-9 of 1"),
        (1 - 1e-9, [4, 1, 7], "gamma within 1e-9 of 1"),
    )
    for gamma, horizons, what in cases:
        got = _end_bias(student, gamma, horizons)
        want = np.array(end_bias_by_enumeration(gamma, horizons))
        if not np.allclose(got, want, rtol=1e-9, atol=1e-15):
            raise fb.fail(
                f"trajectory_end_bias(gamma={gamma!r}, horizons={horizons})",
                inputs=what,
                expected=f"({want[0]:.12g}, {want[1]:.12g}) (relative error below 1e-9)",
                got=f"({got[0]:.12g}, {got[1]:.12g})",
                hint="with gamma close to 1, 1 - gamma**T cancels almost every digit; compute it without the "
                "subtraction (np.expm1 and np.log, or a sum of powers)"
                if gamma > 0.99
                else "check the edge cases: with gamma = 0 the offset is always 1; with T = 1 only Delta = 1 fits",
            )


#: How a correct submission's chance failures are bounded (``problems.FalseNegativeDesign``; read by
#: ``benchmarks/false_negative_design.py``, not by grading).
FALSE_NEGATIVE_DESIGNS += [
    problems.exact_design("test_q1_pairs_on_short_trajectories", "support of the triples on trajectories of 3 steps"),
]
# ==================== END HIDDEN TESTS ======================
