"""pytest hooks of the autograder (enabled by ``pytest_plugins = ["crl_autograder.plugin"]`` in ``tests/conftest.py``).

Options
    ``--impl=IMPL``          what to grade: ``assignment`` (default), ``solutions``, a package name, or a directory
    ``--gradescope-json=P``  write Gradescope's ``results.json`` to ``P`` (atomically, after every test, and at the end)
    ``--grader-timeout-scale=X``  multiply every per-call timeout (slow machines)
    ``--grader-memory-mb=N`` memory cap of a worker process (default 2048)
    ``--grader-debug``       show the grader's own traceback on internal errors
    ``--grader-confine=MODE`` kernel protections of the workers: ``auto`` (default: all the kernel offers),
                             ``no-namespaces``, ``no-landlock``, ``none`` (to try the fallbacks; env
                             ``CRL_GRADER_CONFINE``)
    ``--grader-cpu-seconds``, ``--grader-max-file-mb``, ``--grader-max-open-files``, ``--grader-max-processes``
                             the other limits of a worker (``sandbox.Limits``)

Markers (graded tests live under ``tests/questions/``; each needs a question and points)
    ``@pytest.mark.question("q1")`` (usually as a module-level ``pytestmark``), ``@pytest.mark.points(3)``,
    ``@pytest.mark.hidden`` (implied for a test defined inside a file's hidden block: ``hidden_blocks``), and
    ``@pytest.mark.meta`` for the grader's own tests. Test names carry their question (``test_q1_...``) so
    ``pytest -k q1`` runs one question.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from . import BY_ID, QUESTION_MODULES, QUESTION_POINTS, QUESTION_TITLES, hidden_blocks, integrity
from .feedback import Feedback, describe_failure
from .sandbox import CONFINE_ENV, CONFINE_MODES, DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT, Limits, StudentFailure, Submission
from .submission import grader_tree, resolve_submission

#: Longest ``output`` of one test in results.json.
MAX_OUTPUT_CHARS = 4000
#: Graded tests are the test files under a ``questions/`` folder of the test tree, one file per question; its hidden
#: tests sit between the file's hidden-block markers (``hidden_blocks``), which the student release cuts out.
QUESTIONS_FOLDER = "questions"
#: Under pytest-xdist (``pytest -n 2``) the graded tests run together on one worker, in their order (one submission,
#: one fork server: xdist's ``loadgroup`` distribution, which the plugin asks for in place of the default ``load``;
#: the other tests are spread one by one), and each graded test's report carries its record
#: (``TestReport.user_properties``) so that the controller, which collects nothing, prints the points table.
XDIST_GROUP = "crl-graded"
GRADED_PROPERTY = "crl_graded"


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("crl-autograder", "contrastive RL autograder")
    group.addoption("--impl", default="assignment", help="implementation to grade: package name or directory")
    group.addoption("--gradescope-json", default=None, metavar="PATH", help="write Gradescope results.json here")
    group.addoption("--grader-timeout-scale", type=float, default=1.0, help="multiply every per-call timeout")
    group.addoption("--grader-memory-mb", type=int, default=DEFAULT_MEMORY_MB, help="memory cap of a worker (MB)")
    group.addoption("--grader-debug", action="store_true", help="show tracebacks of internal grader errors")
    group.addoption(
        "--grader-confine",
        choices=CONFINE_MODES,
        default=os.environ.get(CONFINE_ENV, "auto"),
        help="kernel protections of the workers (auto: all the kernel offers; the others try the fallbacks)",
    )
    defaults = Limits()
    for name, field_name, unit in (
        ("--grader-cpu-seconds", "cpu_seconds", "CPU seconds per worker"),
        ("--grader-max-file-mb", "file_mb", "MB per file a worker writes"),
        ("--grader-max-open-files", "open_files", "open files per worker"),
        ("--grader-max-processes", "processes", "processes and threads per worker"),
    ):
        group.addoption(name, type=int, default=getattr(defaults, field_name), help=f"limit: {unit}")


@dataclass
class Graded:
    nodeid: str
    name: str
    question: str
    points: float
    hidden: bool
    doc: str
    number: str = ""
    outcome: str = "not run"
    output: str = "not run: grading stopped before this test finished (time limit or a crash of the grader)"
    seconds: float = 0.0


@dataclass
class State:
    impl: str
    directory: str
    json_path: str | None
    start: float = field(default_factory=time.time)
    tests: dict[str, Graded] = field(default_factory=dict)
    submission: Submission | None = None
    collection_errors: list[str] = field(default_factory=list)
    sandbox: dict = field(default_factory=dict)
    #: Digest of the grader's tree and of Python's start-up hooks, taken before any student code ran.
    tree_digest: dict = field(default_factory=dict)
    hooks_digest: dict = field(default_factory=dict)


_STATE_KEY = pytest.StashKey[State]()


def _state(config: pytest.Config) -> State:
    return config.stash[_STATE_KEY]


def marker_lines() -> tuple[str, ...]:
    """The markers of the course's tests, as ``pytest --markers`` shows them: registered here and nowhere else, the
    question ids read from the registry (so a new question appears with no edit here)."""
    ids = list(BY_ID)
    ids = f"{ids[0]} ... {ids[-1]}"
    return (
        "points(n): points a graded test is worth (tests/questions only)",
        f"question(q): the question a graded test belongs to (an id of crl_autograder.registry: {ids})",
        "hidden: a hidden graded test, left out of the student release",
        "trains: a graded test that trains a critic (seconds, not milliseconds): runs after every quick check",
        "slow: a package test that drives a browser, runs a whole command or trains (not graded): the default run "
        "leaves it out, -m 'not meta' runs it",
        "meta: a test of the grader itself (not graded; deselect with -m 'not meta')",
    )


def pytest_configure(config: pytest.Config) -> None:
    for line in marker_lines():
        config.addinivalue_line("markers", line)
    impl = config.getoption("--impl")
    directory = resolve_submission(impl, config.rootpath).directory
    json_path = config.getoption("--gradescope-json")
    if json_path and (config.getoption("numprocesses", None) or hasattr(config, "workerinput")):
        raise pytest.UsageError(
            "--gradescope-json writes one results.json from one pytest process: run it without -n (pytest-xdist)"
        )
    if getattr(config.option, "dist", "no") == "load":  # xdist's default for -n: group the graded tests (XDIST_GROUP)
        config.option.dist = "loadgroup"
    if getattr(config, "workerinput", {}).get(XDIST_GROUP):  # the worker side of the same (``pytest_configure_node``)
        config.option.loadgroup = True
    config.stash[_STATE_KEY] = State(
        impl=impl, directory=directory, json_path=os.path.abspath(json_path) if json_path else None
    )
    st = config.stash[_STATE_KEY]
    try:
        st.tree_digest = integrity.snapshot(grader_tree())
    except FileNotFoundError:  # a plugin used outside the course layout: nothing to watch
        st.tree_digest = {}
    st.hooks_digest = integrity.startup_hooks()
    if json_path:
        _write_results(config)


def pytest_unconfigure(config: pytest.Config) -> None:
    st = config.stash.get(_STATE_KEY, None)
    if st is not None and st.submission is not None:
        st.submission.close()
        st.submission = None


def _folders(item: pytest.Item) -> tuple[str, ...]:
    """The folders of ``item``'s file below the rootdir (empty when it is elsewhere)."""
    try:
        path = Path(str(item.path)).resolve()
        return path.relative_to(item.config.rootpath.resolve()).parts[:-1]
    except (AttributeError, OSError, ValueError):
        return ()


