"""Run the graded suite in a fresh pytest process on a submission and read back its results.json."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
QUESTIONS = os.path.join(REPO, "tests", "questions")


def grade(
    impl: str,
    *,
    questions: list[str] | None = None,
    extra: list[str] | None = None,
    timeout: float = 300,
    env: dict | None = None,
) -> dict:
    """Grade ``impl`` (a directory or package) with the graded tests (of ``questions`` only, if given).

    Returns the parsed results.json plus ``_per_question`` {q: (score, max)}, ``_returncode`` and ``_stdout``.
    """
    out = tempfile.mkdtemp(prefix="crl-meta-")
    path = os.path.join(out, "results.json")
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        QUESTIONS,
        f"--impl={impl}",
        f"--gradescope-json={path}",
        "-q",
        "-p",
        "no:cacheprovider",
        "-p",
        "no:randomly",
    ]
    if questions:
        cmd += ["-k", " or ".join(questions)]
    cmd += extra or []
    full_env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    full_env.update(env or {})
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout, env=full_env)
    with open(path) as f:
        results = json.load(f)
    per: dict[str, list[float]] = {}
    for t in results["tests"]:
        q = t["tags"][0]
        row = per.setdefault(q, [0.0, 0.0])
        row[0] += t["score"]
        row[1] += t["max_score"]
    results["_per_question"] = {q: tuple(v) for q, v in per.items()}
    results["_returncode"] = proc.returncode
    results["_results_dir"] = out
    results["_stdout"] = proc.stdout[-6000:] + proc.stderr[-3000:]
    return results
