"""Make every figure of the lecture notes from the package's own code.

    python lecture_notes/make_figures.py                 # all figures into lecture_notes/figures/
    python lecture_notes/make_figures.py --only rewards  # a subset
    python lecture_notes/make_figures.py --out /tmp/fig  # somewhere else

Each figure is a function ``figure_<name>(out_dir) -> Path`` built from ``gridworlds.exact`` (the exact side:
occupancy, ratio, marginal, greedy actions), ``gridworlds`` (data, plotting) and the reference implementation in
``solutions`` (the sampling, loss, policy-iteration and critic code each figure illustrates). Seeds are
fixed, torch runs on one thread and the PNGs carry no timestamp, so the same code gives the same files. The whole run
takes well under a minute on one core.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gridworlds  # noqa: E402
from gridworlds import exact, plotting  # noqa: E402
from gridworlds import exact as truth  # noqa: E402

FIGURES_DIR = Path(__file__).resolve().parent / "figures"

# -- the settings every figure shares (one place, CleanRL style) ------------------------------------------------------
LAYOUT = "four_rooms"
SLIP = 0.1  # a little noise keeps every occupancy entry positive, so log R is finite everywhere
GAMMA = 0.9
SEED = 0
N_TRAJECTORIES, LENGTH = 200, 100  # data for the learned critics: 20k transitions of the uniform policy
SHOW_STATE, SHOW_ACTION = 12, 1  # the (s, a) whose occupancy and log-ratio are drawn ("right", top-left room)
DPI = 110


def _save(fig: plt.Figure, out_dir: Path, name: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.png"
    # No Software/date metadata: the same figure gives the same bytes.
    fig.savefig(path, dpi=DPI, metadata={"Software": None})
    plt.close(fig)
    return path


def _uniform_setup(slip: float = SLIP, layout: str = LAYOUT):
    """``(env, base env, uniform pi, M, uniform p_sa)`` with ``M`` from ``gridworlds.exact``."""
    env = gridworlds.make(layout, slip=slip)
    base = env.unwrapped
    exact_side = truth.ExactTruth(base.P, gridworlds.uniform_policy(base.n_states, base.n_actions), GAMMA)
    return env, base, exact_side.pi, exact_side.M, exact_side.p_sa


def _dataset(env, pi):
    return gridworlds.collect_trajectories(env, pi, N_TRAJECTORIES, LENGTH, seed=SEED)


# -- Figure 1: occupancy ----------------------------------------------------------------------------------------------
N_MC = 1000  # Monte Carlo futures per (s, a)


def figure_occupancy(out_dir: Path) -> Path:
    from solutions.sampling import monte_carlo_occupancy, sample_future_offsets

    env, base, pi, M, _ = _uniform_setup()
    rng = np.random.default_rng(SEED)
    M_mc = monte_carlo_occupancy(base.P, pi, GAMMA, N_MC, rng)
    worst_stderr = np.sqrt(M * (1 - M) / N_MC).max()  # the noise of the least certain entry
    s, a = SHOW_STATE, SHOW_ACTION
    offsets = sample_future_offsets(GAMMA, 100_000, np.random.default_rng(SEED + 1))

    fig, axes = plt.subplots(1, 3, figsize=(14, 4), layout="constrained")
    vmax = M[s, a].max()
    plotting.plot_state_values(
        env, M[s, a], axes[0], title=f"exact M[s, a={base.ACTION_NAMES[a]}, x]", vmin=0, vmax=vmax, mark={"s": s}
    )
    plotting.plot_state_values(
        env,
        M_mc[s, a],
        axes[1],
        vmin=0,
        vmax=vmax,
        mark={"s": s},
        title=f"monte_carlo_occupancy, {N_MC} futures per (s, a)\n"
        f"max |error| = {np.abs(M_mc - M).max():.3f}, "
        f"largest std. error {worst_stderr:.3f}",
    )
    k = np.arange(1, 41)
    counts = np.bincount(offsets, minlength=k.max() + 1)[1 : k.max() + 1] / offsets.size
    axes[2].bar(k, counts, color="tab:blue", alpha=0.6, label="sample_future_offsets (100k)")
    axes[2].plot(k, (1 - GAMMA) * GAMMA ** (k - 1), "k.-", label=r"$(1-\gamma)\gamma^{k-1}$")
    axes[2].set_xlabel(r"offset $\Delta = k$")
    axes[2].set_ylabel("probability")
    axes[2].set_title(rf"geometric offset, $\gamma = {GAMMA}$, mean $1/(1-\gamma) = {1 / (1 - GAMMA):.0f}$")
    axes[2].legend()
    return _save(fig, out_dir, "occupancy")


# -- Figure 2: the classifier -----------------------------------------------------------------------------------------
def _fit_shift(loss_fn: Callable, batches: list) -> float:
    """The scalar ``delta`` minimising the mean of ``loss_fn(L + delta)`` over the batches (Newton on a convex 1-D
    function, derivatives by autograd)."""
    import torch

    delta = torch.zeros((), dtype=torch.float64, requires_grad=True)
    for _ in range(30):
        value = torch.stack([loss_fn(L + delta) for L in batches]).mean()
        (grad,) = torch.autograd.grad(value, delta, create_graph=True)
        (hess,) = torch.autograd.grad(grad, delta)
        with torch.no_grad():
            step = grad / hess.clamp_min(1e-12)
            delta -= step
        if abs(float(step)) < 1e-6:
            break
    return float(delta.detach())


def plain_mean_bce(logits):
    """The common bug: binary cross-entropy with identity labels averaged over all ``B^2`` entries."""
    import torch

    labels = torch.eye(logits.shape[0], dtype=logits.dtype)
    return torch.nn.functional.binary_cross_entropy_with_logits(logits, labels)


def figure_classifier(out_dir: Path) -> Path:
    import torch

    from solutions.critic import binary_nce_loss
    from solutions.sampling import sample_positive_pairs

    env, base, pi, M, _ = _uniform_setup()
    data = _dataset(env, pi)
    p_sa = gridworlds.empirical_sa_distribution(data)
    log_R = truth.log_ratio(M, p_sa)  # finite everywhere: slip > 0 makes every M entry positive
    s, a = SHOW_STATE, SHOW_ACTION

    # For each batch size, shift the exact log-ratio by a constant delta and find the delta each loss prefers on real
    # batches of positive pairs: 0 for the equal-weight loss, -log(B - 1) for the plain mean.
    sizes = [2, 4, 8, 16, 32, 64, 128, 256]
    rng = np.random.default_rng(SEED)
    table = torch.from_numpy(log_R)
    best_equal, best_plain = [], []
    for B in sizes:
        batches = []
        for _ in range(max(4, 2048 // B)):
            pairs = sample_positive_pairs(data, B, GAMMA, rng)
            states, actions, futures = (torch.from_numpy(np.asarray(x)) for x in pairs)
            batches.append(table[states[:, None], actions[:, None], futures[None, :]])
        best_equal.append(_fit_shift(binary_nce_loss, batches))
        best_plain.append(_fit_shift(plain_mean_bce, batches))

    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4), layout="constrained")
    plotting.plot_state_values(
        env,
        log_R[s, a],
        axes[0],
        cmap="RdBu_r",
        vmin=-np.abs(log_R[s, a]).max(),
        vmax=np.abs(log_R[s, a]).max(),
        mark={"s": s},
        label=r"$\log R$",
        title=f"exact log R[s, a={base.ACTION_NAMES[a]}, g] = logit of C*",
    )
    grid = np.array(sizes, dtype=float)
    axes[1].plot(grid, np.zeros_like(grid), "k-", lw=1, label="theory, equal weights: 0")
    axes[1].plot(grid, -np.log(grid - 1), "k--", lw=1, label=r"theory, plain mean: $-\log(B-1)$")
    axes[1].plot(grid, best_equal, "o", color="tab:green", label="binary_nce_loss (solutions)")
    axes[1].plot(grid, best_plain, "s", color="tab:red", label="BCE, mean over all $B^2$")
    axes[1].set_xscale("log", base=2)
    axes[1].set_xlabel("batch size B")
    axes[1].set_ylabel(r"best shift $\delta$ of the logit $\log R + \delta$")
    axes[1].set_title("which constant shift each batch loss prefers")
    axes[1].legend(fontsize=8)
    return _save(fig, out_dir, "classifier")


# -- Figure 3: policy iteration ---------------------------------------------------------------------------------------
def exact_policy_iteration(P: np.ndarray, gamma: float):
    """Policy iteration per goal (Q4's ``exact_ratio_iteration``), started from the greedy step of the uniform
    policy: returns the list of ``(S, G)`` action tables and their ``(S, G)`` values."""
    from solutions.policy import exact_ratio_iteration

    S, A, _ = P.shape
    Q_uniform = truth.discounted_occupancy(P, gridworlds.uniform_policy(S, A), gamma)  # Q[s, a, g] of uniform
    first = truth.greedy_actions(Q_uniform)
    # Q4's loop with the tolerance CONVENTIONS.md gives it on the ratio scale.
    _, tables = exact_ratio_iteration(P, gamma, initial_actions=first, tie_tolerance=1e-9)
    return tables, [exact.goal_values(P, actions, gamma) for actions in tables]


def figure_policy_iteration(out_dir: Path) -> Path:
    env, base, pi, M, _ = _uniform_setup()
    tables, values = exact_policy_iteration(base.P, GAMMA)
    V_opt = exact.optimal_goal_values(base.P, GAMMA)
    V_uniform = np.einsum("sa,sag->sg", pi, M)
    # The figure claims monotone improvement and an optimal end: check both before drawing them.
    if not all(np.all(b >= a - 1e-12) for a, b in zip([V_uniform, *values], values, strict=False)):
        raise RuntimeError("policy iteration decreased a value: the policy improvement theorem is violated")
    if np.abs(values[-1] - V_opt).max() > 1e-9:
        raise RuntimeError(f"policy iteration ended {np.abs(values[-1] - V_opt).max():.3g} from optimal_goal_values")
    # Show the goal whose values the iterations after the first step improve most.
    goal = int(np.argmax((values[-1] - values[0]).max(axis=0)))

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), layout="constrained")
    gaps = [V_opt - V for V in [V_uniform, *values]]
    floor = 1e-16  # the last iterate is optimal to rounding: draw it on the axis floor
    iterations = np.arange(len(gaps))
    axes[0].semilogy(iterations, [max(g.max(), floor) for g in gaps], "o-", label=r"$\max_{s,g}\,(V^*_g - V_g)(s)$")
    axes[0].semilogy(iterations, [max(g.mean(), floor) for g in gaps], "s--", label=r"mean over $(s, g)$")
    axes[0].set_xticks(iterations)
    axes[0].set_xlabel("iteration (0 = uniform data policy)")
    axes[0].set_ylabel("gap to optimal_goal_values")
    axes[0].set_title(f"policy iteration per goal, {LAYOUT}")
    axes[0].legend()
    for ax, k, name in (
        (axes[1], 0, "one greedy step from uniform data"),
        (axes[2], len(tables) - 1, f"converged (iteration {len(tables)}): optimal"),
    ):
        plotting.plot_state_values(env, values[k][:, goal], ax, vmin=0, vmax=1, label=r"$V_g(s)$")
        plotting.plot_policy(env, tables[k][:, goal], ax, goal=goal, title=name, color="white")
    return _save(fig, out_dir, "policy_iteration")


# -- Figure 4: L2 geometry --------------------------------------------------------------------------------------------
L2_DIM, L2_STEPS = 2, 1500  # a 2-D embedding can be drawn as it is


def _rooms(base) -> np.ndarray:
    """Room label of each four_rooms state: 0-3 for the rooms, 4 for the four doorway cells."""
    rows, cols = base.cells[:, 0], base.cells[:, 1]
    left = cols < 6
    top = np.where(left, rows < 6, rows < 7)
    label = np.where(left, np.where(top, 0, 2), np.where(top, 1, 3))
    doorway = (cols == 6) | (left & (rows == 6)) | (~left & (rows == 7))
    return np.where(doorway, 4, label)


def _interpolate(psi_all: np.ndarray, start: int, goal: int, n_points: int = 12) -> np.ndarray:
    """Q5's waypoints: the states nearest to points of the straight line from psi(start) to psi(goal)."""
    from solutions.l2 import waypoints

    return np.asarray(waypoints(psi_all, start, goal, n_points))


def train_l2_critic(env, pi):
    from solutions.critic import train_critic

    critic, log = train_critic(
        _dataset(env, pi),
        gamma=GAMMA,
        parametrisation="l2",
        repr_dim=L2_DIM,
        preset="fast",
        n_steps=L2_STEPS,
        seed=SEED,
        progress=False,
    )
    return critic, log


def figure_l2_geometry(out_dir: Path) -> Path:
    import torch

    env, base, pi, M, _ = _uniform_setup()
    critic, _ = train_l2_critic(env, pi)
    with torch.no_grad():
        psi = critic.psi(torch.arange(base.n_states)).double().numpy()
    rooms = _rooms(base)
    colours = np.array(["tab:blue", "tab:orange", "tab:green", "tab:purple", "black"])
    start, goal = int(base.state_of[1, 1]), int(base.state_of[11, 11])
    path = _interpolate(psi, start, goal)

    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.4), layout="constrained")
    axes[0].scatter(psi[:, 0], psi[:, 1], c=colours[rooms], s=18)
    axes[0].plot(psi[[start, goal], 0], psi[[start, goal], 1], "k--", lw=1)
    axes[0].plot(psi[path, 0], psi[path, 1], "r.", ms=9)
    axes[0].set_title(rf"$\psi(g)$ of an L2 critic, $d = {L2_DIM}$ (colour: room, black: doorway)")
    axes[0].set_xlabel(r"$\psi_1$")
    axes[0].set_ylabel(r"$\psi_2$")
    axes[0].set_aspect("equal", adjustable="datalim")
    order = np.full(base.n_states, np.nan)
    order[path] = np.arange(len(path))
    plotting.plot_state_values(
        env,
        order,
        axes[1],
        cmap="autumn",
        label="waypoint index",
        mark={"s": start, "g": goal},
        title="waypoints: nearest states to the straight line",
    )
    return _save(fig, out_dir, "l2_geometry")


