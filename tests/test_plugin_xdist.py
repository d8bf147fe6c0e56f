"""The plugin under pytest-xdist (the README's ``pytest --impl=solutions -n 2``): the controller, which collects
nothing, prints the same points table as one process does, from the records the workers attach to their reports;
the graded tests run on one worker; a Gradescope results.json is refused with ``-n``."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("xdist")
pytestmark = pytest.mark.slow  # each test runs pytest itself, in up to three processes

ROOT = Path(__file__).resolve().parents[1]
#: Q2's and Q6's visible tests (their hidden blocks left out, to stay fast)
TESTS = ["tests/questions/test_q2_bayes.py", "tests/questions/test_q6_rewards.py", "-m", "not hidden"]


def _pytest(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", "-rA", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)


def _table(stdout: str) -> list[str]:
    """The points table's rows (question, tests passed, points), spaces collapsed."""
    rows = stdout.split("points per question", 1)[-1].split("short test summary", 1)[0].splitlines()[2:]
    return [" ".join(r.split()) for r in rows if re.search(r"\d+ / \d+", r)]


@pytest.fixture(scope="module")
def half_done(tmp_path_factory) -> Path:
    """Q2 right, Q6's rewards.py absent: some points, some failures."""
    sub = tmp_path_factory.mktemp("half-done")
    shutil.copyfile(ROOT / "solutions" / "bayes.py", sub / "bayes.py")
    return sub


def test_the_controller_prints_the_table_one_process_prints(half_done):
    one = _pytest(*TESTS, f"--impl={half_done}")
    two = _pytest(*TESTS, f"--impl={half_done}", "-n", "2", "-vv")
    assert one.returncode == two.returncode == 1, (one.stdout[-2000:], two.stdout[-2000:])
    table = _table(two.stdout)
    assert table and table == _table(one.stdout), (_table(one.stdout), table)
    assert any(row.startswith("Beyond one goal") and " 0 / 11 " in row for row in table), table
    assert any(row.startswith("Bayes-optimal") and " 11 / 11 " in row for row in table), table
    # every graded test ran on the same worker (the verbose lines name it: "[gw0] [ 10%] PASSED tests/...")
    workers = re.findall(r"\[(gw\d+)\] \[\s*\d+%\] (?:PASSED|FAILED)", two.stdout)
    assert len(workers) == 16 and len(set(workers)) == 1, workers  # Q2's 6 visible tests and Q6's 10


def test_gradescope_json_is_refused_with_n(tmp_path):
    done = _pytest(*TESTS, "--impl=solutions", "-n", "2", f"--gradescope-json={tmp_path / 'r.json'}")
    assert done.returncode != 0 and "without -n" in done.stdout + done.stderr, done.stdout[-2000:] + done.stderr
    assert not (tmp_path / "r.json").exists()
