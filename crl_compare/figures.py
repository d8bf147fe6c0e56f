"""The slide-ready comparison figure of ``crl-compare``: six panels, one function each."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402

from gridworlds import ACTION_NAMES, exact  # noqa: E402
from gridworlds.plotting import plot_policy, plot_state_values  # noqa: E402


def _moving_average(x: np.ndarray, window: int) -> np.ndarray:
    window = max(1, min(window, len(x)))
    return np.convolve(x, np.ones(window) / window, mode="valid")


def _cell(env: Any, state: int) -> tuple[int, ...]:
    return tuple(int(v) for v in env.cells[state])


def _map_panels(axes: np.ndarray, env: Any, tables: dict, state: int, action: int) -> None:
    """Top row: exact ``log R[s, a, :]``, learned ``f[s, a, :]`` (one colour scale) and their difference."""
    exact_row, learned_row = tables["log_ratio"][state, action], tables["logits"][state, action]
    where = f"$s$ = {_cell(env, state)}, $a$ = {ACTION_NAMES[action]}"
    finite = np.isfinite(exact_row)
    low = min(exact_row[finite].min(), learned_row.min())
    high = max(exact_row[finite].max(), learned_row.max())
    common = {"vmin": low, "vmax": high, "mark": {"s": state}}
    title = f"exact $\\log R(s, a, g)$ over goals $g$\n{where}"
    plot_state_values(env, np.where(finite, exact_row, np.nan), axes[0], title=title, label=r"$\log R$", **common)
    plot_state_values(env, learned_row, axes[1], title=f"learned logit $f(s, a, g)$\n{where}", label=r"$f$", **common)
    difference = np.where(finite, learned_row - exact_row, np.nan)
    span = max(1e-6, float(np.nanmax(np.abs(difference))))
    plot_state_values(
        env,
        difference,
        axes[2],
        cmap="RdBu_r",
        norm=TwoSlopeNorm(0.0, -span, span),
        mark={"s": state},
        title=f"$f - \\log R$\n{where}",
        label="difference",
    )


def _scatter_panel(fig: plt.Figure, ax: plt.Axes, tables: dict, metrics: dict) -> None:
    """Learned against exact over every finite triple, with the identity line."""
    log_R, logits = tables["log_ratio"], tables["logits"]
    keep = np.isfinite(log_R).ravel()
    x, y = log_R.ravel()[keep], logits.ravel()[keep]
    hb = ax.hexbin(x, y, gridsize=60, bins="log", cmap="Blues", mincnt=1)
    lo, hi = min(x.min(), y.min()), max(x.max(), y.max())
    ax.plot([lo, hi], [lo, hi], "k--", linewidth=1, label="identity $f = \\log R$")
    ax.set_xlabel(r"exact $\log R(s, a, g)$")
    ax.set_ylabel(r"learned $f(s, a, g)$")
    ax.set_title(
        f"all {keep.sum()} triples $(s, a, g)$\nweighted Pearson {metrics['pearson']:.3f}, "
        f"Spearman {metrics['spearman']:.3f}"
    )
    ax.legend(loc="upper left")
    fig.colorbar(hb, ax=ax, fraction=0.046, pad=0.04, label="triples per bin")


def _curve_panel(ax: plt.Axes, tables: dict, metrics: dict) -> None:
    """The batch loss of training against the exact loss of the result and the Bayes-optimal floor."""
    curve, config = tables["loss_curve"], metrics["config"]
    steps = np.arange(len(curve))
    ax.plot(steps, curve, color="0.8", linewidth=0.6, label="batch loss")
    window = max(1, len(curve) // 30)
    ax.plot(steps[window - 1 :], _moving_average(curve, window), color="C0", label=f"moving average ({window} steps)")
    bayes, learned = metrics["loss_bayes_optimal"], metrics["loss_learned"]
    ax.axhline(bayes, color="k", linestyle="--", label=f"Bayes-optimal loss {bayes:.4f}")
    ax.axhline(
        learned,
        color="C3",
        linestyle=":",
        label=f"learned, exact loss {learned:.4f} (+{100 * metrics['excess_loss']:.1f}%)",
    )
    ax.set_xlabel("training step")
    ax.set_ylabel("classifier loss (minus Eq. 9)")
    ax.set_ylim(bayes * 0.9, float(np.percentile(curve, 99)) * 1.05)
    ax.set_title(f"learning curve ({config['parametrisation']}, {config['loss']})")
    ax.legend(loc="upper right", fontsize=8)


def _policy_panel(ax: plt.Axes, env: Any, tables: dict, metrics: dict, goal: int) -> None:
    """The greedy policy of the learned critic towards one goal, over its exact reach probability."""
    horizon = metrics["config"]["horizon"]
    learned_actions = exact.greedy_actions(tables["logits"])
    reach = exact.reach_probability(env.P, learned_actions, horizon)[:, goal]
    plot_state_values(env, reach, ax, cmap="Greens", vmin=0, vmax=1, label=f"Pr(reach $g$ in {horizon})")
    plot_policy(env, learned_actions[:, goal], ax, goal=goal)
    ax.set_title(
        f"greedy $\\arg\\max_a f(s, a, g)$ towards $g$ = {_cell(env, goal)}\n"
        f"all pairs: learned {100 * metrics['reach_rate_learned']:.1f}%, exact $R$ "
        f"{100 * metrics['reach_rate_exact_ratio']:.1f}%, optimal {100 * metrics['reach_rate_optimal']:.1f}%"
    )


def comparison_figure(result: dict[str, Any], *, state: int, action: int, goal: int, path: Path) -> None:
    """Six panels: exact log R, learned f and their difference on the map for one (s, a); learned vs exact over
    all triples; the learning curve against the Bayes-optimal loss; the greedy policy towards one goal."""
    env, tables, metrics = result["env"], result["tables"], result["metrics"]
    S = env.n_states
    if not (0 <= state < S and 0 <= goal < S and 0 <= action < env.n_actions):
        raise ValueError(
            f"figure needs 0 <= state, goal < {S} and 0 <= action < {env.n_actions}, "
            f"got state {state}, goal {goal}, action {action}"
        )
    config = metrics["config"]
    fig, axes = plt.subplots(2, 3, figsize=(15, 9.5), constrained_layout=True)
    _map_panels(axes[0], env, tables, state, action)
    _scatter_panel(fig, axes[1, 0], tables, metrics)
    _curve_panel(axes[1, 1], tables, metrics)
    _policy_panel(axes[1, 2], env, tables, metrics, goal)
    fig.suptitle(
        f"Contrastive critic vs exact occupancy ratio: {config['layout']}, $\\gamma$ = {config['gamma']}, "
        f"slip = {config['slip']}, {config['impl']}",
        fontsize=14,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def td_figure(result: dict[str, Any], path: Any) -> None:
    """``comparison.png`` for ``--method td``: learned logits against the target's exact ``log(M^{pi_g} / q)``, the TD
    critic beside the Monte Carlo table on the same data (entries with weight ``p_sa q`` > 0, finite truth)."""
    tables, metrics = result["tables"], result["metrics"]
    truth_table = tables["log_ratio"]
    weights = tables["p_sa"][:, :, None] * tables["goal_distribution"][None, None, :]
    mask = (weights > 0) & np.isfinite(truth_table)
    panels = [("TD critic", tables["logits"], metrics["pearson"], metrics["reach_rate_learned"])]
    if "mc_logits" in tables:
        panels.append(
            ("Monte Carlo table", tables["mc_logits"], metrics["mc_pearson_vs_target"], metrics["mc_reach_rate"])
        )
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4.5), squeeze=False)
    x = truth_table[mask]
    for ax, (name, logits, r, reach) in zip(axes[0], panels, strict=True):
        ax.scatter(x, logits[mask], s=2, alpha=0.2)
        lo, hi = float(x.min()), float(x.max())
        ax.plot([lo, hi], [lo, hi], "k--", lw=1)
        ax.set_xlabel(f"exact log(M^target / q), target = {metrics['target']}")
        ax.set_ylabel("learned logit f(s, a, g)")
        ax.set_title(f"{name}\nweighted Pearson {r:.3f}, greedy reach {100 * reach:.1f}%")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
