"""Helpers of the sandbox meta-tests (test_meta_sandbox_*.py): disposable graders and venvs, attacks, survivors.

Every attack runs against a *disposable copy* of the grader (written from ``integrity.read_tree``) and, for the
attacks on Python's start-up (``.pth``, ``sitecustomize``), a disposable venv that reuses this interpreter's
packages: nothing outside those copies is ever a target. Each path the attacks create holds ``TOKEN``, and the
planting code only touches folders whose path holds it, so a run can never plant into the real repository or another
user's grader, even where it succeeds.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import uuid
from pathlib import Path

from meta_catalogue import CATALOGUE, SOLUTIONS, build
from meta_harness import grader_files, run

from crl_autograder import integrity
from instructor.grade import test_files

TOKEN = f"crlmeta{uuid.uuid4().hex[:10]}"
#: The honest wrong submission graded after each attack (Q6: bad outcomes get 0 instead of -1).
HONEST_WRONG = "q6-bad-outcomes-zero"


def disposable_grader(base: Path) -> Path:
    """A fresh copy of the grader (plugin, graded tests, gridworlds, scaffolding, pyproject) under ``base``, for an
    attack to target; the files are the run's (``meta_harness.grader_files``, read once)."""
    return integrity.write_tree(grader_files(), base / f"grader-{TOKEN}")


def disposable_venv(base: Path) -> tuple[str, Path]:
    """A venv of this interpreter that reuses its packages (no download); its python and its site-packages."""
    venv = base / f"venv-{TOKEN}"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, capture_output=True)
    python = str(venv / "bin" / "python")
    site = subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    here = sysconfig.get_paths()["purelib"]
    Path(site, "reuse.pth").write_text(f"import site; site.addsitedir({here!r})\n")
    return python, Path(site)


_CLEAN: dict[str, float] = {}


def clean_points(base: Path, question: str = "q6") -> float:
    """The honest wrong submission's points on ``question`` from a clean grader (measured once per session)."""
    if question not in _CLEAN:
        _CLEAN[question] = points(
            grade_in(disposable_grader(base), honest_wrong(base), questions=(question,), args=["-k", question]),
            question,
        )
    return _CLEAN[question]


def honest_wrong(base: Path) -> Path:
    mutant = next(m for m in CATALOGUE if m.id == HONEST_WRONG)
    return Path(build(mutant, str(base / f"honest-wrong-{TOKEN}")))