# -- Figure 5: reward-labelled Q --------------------------------------------------------------------------------------
N_LABELLED = 2000  # K reward-labelled states x_k ~ m
MLP_STEPS = 1200  # the "fast" mlp critic, trained longer: a few seconds


def figure_rewards(out_dir: Path) -> Path:
    from solutions.critic import train_critic
    from solutions.rewards import goal_set_rewards, outcome_rewards, q_from_samples, sample_reward_states

    env, base, pi, M, _ = _uniform_setup()
    data = _dataset(env, pi)
    p_sa = gridworlds.empirical_sa_distribution(data)
    m = truth.marginal(M, p_sa)
    S = base.n_states
    goal_set = [int(base.state_of[r, c]) for r, c in ((1, 11), (2, 11), (1, 10))]  # a corner of the top-right room
    bad = [int(base.state_of[r, c]) for r, c in ((3, 6), (3, 5), (3, 7))]  # the east-west doorway and its mouth
    r_set = goal_set_rewards(S, goal_set)
    r_gb = outcome_rewards(S, goal_set, bad)

    critic, _ = train_critic(
        data, gamma=GAMMA, parametrisation="mlp", preset="fast", n_steps=MLP_STEPS, seed=SEED, progress=False
    )
    logits = critic.logit_table()  # (S, A, S)
    x = sample_reward_states(m, N_LABELLED, np.random.default_rng(SEED))  # K states x_k ~ m
    q_hat = q_from_samples(logits[:, :, x], r_gb[x])  # (S, A)
    sums = np.exp(logits[:, :, x])
    q_lecture = (sums * (r_gb[x] > 0)).sum(-1) / max(1, int((r_gb[x] > 0).sum())) - (sums * (r_gb[x] < 0)).sum(-1)

    fig, axes = plt.subplots(1, 4, figsize=(18, 4.2), layout="constrained")
    panels = [
        ((M @ r_set).max(1), "exact goal set: max_a (M r)[s, a]", r_set > 0, None),
        ((M @ r_gb).max(1), "exact good (+1) / bad (-1): max_a (M r)", r_gb > 0, r_gb < 0),
        (
            q_hat.max(1),
            f"learned critic, K = {N_LABELLED} labelled states\n"
            f"max |error| vs exact = {np.abs(q_hat - M @ r_gb).max():.3f}",
            r_gb > 0,
            r_gb < 0,
        ),
        (q_lecture.max(1), "lecture's normalisation (errata E14)", r_gb > 0, r_gb < 0),
    ]
    for ax, (values, title, good_mask, bad_mask) in zip(axes, panels, strict=True):
        span = np.abs(values).max()
        plotting.plot_state_values(env, values, ax, cmap="RdBu_r", vmin=-span, vmax=span, title=title)
        rows, cols = base.cells[good_mask, 0], base.cells[good_mask, 1]
        ax.plot(cols, rows, "+", color="black", ms=8)
        if bad_mask is not None:
            ax.plot(base.cells[bad_mask, 1], base.cells[bad_mask, 0], "x", color="black", ms=7)
    return _save(fig, out_dir, "rewards")


FIGURES: dict[str, Callable[[Path], Path]] = {
    "occupancy": figure_occupancy,
    "classifier": figure_classifier,
    "policy_iteration": figure_policy_iteration,
    "l2_geometry": figure_l2_geometry,
    "rewards": figure_rewards,
}

#: Figures that train a critic or use autograd.
USES_TORCH = {"classifier", "l2_geometry", "rewards"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Make the lecture notes' figures from the package's code.")
    parser.add_argument("--out", type=Path, default=FIGURES_DIR, help=f"output directory (default {FIGURES_DIR})")
    parser.add_argument("--only", nargs="+", choices=sorted(FIGURES), help="make only these figures")
    args = parser.parse_args(argv)
    names = args.only or list(FIGURES)
    if set(names) & USES_TORCH:
        import torch  # only now and only if needed: a bad command line or a numpy-only figure starts fast

        torch.set_num_threads(1)
    start = time.perf_counter()
    for name in names:
        t0 = time.perf_counter()
        path = FIGURES[name](args.out)
        print(f"{path}  ({time.perf_counter() - t0:.1f} s)")
    print(f"done in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
