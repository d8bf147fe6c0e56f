"""Q7 benchmark: transitions needed to estimate the data policy's occupancy to a fixed accuracy, four estimators.

Estimators (all on the same uniform-policy data, all estimating the data policy's ``M``):

* ``mc_contrastive``: a free ``(S, A, S)`` logit table trained with binary NCE on Monte Carlo future pairs
  (``crl_compare.td.train_mc``); ``M_hat ~ exp(f) m_hat`` with ``m_hat`` the sampler's future marginal, rows normalised;
* ``td_contrastive``: the C-learning TD loss on the same table with the data's next action (SARSA, so the fixed point
  is the data policy's ratio, ``scaffolding.td.train_td``); ``M_hat ~ exp(f) q``, rows normalised;
* ``sr_td``: the tabular successor representation by TD (``scaffolding.td.sr_by_td``);
* ``mc_counts``: the count-based Monte Carlo estimate (``scaffolding.td.count_occupancy``).

Error: the mean over all ``(s, a)`` of the total-variation distance ``0.5 sum_x |M_hat[s, a, x] - M[s, a, x]|``
to the exact ``M`` (``gridworlds.exact``). Every trained estimator gets the same optimisation budget whatever the data
size (``STEPS`` batches of ``BATCH``; ``MC_BATCH`` anchors for the MC table, whose ``B^2`` logits cost the most), so
the curves measure data, not compute. Transitions needed for an error
``EPS``: log-log interpolation between the two grid sizes that bracket the first crossing (``inf``: not reached on
the grid). Three seeds (data and training), four_rooms and the 5 x 5 open grid, gamma 0.9.

Run: ``OMP_NUM_THREADS=1 python benchmarks/td_sample_efficiency.py`` (writes ``results/td_sample_efficiency.json``
and ``.md``; about 15 minutes on one quiet core).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

import gridworlds
import solutions.td as td_solution
from crl_compare import td as compare
from gridworlds import exact
from scaffolding import td as engine
from scaffolding.config import TDConfig

GAMMA = 0.9
LENGTH = 100
TRAJECTORIES = (10, 30, 100, 300, 1000, 3000, 10000)  # x 100 steps: 1e3 ... 1e6 transitions
SEEDS = (0, 1, 2)
STEPS, BATCH = 3000, 512
MC_BATCH = 256  # the MC table's (B, B) logit matrix costs B^2: 256 positives and 65 280 negatives a step
EPS = (0.2, 0.1, 0.05)
LAYOUTS = {"four_rooms": {}, "open5": {"size": 5}}
METHODS = ("mc_contrastive", "td_contrastive", "sr_td", "mc_counts")
OUT = Path(__file__).parent / "results"


def _normalise(M: np.ndarray) -> np.ndarray:
    return M / M.sum(axis=-1, keepdims=True)


def future_marginal(dataset: gridworlds.Dataset, n: int = 200_000, seed: int = 0) -> np.ndarray:
    """The law of the futures ``train_mc``'s sampler draws (the negatives of the MC critic), by sampling it."""
    rng = np.random.default_rng(seed)
    n_traj, T = dataset.actions.shape
    delta = np.minimum(rng.geometric(1.0 - GAMMA, size=n), T)
    i = rng.integers(n_traj, size=n)
    t = (rng.random(n) * (T - delta + 1)).astype(np.int64)
    return np.bincount(dataset.states[i, t + delta], minlength=dataset.n_states) / n


def estimate(method: str, dataset: gridworlds.Dataset, seed: int) -> np.ndarray:
    if method == "mc_counts":
        return engine.count_occupancy(dataset, GAMMA)
    if method == "sr_td":
        return engine.sr_by_td(dataset, GAMMA, module=td_solution, n_steps=STEPS, batch_size=BATCH, lr=0.5, seed=seed)
    if method == "td_contrastive":
        # Bootstrapping needs many target refreshes: a faster target (tau 0.1) and rate, and 8 random goals per
        # transition (four_rooms, 1e5 transitions: mean TV 0.51 with the crl-compare defaults, 0.06 with these).
        td_config = TDConfig(n_steps=STEPS, batch_size=BATCH, lr=0.05, tau=0.1, goals_per_transition=8, seed=seed)
        f, _ = engine.train_td(dataset, GAMMA, module=td_solution, target="data", config=td_config)
        return _normalise(np.exp(f) * engine.goal_distribution(dataset)[None, None, :])
    f = compare.train_mc(dataset, GAMMA, TDConfig(n_steps=STEPS, batch_size=MC_BATCH, seed=seed))
    return _normalise(np.exp(f) * future_marginal(dataset, seed=seed)[None, None, :])


def tv_error(M_hat: np.ndarray, M: np.ndarray) -> float:
    return float(0.5 * np.abs(M_hat - M).sum(axis=-1).mean())


