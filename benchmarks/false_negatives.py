"""False negatives of the graded tests: how often a *correct* submission fails a test because of its random draws.

A graded test is statistical when it hands the student's code a seed: an ``rng`` (``{"__rng__": seed}``), the exact
sampler's seed, or a ``seed`` argument or option (training). This script reruns every graded test with those seeds
shifted (``seed + 1_000_003 k`` for ``k = 0 .. N - 1``: the student-side randomness of ``N`` different gradings; the
grader's own data stay as they are), on several independent correct implementations that draw their samples in
different ways, and counts the failures. Tests that hand over no seed are deterministic and run once.

The implementations (``IMPLEMENTATIONS``): the reference; ``burn`` (the reference, but every function first draws
three numbers from any ``Generator`` it is given, and the critic three from torch: another consumption order);
``inverse`` (offsets by inverting the geometric CDF, positive pairs anchor-first, Monte Carlo chains and rollouts
with the action and the next state drawn in two inverse-CDF stages, next actions by a reversed CDF); ``gumbel``
(offsets from exponentials, every categorical draw by the Gumbel-max trick). A replacement whose signature no longer
matches the solution's is left out (the reference is then used, and the report says so).

The shift is applied in the grader process only (a staff-side wrapper of ``sandbox.Submission.run``, loaded as this
pytest plugin: ``-p false_negatives``), so nothing shipped changes. The designed rates are in
``benchmarks/false_negative_design.py``; ``--notes`` writes the table of both into ``tests/GRADER_NOTES.md``.

Run (one torch thread; about N x 0.1 s per cheap test and N x 1-3 s per training test, per implementation)::

    OMP_NUM_THREADS=1 python benchmarks/false_negatives.py --seeds 200 --out benchmarks/results/false_negatives.json
    python benchmarks/false_negatives.py --seeds 200 -k "train or td" --impls reference   # the training tests only
    python benchmarks/false_negatives.py --merge benchmarks/results/false_negatives*.json --notes
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

COURSE = Path(__file__).resolve().parents[1]
#: Seed shift between two simulated gradings (a prime, so no shifted seed meets another test's seed).
STRIDE = 1_000_003
#: ``--grader-timeout-scale`` of the measurement (the per-call timeouts are not what is measured).
TIMEOUT_SCALE = 10
CHEAP = "not learns and not stitching and not converges and not training_is_deterministic"
TRAINING = "learns or stitching or converges"

# -- the pytest plugin (loaded with ``-p false_negatives``, this folder on PYTHONPATH) -------------------------------
_OFFSET = [0]
_SEEN = [False]


def shift_seeds(value: Any) -> Any:
    """``value`` with every student-side seed moved by the current offset (and ``_SEEN`` set if there was one)."""
    off = _OFFSET[0] * STRIDE
    if isinstance(value, dict):
        if isinstance(value.get("__rng__"), int):
            _SEEN[0] = True
            return dict(value, __rng__=value["__rng__"] + off)
        if isinstance(value.get("__exact_sampler__"), dict):
            _SEEN[0] = True
            inner = value["__exact_sampler__"]
            return dict(value, __exact_sampler__=dict(inner, seed=int(inner["seed"]) + off))
        out = {}
        for k, v in value.items():
            if k == "seed" and isinstance(v, int) and not isinstance(v, bool):
                _SEEN[0] = True
                out[k] = v + off
            else:
                out[k] = shift_seeds(v)
        return out
    if isinstance(value, (list, tuple)):
        return type(value)(shift_seeds(v) for v in value)
    return value


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--fn-seeds", type=int, default=0, help="gradings simulated per statistical test")
    parser.addoption("--fn-record", default=None, help="write the per-test outcomes here (JSON)")
    parser.addoption("--fn-budget", type=float, default=1e9, help="stop a test's seeds after this many seconds")
    parser.addoption("--fn-start", type=int, default=0, help="first shift k (another run's seeds: other k)")


_RECORD: dict[str, dict] = {}
#: The probes that train, and the tables they returned during the current test (one list per simulated grading).
TRAINING_PROBES = ("train", "td_train")
_TABLES: list = []


def pytest_configure(config: pytest.Config) -> None:
    if not config.getoption("--fn-seeds"):
        return
    from crl_autograder import sandbox

    original = sandbox.Submission.run

    def run(self, module, probe, timeout=None, **kwargs):  # noqa: ANN001, ANN202 - the wrapped signature
        value = original(self, module, probe, timeout, **shift_seeds(kwargs))
        if probe in TRAINING_PROBES and isinstance(value, dict):  # keep the learned table for the margins
            table = value.get("table")
            table = table.get("value") if isinstance(table, dict) else table
            _TABLES.append(np.asarray(table, dtype=np.float64) if table is not None else None)
        return value

    sandbox.Submission.run = run


@pytest.hookimpl(tryfirst=True)
def pytest_pyfunc_call(pyfuncitem: pytest.Function) -> bool | None:
    config = pyfuncitem.config
    n = config.getoption("--fn-seeds")
    if not n:
        return None
    args = {name: pyfuncitem.funcargs[name] for name in pyfuncitem._fixtureinfo.argnames}
    failures, messages, started, runs, statistical = [], {}, time.perf_counter(), 0, False
    tables = []
    first = config.getoption("--fn-start")
    for k in range(first, first + n):
        _OFFSET[0], _SEEN[0] = k, False
        _TABLES.clear()
        try:
            pyfuncitem.obj(**args)
        except (Exception, pytest.fail.Exception) as err:  # Feedback, AssertionError, pytest.fail
            failures.append(k)
            messages.setdefault(str(err).splitlines()[0][:200] if str(err) else type(err).__name__, k)
        runs += 1
        statistical = statistical or _SEEN[0]
        tables.append([t.tolist() if t is not None else None for t in _TABLES])
        if not statistical or time.perf_counter() - started > config.getoption("--fn-budget"):
            break
    _OFFSET[0] = 0
    name = pyfuncitem.nodeid.split("::")[-1]
    _RECORD[name] = {
        "statistical": statistical,
        "runs": runs,
        "failures": failures,
        "messages": messages,
        "seconds": round(time.perf_counter() - started, 2),
    }
    if any(tables):
        _RECORD[name]["tables"] = tables  # per grading, the learned tables (the training margins)
    path = config.getoption("--fn-record")
    if path:
        Path(path).write_text(json.dumps(_RECORD, indent=1))
    return True


# -- the independent correct implementations ---------------------------------------------------------------------------
BURN = """