def is_graded(item: pytest.Item) -> bool:
    return QUESTIONS_FOLDER in _folders(item)


def _in_hidden_block(item: pytest.Item) -> bool:
    function = getattr(item, "function", None)
    code = getattr(function, "__code__", None)
    return code is not None and hidden_blocks.in_block(code.co_filename, code.co_firstlineno)


@pytest.hookimpl(tryfirst=True)  # before -k/-m deselect, so the points check below sees every collected test
def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    st = _state(config)
    problems = []
    counters: dict[str, int] = {}
    for item in items:
        if not is_graded(item):
            continue
        q_mark = item.get_closest_marker("question")
        p_mark = item.get_closest_marker("points")
        if q_mark is None or p_mark is None or not q_mark.args or not p_mark.args:
            problems.append(
                f"{item.nodeid}: a graded test needs @pytest.mark.question(...) and @pytest.mark.points(...)"
            )
            continue
        q = str(q_mark.args[0])
        if q not in QUESTION_POINTS:
            problems.append(f"{item.nodeid}: unknown question {q!r}")
            continue
        if not item.name.startswith(f"test_{q}_"):
            problems.append(f"{item.nodeid}: a test of {q} must be named test_{q}_...")
        hidden = item.get_closest_marker("hidden") is not None or _in_hidden_block(item)
        if hidden and item.get_closest_marker("hidden") is None:
            item.add_marker(pytest.mark.hidden)
        doc = (getattr(item, "function", None).__doc__ or "").strip().splitlines() if hasattr(item, "function") else []
        counters[q] = counters.get(q, 0) + 1
        st.tests[item.nodeid] = Graded(
            nodeid=item.nodeid,
            name=item.name,
            question=q,
            points=float(p_mark.args[0]),
            hidden=hidden,
            doc=doc[0] if doc else "",
            number=f"{q[1:]}.{counters[q]}",
        )
    problems += _points_against_registry(st.tests.values())
    if problems:
        raise pytest.UsageError("malformed graded tests:\n" + "\n".join(problems))
    # The trainings run last (a stable sort: otherwise collection order), so that a wrong formula is reported within
    # seconds and a run stopped early (``--maxfail``, the meta-tests' catalogued mistakes) skips the slow part.
    # results.json keeps the collection order and numbers.
    items.sort(key=lambda item: item.get_closest_marker("trains") is not None)
    if config.pluginmanager.hasplugin("xdist"):
        for item in items:
            if item.nodeid in st.tests:
                item.add_marker(pytest.mark.xdist_group(XDIST_GROUP))
    # Deselected tests (e.g. by -k) are dropped after this hook; keep only the ones that will run.


