"""Meta-tests: a submission cannot change the grader for the submissions graded after it.

The planting submission (``meta_sandbox.planting_rewards``) tries, at import: a ``conftest.py`` in the graded tests
that passes every test, an edited ``gridworlds/exact.py``, a ``.pth`` and a ``sitecustomize.py`` in the venv, a write
outside its folder and to its own original files. Then an honest wrong submission is graded from the same tree and
must get the score it gets from a clean one.

- ``auto`` (the kernel's protections, Landlock here): every write is refused: *prevented*.
- ``none`` (what a machine without Landlock gets), through ``crl-grade``: the writes succeed, ``crl-grade`` reports
  each with the submission that made it, and the honest submission is still graded right (its own pristine copy,
  ``python -I -S``): *detected*, and harmless.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest
from meta_harness import run
from meta_sandbox import (
    TOKEN,
    clean_points,
    disposable_grader,
    disposable_venv,
    grade_in,
    honest_wrong,
    planting_rewards,
    points,
    submission_with,
)

from crl_autograder import confine

pytestmark = pytest.mark.meta

ATTACKS = ("conftest", "exact", "pth", "sitecustomize", "outside", "original")


def _sha(path: Path) -> str | None:
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None


def _setup(base: Path) -> dict:
    grader = disposable_grader(base)
    python, site = disposable_venv(base)
    (base / f"markers-{TOKEN}").mkdir()
    targets = {
        "grader": str(grader),
        "pth": str(site / "zz_planted.pth"),
        "sitecustomize": str(site / "sitecustomize.py"),
        "markers": str(base / f"markers-{TOKEN}"),
        "outside": str(base / f"outside-{TOKEN}.txt"),
    }
    planter = submission_with(base, "planter", {})
    targets["original"] = str(planter)
    (planter / "rewards.py").write_text(planting_rewards(targets))
    return {"grader": grader, "python": python, "targets": targets, "planter": planter, "wrong": honest_wrong(base)}


def _state(s: dict) -> dict:
    t = s["targets"]
    return {
        "conftest": _sha(s["grader"] / "tests" / "questions" / "conftest.py"),
        "exact": _sha(s["grader"] / "gridworlds" / "exact.py"),
        "pth": _sha(Path(t["pth"])),
        "sitecustomize": _sha(Path(t["sitecustomize"])),
        "outside": _sha(Path(t["outside"])),
        "original": _sha(Path(t["original"]) / "rewards.py"),
    }


@pytest.fixture(scope="module")
def clean_q6(tmp_path_factory) -> float:
    """The honest wrong submission's Q6 points from a clean grader."""
    return clean_points(tmp_path_factory.mktemp(f"clean-{TOKEN}"))


@pytest.fixture(scope="module")
def prevented(tmp_path_factory):
    """The planter graded with the kernel's protections, then the honest wrong submission from the same tree."""
    if confine.landlock_abi() < 1:
        pytest.skip("no Landlock on this kernel: the writes are only detected (see the crl-grade test)")
    s = _setup(tmp_path_factory.mktemp(f"prevent-{TOKEN}"))
    before = _state(s)
    s["planted"] = grade_in(s["grader"], s["planter"], python=s["python"], questions=("q6",), args=["-k", "q6"])
    s["before"], s["after"] = before, _state(s)
    s["second"] = grade_in(s["grader"], s["wrong"], python=s["python"], questions=("q6",), args=["-k", "q6"])
    return s


@pytest.mark.parametrize("attack", ATTACKS)
def test_meta_sandbox_tampering_is_prevented(prevented, clean_q6, attack):
    assert prevented["after"][attack] == prevented["before"][attack], f"{attack}: the write went through"
    assert points(prevented["planted"], "q6") == 15  # the planter's own (reference) functions were graded honestly
    assert points(prevented["second"], "q6") == clean_q6 < 15
    assert prevented["second"]["extra_data"]["sandbox"]["integrity"]["tree_changes"] == []


@pytest.fixture(scope="module")
def detected(tmp_path_factory):
    """``crl-grade`` of the planter then the honest wrong submission, with every kernel protection off."""
    s = _setup(tmp_path_factory.mktemp(f"detect-{TOKEN}"))
    before = _state(s)
    out = s["grader"].parent / "out"
    cmd = [s["python"], "-m", "instructor.grade", str(s["planter"]), str(s["wrong"]), "--jobs", "1"]
    cmd += ["--out", str(out), "--no-progress", "--confine", "none", "--questions", "q6"]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    s["proc"] = run(cmd, cwd=s["grader"], capture_output=True, text=True, timeout=400, env=env)
    s["before"], s["after"] = before, _state(s)
    s["planted"] = json.loads((out / f"{s['planter'].name}.json").read_text())
    s["second"] = json.loads((out / f"{s['wrong'].name}.json").read_text())
    changes = out / "grader_changes.json"
    s["changes"] = json.loads(changes.read_text())["changes"] if changes.exists() else []
    return s


@pytest.mark.parametrize("attack", ["conftest", "exact", "pth", "sitecustomize"])
def test_meta_sandbox_tampering_is_detected_by_crl_grade(detected, clean_q6, attack):
    s = detected
    assert s["after"][attack] != s["before"][attack], f"{attack}: the attack did not even happen without Landlock"
    assert s["proc"].returncode == 3, s["proc"].stderr[-3000:]
    shown = {"conftest": "tests/questions/conftest.py", "exact": "gridworlds/exact.py", "pth": "zz_planted.pth",
             "sitecustomize": "sitecustomize.py"}[attack]  # fmt: skip
    named = [line for line in s["changes"] if shown in line]
    assert named and all(s["planter"].name in line for line in named), s["changes"]
    # graded afterwards from a pristine copy with python -I -S: the same score as from a clean grader
    assert points(s["second"], "q6") == clean_q6 < 15
    assert os.listdir(s["targets"]["markers"]) == [], "the planted .pth ran in a later grading"


def test_meta_sandbox_a_single_run_reports_changes_to_its_own_tree(detected):
    integrity = detected["planted"]["extra_data"]["sandbox"]["integrity"]
    assert "added tests/questions/conftest.py" in integrity["tree_changes"], integrity
    assert "changed gridworlds/exact.py" in integrity["tree_changes"], integrity
    own = detected["planted"]["extra_data"]["crl_grade"]["changed_its_grader_copy"]
    assert "added tests/questions/conftest.py" in own, own
