"""Meta-test: the class rehearsal (``benchmarks/class_rehearsal.py``) in small: 30 submissions graded on Q2 and Q6 by
``crl-grade`` (three catalogued mistakes of each, the others in the full rehearsal), killed with SIGKILL halfway and
resumed. Every score is the expected one, the rerun skips exactly what was finished and grades the rest once, nothing
is left running or written outside the rehearsal's folder.

The full class (300 submissions, every question) is the benchmark itself; its figures are in ``tests/GRADER_NOTES.md``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import Future
from pathlib import Path

import pytest
from meta_harness import REPO, RUN_DIR, background, run

pytestmark = pytest.mark.meta


def _rehearse() -> tuple[Path, subprocess.CompletedProcess]:
    out = RUN_DIR / "rehearsal"
    cmd = [sys.executable, os.path.join(REPO, "benchmarks", "class_rehearsal.py"), "--size", "30", "--jobs", "2"]
    cmd += ["--questions", "q2", "q6", "--max-mistakes", "3", "--out", str(out), "--keep"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    # One lane although crl-grade runs --jobs 2: the rehearsal's calibration, kill and rerun leave cores idle (it used
    # 66 CPU seconds in 78 s of wall time on 17 Dec 2026), so holding both lanes kept a core unused.
    return out, run(cmd, capture_output=True, text=True, timeout=900, env=env, lanes=1)


def _start() -> Future:
    return background("class-rehearsal", _rehearse)


def planned_runs(item: pytest.Item) -> list:
    return [_start]


def test_meta_class_rehearsal_small():
    out, proc = _start().result()
    assert (out / "report.json").exists(), proc.stdout[-2000:] + proc.stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    assert report["mismatches"] == [], report["mismatches"]
    kill = report["kill"]
    assert kill["killed"] and 0 < kill["complete_at_kill"] < 30, kill
    assert kill["rerun_said"].startswith(f"{kill['complete_at_kill']} of 30 already graded"), kill
    assert kill["regraded_after_kill"] == [] and kill["complete_after_rerun"] == 30, kill
    assert kill["left_running_after_kill"] == [] and report["left_running"] == [], report
    assert report["written_outside"] == [] and not report["work_dir_left"], report
    assert not report["class_changed"] and not report["course_changed"], report
    assert report["ok"] and proc.returncode == 0, proc.stdout[-3000:]
