"""Q7 benchmark: the default ``crl-compare --method td`` run on four_rooms and the three exact checks of the tests.

* ``default``: four_rooms, gamma 0.9, 30 000 uniform trajectories of 100 steps (the comparison's data), the TD critic
  with greedy next actions and ``scaffolding.config.TDConfig()`` (free table, Polyak 0.01, Adam 0.01 decayed linearly to
  0, batch 1024, 3000 steps), seeds 0-2, against the exact optimal ratio ``log(Q* / q)``; the Monte Carlo table on
  the same data beside it. Targets: weighted Pearson >= 0.95, greedy reach >= 98% within 100 steps, <= 60 s.
* ``no_decay``: the same with a constant learning rate (the drift of lecture_notes/06_td.md, Sec. 6.7).
* the graded checks' problems (tests/questions/test_q7_td.py) with the reference solution, plus the Monte Carlo
  estimators on the same data: off-policy evaluation, optimal control, stitching.

Run: ``OMP_NUM_THREADS=1 python benchmarks/td_compare.py`` (writes results/td_compare.json; a few minutes).
"""

from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path

import numpy as np
import torch

import gridworlds
import solutions.td as td_solution
from crl_compare import td as compare
from gridworlds import exact
from gridworlds.metrics import weighted_pearson
from scaffolding import td as engine
from scaffolding.config import TDConfig

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results"


def _tests():
    spec = importlib.util.spec_from_file_location("test_q7_td", ROOT / "tests" / "questions" / "test_q7_td.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def default_runs(seeds=(0, 1, 2)) -> list[dict]:
    env = gridworlds.make("four_rooms")
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    rows = []
    for seed, decay in [(s, True) for s in seeds] + [(0, False)]:
        t0 = time.perf_counter()
        d = gridworlds.collect_trajectories(env, pi, 30_000, 100, seed)
        config = TDConfig(seed=seed, decay=decay)
        res = compare.compare_td(d, env.unwrapped.P, 0.9, pi, td_module=td_solution, config=config, with_mc=decay)
        m = {k: v for k, v in res["metrics"].items() if isinstance(v, (int, float, str))}
        m.update(seed=seed, decay=decay, wall_seconds=time.perf_counter() - t0)
        rows.append(m)
        print(json.dumps(m), flush=True)
    return rows


def checks() -> dict:
    V = _tests()
    cfg = TDConfig(**V.FAST)
    out: dict = {}
    # off-policy evaluation
    env, P, pi_data, d = V.open_problem()
    pi_t = V.directed_policy(env.n_states, env.n_actions)
    f, _ = engine.train_td(d, V.GAMMA, module=td_solution, target=pi_t, config=cfg)
    q, p_sa = engine.goal_distribution(d), engine.sa_distribution(d)
    w = p_sa[:, :, None] * q[None, None, :]
    want = exact.target_log_ratio(P, exact.target_policy_table(pi_t, P, V.GAMMA, pi_data), q, V.GAMMA)
    data_ratio = exact.target_log_ratio(P, exact.target_policy_table("data", P, V.GAMMA, pi_data), q, V.GAMMA)
    mc = compare.train_mc(d, V.GAMMA, TDConfig(**{**V.FAST, "batch_size": 256}))
    # The MC table estimates log(M / m) with m the future marginal; compare it after removing its per-goal offset
    # by Pearson only (the offset log(m / q) is a function of g).
    out["ope"] = {
        "td_pearson_target": weighted_pearson(f, want, w),
        "td_pearson_data": weighted_pearson(f, data_ratio, w),
        "td_error_target": V.weighted_error(f, want, w),
        "td_error_data": V.weighted_error(f, data_ratio, w),
        "mc_pearson_target": weighted_pearson(mc, want, w),
        "mc_pearson_data": weighted_pearson(mc, data_ratio, w),
    }
    # optimal control
    env, P, pi_data, d = V.open_problem(1)
    f, _ = engine.train_td(d, V.GAMMA, module=td_solution, target="greedy", config=cfg)
    q, p_sa = engine.goal_distribution(d), engine.sa_distribution(d)
    w = p_sa[:, :, None] * q[None, None, :]
    want = np.log(exact.optimal_goal_q(P, V.GAMMA)) - np.log(q)[None, None, :]
    mc = compare.train_mc(d, V.GAMMA, TDConfig(**{**V.FAST, "batch_size": 256}))
    out["control"] = {
        "td_pearson": weighted_pearson(f, want, w),
        "td_error": V.weighted_error(f, want, w),
        "td_reach": exact.reach_rate(P, exact.greedy_actions(f), 6),
        "mc_pearson": weighted_pearson(mc, want, w),
        "mc_reach": exact.reach_rate(P, exact.greedy_actions(mc), 6),
        "optimal_reach": exact.reach_rate(P, exact.optimal_goal_policy(P, V.GAMMA), 6),
    }
    # stitching
    env, P, d, cross = V.cross_problem()
    f, _ = engine.train_td(d, V.GAMMA, module=td_solution, target="greedy", config=cfg)
    mc = compare.train_mc(d, V.GAMMA, TDConfig(**{**V.FAST, "batch_size": 256}))
    with np.errstate(divide="ignore"):
        counts = np.log(engine.count_occupancy(d, V.GAMMA))

    def cross_reach(table: np.ndarray) -> float:
        return float(exact.reach_probability(P, exact.greedy_actions(table), 8)[cross].mean())

    out["stitching"] = {
        "td_cross_reach": cross_reach(f),
        "mc_table_cross_reach": cross_reach(mc),
        "mc_counts_cross_reach": cross_reach(counts),
        "optimal_cross_reach": cross_reach(np.log(exact.optimal_goal_q(P, V.GAMMA))),
    }
    print(json.dumps(out, indent=1), flush=True)
    return out


def main() -> None:
    torch.set_num_threads(1)
    result = {"checks": checks(), "default": default_runs()}
    OUT.mkdir(exist_ok=True)
    (OUT / "td_compare.json").write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
