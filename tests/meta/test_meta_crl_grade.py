"""Meta-test: crl-grade grades a class directory in parallel and writes points per question per student (run from
the run's pristine copy of the grader, as every submission is graded from a pristine copy of it)."""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from concurrent.futures import Future
from pathlib import Path

import pytest
from meta_catalogue import SOLUTIONS
from meta_harness import RUN_DIR, background, pristine_grader, run

from crl_autograder import QUESTION_POINTS

pytestmark = pytest.mark.meta


def _grade_class() -> tuple[Path, subprocess.CompletedProcess]:
    tmp_path = RUN_DIR / "crl-grade-class"
    klass = tmp_path / "class"
    shutil.copytree(SOLUTIONS, klass / "alice", ignore=shutil.ignore_patterns("__pycache__"))
    (klass / "bob").mkdir()
    for name in ("sampling.py", "bayes.py"):
        shutil.copyfile(os.path.join(SOLUTIONS, name), klass / "bob" / name)
    out_csv = tmp_path / "grades.csv"
    proc = run(
        [
            sys.executable,
            "-m",
            "instructor.grade",
            str(klass),
            "--csv",
            str(out_csv),
            "--jobs",
            "2",
            "--out",
            str(tmp_path / "json"),
            "--no-progress",
        ],
        cwd=pristine_grader(),  # the run's copy of the grader: the working tree may be edited meanwhile
        capture_output=True,
        text=True,
        env=dict(os.environ, OMP_NUM_THREADS="1"),
        timeout=300,
        lanes=1,  # --jobs 2, but bob's grading is a few seconds beside alice's full one
    )
    return tmp_path, proc


def _start() -> Future:
    return background("crl-grade-class", _grade_class)


def planned_runs(item: pytest.Item) -> list:
    return [_start]


def test_meta_crl_grade_class_directory():
    tmp_path, proc = _start().result()
    out_csv = tmp_path / "grades.csv"
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out_csv) as f:
        rows = {r["student"]: r for r in csv.DictReader(f)}
    assert float(rows["alice"]["total"]) == sum(QUESTION_POINTS.values())  # extra credit included
    assert float(rows["bob"]["q1"]) == 15 and float(rows["bob"]["q2"]) == 15 and float(rows["bob"]["total"]) == 30
    assert (tmp_path / "json" / "alice.json").exists() and "alice" in proc.stdout
    assert not (tmp_path / "json" / "grader_changes.json").exists()  # honest submissions change nothing