def needed(sizes: np.ndarray, errors: np.ndarray, eps: float) -> float:
    """Transitions at which the error first falls to ``eps`` (log-log interpolation); ``inf`` if never."""
    below = np.nonzero(errors <= eps)[0]
    if not below.size:
        return float("inf")
    k = below[0]
    if k == 0:
        return -float(sizes[0])  # already below at the smallest size: "<= sizes[0]"
    x0, x1, y0, y1 = np.log(sizes[k - 1]), np.log(sizes[k]), np.log(errors[k - 1]), np.log(errors[k])
    return float(np.exp(x0 + (np.log(eps) - y0) * (x1 - x0) / (y1 - y0)))


def main() -> None:
    torch.set_num_threads(1)
    results: dict = {"gamma": GAMMA, "length": LENGTH, "steps": STEPS, "batch": BATCH, "eps": EPS, "runs": []}
    for layout, options in LAYOUTS.items():
        env = gridworlds.make(layout.rstrip("5") if layout == "open5" else layout, **options)
        S, A = env.n_states, env.n_actions
        pi = gridworlds.uniform_policy(S, A)
        M = exact.discounted_occupancy(env.unwrapped.P, pi, GAMMA)
        for seed in SEEDS:
            for n_traj in TRAJECTORIES:
                d = gridworlds.collect_trajectories(env, pi, n_traj, LENGTH, seed=1000 * seed + n_traj)
                for method in METHODS:
                    t0 = time.perf_counter()
                    err = tv_error(estimate(method, d, seed), M)
                    row = {
                        "layout": layout,
                        "seed": seed,
                        "transitions": n_traj * LENGTH,
                        "method": method,
                        "error": err,
                        "seconds": time.perf_counter() - t0,
                    }
                    results["runs"].append(row)
                    print(json.dumps(row), flush=True)
    OUT.mkdir(exist_ok=True)
    (OUT / "td_sample_efficiency.json").write_text(json.dumps(results, indent=1) + "\n")
    (OUT / "td_sample_efficiency.md").write_text(table(results) + "\n")
    print(table(results))


def _fmt(x: float) -> str:
    if not np.isfinite(x):
        return "> 1e6"
    return f"<= {-x:.0f}" if x < 0 else f"{x:.3g}"


def ratios(results: dict, eps: float, layout: str) -> dict[str, float]:
    """Median over seeds of (transitions needed by each method) / (transitions needed by td_contrastive)."""
    out = {}
    for method in METHODS:
        per_seed = []
        for seed in SEEDS:
            rows = {}
            for m in (method, "td_contrastive"):
                rs = sorted(
                    (r for r in results["runs"] if r["layout"] == layout and r["method"] == m and r["seed"] == seed),
                    key=lambda r: r["transitions"],
                )
                rows[m] = needed(
                    np.array([r["transitions"] for r in rs], float), np.array([r["error"] for r in rs]), eps
                )
            per_seed.append(abs(rows[method]) / abs(rows["td_contrastive"]))
        out[method] = float(np.median(per_seed))
    return out


def table(results: dict) -> str:
    runs = results["runs"]
    at_1e6 = []
    for layout in LAYOUTS:
        errs = []
        for m in METHODS:
            values = [r["error"] for r in runs if (r["layout"], r["method"], r["transitions"]) == (layout, m, 10**6)]
            errs.append(f"{m} {np.median(values):.3f}")
        at_1e6.append(f"{layout}: " + ", ".join(errs))
    lines = ["Mean TV error at 1e6 transitions (median of 3 seeds): " + "; ".join(at_1e6), ""]
    for eps in EPS:
        lines += [
            f"Transitions needed for a mean TV error <= {eps} (median of 3 seeds; min-max):",
            "",
            "| layout | " + " | ".join(METHODS) + " |",
            "| --- |" + " ---: |" * len(METHODS),
        ]
        for layout in LAYOUTS:
            cells = []
            for method in METHODS:
                per_seed = []
                for seed in SEEDS:
                    rows = sorted(
                        (r for r in runs if r["layout"] == layout and r["method"] == method and r["seed"] == seed),
                        key=lambda r: r["transitions"],
                    )
                    sizes = np.array([r["transitions"] for r in rows], dtype=float)
                    per_seed.append(needed(sizes, np.array([r["error"] for r in rows]), eps))
                v = np.sort(per_seed)
                cells.append(f"{_fmt(v[1])} ({_fmt(v[0])} to {_fmt(v[2])})")
            lines.append(f"| {layout} | " + " | ".join(cells) + " |")
        for layout in LAYOUTS:
            r = ratios(results, eps, layout)
            lines.append(f"\nneeded / td_contrastive's, {layout}: " + ", ".join(f"{m} {v:.2g}x" for m, v in r.items()))
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--table":
        print(table(json.loads((OUT / "td_sample_efficiency.json").read_text())))
    else:
        main()
