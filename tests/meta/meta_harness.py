"""Grade submissions for the meta-tests, fast: many gradings share one warm process, and run two at a time.

What a meta-test asks for is a ``Grading``: a submission directory, the questions, extra pytest options and
environment. ``graded(g)`` returns its results.json (parsed) plus ``_per_question`` {q: (score, max)},
``_returncode``, ``_results_dir``, ``_seconds`` and ``_stdout``.

How it runs (the one mechanism every catalogued mistake goes through):

- **One pristine grader per run.** Every grading runs ``pytest tests/questions`` in one copy of the grader
  (``pristine_grader``: the plugin, the graded tests, gridworlds, scaffolding, crl_compare, as
  ``submission.grader_tree`` lists them), written once per run from the files read when the run started. Edits to
  the working tree during the run (seven people share it) do not reach a grading that already started.
- **One warm driver, a fresh pytest session per submission.** ``grade_many`` starts one driver process
  (``DRIVER``). It imports pytest, the plugin, numpy, torch and every graded test module once (a ``--collect-only``
  session), then ``fork``s one child per grading; each child runs its own complete pytest session (its own
  ``--impl``, results.json, workers and per-question accounting) and exits. No state passes from one submission to
  the next: every child starts from the same untouched parent. What is shared is the 3-4 s of interpreter start,
  imports and test-module loading that a separate process per mutant paid each time.
- **Lanes.** At most ``JOBS`` (env ``CRL_META_JOBS``, default: the CPU count plus one) gradings or other heavy
  subprocesses run at once, across the driver and the tests' own subprocesses (``lane()``: one ``flock`` per lane, so
  it holds across processes). A test's own subprocess gets the next free lane before the driver starts another child.
- **Prefetch.** ``tests/meta/conftest.py`` asks every collected test for the gradings it will need
  (``planned_gradings(item)`` in its module) and starts them all in one driver in the background; the tests then
  only wait for their results. Whatever is in the catalogue is collected, so new mutants are picked up.

``fresh=True`` grades in a plain new ``python -m pytest`` process instead (no driver): the determinism test uses it to
check that the driver's forked sessions grade exactly as a fresh process does.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import functools
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from instructor.grade import test_files

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
QUESTIONS = os.path.join(REPO, "tests", "questions")
#: Gradings (and other heavy subprocesses) at once: one more than the cores, because several meta-tests hold a lane
#: while their subprocess waits (time limits, sleepers, a daemon's delay). Measured on 2 cores, 17 Dec 2026: the meta
#: suite took 285-303 s with 2 lanes and 261 s with 3.
JOBS = max(1, int(os.environ.get("CRL_META_JOBS", (os.cpu_count() or 1) + 1)))
ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"}
#: Where this run keeps its lanes, its pristine grader and its results (removed at exit).
RUN_DIR = Path(tempfile.mkdtemp(prefix="crl-meta-run-"))
atexit.register(shutil.rmtree, RUN_DIR, True)


# -- lanes -----------------------------------------------------------------------------------------------------------
def _lane_files() -> list[Path]:
    lanes = RUN_DIR / "lanes"
    lanes.mkdir(exist_ok=True)
    return [lanes / f"{k}.lock" for k in range(JOBS)]


#: While this folder holds a file, a test of the main process waits for a lane: the driver starts no new child.
WANT = RUN_DIR / "lanes-wanted"
WANT.mkdir()


def acquire_lane(priority: bool = True) -> int:
    """Block until one lane is free; return its open, locked file descriptor (``os.close`` frees it)."""
    files = _lane_files()
    mine = WANT / f"{os.getpid()}-{threading.get_ident()}-{time.monotonic_ns()}"
    if priority:
        mine.touch()
    try:
        while True:
            for path in files:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    return fd
                except BlockingIOError:
                    os.close(fd)
            time.sleep(0.05)
    finally:
        if priority:
            with contextlib.suppress(FileNotFoundError):
                mine.unlink()


@contextlib.contextmanager
def lane(count: int = 1, priority: bool = True):
    """Hold ``count`` lanes (at most ``JOBS``) while the block runs a heavy subprocess; with ``priority`` (a test
    waiting in the main process) before the driver starts its next child."""
    fds = [acquire_lane(priority) for _ in range(min(count, JOBS))]
    try:
        yield
    finally:
        for fd in fds:
            os.close(fd)


def run(cmd: list[str], *, lanes: int = 1, **kwargs) -> subprocess.CompletedProcess:
    """``subprocess.run`` in a lane (the meta-tests' own heavy subprocesses)."""
    with lane(lanes):
        return subprocess.run(cmd, **kwargs)


# -- the grader ------------------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def grader_files() -> dict[str, bytes]:
    """The grader's files as they were when the run first asked (read once: every copy of a run is the same)."""
    from crl_autograder import integrity
    from crl_autograder.submission import grader_tree

    files = integrity.read_tree(grader_tree())
    # The graded tests' helper modules beside them (tests/problems.py) belong to the grader as well; until
    # submission.GRADER_FILES lists them, add them here so that the copy can run.
    for helper in Path(REPO, "tests").glob("*.py"):
        if not helper.name.startswith("test_"):
            files.setdefault(f"tests/{helper.name}", helper.read_bytes())
    return files


_PRISTINE_LOCK = threading.Lock()


def pristine_grader() -> Path:
    """The run's one copy of the grader that every non-attacking grading runs from (never written to); written once,
    by whichever thread asks first."""
    with _PRISTINE_LOCK:
        return _write_pristine_grader()


@functools.lru_cache(maxsize=1)
def _write_pristine_grader() -> Path:
    from crl_autograder import integrity

    return integrity.write_tree(grader_files(), RUN_DIR / "grader")


def submission_path(impl: str) -> str:
    """``solutions`` and ``assignment`` are the repository's folders (the pristine grader holds neither)."""
    return os.path.join(REPO, impl) if impl in ("solutions", "assignment") else os.path.abspath(impl)


# -- gradings --------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Grading:
    """One grading: ``impl`` (a directory) on ``questions`` (all if empty), with ``extra`` pytest options and ``env``
    (pairs) added; ``fresh``: in a plain new process instead of the driver; ``tag`` tells apart repeats."""

    impl: str
    questions: tuple[str, ...] = ()
    extra: tuple[str, ...] = ()
    env: tuple[tuple[str, str], ...] = ()
    fresh: bool = False
    timeout: float = 300
    tag: str = ""
    #: Stop the session after the first failing test whose feedback contains this phrase (case-insensitive): a
    #: catalogued mistake need not run its question's trainings once a quick check has named the cause.
    stop_when: str = ""

    def args(self, json_path: str) -> list[str]:
        # A grading of some questions collects only their test files (and selects them with -k as well), as
        # crl-grade --questions does: collecting every file imports torch and rewrites eight test modules. A fresh
        # Q2 session took 4.7 s against 1.5 s; in the warm driver the one-question gradings became 3-19% shorter
        # (18 Dec 2026).
        files = test_files(Path(REPO), list(self.questions))
        args = [*files, f"--impl={submission_path(self.impl)}", f"--gradescope-json={json_path}"]
        args += ["-q", "-p", "no:cacheprovider", "-p", "no:randomly"]
        if self.questions:
            args += ["-k", " or ".join(self.questions)]
        return args + list(self.extra)

    @property
    def cost(self) -> float:
        """A rough guess of its duration, to start the longest first (Q7 trains for about 20 s, Q3 for 8 s)."""
        weights = {"q7": 30.0, "q3": 12.0}
        return sum(weights.get(q, 5.0) for q in (self.questions or ("q1", "q2", "q3", "q4", "q5", "q6", "q7")))


DRIVER = r"""
import gc, json, os, sys, time
sys.path.insert(0, os.getcwd())
plan = json.load(open(sys.argv[1]))
import ctypes, fcntl, signal
import pytest

# The driver and each of its children end with their parent (an interrupted meta run leaves nothing grading).
_prctl = ctypes.CDLL(None, use_errno=True).prctl
_prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG

# Warm up once: pytest, its plugins, the autograder plugin, numpy, torch and every graded test module.
with open(os.devnull, "w") as null:
    fd1, fd2 = os.dup(1), os.dup(2)
    os.dup2(null.fileno(), 1), os.dup2(null.fileno(), 2)
    try:
        pytest.main(["tests/questions", "--collect-only", "-q", "-p", "no:cacheprovider", "-p", "no:randomly",
                     "--impl=" + plan["warm_impl"]])
    finally:
        sys.stdout.flush(), sys.stderr.flush()
        os.dup2(fd1, 1), os.dup2(fd2, 2)


class StopWhen:  # ends the session after the first failing test whose feedback (report text) has the phrase

    def __init__(self, phrase):
        self.phrase = phrase.lower()

    @pytest.hookimpl(trylast=True)
    def pytest_runtest_logreport(self, report):
        if report.failed and self.phrase in str(report.longrepr).lower():
            self.session.shouldstop = "a failing test named the cause: " + self.phrase

    def pytest_sessionstart(self, session):
        self.session = session


# One fork server for every grading of this driver (the plugin's SHARED_FORK_SERVER_ENV), as a class run shares one:
# numpy and torch are imported once per meta run, not once per grading. A grading with other limits starts its own.
from crl_autograder import confine, sandbox

shared = None
if os.environ.get(sandbox.FORK_SERVER_ENV, "1") != "0":
    try:
        os.chmod(plan["run_dir"], 0o711)  # nobody passes through to its home, and sees nothing else
        drop = sandbox.can_drop_privileges()
        home = sandbox.private_home(os.path.join(plan["run_dir"], "fork-server"), drop)
        shared = sandbox.ForkServer(home, sandbox.Limits(), drop, sandbox.python_path_for_workers())
    except Exception as err:
        print("no shared fork server:", repr(err), flush=True)
        shared = None


def free_lane():
    if os.listdir(plan["want"]):
        return None
    for path in plan["lanes"]:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return fd
        except BlockingIOError:
            os.close(fd)
    return None


running = {}
pending = list(plan["runs"])
while pending or running:
    for pid, status in confine.reap_ended():  # note every child that ended
        job, started = running.pop(pid)
        status = -9 if job.get("killed") else status
        with open(job["done"] + ".tmp", "w") as f:
            code = status if status == -9 else os.waitstatus_to_exitcode(status)
            json.dump({"returncode": code, "seconds": time.time() - started}, f)
        os.replace(job["done"] + ".tmp", job["done"])
    for pid, (job, started) in running.items():  # a grading past its own time limit ends (its workers with it)
        if time.time() - started > job["timeout"] and not job.get("killed"):
            job["killed"] = True
            os.kill(pid, 9)
    fd = free_lane() if pending else None
    if fd is None:
        time.sleep(0.05)
        continue
    job = pending.pop(0)
    sys.stdout.flush(), sys.stderr.flush()
    started = time.time()
    client = None
    if shared is not None and shared.alive():
        try:
            client = shared.new_client()
        except OSError as err:
            print("the shared fork server failed:", repr(err), flush=True)
    # Everything the driver holds is left out of the child's garbage collections: pytest's gc.collect() at the end of
    # each session otherwise walks (and copies on write) the whole warm heap, 0.3 CPU-s a grading (measured 18 Dec).
    gc.freeze()
    pid = os.fork()
    if pid == 0:  # the child: one complete pytest session for one submission, then exit
        code = 1
        try:
            _prctl(1, signal.SIGKILL)
            log = os.open(job["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            os.dup2(log, 1), os.dup2(log, 2)
            os.environ.update(job["env"])
            if client is not None:
                os.environ[sandbox.SHARED_FORK_SERVER_ENV] = shared.share(client)
            plugins = [StopWhen(job["stop_when"])] if job.get("stop_when") else []
            code = pytest.main(job["args"], plugins=plugins)
        except BaseException as err:
            print("driver child failed:", repr(err), flush=True)
        finally:
            sys.stdout.flush(), sys.stderr.flush()
            os._exit(int(code))
    os.close(fd)  # the child holds the lane until it exits
    if client is not None:
        client.close()
    running[pid] = (job, started)
"""


@dataclass
class _Slot:
    directory: Path
    done: threading.Event = field(default_factory=threading.Event)
    error: str = ""


_SLOTS: dict[Grading, _Slot] = {}
_LOCK = threading.Lock()
_COUNTER = iter(range(10**9))


def _new_slot(g: Grading) -> _Slot:
    directory = RUN_DIR / "results" / f"g{next(_COUNTER)}"
    directory.mkdir(parents=True)
    return _Slot(directory)


def _run_driver(gradings: list[Grading], slots: list[_Slot]) -> None:
    try:
        _drive(gradings, slots)
    except BaseException as err:
        for s in slots:
            if not s.done.is_set():
                s.error = f"the grading driver failed: {err!r}"
                s.done.set()


def _drive(gradings: list[Grading], slots: list[_Slot]) -> None:
    plan = {
        "warm_impl": submission_path("solutions"),
        "lanes": [str(p) for p in _lane_files()],
        "want": str(WANT),
        "run_dir": str(RUN_DIR),
        "runs": [
            {
                "args": g.args(str(s.directory / "results.json")),
                "env": dict(g.env),
                "log": str(s.directory / "log.txt"),
                "done": str(s.directory / "done.json"),
                "timeout": g.timeout,
                "stop_when": g.stop_when,
            }
            for g, s in zip(gradings, slots, strict=True)
        ],
    }
    plan_path = slots[0].directory / "plan.json"
    plan_path.write_text(json.dumps(plan))
    env = dict(os.environ, **ENV)
    env.pop("CRL_GRADER_CONFINE", None)
    proc = subprocess.Popen(
        [sys.executable, "-c", DRIVER, str(plan_path)],
        cwd=pristine_grader(),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    waiting = list(slots)
    while waiting:
        for s in [s for s in waiting if (s.directory / "done.json").exists()]:
            s.done.set()
            waiting.remove(s)
        if proc.poll() is not None and not any((s.directory / "done.json").exists() for s in waiting):
            out = proc.stdout.read() if proc.stdout else ""
            for s in waiting:
                s.error = f"the grading driver ended (status {proc.returncode}) before this grading:\n{out[-3000:]}"
                s.done.set()
            return
        time.sleep(0.05)
    proc.wait()


def _end_with_us() -> None:
    """In a fresh grading's process: end when the meta run ends."""
    from crl_autograder import confine

    with contextlib.suppress(OSError):
        confine.prctl(confine.PR_SET_PDEATHSIG, signal.SIGKILL)


def _run_fresh(g: Grading, s: _Slot) -> None:
    try:
        _run_fresh_process(g, s)
    except BaseException as err:
        s.error = f"the fresh grading failed to run: {err!r}"
    finally:
        s.done.set()


def _run_fresh_process(g: Grading, s: _Slot) -> None:
    cmd = [sys.executable, "-m", "pytest", *g.args(str(s.directory / "results.json"))]
    env = dict(os.environ, **ENV)
    env.pop("CRL_GRADER_CONFINE", None)
    env.update(dict(g.env))
    with lane(priority=False):
        started = time.time()
        try:
            proc = subprocess.run(
                cmd,
                cwd=pristine_grader(),
                capture_output=True,
                text=True,
                timeout=g.timeout,
                env=env,
                preexec_fn=_end_with_us,
            )
            code, out = proc.returncode, proc.stdout + proc.stderr
        except subprocess.TimeoutExpired as err:
            code, out = -9, f"timed out after {g.timeout} s: {err}"
    (s.directory / "log.txt").write_text(out)
    (s.directory / "done.json").write_text(json.dumps({"returncode": code, "seconds": time.time() - started}))


def prefetch(gradings: list[Grading]) -> None:
    """Start ``gradings`` in the background (the longest first): the plain ones in one driver, the fresh ones in
    threads. Each is graded once per run, however many tests ask for it."""
    with _LOCK:
        new = [g for g in dict.fromkeys(gradings) if g not in _SLOTS]
        for g in new:
            _SLOTS[g] = _new_slot(g)
    driven = sorted((g for g in new if not g.fresh), key=lambda g: -g.cost)
    if driven:
        threading.Thread(target=_run_driver, args=(driven, [_SLOTS[g] for g in driven]), daemon=True).start()
    for g in (g for g in new if g.fresh):
        threading.Thread(target=_run_fresh, args=(g, _SLOTS[g]), daemon=True).start()


def graded(g: Grading) -> dict:
    """The results of grading ``g`` (prefetched, or graded now)."""
    prefetch([g])
    slot = _SLOTS[g]
    slot.done.wait()  # each grading has its own time limit (the driver's, or subprocess.run's)
    if slot.error:
        raise RuntimeError(slot.error)
    return _read(slot)


def grade_many(gradings: list[Grading]) -> list[dict]:
    """Grade several at once (two at a time on two cores); their results in the same order."""
    prefetch(gradings)
    return [graded(g) for g in gradings]


# -- other long runs of the meta-tests, started when collection ends ------------------------------------------------
_BACKGROUND: dict[str, Future] = {}
_POOL = ThreadPoolExecutor(max_workers=8, thread_name_prefix="meta-background")


def background(key: str, fn: Callable[[], Any]) -> Future:
    """``fn()`` started once per run in a thread (its subprocesses take lanes through ``run``); the same future for
    every caller of ``key``. A test module lists its long runs in ``planned_runs(item)`` (``conftest.py`` starts them
    when collection ends), so a chain of subprocesses such as the release's install runs beside the other tests
    instead of after them."""
    with _LOCK:
        if key not in _BACKGROUND:
            _BACKGROUND[key] = _POOL.submit(fn)
        return _BACKGROUND[key]


def timings() -> list[dict]:
    """Every finished grading of this run: its submission (folder name), questions and seconds."""
    rows = []
    for g, s in list(_SLOTS.items()):
        done = s.directory / "done.json"
        if s.done.is_set() and done.exists():
            seconds = json.loads(done.read_text())["seconds"]
            rows.append(
                {
                    "impl": Path(g.impl).name + (f"#{g.tag}" if g.tag else ""),
                    "questions": list(g.questions),
                    "fresh": g.fresh,
                    "seconds": round(seconds, 2),
                }
            )
    return rows


def _read(slot: _Slot) -> dict:
    done = json.loads((slot.directory / "done.json").read_text())
    log = (slot.directory / "log.txt").read_text(errors="replace") if (slot.directory / "log.txt").exists() else ""
    try:
        results = json.loads((slot.directory / "results.json").read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise RuntimeError(f"no results.json ({err}); pytest said:\n{log[-4000:]}") from None
    per: dict[str, list[float]] = {}
    for t in results["tests"]:
        row = per.setdefault(t["tags"][0], [0.0, 0.0])
        row[0] += t["score"]
        row[1] += t["max_score"]
    results["_per_question"] = {q: tuple(v) for q, v in per.items()}
    results["_returncode"] = done["returncode"]
    results["_seconds"] = done["seconds"]
    results["_results_dir"] = str(slot.directory)
    results["_stdout"] = log[-9000:]
    return results


def grade(
    impl: str,
    *,
    questions: list[str] | None = None,
    extra: list[str] | None = None,
    timeout: float = 300,
    env: dict | None = None,
) -> dict:
    """Grade ``impl`` (a directory, ``solutions`` or ``assignment``) with the graded tests (of ``questions`` only, if
    given): ``graded`` of the matching ``Grading``."""
    return graded(
        Grading(
            impl=submission_path(impl),
            questions=tuple(questions or ()),
            extra=tuple(extra or ()),
            env=tuple(sorted((env or {}).items())),
            timeout=timeout,
        )
    )
