"""Q7 benchmark: *why* a constant-rate TD critic with greedy next actions drifts (lecture_notes/06_td.md, Sec. 6.7).

The drift benchmark (``td_drift.py``) shows that the greedy-target table drifts after 3000 steps at a constant
Adam rate and does not with the decay. This script measures the candidate mechanisms on the same problem
(four_rooms, slip 0, gamma 0.9, 3000 uniform trajectories of 100 steps, ``TDConfig`` defaults but a constant rate,
12 000 steps, seed 0), one run per invocation so that each stays under about a minute of CPU:

* ``--run greedy``: greedy ``a'`` from the Polyak target (the drifting run);
* ``--run optimal``: ``a'`` drawn from the *exact* optimal goal-conditioned policy (a fixed table, ties to the lowest
  index): the same fixed point ``log(Q* / q)`` as ``greedy``, the same bootstrap noise, but no max over noisy logits;
* ``--run uniform``: ``a'`` from the uniform policy (fixed): the fixed point is the uniform policy's ``log(M / q)``;
* ``--run greedy_decay``: ``greedy`` with the default linear decay (the cure).

Every 1000 steps it records, with the weights ``p_sa(s, a) q(g)`` of the comparison:

* ``pearson``, ``mean_abs_error`` and ``mean_error`` (signed) of the trained table against the run's own exact
  ``log(M^{pi_g} / q)``, ``target_error_p99`` (99th percentile of the target table's absolute error), ``reach``
  (greedy reach rate within 100 steps) and ``suboptimal_share`` (the share of ``(s, g)`` whose greedy action is not
  optimal in the exact ``Q*``);
* ``jitter_median`` / ``jitter_p99``: the noise the bootstrap reads. Per entry, the standard deviation of the Polyak
  target table over the last 1000 steps (20 snapshots, 50 steps apart), after removing each entry's linear trend
  over the window (the drift itself), weighted median and 99th percentile; ``trained_jitter_*`` the same for the
  trained table (the one whose greedy actions are rolled out);
* ``max_gap``: the maximisation bias in the bootstrap, ``E[max_a' f_T(s', a', g) - f_T(s', a*(s', g), g)]`` (nats,
  weights ``p(s') q(g)``, ``a*`` the exact optimal action), i.e. how far the greedy read-out sits above the value of the
  action it should pick. Reading ``e^{f}`` this inflates the bootstrap by about ``e^{max_gap}``; the recursion stops
  contracting once that reaches ``1 / gamma`` (``log(1 / 0.9) = 0.105`` nats);
  ``max_gap_tied`` the same over the entries whose best action is tied in ``Q*``;
* ``ties``: from the exact ``Q*`` only, the share of bootstrap entries ``(s', g)`` whose best action is tied (within
  ``1e-9`` relative) with k - 1 others, k = 1..5.

Run: ``OMP_NUM_THREADS=1 python benchmarks/td_drift_mechanism.py --run greedy`` (and optimal, uniform,
greedy_decay); each merges its record into ``benchmarks/results/td_drift_mechanism.json``. Measured on the course
machine (2 cores shared with other jobs, no GPU, one torch thread).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

import gridworlds  # noqa: E402
from gridworlds import exact  # noqa: E402
from gridworlds.metrics import weighted_pearson  # noqa: E402
from scaffolding import td as given  # noqa: E402
from scaffolding.config import TDConfig  # noqa: E402
from solutions import td as td_solution  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "td_drift_mechanism.json"
RUNS = ("greedy", "optimal", "uniform", "greedy_decay")
GAMMA, N_TRAJ, LENGTH, N_STEPS, WINDOW, EVERY = 0.9, 3000, 100, 12_000, 1000, 50


def _weighted_quantile(x: np.ndarray, w: np.ndarray, q: float) -> float:
    order = np.argsort(x)
    cw = np.cumsum(w[order])
    return float(x[order][np.searchsorted(cw, q * cw[-1])])


def _detrended_std(stack: np.ndarray) -> np.ndarray:
    """Per entry, the standard deviation over snapshots ``(n, ...)`` after removing the entry's linear trend."""
    t = np.arange(len(stack), dtype=float).reshape(-1, *([1] * (stack.ndim - 1)))
    t -= t.mean()
    centred = stack - stack.mean(axis=0)
    slope = (t * centred).sum(axis=0) / (t**2).sum()
    return (centred - slope * t).std(axis=0).ravel()


def tie_shares(Q: np.ndarray) -> list[float]:
    """Share of ``(s', g)`` whose best action ties with ``k - 1`` others (k = 1..A), from the exact ``Q*`` only."""
    best = Q.max(axis=1, keepdims=True)
    k = (Q >= best * (1 - 1e-9)).sum(axis=1)  # (S, G)
    return [float(np.mean(k == j)) for j in range(1, Q.shape[1] + 1)]


