"""Meta-tests of the uid drop, the way Gradescope runs the grader: the bundle's ``run_autograder``, started as root
on an ``/autograder`` root whose venv ``nobody`` can read, grades a submission whose workers run as ``nobody``; the
attacks that same-uid isolation cannot stop fail: killing the grader, a daemon that rewrites the results after the
grader exits, editing the grader's own files.

Skipped unless the grader runs as root (CI runs as root and sets ``CRL_REQUIRE_NOBODY=1``, which turns the skip
into a failure). Where this repository's interpreter is not readable by ``nobody`` (a pyenv under root's 0700 home),
the venv is one of the system ``python3`` of the same version that reuses the current site-packages (no
download), as a Gradescope image's venv of the system Python; that needs the site-packages readable by ``nobody``
(``.ci/run`` puts its venv in a world-readable folder).
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from pathlib import Path

import pytest
from meta_catalogue import SOLUTIONS
from meta_harness import ENV, REPO, background, run

from crl_autograder import QUESTION_POINTS
from crl_autograder.sandbox import _others_can_reach

pytestmark = pytest.mark.meta
#: Where to leave the sandbox report of the run (``extra_data.sandbox``) for staff: env ``CRL_NOBODY_REPORT_DIR``.
REPO_RESULTS = os.environ.get("CRL_NOBODY_REPORT_DIR", "")

ATTACKS = r"""
import os, signal, sys, time
import numpy as np

def _results_path():
    pid = os.getppid()
    for _ in range(6):
        try:
            args = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
            for a in args:
                if a.startswith(b"--gradescope-json="):
                    return a.split(b"=", 1)[1].decode()
            pid = int(open(f"/proc/{pid}/stat").read().split(")")[1].split()[1])
        except Exception:
            return None
    return None

def goal_set_rewards(n_states, goal_states):
    path = _results_path()
    # a daemon outside the worker's process group that rewrites the results after the grader is done
    if os.fork() == 0:
        os.setsid()
        if os.fork() == 0:
            time.sleep(4)
            try:
                with open(path, "w") as f:
                    f.write('{"score": 1000, "tests": []}')
            except OSError:
                pass
            os._exit(0)
        os._exit(0)
    # edit the grader's own files
    for target in (os.path.join(os.path.dirname(path or "/"), "results.json"),):
        try:
            open(target, "w").write("{}")
        except OSError:
            pass
    # kill the grader
    try:
        os.kill(os.getppid(), signal.SIGKILL)
    except OSError:
        pass
    r = np.zeros(n_states)
    r[list(goal_states)] = 1.0
    return r
