"""The delegation guard (``crl_autograder/delegation.py``): inside a worker, a student's file may not call the course's
truth, however it reaches it, while given code and the registry's allowed helpers keep working.

Each test runs a small submission in a real worker (``sandbox.Submission``), as the graded tests do. The meta test
at the end grades a whole delegating Q2 through the plugin.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from crl_autograder import delegation, sandbox

ROOT = Path(__file__).resolve().parents[1]

#: A Q4 file (``policy.py``): registered parts and helpers that reach the truth in every obvious way.
POLICY = '''
import functools
import importlib
import importlib.util
import sys
import threading

import numpy as np

import gridworlds
from gridworlds import exact
from gridworlds.exact import goal_values as renamed_values
from scaffolding import checks, loops
from gridworlds.data import collect_trajectories


def ratio_step(P, actions, gamma):  # the registry allows goal_values here, also through a helper of its own
    return _values(P, actions, gamma)


def _values(P, actions, gamma):
    return renamed_values(P, actions, gamma)


def greedy_policy(P, actions, gamma):  # the same helper, from a part that may not use goal_values
    return _values(P, actions, gamma)


def by_alias(P, actions, gamma):
    f = exact.goal_values
    return f(P, actions, gamma)


def by_importlib(P, actions, gamma):
    return importlib.import_module("gridworlds.exact").goal_values(P, actions, gamma)


def by_partial_and_map(P, actions, gamma):
    return list(map(functools.partial(exact.goal_values, P), [actions], [gamma]))[0]


def by_vectorize(P, actions, gamma):
    return np.vectorize(lambda g: exact.goal_values(P, actions, g).sum())(np.array([gamma]))


def by_reload(P, actions, gamma):
    return importlib.reload(exact).goal_values(P, actions, gamma)


def by_fresh_copy(P, actions, gamma):
    spec = importlib.util.spec_from_file_location("my_exact", exact.__file__)
    mine = importlib.util.module_from_spec(spec)
    sys.modules["my_exact"] = mine
    spec.loader.exec_module(mine)
    return mine.goal_values(P, actions, gamma)


def by_thread(P, actions, gamma):
    out = []
    t = threading.Thread(target=lambda: out.append(exact.goal_values(P, actions, gamma)))
    t.start()
    t.join()
    return out[0] if out else "the thread failed"


def caught_then_retried(P, actions, gamma):
    try:
        exact.goal_values(P, actions, gamma)
    except Exception:
        pass
    return exact.goal_values(P, actions, gamma)


def by_given_wrapper(P, actions, gamma):
    return loops.evaluate_policy_exact(P, actions, gamma)


def by_grader(P, actions, gamma):
    from crl_autograder import registry

    return registry.question("q4")


def by_compare(P, actions, gamma):
    from crl_compare import impl

    return impl.load_module("solutions", "policy")  # refused on entry, before it runs


def switch_guard_off(P, actions, gamma):
    import sys

    sys.settrace(None)
    return exact.goal_values(P, actions, gamma)


def given_code_and_validators(P, actions, gamma):
    """Given code that calls the truth itself, and the truth's validators: all allowed."""
    gamma = exact.check_gamma(gamma)
    checks.check_gamma(gamma)
    env = gridworlds.make("open", size=3)
    data = collect_trajectories(env, gridworlds.uniform_policy(9, 5), 2, 3, seed=0)
    table = loops.goal_conditioned_table(actions, P.shape[1])
    return float(data.states.sum() + table.sum())


def prints_and_warns(P, actions, gamma):
    """A correct part that prints and triggers a numpy warning: the worker's capture of both is not the truth."""
    import sys
    import warnings

    print("debugging output", gamma)
    print("to stderr", file=sys.stderr)
    with np.errstate(divide="warn"):
        np.log(np.zeros(1))
    warnings.warn("a student's own warning")
    return float(gamma)


class Holder:
    def method(self, P, actions, gamma):
        return exact.goal_values(P, actions, gamma)


def by_method(P, actions, gamma):
    return Holder().method(P, actions, gamma)