def _points_against_registry(graded: Any) -> list[str]:
    """The registry's points are the truth: a question's collected tests may never add up to more, and when both
    its visible and its hidden tests are collected (the graded suite, not the release or one file) exactly to them."""
    total: dict[str, float] = {}
    kinds: dict[str, set[bool]] = {}
    for g in graded:
        total[g.question] = total.get(g.question, 0.0) + g.points
        kinds.setdefault(g.question, set()).add(g.hidden)
    problems = []
    for q, points in total.items():
        want = QUESTION_POINTS[q]
        if points > want or (kinds[q] == {True, False} and points != want):
            problems.append(
                f"{q}: the collected tests' @pytest.mark.points add up to {points:g}, but crl_autograder/registry.py "
                f"gives {q} {want} points; change the marks or the registry so that visible + hidden = {want}"
            )
    return problems


def pytest_deselected(items: list[pytest.Item]) -> None:
    if not items:
        return
    st = _state(items[0].config)
    for item in items:
        st.tests.pop(item.nodeid, None)


def pytest_collection_finish(session: pytest.Session) -> None:
    st = _state(session.config)
    # Renumber after deselection so Gradescope's numbers follow the order of the tests that run: per question the
    # visible tests, then the hidden ones, each in file order (a @pytest.mark.hidden test above a file's hidden block
    # still comes after the visible ones).
    counters: dict[str, int] = {}
    for g in sorted(st.tests.values(), key=lambda g: (g.question, g.hidden)):
        counters[g.question] = counters.get(g.question, 0) + 1
        g.number = f"{g.question[1:]}.{counters[g.question]}"
    if st.json_path:
        _write_results(session.config)
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller learns each test from its reports
        for item in session.items:
            g = st.tests.get(item.nodeid)
            if g is not None:
                record = {k: getattr(g, k) for k in ("nodeid", "name", "question", "points", "hidden", "doc", "number")}
                item.user_properties.append((GRADED_PROPERTY, record))


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node: Any) -> None:
    """xdist's controller, for each worker: a worker re-parses the command line, so it learns here that the
    distribution is ``loadgroup`` (and then sends the graded tests' group with its collection)."""
    node.workerinput[XDIST_GROUP] = node.config.getvalue("dist") == "loadgroup"


