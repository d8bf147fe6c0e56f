"""The main job, ``crl-compare``'s default run: the code and setting of an old commit against today's, in one run.

    python benchmarks/main_job.py compare --seeds 0 0   # old (33407d2) vs new COMPARE, alternating, per seed
    python benchmarks/main_job.py compare --seeds 0 --key compare_quiet   # the same, kept under another key
    python benchmarks/main_job.py one --key search --config n_steps=1000,lr=0.006 --config ... [--seeds 0 1 2]
    python benchmarks/main_job.py one --key quick --settings n_trajectories=3000 --config n_steps=500
    python benchmarks/main_job.py one --key fast_preset --base l2:fast --settings n_trajectories=2000 --config ""

``one`` runs today's tree with each ``--config`` (changes to its ``COMPARE``, ``name=value,...``; empty: ``COMPARE``
itself; with ``--base p:preset`` changes to ``resolve_config(p, preset)`` instead) and ``--settings`` (changes to
``CompareSettings``), appending the runs to the key ``--key``. The searches,
quick runs and the Pareto front of the results file were made this way; the commands are in its ``commands`` list.

Every run is one child process (``python -c``, one torch thread) doing what ``crl-compare --quiet`` does
(``crl_compare.cli.run``: collect 30 000 x 100 uniform transitions on four_rooms, train, score against the exact
ratio): the *old* runs import the tree of ``--old-commit`` (extracted by ``git archive`` into a temporary directory put
first on ``PYTHONPATH``) with its ``COMPARE``; the *new* runs import this tree with a given ``TrainingConfig`` (or its
``COMPARE``). One run at a time; old and new alternate. Recorded per run: the metrics (Pearson, excess loss, greedy
reach), the seconds the run reports (``train_seconds``, ``total_seconds``: data, training and scoring, without
imports), the child's wall and CPU seconds, and the load average before and after. Results are merged into
``results/main_job.json`` (one key per mode), so the modes can run at different times.

On a machine shared with other jobs wall seconds are upper bounds; the CPU seconds of the child move less.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "main_job.json"

CHILD = r"""
import json, sys, time, dataclasses, resource
t0 = time.perf_counter()
import torch
torch.set_num_threads(1)
from crl_compare import cli
from scaffolding import config as C
spec = json.loads(sys.argv[1])
base = C.COMPARE if spec.get("base") is None else C.resolve_config(*spec["base"])
cfg = base if spec["config"] is None else dataclasses.replace(base, **spec["config"])
cfg = dataclasses.replace(cfg, seed=spec["seed"], n_threads=1)
settings = cli.CompareSettings(quiet=True, **spec.get("settings", {}))
t1 = time.perf_counter()
result = cli.run(settings, cfg)
m = result["metrics"]
keys = ("pearson", "spearman", "excess_loss", "reach_rate_learned", "reach_rate_exact_ratio", "reach_rate_optimal",
        "train_seconds", "total_seconds")
out = {k: m[k] for k in keys}
out["import_seconds"] = t1 - t0
out["config"] = dataclasses.asdict(cfg)
out["module"] = cli.__file__
print("RESULT " + json.dumps(out))
"""


def extract(commit: str, directory: Path) -> Path:
    """The tree of ``commit`` in ``directory`` (``git archive``)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(directory, filter="data")
    return directory


def run_one(
    tree: Path, config: dict | None, seed: int, settings: dict | None = None, label: str = "", base: list | None = None
) -> dict:
    """One child run of ``crl_compare.cli.run`` from ``tree`` (its ``COMPARE``, or ``resolve_config(*base)``, changed
    by ``config``)."""
    spec = {"config": config, "seed": seed, "settings": settings or {}, "base": base}
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    load_before = os.getloadavg()
    wall = time.perf_counter()
    usage = os.times()
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(spec)], cwd=tree, env=env, capture_output=True, text=True
    )
    after = os.times()
    wall = time.perf_counter() - wall
    if proc.returncode != 0:
        raise RuntimeError(f"child failed ({label}): {proc.stderr[-3000:]}")
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")][-1]
    out = json.loads(line[len("RESULT ") :])
    expected = str(tree.resolve())
    if not str(Path(out["module"]).resolve()).startswith(expected):
        raise RuntimeError(f"the child imported {out['module']}, not the tree {expected}")
    out.update(
        label=label,
        seed=seed,
        settings=settings or {},
        changes=config,
        base=base,
        wall_seconds=wall,
        cpu_seconds=(after.children_user - usage.children_user) + (after.children_system - usage.children_system),
        load_before=load_before,
        load_after=os.getloadavg(),
    )
    print(
        f"  {label:>24} seed {seed}: Pearson {out['pearson']:.4f}  excess {100 * out['excess_loss']:.2f}%  "
        f"reach {100 * out['reach_rate_learned']:.2f}%  train {out['train_seconds']:.1f} s  total "
        f"{out['total_seconds']:.1f} s  child wall {wall:.1f} s cpu {out['cpu_seconds']:.1f} s  "
        f"load {load_before[0]:.1f}",
        flush=True,
    )
    return out


def save(key: str, value) -> None:
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    data[key] = value
    data.setdefault("commands", []).append(" ".join(["python", "benchmarks/main_job.py", *sys.argv[1:]]))
    data["machine"] = machine()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(data, indent=2) + "\n")