def run(name: str, seed: int = 0, n_steps: int = N_STEPS) -> dict:
    torch.set_num_threads(1)
    env = gridworlds.make("four_rooms")
    P = env.unwrapped.P
    S, A = env.n_states, env.n_actions
    data = gridworlds.collect_trajectories(env, gridworlds.uniform_policy(S, A), N_TRAJ, LENGTH, seed)
    tr = given.transitions(data)
    q, p_sa = given.goal_distribution(data), given.sa_distribution(data)
    weights = p_sa[:, :, None] * q[None, None, :]
    Q_star = exact.optimal_goal_q(P, GAMMA)
    a_star = exact.optimal_goal_policy(P, GAMMA)  # (S, G)
    if name in ("greedy", "greedy_decay"):
        target, truth = "greedy", np.log(Q_star) - np.log(q)
    elif name == "optimal":
        target = np.eye(A)[a_star]  # (S, G, A)
        truth = np.log(Q_star) - np.log(q)
    else:
        target = gridworlds.uniform_policy(S, A)
        truth = np.log(exact.discounted_occupancy(P, target, GAMMA)) - np.log(q)
    config = dataclasses.replace(TDConfig(), n_steps=n_steps, decay=(name == "greedy_decay"), seed=seed)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    n = len(tr["s"])
    table = torch.zeros((S, A, S), dtype=torch.float64, requires_grad=True)
    target_table = torch.zeros((S, A, S), dtype=torch.float64)
    opt = torch.optim.Adam([table], lr=config.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: max(0.0, 1.0 - k / n_steps) if config.decay else 1.0)
    p_next = np.bincount(tr["s_next"], minlength=S) / n  # law of s' in the bootstrap
    w_sg = p_next[:, None] * q[None, :]
    tied = (Q_star >= Q_star.max(axis=1, keepdims=True) * (1 - 1e-9)).sum(axis=1) >= 2  # (S', G): k >= 2 ties
    snapshots, trained_snapshots, records = [], [], []
    t0 = time.perf_counter()
    for step in range(1, n_steps + 1):
        i = rng.integers(n, size=config.batch_size)
        g = tr["s_next"][rng.integers(n, size=len(i))]
        a_next = td_solution.next_actions(target_table, tr["s_next"][i], g, tr["a_next"][i], target=target, rng=rng)
        loss = td_solution.td_loss(table, target_table, tr["s"][i], tr["a"][i], tr["s_next"][i], a_next, g, GAMMA)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        with torch.no_grad():
            target_table.mul_(1.0 - config.tau).add_(config.tau * table.detach())
        if step % EVERY == 0:
            snapshots.append(target_table.numpy().copy())
            trained_snapshots.append(table.detach().numpy().copy())
        if step % WINDOW == 0:
            f = table.detach().numpy()
            fT = target_table.numpy()
            jitter = _detrended_std(np.stack(snapshots))
            trained_jitter = _detrended_std(np.stack(trained_snapshots))
            gap = fT.max(axis=1) - np.take_along_axis(fT, a_star[:, None, :], axis=1)[:, 0, :]  # (S', G)
            records.append(
                {
                    "step": step,
                    "pearson": weighted_pearson(f, truth, weights),
                    "mean_abs_error": float((weights * np.abs(f - truth)).sum() / weights.sum()),
                    "mean_error": float((weights * (f - truth)).sum() / weights.sum()),
                    "target_error_p99": _weighted_quantile(np.abs(fT - truth).ravel(), weights.ravel(), 0.99),
                    "suboptimal_share": float(
                        np.mean(
                            np.take_along_axis(Q_star, exact.greedy_actions(f)[:, None, :], 1)[:, 0]
                            < Q_star.max(1) * (1 - 1e-9)
                        )
                    ),
                    "reach": float(
                        exact.reach_probability(P, exact.greedy_actions(f), 100)[~np.eye(S, dtype=bool)].mean()
                    ),
                    "jitter_median": _weighted_quantile(jitter, weights.ravel(), 0.5),
                    "jitter_p99": _weighted_quantile(jitter, weights.ravel(), 0.99),
                    "trained_jitter_median": _weighted_quantile(trained_jitter, weights.ravel(), 0.5),
                    "trained_jitter_p99": _weighted_quantile(trained_jitter, weights.ravel(), 0.99),
                    "max_gap": float((w_sg * gap).sum() / w_sg.sum()),
                    "max_gap_tied": float((w_sg * gap)[tied].sum() / w_sg[tied].sum()),
                }
            )
            snapshots, trained_snapshots = [], []
            print(json.dumps({"run": name, **records[-1]}), flush=True)
    return {
        "run": name,
        "seed": seed,
        "problem": f"four_rooms slip 0, gamma {GAMMA}, {N_TRAJ} x {LENGTH} uniform trajectories, "
        f"TDConfig defaults, constant rate unless decay, {n_steps} steps",
        "ties": tie_shares(Q_star),
        "seconds": time.perf_counter() - t0,
        "machine": "2 cores (shared), no GPU, one torch thread",
        "records": records,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", choices=RUNS, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=N_STEPS, help="fewer for a smoke test (then nothing is written)")
    args = parser.parse_args(argv)
    result = run(args.run, args.seed, args.steps)
    if args.steps != N_STEPS:
        return
    old = json.loads(OUT.read_text()) if OUT.exists() else {}
    old[f"{args.run}/seed{args.seed}"] = result
    OUT.write_text(json.dumps(old, indent=1) + "\n")


if __name__ == "__main__":
    main()