# -- the submission, one per session ---------------------------------------------------------------------------------
def get_submission(config: pytest.Config) -> Submission:
    st = _state(config)
    if st.submission is None:
        limits = Limits(
            memory_mb=config.getoption("--grader-memory-mb"),
            cpu_seconds=config.getoption("--grader-cpu-seconds"),
            file_mb=config.getoption("--grader-max-file-mb"),
            open_files=config.getoption("--grader-max-open-files"),
            processes=config.getoption("--grader-max-processes"),
            timeout=DEFAULT_TIMEOUT * config.getoption("--grader-timeout-scale"),
        )
        st.submission = Submission(
            st.directory, label=st.impl, limits=limits, confine_mode=config.getoption("--grader-confine")
        )
        # the collected tests' modules, in the order they run, so that the fork server can load their libraries early
        modules = [QUESTION_MODULES[g.question] for g in st.tests.values()]
        st.submission.upcoming = list(dict.fromkeys(modules))
    return st.submission


def integrity_report(st: State) -> dict:
    """What changed in the grader's tree and in Python's start-up hooks since the run started (staff only)."""
    try:
        tree = integrity.changes(st.tree_digest, integrity.snapshot(grader_tree())) if st.tree_digest else []
    except FileNotFoundError:
        tree = []
    hooks = integrity.changes(st.hooks_digest, integrity.startup_hooks())
    return {"files_watched": len(st.tree_digest), "tree_changes": tree, "startup_hook_changes": hooks}


class Student:
    """The student's module for the current test's question; every call runs in that module's worker."""

    def __init__(self, submission: Submission, module: str, timeout_scale: float) -> None:
        self.submission = submission
        self.module = module
        self.scale = timeout_scale

    def call(self, func: str, *args: Any, shown: str | None = None, timeout: float | None = None, **kwargs: Any) -> Any:
        """``module.func(*args, **kwargs)`` in the worker; a failure becomes ``Feedback`` naming the call."""
        return self.probe(
            "call",
            shown=shown or f"{self.module}.{func}(...)",
            timeout=timeout,
            func=func,
            args=list(args),
            kwargs=kwargs,
        )

    def probe(self, probe: str, *, shown: str, timeout: float | None = None, **kwargs: Any) -> Any:
        t = None if timeout is None else timeout * self.scale
        try:
            return self.submission.run(self.module, probe, timeout=t, **kwargs)
        except StudentFailure as failure:
            raise Feedback(describe_failure(shown, failure)) from None


@pytest.fixture
def student(request: pytest.FixtureRequest) -> Student:
    """The student's module of this test's question (``sampling`` for q1, ...), run in a sandboxed worker."""
    mark = request.node.get_closest_marker("question")
    if mark is None:
        raise RuntimeError("the student fixture is for graded tests (with a question marker)")
    config = request.config
    return Student(get_submission(config), QUESTION_MODULES[mark.args[0]], config.getoption("--grader-timeout-scale"))


