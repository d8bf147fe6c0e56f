"""Meta-tests: crl-release writes a student release that runs without solutions/, and a Gradescope bundle that
grades a correct and a broken submission on a simulated /autograder root."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile

import pytest
from crl_autograder import QUESTION_POINTS
from meta_catalogue import SOLUTIONS
from meta_harness import REPO

pytestmark = pytest.mark.meta
ENV = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    out = tmp_path_factory.mktemp("release")
    subprocess.run(
        [sys.executable, "-m", "instructor.release", "--out", str(out)],
        cwd=REPO,
        check=True,
        capture_output=True,
        env=ENV,
    )
    return out


def test_meta_release_has_no_solutions_and_no_hidden_tests(release):
    student = release / "student"
    paths = [p.relative_to(student).as_posix() for p in student.rglob("*")]
    assert "assignment/sampling.py" in paths and "tests/questions/test_q1_sampling.py" in paths
    assert not any(p.startswith("solutions") or "/hidden" in p or p.startswith("tests/meta") for p in paths)
    with zipfile.ZipFile(release / "autograder.zip") as zf:
        names = zf.namelist()
    assert {"setup.sh", "run_autograder", "requirements.txt"} <= set(names)
    assert any(n.startswith("tests/questions/hidden/") for n in names)
    assert not any(n.startswith(("solutions/", "assignment/", "tests/meta/")) for n in names)


def _points(json_path) -> dict:
    with open(json_path) as f:
        res = json.load(f)
    per: dict = {}
    for t in res["tests"]:
        row = per.setdefault(t["tags"][0], [0.0, 0.0])
        row[0] += t["score"]
        row[1] += t["max_score"]
    return res, per


def test_meta_student_release_runs_its_visible_tests_without_solutions(release, tmp_path):
    student = release / "student"
    copy = tmp_path / "reference"
    shutil.copytree(SOLUTIONS, copy, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "r.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "tests/questions",
            f"--impl={copy}",
            f"--gradescope-json={out}",
            "-q",
            "-p",
            "no:cacheprovider",
        ],
        cwd=student,
        capture_output=True,
        text=True,
        env=ENV,
    )
    res, per = _points(out)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert all(t["visibility"] == "visible" for t in res["tests"])
    assert all(score == full for score, full in per.values()), per
    # the stubs as shipped: zero, and the run completes
    out2 = tmp_path / "r2.json"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "tests/questions",
            f"--gradescope-json={out2}",
            "-q",
            "-p",
            "no:cacheprovider",
        ],
        cwd=student,
        capture_output=True,
        text=True,
        env=ENV,
    )
    res2, _ = _points(out2)
    assert res2["score"] == 0 and len(res2["tests"]) == len(res["tests"])


@pytest.mark.parametrize("kind", ["correct", "broken"])
def test_meta_bundle_grades_on_a_simulated_autograder_root(release, tmp_path, kind):
    root = tmp_path / "autograder"
    (root / "source").mkdir(parents=True)
    (root / "submission").mkdir()
    with zipfile.ZipFile(release / "autograder.zip") as zf:
        zf.extractall(root / "source")
    for script in ("run_autograder", "setup.sh"):
        os.chmod(root / "source" / script, 0o755)
    if kind == "correct":
        # students upload a folder: the grader finds the modules one level down
        shutil.copytree(SOLUTIONS, root / "submission" / "assignment", ignore=shutil.ignore_patterns("__pycache__"))
    else:
        (root / "submission" / "sampling.py").write_text("import numpy as np\ndef sample_future_offsets(:\n")
        shutil.copyfile(os.path.join(SOLUTIONS, "bayes.py"), root / "submission" / "bayes.py")
    env = dict(ENV, AUTOGRADER_ROOT=str(root), AUTOGRADER_PYTHON=sys.executable)
    subprocess.run([str(root / "source" / "run_autograder")], env=env, capture_output=True, timeout=300, check=True)
    res, per = _points(root / "results" / "results.json")
    if kind == "correct":
        assert res["score"] == sum(QUESTION_POINTS.values()), per
    else:
        assert per["q2"] == [QUESTION_POINTS["q2"]] * 2 and res["score"] == QUESTION_POINTS["q2"], per
        assert any(t["visibility"] == "hidden" for t in res["tests"])
