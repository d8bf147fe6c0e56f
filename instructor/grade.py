"""``crl-grade``: grade one student's directory or a whole class's, in parallel, with the autograder.

Usage::

    crl-grade path/to/alice                       # one submission: points table, exit status 0
    crl-grade submissions/ --csv grades.csv       # every subdirectory of submissions/ is a student
    crl-grade alice bob carol --jobs 2 --out results/
    crl-grade alice --json results.json           # Gradescope's results.json of one submission

Each submission is graded by its own ``pytest tests/questions --impl=DIR --gradescope-json=...`` process (the
grader's sandbox runs the student's code in further processes of its own), so one submission cannot disturb
another's grade. The CSV has one row per student: ``student, q1, ..., q6, total``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TESTS = REPO / "tests"
QUESTIONS = ("q1", "q2", "q3", "q4", "q5", "q6")
MODULE_FILES = {"sampling.py", "bayes.py", "critic.py", "policy.py", "l2.py", "rewards.py"}


def _has_modules(path: Path, depth: int = 2) -> bool:
    if not path.is_dir():
        return False
    if MODULE_FILES & {p.name for p in path.iterdir()}:
        return True
    return depth > 0 and any(_has_modules(p, depth - 1) for p in path.iterdir() if p.is_dir())


def find_submissions(paths: list[str]) -> list[tuple[str, Path]]:
    """``(student name, directory)`` pairs: a path holding module files is one submission; a path holding none
    directly but subdirectories that do is a class directory (one student per subdirectory)."""
    found = []
    for raw in paths:
        path = Path(raw)
        if not path.is_dir():
            raise SystemExit(f"crl-grade: {raw} is not a directory")
        if MODULE_FILES & {p.name for p in path.iterdir()}:
            found.append((path.name, path))
            continue
        students = sorted(p for p in path.iterdir() if p.is_dir() and not p.name.startswith(".") and _has_modules(p))
        if len(students) == 1 and not any(MODULE_FILES & {q.name for q in s.iterdir()} for s in students):
            found.append((path.name, students[0]))
        elif students:
            found.extend((p.name, p) for p in students)
        else:
            found.append((path.name, path))  # graded anyway: every question scores 0 and says why
    names = [n for n, _ in found]
    if len(set(names)) != len(names):
        found = [(f"{n}-{i}", p) for i, (n, p) in enumerate(found)]
    return found


def grade_one(directory: Path, json_path: Path, timeout_scale: float = 1.0, wall_timeout: float = 1800) -> dict:
    """Run the graded suite on one submission; return its results.json (a zero result if pytest itself failed)."""
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        str(TESTS / "questions"),
        f"--impl={directory.resolve()}",
        f"--gradescope-json={json_path}",
        f"--grader-timeout-scale={timeout_scale}",
        "-q",
        "-p",
        "no:cacheprovider",
    ]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
    try:
        subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=wall_timeout, env=env)
    except subprocess.TimeoutExpired:
        pass
    try:
        with open(json_path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError):
        return {"score": 0.0, "tests": [], "output": "grading failed to produce results"}


def per_question(results: dict) -> dict[str, float]:
    points = {q: 0.0 for q in QUESTIONS}
    for t in results.get("tests", []):
        q = (t.get("tags") or ["?"])[0]
        if q in points:
            points[q] += float(t.get("score", 0.0))
    return points


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="crl-grade", description=__doc__.split("\n\n")[0])
    parser.add_argument("submissions", nargs="+", help="a student's directory, several, or a class directory")
    parser.add_argument("--json", help="(one submission) write its Gradescope results.json here")
    parser.add_argument("--out", help="directory for every student's results.json (<student>.json)")
    parser.add_argument("--csv", help="write points per question per student here")
    parser.add_argument("--jobs", type=int, default=max(1, (os.cpu_count() or 2) // 2), help="submissions at once")
    parser.add_argument("--timeout-scale", type=float, default=1.0, help="multiply the per-call timeouts")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    submissions = find_submissions(args.submissions)
    if args.json and len(submissions) != 1:
        parser.error("--json is for one submission; use --out DIR for several")
    out_dir = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="crl-grade-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    from tqdm.auto import tqdm

    bar = tqdm(
        total=len(submissions), desc="grading", unit="submission", disable=args.no_progress or len(submissions) < 2
    )
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = {
            pool.submit(grade_one, path, out_dir / f"{name}.json", args.timeout_scale): name
            for name, path in submissions
        }
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            bar.update(1)
    bar.close()

    rows = []
    for name, _ in submissions:
        points = per_question(results[name])
        rows.append([name] + [points[q] for q in QUESTIONS] + [sum(points.values())])
    maxima = {q: 0.0 for q in QUESTIONS}
    for t in next(iter(results.values()), {}).get("tests", []):
        q = (t.get("tags") or ["?"])[0]
        if q in maxima:
            maxima[q] += float(t.get("max_score", 0.0))
    width = max(12, max(len(r[0]) for r in rows) + 2)
    header = f"{'student':<{width}}" + "".join(f"{q.upper():>7}" for q in QUESTIONS) + f"{'total':>8}"
    print(header)
    print(f"{'(max)':<{width}}" + "".join(f"{maxima[q]:>7g}" for q in QUESTIONS) + f"{sum(maxima.values()):>8g}")
    for r in rows:
        print(f"{r[0]:<{width}}" + "".join(f"{v:>7g}" for v in r[1:-1]) + f"{r[-1]:>8g}")
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["student"] + list(QUESTIONS) + ["total"])
            w.writerows(rows)
        print(f"points written to {args.csv}")
    if args.json:
        shutil.copyfile(out_dir / f"{submissions[0][0]}.json", args.json)
        print(f"Gradescope results written to {args.json}")
    elif args.out:
        print(f"results.json of every student in {out_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
