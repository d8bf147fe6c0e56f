"""The run times the handout and the release README quote: ``crl-compare`` at its defaults and at the quick setting,
and a student's whole visible ``pytest`` run, each timed from a fresh process on this machine.

    python benchmarks/handout_timings.py [--repeats 2] [--skip-pytest]

Writes ``benchmarks/results/handout_timings.json``: per command every wall time (seconds), its CPU time, the machine
(cores, memory, Python, torch) and the load average before and after each run, so a reader can tell a quiet
machine from a shared one. The documents quote the range of the wall times, with the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "handout_timings.json"
QUICK = ["--n-trajectories", "3000", "--n-steps", "500"]


def _machine() -> dict:
    import torch

    with open("/proc/meminfo") as f:
        mem_kb = int(f.readline().split()[1])
    return {
        "cores": os.cpu_count(),
        "memory_gib": round(mem_kb / 2**20, 1),
        "python": platform.python_version(),
        "torch": torch.__version__.split("+")[0],
        "platform": platform.platform(),
        "gpu": bool(torch.cuda.is_available()),
    }


def _time(cmd: list[str]) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode not in (0, 1):  # pytest: 1 = some test failed, still a timing
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return {
        "wall_seconds": round(wall, 1),
        "cpu_seconds": round(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, 1),
        "load_average_before": round(load_before, 2),
        "load_average_after": round(os.getloadavg()[0], 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--skip-pytest", action="store_true")
    parser.add_argument("--keep", type=Path, default=None, help="keep the crl-compare outputs here (the report's "
                        "reference figures use the first quick and default runs)")  # fmt: skip
    args = parser.parse_args(argv)
    compare = [sys.executable, "-m", "crl_compare.cli", "--impl", "solutions", "--quiet"]
    runs: dict[str, list[dict]] = {"crl-compare (defaults)": [], "crl-compare (quick)": [], "pytest (visible)": []}
    with tempfile.TemporaryDirectory() as scratch:
        tmp = str(args.keep) if args.keep else scratch
        for k in range(args.repeats):
            runs["crl-compare (quick)"].append(_time(compare + QUICK + ["--out", f"{tmp}/quick{k}"]))
            runs["crl-compare (defaults)"].append(_time(compare + ["--out", f"{tmp}/default{k}"]))
            if not args.skip_pytest:
                visible = [sys.executable, "-m", "pytest", "tests/questions", "-m", "not hidden"]
                runs["pytest (visible)"].append(_time(visible + ["--impl=solutions", "-q", "-p", "no:cacheprovider"]))
            print(json.dumps({name: r[-1] for name, r in runs.items() if r}), flush=True)
    result = {
        "machine": _machine(),
        "commands": {
            "crl-compare (defaults)": "crl-compare --impl solutions --quiet (30 000 trajectories x 100 steps)",
            "crl-compare (quick)": "crl-compare --impl solutions --quiet " + " ".join(QUICK),
            "pytest (visible)": "pytest tests/questions -m 'not hidden' --impl=solutions",
        },
        "runs": {name: r for name, r in runs.items() if r},
        "wall_range_seconds": {
            name: [min(x["wall_seconds"] for x in r), max(x["wall_seconds"] for x in r)]
            for name, r in runs.items()
            if r
        },  # fmt: skip
    }
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["wall_range_seconds"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
