"""How long people wait for the test suites: the README's test command (the default ``-m``, which leaves the slow
package tests out) and every package test (``-m 'not meta'``, what CI runs; also with the two BLAS threads per
worker of before), one process, the graded suite, ``crl-grade`` on one submission, a student release's own
``pytest`` and (with ``--meta``) the grader's meta-tests, each from a fresh process, with the sandbox's fork server
on and off (``CRL_GRADER_FORK_SERVER``).

    python benchmarks/suite_times.py [--repeats 2] [--meta] [--fork-server-only]
                                     [--out benchmarks/results/suite_times.json]

The runs interleave (repeat ``r`` runs every command once, fork server off then on), so that a shared machine's load
hits both alike; the meta-tests run with the fork server only (without it they took 980 s on this machine). Recorded
per run: the wall time and the load average before and after; and the machine (cores, memory, CPU model, Python,
torch). The issues' targets (issue 21: ``pytest`` 30 s, one ``crl-grade`` 20 s; issue 20: meta-tests 4 min) are wall
times on a quiet two-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "suite_times.json"


def student_release(scratch: str) -> Path:
    """A student release (``crl-release``) whose ``assignment/`` holds the reference solutions: what a student who
    has finished waits for when running the release's default ``pytest``."""
    out = Path(scratch) / "release"
    subprocess.run([str(Path(sys.executable).with_name("crl-release")), "--out", str(out)], check=True,
                   capture_output=True)  # fmt: skip
    student = out / "student"
    for source in (ROOT / "solutions").glob("*.py"):
        if source.name != "__init__.py":
            (student / "assignment" / source.name).write_bytes(source.read_bytes())
    return student


def commands(scratch: str, meta: bool) -> dict[str, tuple[list[str], Path, dict[str, str]]]:
    """name -> (command, folder, extra environment)."""
    py = sys.executable
    pytest = [py, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    two_blas_threads = {name: "2" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    out = {
        "pytest --impl=solutions -n 2 (README, default -m)": ([*pytest, "--impl=solutions", "-n", "2"], ROOT, {}),
        "pytest --impl=solutions -n 2 -m 'not meta' (every package test, CI)": (
            [*pytest, "--impl=solutions", "-n", "2", "-m", "not meta"],
            ROOT,
            {},
        ),
        "the same with 2 BLAS threads per worker (before tests/conftest.py pinned them)": (
            [*pytest, "--impl=solutions", "-n", "2", "-m", "not meta"],
            ROOT,
            two_blas_threads,
        ),
        "pytest --impl=solutions (one process, default -m)": ([*pytest, "--impl=solutions"], ROOT, {}),
        "graded suite (pytest tests/questions)": ([*pytest, "tests/questions", "--impl=solutions"], ROOT, {}),
        "crl-grade solutions (one submission)": (
            [str(Path(py).with_name("crl-grade")), "solutions", "--json", os.path.join(scratch, "one.json")],
            ROOT,
            {},
        ),
        "student release: pytest (its default, every question solved)": (pytest, student_release(scratch), {}),
    }
    if meta:
        out["meta-tests (pytest -m meta)"] = ([*pytest, "--impl=solutions", "-m", "meta"], ROOT, {})
    return out


def machine() -> dict:
    import torch

    with open("/proc/meminfo") as f:
        mem_kb = int(f.readline().split()[1])
    model = ""
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {
        "cores": os.cpu_count(),
        "memory_gib": round(mem_kb / 2**20, 1),
        "cpu": model,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "platform": platform.platform(),
    }


def timed(cmd: list[str], folder: Path, extra_env: dict[str, str], fork_server: bool) -> dict:
    env = dict(os.environ, CRL_GRADER_FORK_SERVER="1" if fork_server else "0", PYTHONDONTWRITEBYTECODE="1")
    env.update(extra_env)
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stdout[-3000:]}{done.stderr[-2000:]}")
    return {
        "wall_seconds": round(wall, 1),
        "load_average_before": round(load_before, 2),
        "load_average_after": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--meta", action="store_true", help="also the meta-tests (about 10 minutes per run)")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--fork-server-only", action="store_true", help="skip the runs with one exec per worker")
    args = parser.parse_args()
    scratch = tempfile.mkdtemp(prefix="suite-times-")
    runs: dict[str, dict[str, list[dict]]] = {}
    planned = commands(scratch, args.meta)
    for _ in range(args.repeats):
        for name, (cmd, folder, extra_env) in planned.items():
            # exec'd meta-tests: 16 min, measured once (benchmarks/results/meta_gradings_b916236.json)
            modes = (True,) if name.startswith("meta") or args.fork_server_only else (False, True)
            for fork_server in modes:
                key = "fork server" if fork_server else "exec"
                row = timed(cmd, folder, extra_env, fork_server)
                runs.setdefault(name, {}).setdefault(key, []).append(row)
                print(f"{name:70s} {key:12s} {row['wall_seconds']:7.1f} s (load {row['load_average_before']})")
    summary = {
        name: {key: [min(r["wall_seconds"] for r in rows), max(r["wall_seconds"] for r in rows)]
               for key, rows in by.items()}
        for name, by in runs.items()
    }  # fmt: skip
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()  # fmt: skip
    report = {"machine": machine(), "when": time.strftime("%Y-%m-%d %H:%M %Z"), "commit": commit, "runs": runs,
              "wall_range_seconds": summary}  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
