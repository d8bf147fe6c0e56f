"""Q7 benchmark: the TD critic on four_rooms with and without the learning-rate decay, for longer training and for
less data (lecture_notes/06_td.md, Sec. 6.7). Greedy target, gamma 0.9, uniform data, ``TDConfig`` defaults otherwise.

Run: ``OMP_NUM_THREADS=1 python benchmarks/td_drift.py`` (writes results/td_drift.json; about 3 minutes).
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

import gridworlds
from crl_compare import td as engine
from scaffolding.config import TDConfig
from solutions import td as td_solution


def main() -> None:
    torch.set_num_threads(1)
    env = gridworlds.make("four_rooms")
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    rows = []
    for n_traj in (3000, 30_000):
        d = gridworlds.collect_trajectories(env, pi, n_traj, 100, 0)
        for steps in (3000, 12_000):
            for decay in (True, False):
                config = TDConfig(n_steps=steps, decay=decay)
                m = engine.compare_td(d, env.unwrapped.P, 0.9, pi, td_module=td_solution, config=config, with_mc=False)[
                    "metrics"
                ]
                row = {
                    "trajectories": n_traj,
                    "steps": steps,
                    "decay": decay,
                    "pearson": m["pearson"],
                    "reach": m["reach_rate_learned"],
                    "train_seconds": m["train_seconds"],
                }
                rows.append(row)
                print(json.dumps(row), flush=True)
    out = Path(__file__).parent / "results" / "td_drift.json"
    out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
