"""What limits the learned critic's greedy reach (issue 21: about 94% on the default run, where greedy on the exact
ratio reaches 100%; the goal was 97%).

    python benchmarks/reach_limit.py                 # seeds 0 1 2, writes results/reach_limit.json (about 2 minutes)
    python benchmarks/reach_limit.py --seeds 0

For each seed, the default ``crl-compare`` run (``crl_compare.cli.run``: four_rooms, no slip, gamma 0.9, 30 000 x 100
uniform transitions, the reference critic) and, beside it, on the same data:

* *count*: the ratio a table of counts gives, with no network at all. Every transition ``t`` of every trajectory
  puts weight on the later states ``s_{t+k}`` with the sampler's law: ``(1 - gamma) gamma^(k-1)`` renormalised over
  the offsets the trajectory still has (offsets past its end are redrawn, ``CONVENTIONS.md``). The weights summed per
  ``(s, a)`` and normalised are the empirical occupancy ``M_hat``; greedy on ``M_hat`` is greedy on its ratio (the
  marginal does not depend on the action). Also on 3x and 10x the data, to see whether reach grows with the data;
* *decisions*: the share of ``(s, g)`` where the critic's greedy action is not an exact-ratio greedy action (ties
  within the course's tolerance allowed), and the same share among the pairs the trajectories seldom link: at most
  ``RARE`` positive weight per action summed over the data;
* *the margin it needs*: the exact ``log R`` gap between the best action and the next (its distribution), and the
  reach of ``log R`` plus independent Gaussian noise of standard deviation ``sigma`` per entry, against the learned
  critic's own error ``f - log R`` with each ``(s, g)``'s mean over actions taken out (which greedy cannot see).

Deterministic: the data, the training (one torch thread) and the noise are seeded.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

import gridworlds
from crl_compare import cli
from gridworlds import exact

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "reach_limit.json"
#: Pairs ``(s, g)`` whose best-linked action carries at most this much positive weight in the data are "rare".
RARE = 5.0
SIGMAS = (0.02, 0.05, 0.1, 0.15, 0.2, 0.3)


def count_occupancy(dataset, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """``(M_hat (S, A, S), weight (S, A, S))``: the sampler's positive-pair law summed over the data, normalised per
    ``(s, a)`` (rows with no data: uniform), and the unnormalised weights."""
    S, A = dataset.n_states, dataset.n_actions
    states, actions = dataset.states, dataset.actions  # (n, T + 1), (n, T)
    n, T = actions.shape
    w = (1 - gamma) * gamma ** np.arange(T)  # offset k = 1..T has weight w[k - 1]
    Z = np.cumsum(w)[::-1]  # Z[t] = sum of w over the T - t offsets left after t
    pair = states[:, :-1] * A + actions  # (n, T)
    weight = np.zeros(S * A * S)
    for k in range(1, T + 1):  # over offsets, each a vectorised bincount over every transition that has one
        index = pair[:, : T - k + 1] * S + states[:, k:]
        weight += np.bincount(index.ravel(), weights=np.broadcast_to(w[k - 1] / Z[: T - k + 1], index.shape).ravel(),
                              minlength=S * A * S)  # fmt: skip
    weight = weight.reshape(S, A, S)
    rows = weight.sum(axis=2, keepdims=True)
    return np.where(rows > 0, weight / np.where(rows > 0, rows, 1), 1.0 / S), weight


def wrong_decisions(values: np.ndarray, log_R: np.ndarray) -> np.ndarray:
    """``(S, G)`` bool: the greedy action of ``values`` is not within the tie tolerance of the best exact ``log R``."""
    chosen = exact.greedy_actions(values)
    best = log_R.max(axis=1)
    picked = np.take_along_axis(log_R, chosen[:, None, :], axis=1)[:, 0, :]
    return picked < best - exact.TIE_TOLERANCE


def one_seed(seed: int) -> dict:
    settings = cli.CompareSettings(quiet=True, impl="solutions")
    config = dataclasses.replace(cli.default_config(settings), seed=seed)
    start = time.perf_counter()
    result = cli.run(settings, config)
    seconds = time.perf_counter() - start
    env, pi, dataset = cli.collect(settings, config)  # the same data again (seeded)
    tables = result["tables"]
    f, log_R, P = tables["logits"], tables["log_ratio"], tables["P"]
    S = env.n_states
    off = ~np.eye(S, dtype=bool)
    horizon = settings.horizon

    M_hat, weight = count_occupancy(dataset, config.gamma)
    counts = {"1x": exact.reach_rate(P, exact.greedy_actions(M_hat), horizon)}
    for factor in (3, 10):
        more = gridworlds.collect_trajectories(env, pi, factor * settings.n_trajectories, settings.length, seed)
        M_more = count_occupancy(more, config.gamma)[0]
        counts[f"{factor}x"] = exact.reach_rate(P, exact.greedy_actions(M_more), horizon)

    wrong = wrong_decisions(f, log_R)
    rare = weight.max(axis=1) <= RARE  # (S, G)
    sorted_log_R = np.sort(log_R, axis=1)
    gap = (sorted_log_R[:, -1] - sorted_log_R[:, -2])[off]
    error = f - log_R
    error = (error - error.mean(axis=1, keepdims=True))[np.broadcast_to(off[:, None, :], error.shape)]
    rng = np.random.default_rng(seed)
    noisy = {str(s): exact.reach_rate(P, exact.greedy_actions(log_R + s * rng.standard_normal(log_R.shape)), horizon)
             for s in SIGMAS}  # fmt: skip
    return {
        "seed": seed,
        "run_seconds": round(seconds, 1),
        "reach_learned": result["metrics"]["reach_rate_learned"],
        "reach_exact_ratio": result["metrics"]["reach_rate_exact_ratio"],
        "reach_count_ratio": counts,
        "wrong_decision_share": float(wrong[off].mean()),
        "rare_pair_share": float(rare[off].mean()),
        "wrong_decision_share_rare_pairs": float(wrong[off & rare].mean()) if (off & rare).any() else None,
        "wrong_decision_share_other_pairs": float(wrong[off & ~rare].mean()),
        "exact_gap_quantiles": {q: float(np.quantile(gap, float(q))) for q in ("0.05", "0.25", "0.5")},
        "learned_error_std_within_s_g": float(error.std()),
        "reach_of_log_R_plus_noise": noisy,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for seed in args.seeds:
        rows.append(one_seed(seed))
        print(json.dumps(rows[-1]), flush=True)
    report = {"benchmark": "benchmarks/reach_limit.py", "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
              "rare_weight": RARE, "rows": rows}  # fmt: skip
    args.out.write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main()
