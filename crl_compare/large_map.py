r"""``crl-compare`` on sampled goals: maps whose dense ``(S, A, S)`` tables do not fit (``large_maze``: 10^4 states,
4 GB per table), or any map with ``--goals K``.

The critic trains exactly as in ``crl_compare.cli.train`` (the implementation's ``Critic``, loss and sampler on the
same data); only the comparison changes. ``K`` goals ``G = (g_1, ..., g_K)`` are drawn without replacement from a child
stream of the seed (``choose_goals``; 100 by default above the dense limit). Both sides are then ``(S, A, K)`` tables of
those goal columns:

* exact: ``M[:, :, G]`` (``gridworlds.exact.sparse_goal_occupancy``), the marginal ``m`` over all ``S`` futures
  (``sparse_marginal``), ``log R[:, :, G] = log(M[:, :, G] / m[G])`` (the 0/0 rule of ``gridworlds.exact``) and the
  optimal action tables of the goals (greedy on ``log`` of ``sparse_optimal_goal_q``: ``GoalTruth.optimal_actions``
  says why the log), all from ``env.P_sparse``;
* learned: ``f(s, a, g_j)`` from the critic's ``pairwise`` on chunks of ``(s, a)`` rows (``goal_logits``), never the
  ``(S, A, S)`` ``logit_table``.

The metrics are those of ``crl_compare.scoring.score`` restricted to the sampled columns (on a map with a dense ``P``,
``--goals K`` gives exactly the dense tables' metrics on those columns, tests/test_instructor/test_large_map.py):

* ``pearson``, ``spearman``: ``gridworlds.metrics.weighted_pearson`` / ``weighted_spearman`` of ``f[:, :, G]`` and
  ``log R[:, :, G]`` over the ``S A K`` entries, weights ``p_sa[s, a] m[g_j]`` (the negatives' mass);
* ``loss_learned``, ``loss_bayes_optimal``: ``gridworlds.exact.class_loss`` over the sampled columns, i.e.
  ``sum_{s, a, j} p_sa M[s, a, g_j] softplus(-f) + p_sa m[g_j] softplus(f)``, of ``f`` and of ``log R``;
  ``excess_loss = loss_learned / loss_bayes_optimal - 1`` (``log R`` is the minimiser column by column, so it is
  still >= 0; it estimates the all-goal excess loss as a ratio of sums over a uniform sample of columns);
* ``reach_rate_*``: ``gridworlds.exact.sparse_reach_probability`` within ``horizon`` steps of the greedy tables
  (``gridworlds.exact.greedy_actions``, the course's tie rule) on ``f``, on ``log R`` and of the optimal policy,
  averaged over the ``(S - 1) K`` start-goal pairs with start != goal. The longest shortest paths of ``large_maze``
  are about 640 moves: give ``--horizon 1000`` there (the default 100 measures short trips only).

Outputs: ``metrics.json`` (with ``n_goals`` and ``goals``), ``tables.npz`` (``goals``, the ``(S, A, K)`` columns
``logits``, ``log_ratio``, ``M``, ``m``, ``optimal_policy`` ``(S, K)``, ``P_sparse`` as ``P_data``, ``P_indices``,
``P_indptr``, ``P_shape``, and ``pi``, ``p_sa``, ``gamma``, ``cells``, ``walls``, ``loss_curve``) and
``comparison.png``, and with ``--html`` ``explorer.html`` (``crl_compare.explorer`` on ``PAGE_GOALS`` of the sampled
goals).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from functools import cached_property
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from gridworlds import empirical_sa_distribution, exact  # noqa: E402

from .explorer import write_explorer  # noqa: E402
from .scoring import score  # noqa: E402

#: Goals compared when a map above the dense limit is run without ``--goals``.
DEFAULT_GOALS = 100
#: ``goal_logits`` evaluates ``pairwise`` on chunks of rows holding about this many hidden activations.
PAIRWISE_FLOATS = 2**23


def dense_fits(env: Any) -> bool:
    """Whether the env's dense ``P`` is within its ``dense_limit_bytes`` (maps without ``P_sparse`` always fit)."""
    base = env.unwrapped
    if not hasattr(base, "P_sparse") or not hasattr(base, "dense_limit_bytes"):
        return True
    return base.dense_bytes <= base.dense_limit_bytes


def samples_goals(env: Any, n_goals: int) -> bool:
    """Whether a comparison runs on sampled goals: ``--goals K`` with ``K > 0``, or a map above the dense limit."""
    return int(n_goals) > 0 or not dense_fits(env)