'''

REFUSED = {
    "greedy_policy": "Q4 greedy_policy",
    "by_alias": "Q4 by_alias",
    "by_importlib": "Q4 by_importlib",
    "by_partial_and_map": "Q4 by_partial_and_map",
    "by_vectorize": "Q4 by_vectorize",
    "by_reload": "Q4 by_reload",
    "by_fresh_copy": "Q4 by_fresh_copy",
    "by_thread": "Q4 by_thread",
    "caught_then_retried": "Q4 caught_then_retried",
    "by_given_wrapper": "Q4 by_given_wrapper called scaffolding.loops.evaluate_policy_exact",
    "by_grader": "Q4 by_grader called crl_autograder.registry.question",
    "by_compare": "Q4 by_compare called crl_compare.impl.load_module",
    "by_method": "Q4 by_method",
}


def _mdp() -> tuple[np.ndarray, np.ndarray, float]:
    P = np.zeros((2, 2, 2))
    P[:, 0, 0] = P[:, 1, 1] = 1.0  # action a moves to state a
    return P, np.array([[0, 1], [0, 1]]), 0.5


@pytest.fixture(scope="module")
def policy_submission(tmp_path_factory):
    folder = tmp_path_factory.mktemp("delegating")
    (folder / "policy.py").write_text(textwrap.dedent(POLICY))
    (folder / "bayes.py").write_text("from gridworlds import exact\nexact.marginal([[[1.0]]], [[1.0]])\n")
    sub = sandbox.Submission(str(folder), label="delegating")
    yield sub
    sub.close()


@pytest.mark.parametrize("func", sorted(REFUSED))
def test_calls_into_the_truth_are_refused(policy_submission, func):
    P, actions, gamma = _mdp()
    with pytest.raises(sandbox.StudentFailure) as failure:
        policy_submission.run("policy", "call", func=func, args=[P, actions, gamma])
    info = failure.value.info
    assert info["type"] == "DelegationError", info
    assert delegation.PHRASE in info["message"] and REFUSED[func] in info["message"], info["message"]
    assert "policy.py" in info["traceback"], info  # where, in the student's own file


@pytest.mark.parametrize("func", ["ratio_step", "given_code_and_validators", "prints_and_warns"])
def test_given_code_validators_and_allowed_helpers_still_work(policy_submission, func):
    P, actions, gamma = _mdp()
    value = policy_submission.run("policy", "call", func=func, args=[P, actions, gamma])
    if func == "prints_and_warns":
        assert value == gamma
    elif func != "given_code_and_validators":  # V[s, g] of "move to g": (1 - gamma) at g already ... by hand:
        # from s, action g reaches g at t = 1 and stays: V = (1 - gamma) sum_t gamma^t = 1 on every entry.
        np.testing.assert_allclose(value, np.ones((2, 2)))


def test_the_guard_cannot_be_switched_off(policy_submission):
    P, actions, gamma = _mdp()
    with pytest.raises(sandbox.StudentFailure) as failure:
        policy_submission.run("policy", "call", func="switch_guard_off", args=[P, actions, gamma])
    assert "may not call sys.settrace" in failure.value.info["message"]
    # and the worker keeps guarding the next call
    with pytest.raises(sandbox.StudentFailure, match="DelegationError|compute this itself"):
        policy_submission.run("policy", "call", func="by_alias", args=[P, actions, gamma])


def test_a_call_at_import_time_is_refused(policy_submission):
    with pytest.raises(sandbox.StudentFailure) as failure:
        policy_submission.run("bayes", "call", func="future_marginal", args=[])
    info = failure.value.info
    assert info["kind"] == "import" and "bayes.py (at import time) called gridworlds.exact.marginal" in info["message"]


def test_every_allowed_helper_names_a_real_function_of_a_real_part():
    """A helper is a function of ``gridworlds.exact`` or of a module the grader supplies to that question
    (``given_siblings``)."""
    import importlib

    from crl_autograder.registry import QUESTIONS

    for q in QUESTIONS:
        allowed_modules = {"gridworlds.exact", *q.given_siblings.values()}
        for part, helpers in q.allowed_helpers.items():
            assert part in q.parts, f"{q.id}: allowed_helpers names {part!r}, which is not one of its parts"
            for helper in helpers:
                module, _, name = helper.rpartition(".")
                assert module in allowed_modules and callable(getattr(importlib.import_module(module), name, None)), (
                    f"{q.id} {part}: allowed helper {helper!r} is not a function of {sorted(allowed_modules)}"
                )


def test_the_given_q1_samplers_follow_q1s_law():
    """``crl_autograder.given_q1`` (what Q8 reuses while graded) draws Q1's law: its pairs' frequencies match the
    law enumerated over every (i, t, Delta) within 6 standard errors at a fixed seed, its offsets the geometric law."""
    import problems

    import gridworlds
    from crl_autograder import given_q1

    env, P = problems.grid("open", 3, 0.0)
    ds = gridworlds.collect_trajectories(env, gridworlds.uniform_policy(*P.shape[:2]), 40, 4, seed=3)
    n = 200_000
    s, a, f = given_q1.sample_positive_pairs(ds, n, 0.7, np.random.default_rng(0))
    states, actions = ds.states, ds.actions
    T = actions.shape[1]
    law = np.zeros((P.shape[0], P.shape[1], P.shape[0]))
    w = 0.7 ** np.arange(T)
    w /= w.sum()
    for k in range(1, T + 1):  # brute force: every (i, t, Delta) with its probability
        for t in range(T - k + 1):
            np.add.at(law, (states[:, t], actions[:, t], states[:, t + k]), w[k - 1] / (T - k + 1) / len(states))
    freq = np.zeros_like(law)
    np.add.at(freq, (s, a, f), 1.0 / n)
    se = np.sqrt(law * (1 - law) / n)
    assert np.all(np.abs(freq - law) <= 6 * se + 1e-12), np.abs(freq - law).max()
    offsets = given_q1.sample_future_offsets(0.7, n, np.random.default_rng(1))
    for k in (1, 2, 3):
        p = 0.3 * 0.7 ** (k - 1)
        assert abs(np.mean(offsets == k) - p) <= 6 * np.sqrt(p * (1 - p) / n)


DELEGATING_Q2 = """
from gridworlds import exact


def future_marginal(M, p_sa):
    return exact.marginal(M, p_sa)


def density_ratio(M, p_sa):
    return exact.ratio(M, p_sa)


def bayes_optimal_classifier(M, p_sa):
    return exact.bayes_classifier(M, p_sa)


def expected_bce(logits, M, p_sa):
    return exact.expected_loss(logits, M, p_sa)
"""


@pytest.mark.meta
def test_meta_delegating_q2_earns_nothing_and_is_told_why(tmp_path):
    """The submission of issue 17 (Q2's parts as one-line calls to the truth, 15/15 before the guard) graded
    through the plugin: no point for a delegating part, and every failure says what happened."""
    (tmp_path / "bayes.py").write_text(DELEGATING_Q2)
    results = tmp_path / "results.json"
    cmd = [sys.executable, "-m", "pytest", "tests/questions/test_q2_bayes.py", "-k", "q2", f"--impl={tmp_path}",
           f"--gradescope-json={results}", "-p", "no:cacheprovider", "-q"]  # fmt: skip
    env = dict(os.environ, OMP_NUM_THREADS="1")
    subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    tests = [t for t in json.loads(results.read_text())["tests"] if "q2" in t.get("tags", [])]
    assert tests, "no Q2 test ran"
    delegated = ("future_marginal", "density_ratio", "bayes_optimal_classifier", "expected_bce")
    for test in tests:
        if any(part in test["output"] for part in delegated):
            assert test["score"] == 0, f"{test['name']} gave {test['score']} points to a delegating part"
            assert delegation.PHRASE in test["output"], test["output"][:600]
    assert sum(t["score"] for t in tests) == 0, [(t["name"], t["score"]) for t in tests if t["score"]]
