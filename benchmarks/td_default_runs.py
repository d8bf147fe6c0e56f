"""Q7 benchmark: the default ``crl-compare --method td`` run (``scaffolding.config.TDConfig()``, 12 000 steps) on
four_rooms, gamma 0.9, 30 000 uniform trajectories of 100 steps, one seed per invocation (each about a minute of CPU
with the Monte Carlo table beside it), against the exact optimal ratio ``log(Q* / q)``.

The numbers of lecture_notes/06_td.md, Sec. 6.8 (Pearson, mean absolute error, reach, seconds) come from here.

Run: ``OMP_NUM_THREADS=1 python benchmarks/td_default_runs.py --seed 0`` (and 1, 2); each merges its record into
``benchmarks/results/td_default_runs.json`` with the wall and CPU seconds (after the imports) and the machine's load
average at the start and the end (the course machine: 2 cores shared with other jobs, no GPU, one torch thread, so
the wall seconds are upper bounds). ``benchmarks/td_main_job.py`` times the whole ``crl-compare --method td``
command, an old commit against this tree.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

import gridworlds  # noqa: E402
from crl_compare.td import compare_td  # noqa: E402
from scaffolding.config import TDConfig  # noqa: E402
from solutions import td as td_solution  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "td_default_runs.json"


def run(seed: int) -> dict:
    torch.set_num_threads(1)
    load_start = os.getloadavg()[0]
    t0, cpu0 = time.perf_counter(), time.process_time()
    env = gridworlds.make("four_rooms")
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    data = gridworlds.collect_trajectories(env, pi, 30_000, 100, seed)
    config = TDConfig(seed=seed)
    res = compare_td(data, env.unwrapped.P, 0.9, pi, td_module=td_solution, config=config)
    metrics = {k: v for k, v in res["metrics"].items() if isinstance(v, (int, float, str))}
    tables = res["tables"]
    covered = (tables["p_sa"][:, :, None] * tables["goal_distribution"][None, None, :] > 0) & np.isfinite(
        tables["log_ratio"]
    )
    # the sup-norm logit error over the trained entries (the epsilon' of the notes' Sec. 3.1 bound)
    metrics["max_abs_error"] = float(np.abs(tables["logits"] - tables["log_ratio"])[covered].max())
    metrics.update(
        seed=seed,
        n_steps=config.n_steps,
        wall_seconds=time.perf_counter() - t0,
        cpu_seconds=time.process_time() - cpu0,
        load_average=[load_start, os.getloadavg()[0]],
        machine="2 cores (shared), 24 GiB, no GPU, Python 3.11, one torch thread",
    )
    return metrics


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    metrics = run(args.seed)
    print(json.dumps(metrics), flush=True)
    old = json.loads(OUT.read_text()) if OUT.exists() else {}
    old[f"seed{args.seed}"] = metrics
    OUT.write_text(json.dumps(old, indent=1) + "\n")


if __name__ == "__main__":
    main()