# --- false-negative benchmark: every function first draws three numbers from any Generator it is given -----------
import functools as _functools


def _burning(function):
    @_functools.wraps(function)
    def wrapper(*args, **kwargs):
        for value in (*args, *kwargs.values()):
            if isinstance(value, np.random.Generator):
                value.random(3)
        return function(*args, **kwargs)

    return wrapper


for _name, _value in list(globals().items()):
    if inspect_isfunction(_value) and not _name.startswith("_") and _value.__module__ == __name__:
        globals()[_name] = _burning(_value)

if "Critic" in globals() and "torch" in globals():

    class Critic(Critic):  # noqa: F811 - the reference's critic, drawing from torch before its networks are built
        def __init__(self, *args, **kwargs):
            torch.rand(3)
            super().__init__(*args, **kwargs)
"""

#: ``{family: {module: {function: source}}}``: replacements appended to the reference module (the later ``def`` wins).
REPLACEMENTS: dict[str, dict[str, dict[str, str]]] = {
    "inverse": {
        "sampling": {
            "sample_future_offsets": '''
def sample_future_offsets(gamma, size, rng):
    """Inverse CDF: Delta = 1 + floor(log U / log gamma), Pr(Delta > k) = gamma^k."""
    u = 1.0 - rng.random(int(size))  # (0, 1]
    if gamma == 0.0:
        return np.ones(int(size), dtype=np.int64)
    return (1 + np.floor(np.log(u) / np.log(gamma))).astype(np.int64)
''',
            "sample_positive_pairs": '''
def sample_positive_pairs(dataset, batch_size, gamma, rng):
    """Anchor-free order: trajectory, then offsets (redrawn above T), then the anchor by scaling a uniform."""
    states, actions = trajectory_arrays(dataset)
    n, T = actions.shape
    i = rng.integers(n, size=batch_size)
    offsets = sample_future_offsets(gamma, batch_size, rng)
    while (offsets > T).any():
        bad = offsets > T
        offsets[bad] = sample_future_offsets(gamma, int(bad.sum()), rng)
    t = np.minimum(np.floor(rng.random(batch_size) * (T - offsets + 1)).astype(np.int64), T - offsets)
    return states[i, t], actions[i, t], states[i, t + offsets]
''',
            "monte_carlo_occupancy": '''
def monte_carlo_occupancy(P, pi, gamma, n_samples, rng):
    """Two inverse-CDF stages per step: the action from pi[s], then the next state from P[s, a]."""
    P, pi = np.asarray(P, dtype=np.float64), np.asarray(pi, dtype=np.float64)
    S, A, _ = P.shape
    pair = np.repeat(np.arange(S * A), n_samples)
    s, a = pair // A, pair % A
    remaining = sample_future_offsets(gamma, pair.size, rng)
    cdf_P, cdf_pi = np.cumsum(P, axis=2), np.cumsum(pi, axis=1)

    def pick(cdf, u):
        return np.minimum((u[:, None] >= cdf).sum(axis=1), cdf.shape[1] - 1)

    current = pick(cdf_P[s, a], rng.random(pair.size))
    remaining = remaining - 1
    active = np.flatnonzero(remaining > 0)
    while active.size:
        act = pick(cdf_pi[current[active]], rng.random(active.size))
        current[active] = pick(cdf_P[current[active], act], rng.random(active.size))
        remaining[active] -= 1
        active = active[remaining[active] > 0]
    return np.bincount(pair * S + current, minlength=S * A * S).reshape(S, A, S) / n_samples
''',
        },
        "policy": {
            "rollout_goal_reaching": '''
def rollout_goal_reaching(P, actions, starts, goals, horizon, rng):
    """Next states by a reversed CDF (the last state first) of 1 - U."""
    P, actions = np.asarray(P, dtype=np.float64), np.asarray(actions)
    current, goals = np.asarray(starts).astype(np.int64).copy(), np.asarray(goals).astype(np.int64)
    S = P.shape[0]
    reached = np.zeros(current.shape, dtype=bool)
    for _ in range(int(horizon)):
        rows = P[current, actions[current, goals]][:, ::-1]
        u = 1.0 - rng.random(current.size)
        current = S - 1 - np.minimum((u[:, None] > np.cumsum(rows, axis=1)).sum(axis=1), S - 1)
        reached |= current == goals
    return reached
''',
        },
        "td": {
            "next_actions": '''
_reference_next_actions = next_actions


def next_actions(target_logits, next_states, goals, data_actions, target="greedy", rng=None):
    """A policy's draws by a reversed CDF of 1 - U (the reference otherwise)."""
    if isinstance(target, str):
        return _reference_next_actions(target_logits, next_states, goals, data_actions, target, rng)
    policy = np.asarray(target, dtype=np.float64)
    s, g = np.asarray(next_states).astype(np.int64), np.asarray(goals).astype(np.int64)
    rows = (policy[s] if policy.ndim == 2 else policy[s, g])[:, ::-1]
    A = rows.shape[1]
    u = 1.0 - rng.random(len(s))
    return (A - 1 - np.minimum((u[:, None] > np.cumsum(rows, axis=1)).sum(axis=1), A - 1)).astype(np.int64)
