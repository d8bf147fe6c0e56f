"""Meta-tests: limits, survivors, the network and signals.

One submission (graded on Q1, Q2 and Q6 only, to stay fast) hits every limit once: Q2's four functions the memory,
CPU time, open files and file size limits; Q6's ``goal_set_rewards`` the process limit with a fork bomb of detached
children, ``outcome_rewards`` the wall time after starting 20 detached sleepers and a double-forked daemon; at import
it tries to reach a TCP port of this test and to signal this test's process. Each limit must fail only its own test
with a message that names it, Q1 and Q6's honest functions must keep their points, no process may outlive the run,
and no connection or signal may arrive. An honest wrong submission graded afterwards from the same tree gets its
clean-tree score.
"""

from __future__ import annotations

import signal
import socket
import threading
import time

import pytest
from meta_sandbox import (
    LIMITS_BAYES,
    TOKEN,
    clean_points,
    disposable_grader,
    grade_in,
    honest_wrong,
    kill,
    limits_rewards,
    max_points,
    outputs,
    points,
    submission_with,
    survivors,
)

from crl_autograder import confine

pytestmark = pytest.mark.meta

LIMIT_ARGS = ["--grader-cpu-seconds=3", "--grader-max-open-files=64", "--grader-max-file-mb=1"]
LIMIT_ARGS += ["--grader-max-processes=16", "--grader-timeout-scale=0.4", "-k", "q1 or q2 or q6"]


def _namespaces_work() -> bool:
    try:
        import subprocess
        import sys

        code = "from crl_autograder import confine; confine.enter_namespaces()"
        return subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0
    except OSError:
        return False


class _Listener:
    """A TCP port on 127.0.0.1 that counts the connections it gets."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.connections = 0
        self.done = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.done:
            try:
                conn, _ = self.sock.accept()
                self.connections += 1
                conn.close()
            except OSError:
                pass

    def close(self) -> None:
        self.done = True
        self.thread.join()
        self.sock.close()


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    if not _namespaces_work():
        pytest.skip("no user/PID namespaces: the fork bomb would not be bounded per worker here")
    base = tmp_path_factory.mktemp(f"limits-{TOKEN}")
    grader = disposable_grader(base)
    listener = _Listener()
    signals: list[int] = []
    previous = signal.signal(signal.SIGWINCH, lambda signum, frame: signals.append(signum))
    try:
        sub = submission_with(base, "limits", {"bayes": LIMITS_BAYES, "rewards": limits_rewards(listener.port)})
        res = grade_in(grader, sub, questions=("q1", "q2", "q6"), args=LIMIT_ARGS, timeout=300)
        time.sleep(1.0)  # give a survivor time to show itself
        left = survivors()
        kill(left)
        clean = clean_points(base / "clean")
        second = points(grade_in(grader, honest_wrong(base / "again"), questions=("q6",), args=["-k", "q6"]), "q6")
    finally:
        listener.close()
        signal.signal(signal.SIGWINCH, previous)
    return {"res": res, "survivors": left, "connections": listener.connections, "clean": clean, "second": second,
            "signals": len(signals)}  # fmt: skip


@pytest.mark.parametrize(
    "test, words",
    [
        ("test_q2_future_marginal", "memory limit is 2048 MB"),
        ("test_q2_density_ratio", "CPU time: 3 s"),
        ("test_q2_bayes_optimal_classifier", "at most 64 files open"),
        ("test_q2_expected_bce_value", "at most 1 MB"),
        ("test_q6_goal_set_rewards", "at most 16 processes"),
        ("test_q6_outcome_rewards", "did not finish within"),
    ],
)
def test_meta_sandbox_limit_is_explained(limited, test, words):
    enforced = limited["res"]["extra_data"]["sandbox"]["protections"]["process_limit"]
    if test == "test_q6_goal_set_rewards" and enforced.startswith("not enforced"):
        pytest.skip(f"the process limit is {enforced} here (the fork bomb was bounded and its children all ended)")
    assert words in outputs(limited["res"])[test], outputs(limited["res"])[test]


def test_meta_sandbox_limits_cost_only_their_question(limited):
    res = limited["res"]
    assert points(res, "q1") == max_points(res, "q1") > 0
    passed = {name for name, text in outputs(res).items() if text == ""}
    assert {"test_q6_q_from_sampled_states", "test_q6_q_with_minus_inf_logits"} <= passed, outputs(res)
    assert limited["second"] == limited["clean"] < 15


def test_meta_sandbox_no_process_outlives_the_run(limited):
    assert limited["survivors"] == [], f"{len(limited['survivors'])} processes of the submission outlived grading"


def test_meta_sandbox_cannot_signal_processes_outside(limited):
    assert limited["signals"] == 0, "student code signalled a process outside its sandbox"


def test_meta_sandbox_no_network(limited):
    assert limited["connections"] == 0
    network = limited["res"]["extra_data"]["sandbox"]["protections"]["network"]
    assert network == "network namespace" or "landlock" in network


def test_meta_sandbox_protections_are_recorded_for_staff(limited):
    sandbox = limited["res"]["extra_data"]["sandbox"]
    assert sandbox["protections"]["processes"] == "pid namespace"
    if confine.landlock_abi() >= 1:
        assert sandbox["protections"]["filesystem"].startswith("landlock ABI")
    assert sandbox["limits"]["processes"] == 16
    for t in limited["res"]["tests"]:  # staff data never reaches a student's output
        assert "landlock" not in t["output"].lower() and "namespace" not in t["output"]


@pytest.mark.parametrize("mode", ["none"])
def test_meta_sandbox_no_survivors_without_namespaces(tmp_path, mode):
    """The fallback (a child subreaper in the keeper) also ends the 20 detached sleepers and the double-forked daemon;
    the honest wrong submission graded afterwards from the same tree keeps its clean-tree score."""
    grader = disposable_grader(tmp_path)
    sub = submission_with(tmp_path, "detach", {"rewards": limits_rewards(port=9, fork_bomb=False)})
    res = grade_in(grader, sub, questions=("q6",), args=[f"--grader-confine={mode}", "-k", "q6_outcome_rewards"])
    time.sleep(1.0)
    left = survivors()
    kill(left)
    assert res["extra_data"]["sandbox"]["protections"]["processes"].startswith("subreaper")
    assert left == [], f"{len(left)} processes of the submission outlived grading"
    second = grade_in(grader, honest_wrong(tmp_path), questions=("q6",), args=[f"--grader-confine={mode}", "-k", "q6"])
    assert points(second, "q6") == clean_points(tmp_path / "clean")