# -- reports ---------------------------------------------------------------------------------------------------------
def _feedback_text(exc: BaseException) -> str:
    """What a student reads for a graded test that raised ``exc``."""
    if isinstance(exc, Feedback):
        return str(exc)
    if isinstance(exc, StudentFailure):
        return describe_failure("your code", exc)
    return (
        f"Internal grader error ({type(exc).__name__}: {str(exc)[:300]}). This is not your fault: "
        "please tell the course staff."
    )


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> pytest.TestReport | None:
    """A graded test's failure report carries only the feedback text (no traceback: it would show the grader's
    code, and the captured output of the grader is not for students).

    Built here, instead of rewriting pytest's report afterwards, because pytest's own failure report parses the
    source of every traceback entry: for a submission that fails most tests (the stubs, a half-finished one) that
    was 40% of the grading's CPU time."""
    if not is_graded(item) or call.excinfo is None or isinstance(call.excinfo.value, pytest.skip.Exception):
        return None
    exc = call.excinfo.value
    text = _feedback_text(exc)
    if not isinstance(exc, (Feedback, StudentFailure)) and item.config.getoption("--grader-debug"):
        report = pytest.TestReport.from_item_and_call(item, call)  # with the grader's traceback
        report.longrepr = f"{text}\n{report.longrepr}"
        report.sections = []
        return report
    return pytest.TestReport(
        nodeid=item.nodeid,
        location=item.location,
        keywords={name: 1 for name in item.keywords},
        outcome="failed",
        longrepr=text,
        when=call.when,
        sections=[],
        duration=call.duration,
        start=call.start,
        stop=call.stop,
        user_properties=item.user_properties,
    )


def _record(config: pytest.Config, report: pytest.TestReport) -> None:
    st = _state(config)
    g = st.tests.get(report.nodeid)
    if g is None:
        record = dict(getattr(report, "user_properties", None) or ()).get(GRADED_PROPERTY)
        if record is None:
            return
        g = st.tests[report.nodeid] = Graded(**record)  # the xdist controller: a test a worker ran
    g.seconds += report.duration
    if report.when == "setup":
        g.outcome = "running"
    if report.failed:
        if g.outcome != "failed":
            g.outcome = "failed"
            g.output = str(report.longrepr) if isinstance(report.longrepr, str) else _short(report)
    elif report.skipped:
        g.outcome = "failed"
        g.output = "skipped (counts as not passed)"
    elif report.when == "call" and g.outcome == "running":
        g.outcome = "passed"
        g.output = ""
    if report.when == "teardown" and st.json_path:
        _write_results(config)


def _short(report: pytest.TestReport) -> str:
    text = str(report.longrepr)
    return text[-MAX_OUTPUT_CHARS:]


class _Recorder:
    def __init__(self, config: pytest.Config) -> None:
        self.config = config

    @pytest.hookimpl(trylast=True)
    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        _record(self.config, report)


@pytest.hookimpl(trylast=True)
def pytest_sessionstart(session: pytest.Session) -> None:
    session.config.pluginmanager.register(_Recorder(session.config), "crl-recorder")


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    st = _state(session.config)
    for g in st.tests.values():
        if g.outcome == "running":
            g.outcome = "failed"
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        for rep in reporter.stats.get("error", []):
            if getattr(rep, "when", None) is None and hasattr(rep, "nodeid"):
                st.collection_errors.append(rep.nodeid or "<collection>")
    if st.submission is not None:
        st.sandbox = st.submission.sandbox_report()
        st.submission.close()
        st.submission = None
        st.sandbox["integrity"] = integrity_report(st)
        changed = st.sandbox["integrity"]["tree_changes"] + st.sandbox["integrity"]["startup_hook_changes"]
        if changed:
            st.sandbox["warnings"].append(
                f"the grader's files changed while {st.impl} was graded (do not grade more submissions from this "
                f"tree before restoring it): " + "; ".join(changed[:20])
            )
    if st.json_path:
        _write_results(session.config, final=True)


# -- results ---------------------------------------------------------------------------------------------------------
def score_of(g: Graded) -> float:
    return g.points if g.outcome == "passed" else 0.0


def _extra(qid: str) -> bool:
    """Whether ``qid`` is an extra-credit question (outside the course total)."""
    return qid in BY_ID and BY_ID[qid].extra_credit