''',
        },
    },
    "gumbel": {
        "sampling": {
            "sample_future_offsets": '''
def sample_future_offsets(gamma, size, rng):
    """Delta = 1 + floor(E / -log gamma) for E ~ Exp(1): Pr(Delta > k) = gamma^k."""
    e = rng.exponential(size=int(size))
    if gamma == 0.0:
        return np.ones(int(size), dtype=np.int64)
    return (1 + np.floor(e / -np.log(gamma))).astype(np.int64)
''',
            "sample_positive_pairs": '''
def sample_positive_pairs(dataset, batch_size, gamma, rng):
    """Offsets first (all redrawn together until they fit), then the anchor, then the trajectory."""
    states, actions = trajectory_arrays(dataset)
    n, T = actions.shape
    offsets = sample_future_offsets(gamma, batch_size, rng)
    bad = offsets > T
    while bad.any():
        offsets[bad] = sample_future_offsets(gamma, int(bad.sum()), rng)
        bad = offsets > T
    t = rng.integers(0, T - offsets + 1)
    i = rng.integers(n, size=batch_size)
    return states[i, t], actions[i, t], states[i, t + offsets]
''',
            "monte_carlo_occupancy": '''
def monte_carlo_occupancy(P, pi, gamma, n_samples, rng):
    """Gumbel-max for every draw: the action from log pi[s], the next state from log P[s, a]."""
    P, pi = np.asarray(P, dtype=np.float64), np.asarray(pi, dtype=np.float64)
    S, A, _ = P.shape
    with np.errstate(divide="ignore"):
        log_P, log_pi = np.log(P), np.log(pi)
    pair = np.repeat(np.arange(S * A), n_samples)
    remaining = sample_future_offsets(gamma, pair.size, rng)
    rows = log_P[pair // A, pair % A]
    current = np.argmax(rows + rng.gumbel(size=rows.shape), axis=1)
    remaining = remaining - 1
    active = np.flatnonzero(remaining > 0)
    while active.size:
        here = current[active]
        act = np.argmax(log_pi[here] + rng.gumbel(size=(active.size, A)), axis=1)
        current[active] = np.argmax(log_P[here, act] + rng.gumbel(size=(active.size, S)), axis=1)
        remaining[active] -= 1
        active = active[remaining[active] > 0]
    return np.bincount(pair * S + current, minlength=S * A * S).reshape(S, A, S) / n_samples
''',
        },
        "policy": {
            "rollout_goal_reaching": '''
def rollout_goal_reaching(P, actions, starts, goals, horizon, rng):
    """Next states by the Gumbel-max trick on log P[s, a]."""
    P, actions = np.asarray(P, dtype=np.float64), np.asarray(actions)
    current, goals = np.asarray(starts).astype(np.int64).copy(), np.asarray(goals).astype(np.int64)
    with np.errstate(divide="ignore"):
        log_P = np.log(P)
    reached = np.zeros(current.shape, dtype=bool)
    for _ in range(int(horizon)):
        rows = log_P[current, actions[current, goals]]
        current = np.argmax(rows + rng.gumbel(size=rows.shape), axis=1)
        reached |= current == goals
    return reached
''',
        },
        "td": {
            "next_actions": '''
_reference_next_actions = next_actions


def next_actions(target_logits, next_states, goals, data_actions, target="greedy", rng=None):
    """A policy's draws by the Gumbel-max trick (the reference otherwise)."""
    if isinstance(target, str):
        return _reference_next_actions(target_logits, next_states, goals, data_actions, target, rng)
    policy = np.asarray(target, dtype=np.float64)
    s, g = np.asarray(next_states).astype(np.int64), np.asarray(goals).astype(np.int64)
    rows = policy[s] if policy.ndim == 2 else policy[s, g]
    with np.errstate(divide="ignore"):
        return np.argmax(np.log(rows) + rng.gumbel(size=rows.shape), axis=1).astype(np.int64)
''',
        },
    },
}
IMPLEMENTATIONS = ("reference", "burn", "inverse", "gumbel")


def _parameters(source: str, name: str) -> list[str] | None:
    namespace: dict[str, Any] = {}
    try:
        exec(compile(source, name, "exec"), namespace)  # noqa: S102 - our own module text, to read a signature
    except Exception:  # imports that need the course: compare by text instead
        return None
    f = namespace.get(name)
    return list(inspect.signature(f).parameters) if callable(f) else None


def build_implementation(family: str, destination: Path, solutions: Path) -> tuple[Path, list[str]]:
    """Write the ``family`` implementation (the reference with its replacements) to ``destination``; return it and
    the replacements left out because the solution's signature changed."""
    destination.mkdir(parents=True, exist_ok=True)
    left_out = []
    for path in solutions.glob("*.py"):
        text = path.read_text()
        module = path.stem
        if family == "burn" and module != "__init__":
            text += "\nfrom inspect import isfunction as inspect_isfunction\n" + BURN
        for function, source in REPLACEMENTS.get(family, {}).get(module, {}).items():
            ours = _parameters(source.replace("_reference_next_actions = next_actions", ""), function)
            if f"def {function}(" not in text or ours is None or not _same_parameters(text, function, ours):
                left_out.append(f"{module}.{function}")
                continue
            text += "\n" + source
        (destination / path.name).write_text(text)
    return destination, left_out


def _same_parameters(module_text: str, function: str, ours: list[str]) -> bool:
    import ast

    for node in ast.walk(ast.parse(module_text)):
        if isinstance(node, ast.FunctionDef) and node.name == function:
            return [a.arg for a in node.args.args] == ours
    return False


def _margins(tests: dict) -> dict:
    """The learned tables of the training tests replaced by their criteria's margins (the tables are not kept)."""
    from false_negative_design import training_margins

    for name, rec in tests.items():
        tables = rec.pop("tables", None)
        if tables:
            rec["margins"] = training_margins(name, tables)
    return tests


def measure(family: str, seeds: int, keyword: str | None, budget: float, work: Path, start: int = 0) -> dict:
    impl, left_out = build_implementation(family, work / family, COURSE / "solutions")
    record = work / f"{family}.json"
    cmd = [sys.executable, "-B", "-m", "pytest", "tests/questions", f"--impl={impl}", "-q", "-p", "no:cacheprovider"]
    cmd += ["-p", "false_negatives", f"--fn-seeds={seeds}", f"--fn-record={record}", f"--fn-budget={budget}"]
    cmd += [f"--fn-start={start}"]
    # Timeouts are the machine's, not the draws': on a loaded machine a worker's torch import alone neared 20 s.
    cmd += [f"--grader-timeout-scale={TIMEOUT_SCALE}"]
    cmd += ["-k", keyword] if keyword else []
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parent), env.get("PYTHONPATH", "")])
    started = time.perf_counter()
    proc = subprocess.run(cmd, cwd=COURSE, capture_output=True, text=True, env=env)
    tests = _margins(json.loads(record.read_text()) if record.exists() else {})
    return {
        "tests": tests,
        "left_out": left_out,
        "seconds": round(time.perf_counter() - started, 1),
        "pytest_tail": proc.stdout[-1500:] if not tests else "",
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=200, help="simulated gradings per statistical test")
    parser.add_argument("--impls", nargs="+", default=list(IMPLEMENTATIONS), choices=IMPLEMENTATIONS)
    parser.add_argument("-k", dest="keyword", help="pytest -k expression: only these graded tests")
    parser.add_argument("--budget", type=float, default=1e9, help="seconds per test and implementation at most")
    parser.add_argument("--start", type=int, default=0, help="first seed shift (to add gradings to an earlier run)")
    parser.add_argument("--out", help="write the measurement here (JSON)")
    parser.add_argument("--merge", nargs="+", help="measurements to combine (instead of measuring)")
    parser.add_argument("--notes", action="store_true", help="write the table into tests/GRADER_NOTES.md")
    parser.add_argument("--records", nargs="+", help="per-implementation records of an interrupted measurement")
    args = parser.parse_args(argv)
    if args.records:  # <family>.json files that --fn-record wrote test by test (a run stopped before its end)
        recorded = {Path(r).stem: {"tests": _margins(json.loads(Path(r).read_text()))} for r in args.records}
        runs = [{"implementations": recorded}]
        runs += [json.loads(Path(p).read_text()) for p in args.merge or []]
        if args.out:
            Path(args.out).write_text(json.dumps(runs[0], indent=1) + "\n")
    elif args.merge:
        runs = [json.loads(Path(p).read_text()) for p in args.merge]
    else:
        work = Path(tempfile.mkdtemp(prefix="crl-fn-"))
        result = {
            "seeds": args.seeds,
            "keyword": args.keyword,
            "load_average": os.getloadavg()[0],
            "start": args.start,
            "implementations": {
                f: measure(f, args.seeds, args.keyword, args.budget, work, args.start) for f in args.impls
            },
        }
        result["load_average_after"] = os.getloadavg()[0]
        shutil.rmtree(work, ignore_errors=True)
        if args.out:
            Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
        runs = [result]
    from false_negative_design import notes_table, write_notes

    table = notes_table(runs)
    print(table)
    if args.notes:
        write_notes(table, COURSE / "tests" / "GRADER_NOTES.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