def machine() -> dict:
    model = "unknown"
    try:
        model = next(
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        pass
    return {
        "nproc": os.cpu_count(),
        "cpu_model": model,
        "written": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "note": "the machine of the last save; each run records its load average: where others' jobs shared the "
        "cores, wall seconds are upper bounds; compare old and new runs that alternate, and their CPU seconds",
    }


def median(values):
    values = sorted(values)
    return values[len(values) // 2]


def summarise(runs: list[dict]) -> dict:
    keys = ("pearson", "excess_loss", "reach_rate_learned", "train_seconds", "total_seconds", "wall_seconds")
    return {k: {"median": median([r[k] for r in runs]), "all": [r[k] for r in runs]} for k in keys + ("cpu_seconds",)}


def pareto(data: dict) -> dict:
    """The runs of the new tree on crl-compare's default data (30 000 x 100), the Pareto front of time (the child's
    CPU seconds: on a quiet machine one thread's wall time is about its CPU time; the wall times of a loaded machine
    are not comparable between runs) against greedy reach, and the best reach within 120 CPU seconds."""
    runs = [r for key, rs in data.items() if key in ("search", "long") for r in rs if not r["settings"]]
    runs += [r for r in data.get("compare", {}).get("runs", {}).get("new", [])]
    points = sorted(
        {(round(r["cpu_seconds"], 1), r["reach_rate_learned"], r["label"], r["seed"]) for r in runs if r["seed"] == 0}
    )
    front = [{"cpu_seconds": seconds, "reach": reach, "setting": label} for seconds, reach, label, _ in _front(points)]
    within = [p for p in points if p[0] <= 120.0]
    top = None
    if within:
        seconds, reach, label, _ = max(within, key=lambda p: p[1])
        top = {"cpu_seconds": seconds, "reach": reach, "setting": label}
    return {"front": front, "best_within_120_cpu_seconds": top, "n_runs": len(points),
            "front_of_seed_medians_2026_12_25": seed_median_front(data)}  # fmt: skip


def seed_median_front(data: dict) -> list[dict]:
    """The quiet 25 Dec runs (keys ``compare_table`` and ``robust_search``, seeds 0-2 of each setting): per setting
    the median over seeds of CPU seconds and of reach, and the Pareto front of those medians. (The 17 Dec CPU seconds
    above came from a machine shared with other jobs, about twice today's for the same run: not comparable.)"""
    by_setting: dict[str, list[dict]] = {}
    for r in data.get("compare_table", {}).get("runs", {}).get("new", []) + data.get("robust_search", []):
        by_setting.setdefault(r["label"], []).append(r)
    medians = sorted(
        (statistics.median(r["cpu_seconds"] for r in rs), statistics.median(r["reach_rate_learned"] for r in rs), label,
         sorted(r["reach_rate_learned"] for r in rs))
        for label, rs in by_setting.items()
    )  # fmt: skip
    return [{"cpu_seconds": round(seconds, 1), "median_reach": reach, "reach_by_seed_sorted": every, "setting": label}
            for seconds, reach, label, every in _front(medians)]  # fmt: skip


def _front(points: list[tuple]) -> list[tuple]:
    """The Pareto front of ``(seconds, reach, ...)`` tuples sorted by seconds: each point that reaches more than
    every cheaper one."""
    front, best = [], -1.0
    for point in points:
        if point[1] > best:
            front.append(point)
            best = point[1]
    return front


def parse_changes(text: str) -> dict:
    """``name=value,name=value`` -> dict (ints, floats, strings)."""
    out: dict = {}
    for item in filter(None, text.split(",")):
        name, value = item.split("=", 1)
        for kind in (int, float):
            try:
                out[name] = kind(value)
                break
            except ValueError:
                continue
        else:
            out[name] = value
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=["compare", "one", "pareto"])
    parser.add_argument("--old-commit", default="33407d2")
    parser.add_argument("--config", action="append", default=[], help="one: name=value,... changes to COMPARE")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--settings", default="", help="one: CompareSettings changes, name=value,...")
    parser.add_argument("--key", default=None, help="the key of the runs (one: appended; compare: replaced)")
    parser.add_argument(
        "--base",
        default=None,
        help="one: PARAMETRISATION:PRESET, start from resolve_config(p, preset) instead of COMPARE (e.g. l2:fast)",
    )
    args = parser.parse_args(argv)
    if args.mode == "pareto":
        save("pareto", pareto(json.loads(OUT.read_text())))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = extract(args.old_commit, Path(tmp) / "old")
        new_tree = ROOT
        if args.mode == "compare":
            runs: dict[str, list] = {"old": [], "new": []}
            for seed in args.seeds:
                for which, tree in (("old", old_tree), ("new", new_tree)):
                    runs[which].append(run_one(tree, None, seed, label=f"{which} COMPARE"))
            pairs = list(zip(runs["old"], runs["new"], strict=True))
            result = {
                "old_commit": args.old_commit,
                "runs": runs,
                "summary": {w: summarise(rs) for w, rs in runs.items()},
                "new_over_old": {
                    k: [n[k] / o[k] for o, n in pairs] for k in ("total_seconds", "train_seconds", "cpu_seconds")
                },
            }
            save(args.key or "compare", result)  # --key: keep an earlier comparison (e.g. compare_quiet)
        elif args.mode == "one":
            settings = parse_changes(args.settings)
            out = []
            for text in args.config or [""]:
                for seed in args.seeds:
                    base = args.base.split(":") if args.base else None
                    label = (f"{args.base} " if base else "") + (text or ("" if base else "COMPARE"))
                    out.append(run_one(new_tree, parse_changes(text), seed, settings, label=label.strip(), base=base))
            data = json.loads(OUT.read_text()) if OUT.exists() else {}
            key = args.key or "search"
            save(key, data.get(key, []) + out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
