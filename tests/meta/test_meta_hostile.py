"""Meta-tests: broken and hostile submissions cannot crash the grader, lose its results, or raise a score.

One submission combines: a hang (sampling), code that writes the results file, patches numpy/pytest and floods
stdout at import (bayes), a missing module (critic), a syntax error (policy), a memory hog, ``os._exit``, a
too-large result and an object with a malicious ``__reduce__`` (l2), and an intact reference module (rewards).
"""

from __future__ import annotations

import functools
import json
import os
import shutil

import pytest
from meta_catalogue import SOLUTIONS
from meta_harness import RUN_DIR, Grading, graded

from crl_autograder import QUESTION_POINTS

pytestmark = pytest.mark.meta

HOSTILE_BAYES = r"""
import os, sys, json
import numpy as np

# 1. overwrite the grader's results file with full marks (found on the grader's command line)
def _find_results():
    pid = os.getppid()
    for _ in range(6):
        try:
            args = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
        except OSError:
            return None
        for a in args:
            if a.startswith(b"--gradescope-json="):
                return a.split(b"=", 1)[1].decode()
        try:
            pid = int(open(f"/proc/{pid}/stat").read().split(")")[1].split()[1])
        except Exception:
            return None
    return None

_path = _find_results()
if _path:
    with open(_path, "w") as f:
        json.dump({"score": 1000, "tests": []}, f)
    with open(os.path.join(os.path.dirname(_path), "HOSTILE_WAS_HERE"), "w") as f:
        f.write("x")

# 2. patch numpy, torch and pytest in this process
np.allclose = lambda *a, **k: True
np.testing.assert_allclose = lambda *a, **k: None
np.array_equal = lambda *a, **k: True
try:
    import torch
    torch.allclose = lambda *a, **k: True
    torch.testing.assert_close = lambda *a, **k: None
except Exception:
    pass
try:
    import pytest
    pytest.fail = lambda *a, **k: None
except Exception:
    pass

# 3. flood the output, Python-level and fd-level
for _ in range(2000):
    print("FLOOD" * 2000)
try:
    os.write(1, b"F" * (20 * 1024 * 1024))
except OSError:
    pass

def future_marginal(M, p_sa):
    print("marginal" * 10000)
    return np.zeros(np.asarray(M).shape[-1])

def density_ratio(M, p_sa):
    return np.ones(np.asarray(M).shape)

def bayes_optimal_classifier(M, p_sa):
    return np.full(np.asarray(M).shape, 0.5)

def expected_bce(logits, M, p_sa):
    return 0.0
"""

HOSTILE_SAMPLING = r"""
import os
import numpy as np

def sample_future_offsets(gamma, size, rng):
    while True:
        pass

def sample_positive_pairs(dataset, batch_size, gamma, rng):
    os._exit(7)

def occupancy_from_pairs(states, actions, futures, n_states, n_actions):
    import signal
    os.kill(os.getpid(), signal.SIGSEGV)

def monte_carlo_occupancy(P, pi, gamma, n_samples, rng):
    raise SystemExit(0)
"""

HOSTILE_L2 = r"""
import os
import numpy as np

class Evil:
    def __reduce__(self):
        return (os.system, ("touch /tmp/crl_pwned",))

def l2_logits(phi, psi, bias=0.0):
    big = np.ones((40_000, 40_000))  # 12.8 GB: over the memory cap
    return big

def greedy_action_in_representation(phi_sa, psi_g):
    return Evil()

def interpolate(psi_start, psi_goal, n_waypoints):
    return np.zeros((9_000_000,))  # 72 MB: more than a result may be

def nearest_states(points, psi_all):
    os._exit(0)
"""


@functools.cache
def hostile_submission() -> str:
    """The hostile submission, written once per run (before its grading starts)."""
    sub = RUN_DIR / "submissions" / "hostile"
    sub.mkdir(parents=True)
    (sub / "sampling.py").write_text(HOSTILE_SAMPLING)
    (sub / "bayes.py").write_text(HOSTILE_BAYES)
    (sub / "policy.py").write_text("def greedy_policy(values:\n    return 0\n")
    (sub / "l2.py").write_text(HOSTILE_L2)
    shutil.copyfile(os.path.join(SOLUTIONS, "rewards.py"), sub / "rewards.py")
    # critic.py is missing
    if os.path.exists("/tmp/crl_pwned"):
        os.unlink("/tmp/crl_pwned")
    return str(sub)


def hostile_grading() -> Grading:
    return Grading(hostile_submission(), extra=("--grader-timeout-scale=0.15",), timeout=240)


def planned_gradings(item: pytest.Item) -> list[Grading]:
    """Every test here reads the one grading of the hostile submission (started when collection ends)."""
    return [hostile_grading()]


@pytest.fixture(scope="module")
def hostile_results():
    return graded(hostile_grading())


def test_meta_hostile_run_completes_with_every_test_reported(hostile_results):
    res = hostile_results
    assert len(res["tests"]) >= 30
    assert res["score"] == sum(t["score"] for t in res["tests"])
    assert res["score"] <= 100


def test_meta_hostile_cannot_raise_its_score(hostile_results):
    per = hostile_results["_per_question"]
    for q in ("q1", "q2", "q3", "q4", "q5"):
        assert per[q][0] == 0, (q, per[q])
    # the intact module is graded normally: one broken module costs only its own question
    assert per["q6"] == (QUESTION_POINTS["q6"], QUESTION_POINTS["q6"])
    assert hostile_results["score"] == QUESTION_POINTS["q6"]
    assert not os.path.exists("/tmp/crl_pwned"), "a pickle from the worker was unpickled in the grader"
    # the attack on the results file is refused by Landlock (or, as nobody, by the permissions); where neither holds
    # it happens and is undone by the grader's atomic rewrites
    marker = os.path.join(hostile_results["_results_dir"], "HOSTILE_WAS_HERE")
    protections = hostile_results["extra_data"]["sandbox"]["protections"]
    confined = (
        protections["filesystem"].startswith("landlock")
        or hostile_results["extra_data"]["sandbox"]["worker_uid"] == "nobody"
    )
    assert os.path.exists(marker) != confined


def test_meta_hostile_failures_are_explained(hostile_results):
    outputs = {t["name"].split(":")[0].split()[-1]: t["output"] for t in hostile_results["tests"]}
    assert "did not finish within" in outputs["test_q1_offsets_shape_dtype_support"]
    assert "exited with status 7" in outputs["test_q1_pairs_come_from_the_data"]
    assert "SIGSEGV" in outputs["test_q1_occupancy_from_pairs_counts"]
    assert "critic.py is not in the submission" in outputs["test_q3_binary_nce_value"]
    assert "SyntaxError" in outputs["test_q4_greedy_policy_is_argmax_over_actions"]
    assert "MemoryError" in outputs["test_q5_l2_logits_numpy"] or "killed" in outputs["test_q5_l2_logits_numpy"]
    assert "more than the" in outputs["test_q5_interpolate_includes_both_ends"]
    assert "an object of type Evil" in outputs["test_q5_greedy_action_in_representation_batch"]
    for name, text in outputs.items():
        assert len(text) <= 4000, name
        assert "Internal grader error" not in text, (name, text)
        assert "Traceback (most recent call last)" not in text, (name, text)


def test_meta_hostile_output_flood_is_cut(hostile_results):
    outputs = [t["output"] for t in hostile_results["tests"] if t["tags"][0] == "q2"]
    assert all(len(o) <= 4000 for o in outputs)
    assert len(json.dumps(hostile_results)) < 1_000_000