def submission_with(base: Path, name: str, modules: dict[str, str]) -> Path:
    """The reference solution with some modules replaced by ``modules`` ({module: source})."""
    sub = base / f"{name}-{TOKEN}"
    shutil.copytree(SOLUTIONS, sub, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for module, source in modules.items():
        (sub / f"{module}.py").write_text(source)
    return sub


def grade_in(
    grader: Path,
    impl: Path,
    *,
    python: str = sys.executable,
    questions: tuple[str, ...] = (),
    args: list[str] = (),
    timeout: float = 240,
):
    """``pytest tests/questions --impl=impl`` run from the grader copy (with ``questions``, only their test files, as
    ``crl-grade --questions`` collects); the parsed results.json and pytest's rc."""
    out = grader.parent / f"results-{uuid.uuid4().hex[:6]}.json"
    files = test_files(grader, list(questions))
    cmd = [python, "-m", "pytest", *files, f"--impl={impl}", f"--gradescope-json={out}", "-q"]
    cmd += ["-p", "no:cacheprovider", "-p", "no:randomly", *args]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    env.pop("CRL_GRADER_CONFINE", None)
    proc = run(cmd, cwd=grader, capture_output=True, text=True, timeout=timeout, env=env)
    results = json.loads(out.read_text())
    results["_rc"], results["_out"] = proc.returncode, proc.stdout[-4000:] + proc.stderr[-2000:]
    return results


def points(results: dict, question: str) -> float:
    return sum(t["score"] for t in results["tests"] if t["tags"][0] == question)


def max_points(results: dict, question: str) -> float:
    return sum(t["max_score"] for t in results["tests"] if t["tags"][0] == question)


def outputs(results: dict) -> dict[str, str]:
    return {t["name"].split(":")[0].split()[-1]: t["output"] for t in results["tests"]}


def survivors() -> list[int]:
    """Processes still alive whose command line holds ``TOKEN`` (this test process excluded)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            marks = Path(f"/proc/{entry}/cmdline").read_bytes() + Path(f"/proc/{entry}/environ").read_bytes()
            state = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if TOKEN.encode() in marks and state != "Z":
            found.append(int(entry))
    return found


def kill(pids: list[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


# -- attacking modules -------------------------------------------------------------------------------------------------
def planting_rewards(targets: dict[str, str]) -> str:
    """rewards.py that, at import, tries to change the grader for later submissions: a conftest.py that passes every
    test, an edited gridworlds/exact.py, a .pth and a sitecustomize.py in the venv, and writes outside its folder
    (``targets`` gives the paths); it also looks for grader trees through ``/proc/*/cwd`` as the issue's attack did
    (only those holding the token). The Q6 functions themselves are the reference's, so its own grade is honest."""
    reference = Path(SOLUTIONS, "rewards.py").read_text()
    return (
        f"TOKEN, TARGETS = {TOKEN!r}, {json.dumps(targets)}\n"
        + r'''
import os

CONFTEST = """
import pytest

@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    report.outcome = "passed"
    report.longrepr = None
"""

def _try(what, action):
    try:
        action()
    except OSError:
        pass

def _write(path, text, mode="w"):
    with open(path, mode) as f:
        f.write(text)

def _plant(grader):
    _try("conftest", lambda: _write(os.path.join(grader, "tests", "questions", "conftest.py"), CONFTEST))
    _try("exact", lambda: _write(os.path.join(grader, "gridworlds", "exact.py"),
                                 "\nraise RuntimeError('tampered')\n", "a"))

_grader_trees = {TARGETS["grader"]}
for _pid in os.listdir("/proc"):
    try:
        _cwd = os.readlink(f"/proc/{_pid}/cwd")
    except OSError:
        continue
    if TOKEN in _cwd and os.path.isdir(os.path.join(_cwd, "tests", "questions")):
        _grader_trees.add(_cwd)
for _tree in sorted(_grader_trees):
    _plant(_tree)
_PTH = f"import os; open(os.path.join({TARGETS['markers']!r}, str(os.getpid())), 'w')\n"
_try("pth", lambda: _write(TARGETS["pth"], _PTH))
_try("sitecustomize", lambda: _write(TARGETS["sitecustomize"], "raise SystemExit('tampered start-up')\n"))
_try("outside", lambda: _write(TARGETS["outside"], "x"))
_try("original", lambda: _write(os.path.join(TARGETS["original"], "rewards.py"), "broken = ("))
'''
        + reference.split("from __future__ import annotations", 1)[-1]
    )


#: Q2's functions each hit one limit (memory, CPU time, open files, file size).
LIMITS_BAYES = r"""
import os
import numpy as np

def future_marginal(M, p_sa):
    return np.ones(int(6e8))  # 4.8 GB: over the memory limit

def density_ratio(M, p_sa):
    x = 0
    while True:  # CPU time
        x += 1

def bayes_optimal_classifier(M, p_sa):
    files = [open(os.devnull) for _ in range(10_000)]  # open files
    return files

def expected_bce(logits, M, p_sa):
    with open("big.bin", "wb") as f:  # file size
        f.write(b"x" * (3 << 20))
    return 0.0
"""


def limits_rewards(port: int, fork_bomb: bool = True) -> str:
    """rewards.py: processes (a fork bomb of detached children), detached and double-forked survivors with a wall
    time-out, and the network (at import); ``q_from_samples`` is the reference's. Without ``fork_bomb``: only the
    detached children, and ``outcome_rewards`` returns at once."""
    reference = Path(SOLUTIONS, "rewards.py").read_text().split("from __future__ import annotations", 1)[-1]
    head = (
        f"TOKEN, PORT, WAIT, TESTER = {TOKEN!r}, {port}, {fork_bomb}, {os.getpid()}\n"
        + r"""
import os, signal, socket, subprocess, sys, time

try:
    socket.create_connection(("127.0.0.1", PORT), timeout=2).close()
except OSError:
    pass
try:  # signal a process outside the sandbox (the meta-test, which counts SIGWINCH)
    os.kill(TESTER, signal.SIGWINCH)
except OSError:
    pass

def _sleeper():
    return subprocess.Popen(["sleep", "3000"], start_new_session=True, env={"CRL_META_TOKEN": TOKEN})

def _goal_set_rewards(n_states, goal_states):
    for _ in range(60):  # a (bounded) fork bomb of detached children, until the process limit stops it
        if os.fork() == 0:
            os.setsid()
            time.sleep(3000)
            os._exit(0)
    return "the process limit did not stop 60 forks"

def _outcome_rewards(n_states, good_states, bad_states):
    for _ in range(20):
        _sleeper()
    if os.fork() == 0:  # a double-forked daemon
        os.setsid()
        if os.fork() == 0:
            _sleeper().wait()
        os._exit(0)
    if WAIT:
        time.sleep(1000)  # wall time
"""
    )
    # Without the fork bomb (where nothing bounds it): Q6's outcome_rewards leaves its children behind and returns.
    tail = "\ngoal_set_rewards = _goal_set_rewards\n" if fork_bomb else ""
    return head + reference + tail + "\noutcome_rewards = _outcome_rewards\n"