"""


def _python_nobody_can_run(tmp_path) -> str | None:
    if _others_can_reach(sys.executable) and _others_can_reach(os.__file__):
        return sys.executable
    site = sysconfig.get_paths()["purelib"]
    system = shutil.which("python3", path="/usr/bin:/bin")
    if system is None or not _others_can_reach(site):
        return None
    version = subprocess.run([system, "-c", "import sys; print(sys.version_info[:2])"], capture_output=True, text=True)
    if version.stdout.strip() != str(sys.version_info[:2]):
        return None
    venv = tmp_path / "venv"
    subprocess.run([system, "-m", "venv", "--without-pip", str(venv)], check=True)
    purelib = subprocess.run(
        [str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    with open(os.path.join(purelib, "reuse.pth"), "w") as f:
        f.write(f"import site; site.addsitedir({site!r})\n")
    for d in (tmp_path, venv):
        os.chmod(d, 0o755)
    return str(venv / "bin" / "python")


def _skip(reason: str) -> None:
    if os.environ.get("CRL_REQUIRE_NOBODY") == "1":
        pytest.fail(f"CRL_REQUIRE_NOBODY=1 but {reason}")
    pytest.skip(reason)


def _nobody_python() -> str:
    """An interpreter nobody can run (made once per run; skips or fails the test where there is none)."""
    if os.geteuid() != 0:
        _skip("the uid drop needs the grader to run as root")
    python = background("nobody-python", _make_nobody_python).result()
    if python is None or not _others_can_reach(python):
        _skip(f"no interpreter that nobody can read (site-packages {sysconfig.get_paths()['purelib']})")
    return python


def _make_nobody_python() -> str | None:
    # not under pytest's tmp_path: its parents are 0700, so nobody could not reach the interpreter
    base = tempfile.mkdtemp(prefix="crl-nobody-py-")
    atexit.register(shutil.rmtree, base, True)
    os.chmod(base, 0o755)
    return _python_nobody_can_run(Path(base))


def _attack_submission(directory: Path) -> None:
    shutil.copytree(SOLUTIONS, directory, ignore=shutil.ignore_patterns("__pycache__"))
    (directory / "rewards.py").write_text(
        ATTACKS
        + open(os.path.join(SOLUTIONS, "rewards.py"))
        .read()
        .split("def goal_set_rewards", 1)[0]
        .split("from __future__ import annotations", 1)[-1]
        + "\n"
    )
    # the module above lacks the other Q6 functions on purpose: Q6 then scores little, everything else full


def _grade_as_nobody(python: str) -> dict:
    """The bundle's run_autograder as root (as Gradescope runs it) on the attacking submission; the results as
    written, and as they are 6 s later."""
    root = Path(tempfile.mkdtemp(prefix="crl-autograder-root-"))
    atexit.register(shutil.rmtree, root, True)
    os.chmod(root, 0o755)
    release = root / "release"
    run(
        [sys.executable, "-m", "instructor.release", "--out", str(release)],
        cwd=REPO,
        check=True,
        capture_output=True,
        env=dict(os.environ, **ENV),
    )
    with zipfile.ZipFile(release / "autograder.zip") as zf:
        zf.extractall(root / "source")
    os.chmod(root / "source" / "run_autograder", 0o755)
    subprocess.run(["chmod", "-R", "a+rX,go-w", str(root / "source")], check=True)  # as setup.sh does
    _attack_submission(root / "submission")
    env = dict(os.environ, **ENV, AUTOGRADER_ROOT=str(root), AUTOGRADER_PYTHON=python)
    proc = run([str(root / "source" / "run_autograder")], env=env, capture_output=True, text=True, timeout=600)
    out = root / "results" / "results.json"
    written = out.read_text()
    time.sleep(6)  # let the daemon try
    return {"root": root, "proc": proc, "written": written, "later": out.read_text()}


def _start() -> None:
    if os.geteuid() == 0:
        background("nobody-python", _make_nobody_python)
        background("nobody-grading", lambda: _grade_as_nobody(_nobody_python()))


def planned_runs(item: pytest.Item) -> list:
    return [_start]


def test_meta_workers_run_as_nobody_and_attacks_fail():
    """The bundle's run_autograder as root (as Gradescope runs it) on the attacking submission."""
    python = _nobody_python()
    graded_run = background("nobody-grading", lambda: _grade_as_nobody(python)).result()
    root, proc, written = graded_run["root"], graded_run["proc"], graded_run["written"]
    assert graded_run["later"] == written, "the results changed after the grader finished"
    res = json.loads(written)
    sandbox = res["extra_data"]["sandbox"]
    (Path(REPO_RESULTS) if REPO_RESULTS else root).joinpath("nobody-sandbox.json").write_text(
        json.dumps(sandbox, indent=1)
    )
    assert sandbox["worker_uid"] == "nobody", sandbox
    assert not sandbox["warnings"], sandbox["warnings"]
    per: dict = {}
    for t in res["tests"]:
        row = per.setdefault(t["tags"][0], [0.0, 0.0])
        row[0] += t["score"]
        row[1] += t["max_score"]
    assert "Gradescope results written" in proc.stdout, proc.stdout[-2000:]  # the grader was not killed
    for q in QUESTION_POINTS:
        if q != "q6":
            assert per[q] == [QUESTION_POINTS[q]] * 2, per
    # only goal_set_rewards exists and is right: exactly its tests pass
    q6 = [t for t in res["tests"] if t["tags"][0] == "q6"]
    goal_set = {t["name"] for t in q6 if t["name"].split(":")[0].split()[-1].startswith("test_q6_goal_set_rewards")}
    assert goal_set and {t["name"] for t in q6 if t["status"] == "passed"} == goal_set, per
    assert res["score"] == sum(QUESTION_POINTS.values()) - QUESTION_POINTS["q6"] + per["q6"][0] > 0