def choose_goals(n_states: int, k: int, seed: int) -> np.ndarray:
    """``k`` distinct goal states, sorted ``(k,)`` int64, from the second child stream of ``seed`` (independent of the
    data's draws, ``default_rng(seed)``, and of the held-out goals', the first child)."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= n_states:
        raise ValueError(f"--goals must be an integer in [1, {n_states}] (S = {n_states}), got {k!r}")
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(2)[1])
    return np.sort(rng.choice(n_states, size=int(k), replace=False)).astype(np.int64)


@torch.no_grad()
def goal_logits(critic: Any, goals: np.ndarray) -> np.ndarray:
    """``f(s, a, goals[j])`` ``(S, A, K)`` float64 from ``critic.pairwise`` on chunks of ``(s, a)`` rows (in
    ``(s, a)`` order, as ``logit_table`` builds its rows); nothing ``(S, A, S)`` is formed."""
    S, A = int(critic.n_states), int(critic.n_actions)
    goal_index = torch.as_tensor(np.asarray(goals, dtype=np.int64))
    hidden = max(1, int(getattr(critic, "hidden", 1)))
    if getattr(critic, "parametrisation", "mlp") == "mlp":  # an (rows, K, hidden) activation
        chunk = max(1, PAIRWISE_FLOATS // (len(goals) * hidden))
    else:  # phi (rows, hidden) then (rows, d), psi, and the (rows, K) logits
        chunk = max(1, PAIRWISE_FLOATS // (len(goals) + hidden + int(getattr(critic, "repr_dim", 1))))
    out = np.empty((S * A, len(goals)))
    for start in range(0, S * A, chunk):
        rows = torch.arange(start, min(S * A, start + chunk))
        out[start : start + len(rows)] = critic.pairwise(rows // A, rows % A, goal_index).double().cpu().numpy()
    if not np.isfinite(out).all():
        raise ValueError("critic.pairwise gave non-finite logits on the sampled goals")
    return out.reshape(S, A, len(goals))


@dataclasses.dataclass(eq=False)
class GoalTruth:
    """The exact side on the goal columns ``goals`` ``(K,)``: transitions ``P`` (``(S * A, S)`` sparse, or dense
    ``(S, A, S)``), data policy ``pi`` ``(S, A)``, ``gamma`` and the pairs' ``p_sa`` ``(S, A)``.

    Like ``gridworlds.exact.ExactTruth`` restricted to those columns: ``M``, ``log_R``, ``weights``, ``positive``
    are ``(S, A, K)``, ``m`` is ``(S,)`` (every future), ``optimal_actions`` ``(S, K)``."""

    P: Any
    pi: np.ndarray
    gamma: float
    p_sa: np.ndarray
    goals: np.ndarray

    @cached_property
    def M(self) -> np.ndarray:
        return exact.sparse_goal_occupancy(self.P, self.pi, self.gamma, self.goals)

    @cached_property
    def m(self) -> np.ndarray:
        return exact.sparse_marginal(self.P, self.pi, self.gamma, self.p_sa)

    @cached_property
    def log_R(self) -> np.ndarray:
        return exact._log_ratio_of(self.M, self.m[self.goals][None, None, :])

    @cached_property
    def positive(self) -> np.ndarray:
        return np.asarray(self.p_sa)[:, :, None] * self.M

    @cached_property
    def weights(self) -> np.ndarray:
        return np.asarray(self.p_sa)[:, :, None] * self.m[self.goals][None, None, :]

    @cached_property
    def bayes_loss(self) -> float:
        return self.expected_loss(self.log_R)

    @cached_property
    def optimal_Q(self) -> np.ndarray:
        return exact.sparse_optimal_goal_q(self.P, self.gamma, self.goals)

    @cached_property
    def optimal_actions(self) -> np.ndarray:
        """Greedy on ``log Q*`` (``gridworlds.exact.greedy_actions``' tie rule in log space): far from a goal of a
        large map ``Q*`` is tiny (``0.9^600 ~ 1e-28``), below the absolute tie tolerance, so greedy on ``Q*`` itself
        would call every action a tie and take action 0 there. On ``log Q*`` the tolerance is relative."""
        with np.errstate(divide="ignore"):
            return exact.greedy_actions(np.log(self.optimal_Q))

    def expected_loss(self, logits: np.ndarray) -> float:
        """The exact expected loss over the sampled columns (``gridworlds.exact.class_loss``)."""
        return exact.class_loss(logits, self.positive, self.weights)

    def reach_rate(self, values_or_actions: np.ndarray, horizon: int) -> float:
        """Mean arrival probability within ``horizon`` over start != goal pairs of an ``(S, K)`` action table, or of
        the greedy table of ``(S, A, K)`` values."""
        table = np.asarray(values_or_actions)
        actions = exact.greedy_actions(table) if table.ndim == 3 else table
        H = exact.sparse_reach_probability(self.P, actions, horizon, self.goals)
        off_goal = np.arange(H.shape[0])[:, None] != self.goals[None, :]
        return float(H[off_goal].mean())


def run(
    settings: Any,
    config: Any,
    env: Any,
    pi: np.ndarray,
    dataset: Any,
    t_start: float,
    train: Callable[..., tuple[np.ndarray, dict, float]],
    run_config: Callable[..., dict[str, Any]],
) -> dict[str, Any]:
    """``crl_compare.cli.run`` on sampled goals: ``train`` is ``cli.train`` (called with ``goals``), ``run_config``
    is ``cli.run_config``. Returns ``{"metrics", "tables", "log", "env"}`` like it."""
    if settings.method != "mc" or settings.observation != "onehot" or settings.held_out_goals:
        raise ValueError(
            "a comparison on sampled goals (--goals, or a map above the dense limit) runs --method mc on one-hot "
            "states without held-out goals only"
        )
    base = env.unwrapped
    k = int(settings.goals) if settings.goals else min(DEFAULT_GOALS, base.n_states)
    goals = choose_goals(base.n_states, k, config.seed)
    logits, log, train_seconds = train(settings, config, dataset, env, None, goals=goals)
    exact_start = time.perf_counter()
    p_sa = empirical_sa_distribution(dataset)
    truth = GoalTruth(base.P_sparse, pi, config.gamma, p_sa, goals)
    metrics = {
        **score(truth, logits, settings.horizon),
        "train_seconds": train_seconds,
        "exact_and_metrics_seconds": time.perf_counter() - exact_start,
        "total_seconds": time.perf_counter() - t_start,
        "n_states": base.n_states,
        "n_actions": base.n_actions,
        "n_goals": len(goals),
        "goals": goals.tolist(),
        "config": run_config(settings, config),
    }
    P = base.P_sparse
    tables = {
        "goals": goals,
        "logits": logits,  # (S, A, K): column j is goal goals[j]
        "log_ratio": truth.log_R,
        "M": truth.M,
        "m": truth.m,
        "P_data": P.data,
        "P_indices": P.indices,
        "P_indptr": P.indptr,
        "P_shape": np.asarray(P.shape, dtype=np.int64),
        "pi": pi,
        "gamma": np.float64(config.gamma),
        "p_sa": p_sa,
        "optimal_policy": truth.optimal_actions,
        "cells": base.cells,
        "walls": base.walls,
        "loss_curve": np.asarray(log["loss"], dtype=np.float64),
        "observation": np.str_(settings.observation),
    }
    return {"metrics": metrics, "tables": tables, "log": log, "env": env}


def format_table(metrics: dict[str, Any]) -> str:
    c = metrics["config"]
    K = metrics["n_goals"]
    return "\n".join(
        [
            f"{c['impl']} critic ({c['parametrisation']}, {c['loss']}) on {c['layout']} "
            f"({metrics['n_states']} states), gamma = {c['gamma']}, slip = {c['slip']}, "
            f"{c['n_trajectories']} x {c['length']} transitions, batch {c['batch_size']}, seed {c['seed']}",
            f"  compared on {K} sampled goals (crl_compare.large_map): the (S, A, {K}) columns of f and log R",
            f"  weighted Pearson  (learned f vs exact log R)   {metrics['pearson']:.4f}",
            f"  weighted Spearman (learned f vs exact log R)   {metrics['spearman']:.4f}",
            f"  expected loss on those columns: learned {metrics['loss_learned']:.5f}, Bayes-optimal "
            f"{metrics['loss_bayes_optimal']:.5f}, excess {100 * metrics['excess_loss']:.2f}%",
            f"  goal reached within {c['horizon']} steps (start != goal, the {K} goals):",
            f"      greedy on learned f   {100 * metrics['reach_rate_learned']:6.2f}%",
            f"      greedy on exact R     {100 * metrics['reach_rate_exact_ratio']:6.2f}%",
            f"      optimal policy        {100 * metrics['reach_rate_optimal']:6.2f}%",
            f"  seconds: training {metrics['train_seconds']:.1f}, exact side and metrics "
            f"{metrics['exact_and_metrics_seconds']:.1f}, total {metrics['total_seconds']:.1f}",
        ]
    )


def write_outputs(result: dict[str, Any], settings: Any) -> list[Path]:
    """``metrics.json`` (atomically), ``tables.npz``, ``comparison.png`` and with ``settings.html`` ``explorer.html``
    in ``settings.out``. The tables are not
    compressed: zlib took 9 s for the three ``(S, A, 100)`` float64 columns of ``large_maze`` (40 MB each)."""
    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "metrics.json.tmp"
    tmp.write_text(json.dumps(result["metrics"], indent=2) + "\n")
    tmp.replace(out / "metrics.json")
    np.savez(out / "tables.npz", **result["tables"])
    comparison_figure(result, out / "comparison.png", goal=settings.goal)
    written = [out / "metrics.json", out / "tables.npz", out / "comparison.png"]
    if settings.html:
        written.append(Path(write_explorer(out / "tables.npz", out / "metrics.json", out / "explorer.html")))
    return written


def _goal_map(env: Any, values: np.ndarray) -> np.ndarray:
    """Per-state values ``(S,)`` on the ``(H, W)`` grid, NaN on walls."""
    grid = np.full(env.walls.shape, np.nan)
    grid[env.cells[:, 0], env.cells[:, 1]] = values
    return grid


def comparison_figure(result: dict[str, Any], path: Path, goal: int | None = None) -> None:
    """Four panels: learned against exact over the sampled columns (a weighted sample of entries), the exact and the
    learned ``max_a`` over actions of one sampled goal's column on the map, and the training loss.

    ``goal``: the goal shown, if it is one of the sampled goals; otherwise the sampled goal nearest the last state."""
    tables, metrics, env = result["tables"], result["metrics"], result["env"].unwrapped
    goals, log_R, logits = tables["goals"], tables["log_ratio"], tables["logits"]
    fig, axes = plt.subplots(1, 4, figsize=(22, 5.5))
    # Scatter: entries drawn with probability proportional to their weight p_sa m[g] (what the Pearson weighs).
    weights = tables["p_sa"][:, :, None] * tables["m"][goals][None, None, :]
    flat_w = weights.ravel() / weights.sum()
    draw = np.random.default_rng(0).choice(flat_w.size, size=min(20_000, flat_w.size), p=flat_w)
    x, y = log_R.ravel()[draw], logits.ravel()[draw]
    keep = np.isfinite(x)
    x, y = x[keep], y[keep]
    axes[0].hexbin(x, y, gridsize=60, bins="log", cmap="Blues", mincnt=1)
    lo, hi = min(x.min(), y.min()), max(x.max(), y.max())
    axes[0].plot([lo, hi], [lo, hi], "k--", linewidth=1, label="identity")
    axes[0].set_xlabel(r"exact $\log R(s, a, g)$")
    axes[0].set_ylabel(r"learned $f(s, a, g)$")
    axes[0].set_title(
        f"{len(goals)} sampled goals: {len(x)} entries drawn by weight $p(s,a)\\,m(g)$\n"
        f"weighted Pearson {metrics['pearson']:.3f}, excess loss {100 * metrics['excess_loss']:.1f}%"
    )
    axes[0].legend(loc="upper left")
    g = int(goal) if goal is not None and int(goal) in set(goals.tolist()) else int(goals[-1])
    j = int(np.searchsorted(goals, g))
    exact_best = log_R[:, :, j].max(axis=1)
    learned_best = logits[:, :, j].max(axis=1)
    finite = np.isfinite(exact_best)
    low = min(exact_best[finite].min(), learned_best.min())
    high = max(exact_best[finite].max(), learned_best.max())
    row, col = env.cells[g]
    for ax, values, name in (
        (axes[1], np.where(finite, exact_best, np.nan), r"exact $\max_a \log R(s, a, g)$"),
        (axes[2], learned_best, r"learned $\max_a f(s, a, g)$"),
    ):
        image = ax.imshow(_goal_map(env, values), vmin=low, vmax=high, cmap="viridis", interpolation="nearest")
        ax.plot(col, row, marker="*", color="red", markersize=12)
        ax.set_title(f"{name}\ngoal {g} at {(int(row), int(col))} (red star)")
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(image, ax=ax, fraction=0.046, pad=0.04)
    curve = tables["loss_curve"]
    axes[3].plot(np.arange(len(curve)), curve, color="0.6", linewidth=0.6, label="batch loss")
    axes[3].set_xlabel("training step")
    axes[3].set_ylabel("loss")
    axes[3].set_title(
        f"training; greedy reach within {metrics['config']['horizon']} steps:\nlearned "
        f"{100 * metrics['reach_rate_learned']:.1f}%, exact ratio {100 * metrics['reach_rate_exact_ratio']:.1f}%, "
        f"optimal {100 * metrics['reach_rate_optimal']:.1f}%"
    )
    axes[3].legend()
    fig.subplots_adjust(left=0.04, right=0.98, bottom=0.1, top=0.85, wspace=0.3)
    fig.savefig(path, dpi=90)
    plt.close(fig)
