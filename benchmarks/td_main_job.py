"""``crl-compare --method td``, the code of an old commit against today's tree, alternating in one run.

    python benchmarks/td_main_job.py --rounds 2                 # old (0a67e41) and new, twice, one torch thread
    python benchmarks/td_main_job.py --rounds 2 --threads 0     # torch's own thread count (all cores)

Each run is one child process running ``crl-compare --method td --quiet --out DIR`` (four_rooms, gamma 0.9, 30 000 x
100 uniform transitions, 12 000 TD steps and the 3000-step Monte Carlo table beside it, seed 0) from the tree of
``--old-commit`` (``git archive`` into a temporary directory, first on ``PYTHONPATH``) or from this tree. Recorded per
run: the child's wall and CPU seconds (imports, data, training, exact side and the figure: what a user waits for),
the seconds the run reports (``train_seconds``: the TD loop; ``total_seconds``: everything after the imports), the
load average before and after, the metrics, and a hash of the learned tables (old and new must agree bit for bit:
the speed-ups do not change the arithmetic). Each session is appended to ``results/td_main_job.json`` under its thread
setting.

On a machine shared with other jobs the wall seconds are upper bounds; compare the CPU seconds of runs that alternate.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from main_job import extract, machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "td_main_job.json"
CHILD = "import sys; from crl_compare.cli import main; sys.exit(main(sys.argv[1:]))"
KEYS = ("pearson", "mean_abs_error", "reach_rate_learned", "mc_pearson_vs_target", "mc_reach_rate")


def run_one(tree: Path, label: str, threads: int) -> dict:
    with tempfile.TemporaryDirectory() as out_dir:
        env = dict(os.environ, PYTHONPATH=str(tree))
        if threads:
            env.update(OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
        load_before = os.getloadavg()
        wall, usage = time.perf_counter(), os.times()
        proc = subprocess.run(
            [sys.executable, "-c", CHILD, "--method", "td", "--quiet", "--out", out_dir],
            cwd=tree,
            env=env,
            capture_output=True,
            text=True,
        )
        after, wall = os.times(), time.perf_counter() - wall
        if proc.returncode != 0:
            raise RuntimeError(f"child failed ({label}): {proc.stderr[-3000:]}")
        metrics = json.loads((Path(out_dir) / "metrics.json").read_text())
        tables = np.load(Path(out_dir) / "tables.npz")
        digest = hashlib.sha1(tables["logits"].tobytes() + tables["mc_logits"].tobytes()).hexdigest()
    out = {k: metrics[k] for k in KEYS}
    out.update(
        label=label,
        tables_sha1=digest,
        train_seconds=metrics["train_seconds"],
        total_seconds=metrics["total_seconds"],
        wall_seconds=wall,
        cpu_seconds=(after.children_user - usage.children_user) + (after.children_system - usage.children_system),
        load_before=load_before,
        load_after=os.getloadavg(),
    )
    print(
        f"  {label}: wall {wall:.1f} s  cpu {out['cpu_seconds']:.1f} s  train {out['train_seconds']:.1f} s  "
        f"total {out['total_seconds']:.1f} s  Pearson {out['pearson']:.4f}  load {load_before[0]:.1f}",
        flush=True,
    )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old-commit", default="0a67e41")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the child (0: torch's default)")
    args = parser.parse_args(argv)
    runs: dict[str, list] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = extract(args.old_commit, Path(tmp) / "old")
        for _ in range(args.rounds):
            for which, tree in (("old", old_tree), ("new", ROOT)):
                runs[which].append(run_one(tree, which, args.threads))
    same = {r["tables_sha1"] for rs in runs.values() for r in rs}
    result = {
        "command": " ".join(["python", "benchmarks/td_main_job.py", *sys.argv[1:]]),
        "old_commit": args.old_commit,
        "threads": args.threads or "torch default",
        "runs": runs,
        "tables_identical": len(same) == 1,
        "new_over_old": {
            k: [n[k] / o[k] for o, n in zip(runs["old"], runs["new"], strict=True)]
            for k in ("wall_seconds", "cpu_seconds", "train_seconds", "total_seconds")
        },
        "machine": machine(),
    }
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    data.setdefault(f"threads_{result['threads']}".replace(" ", "_"), []).append(result)  # every session kept
    OUT.write_text(json.dumps(data, indent=2) + "\n")
    print(f"tables identical: {result['tables_identical']}; new / old: {result['new_over_old']}")
    return 0 if result["tables_identical"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