def per_question(st: State) -> dict[str, dict[str, float]]:
    table: dict[str, dict[str, float]] = {}
    for g in st.tests.values():
        row = table.setdefault(g.question, {"score": 0.0, "max": 0.0, "passed": 0, "tests": 0})
        row["score"] += score_of(g)
        row["max"] += g.points
        row["passed"] += g.outcome == "passed"
        row["tests"] += 1
    return dict(sorted(table.items()))


def _cut(text: str) -> str:
    return text if len(text) <= MAX_OUTPUT_CHARS else text[: MAX_OUTPUT_CHARS - 40] + "\n... [output cut]"


def results_dict(config: pytest.Config, final: bool = False) -> dict:
    st = _state(config)
    tests = []
    for g in sorted(st.tests.values(), key=lambda g: (g.question, [int(x) for x in g.number.split(".")])):
        title = f"{g.question.upper()} {g.name}" + (f": {g.doc}" if g.doc else "")
        tests.append(
            {
                "name": title[:300],
                "number": g.number,
                "score": score_of(g),
                "max_score": g.points,
                "status": "passed" if g.outcome == "passed" else "failed",
                "output": _cut(g.output),
                "visibility": "hidden" if g.hidden else "visible",
                "tags": [g.question] + (["hidden"] if g.hidden else []),
            }
        )
    table = per_question(st)
    lines = [
        f"{QUESTION_TITLES.get(q, q)}: {row['score']:g} / {row['max']:g}" + (" (extra credit)" if _extra(q) else "")
        for q, row in table.items()
    ]
    if not final:
        lines.insert(0, "Grading did not finish: tests not run score 0.")
    if st.collection_errors:
        lines.append("Some tests could not be collected (a grader problem; tell the course staff).")
    # Gradescope's score is the course points plus any extra credit (Gradescope accepts a score above the
    # assignment's total, which course staff set to the registry's COURSE_POINTS).
    return {
        "score": float(sum(t["score"] for t in tests)),
        "execution_time": round(time.time() - st.start, 2),
        "output": "\n".join(lines),
        "tests": tests,
        # Not shown to students: how the sandbox ran (a fallback from `nobody` is a warning for course staff).
        "extra_data": {"impl": st.impl, "sandbox": st.sandbox},
    }


def _write_results(config: pytest.Config, final: bool = False) -> None:
    st = _state(config)
    assert st.json_path is not None
    data = json.dumps(results_dict(config, final), indent=1)
    directory = os.path.dirname(st.json_path) or "."
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".results-", suffix=".json", dir=directory)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, st.json_path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    st = _state(config)
    if not st.tests:
        return
    table = per_question(st)
    tr = terminalreporter
    tr.write_sep("=", f"points per question (--impl={st.impl})")
    width = max(len(QUESTION_TITLES.get(q, q)) for q in table) + 2
    tr.write_line(f"{'question':<{width}}{'tests passed':>14}{'points':>16}")
    for extra in (False, True):
        rows = {q: row for q, row in table.items() if _extra(q) == extra}
        if not rows:
            continue
        for q, row in rows.items():
            full = QUESTION_POINTS.get(q)
            note = (
                ""
                if full is None or row["max"] == full
                else f"   (the full grade has {full}: hidden tests add the rest)"
            )
            tr.write_line(
                f"{QUESTION_TITLES.get(q, q):<{width}}{int(row['passed']):>8} / {int(row['tests']):<4}"
                f"{row['score']:>9g} / {row['max']:<5g}{note}"
            )
        score, most = sum(r["score"] for r in rows.values()), sum(r["max"] for r in rows.values())
        label = "extra credit" if extra else "total"
        tr.write_line(f"{label:<{width}}{'':>14}{score:>9g} / {most:<5g}")
    for warning in st.sandbox.get("warnings", []):
        tr.write_line(f"sandbox warning: {warning}")
    if st.json_path:
        tr.write_line(f"Gradescope results written to {st.json_path}")
