"""``crl-grade``: grade one student's directory or a whole class's, in parallel, with the autograder.

Usage::

    crl-grade path/to/alice                       # one submission: points table, exit status 0
    crl-grade submissions/ --csv grades.csv       # every subdirectory of submissions/ is a student
    crl-grade alice bob carol --jobs 2 --out results/
    crl-grade alice --json results.json           # Gradescope's results.json of one submission

Each submission is graded by its own ``pytest tests/questions`` process, run from a **pristine copy of the grader**
(the plugin, the graded tests, ``gridworlds``, ``scaffolding``) written for it from the contents read when
``crl-grade`` started, and started as ``python -I -S`` (no ``.pth`` file, no ``sitecustomize``). Whatever one
submission manages to change, the next one is graded by the grader as it was. Before and after each submission the
grader's installed tree and Python's start-up hooks are compared with their state at start-up, and each
submission's own copy after its run: every change is reported with the submission(s) that may have made it (exit
status 3). The CSV has one row per student: ``student, q1, ..., total``.

**Resuming.** Everything a run writes lies in its ``--out`` folder: each submission's results (``<student>.json``,
written atomically when its grading has finished) and, while it is graded, its working folder
(``.crl-grade-work/<student>/``: the grader copy, pytest's temporary files, the workers' homes). Each results file
records a digest of what was graded (the submission's files as the grader copies them, the grader's files, the
options). A rerun into the same folder skips every submission whose results carry the digest it would have now,
so after an interruption (even ``kill -9``) a rerun grades only what was not finished, and a changed submission
(or grader) is graded again; ``--regrade`` grades everything.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from crl_autograder import QUESTION_MODULES, confine, integrity, sandbox
from crl_autograder.sandbox import CONFINE_ENV, CONFINE_MODES
from crl_autograder.submission import MAX_SUBMISSION_FILE_BYTES, find_submissions, grader_tree

QUESTIONS = tuple(QUESTION_MODULES)
#: Runs pytest with the pristine copy first on the path and the interpreter's package folders after it, without
#: ``site`` (argv: the folders as JSON, then pytest's arguments).
BOOTSTRAP = (
    "import json, os, sys; sys.path[:0] = [os.getcwd()]; sys.path += json.loads(sys.argv[1]); "
    "import pytest; sys.exit(pytest.main(sys.argv[2:]))"
)
#: The folder (inside ``--out``) of the submissions being graded; what a killed run leaves there is removed by the next.
WORK_DIR = ".crl-grade-work"


class Watch:
    """The grader as it was when ``crl-grade`` started (in this process's memory, which no submission's code can
    reach), and the changes seen since, each with the submissions that may have made them."""

    def __init__(self) -> None:
        self.parts = grader_tree()
        self.files = integrity.read_tree(self.parts)
        self.digest = integrity.digest(self.files)
        self.hooks = integrity.startup_hooks()
        self.python_path = [p for p in sys.path if p and os.path.isabs(p) and os.path.isdir(p)]
        self.lock = threading.Lock()
        self.reported: set[str] = set()
        self.suspects: list[str] = []  # graded (or being graded) since the last clean check
        self.findings: list[dict] = []

    def pristine_copy(self, destination: Path) -> Path:
        return integrity.write_tree(self.files, destination)

    def check(self, name: str, when: str) -> list[str]:
        """Compare the installed grader and the start-up hooks with the start; report new changes."""
        with self.lock:
            if when == "before":
                self.suspects.append(name)
            now = integrity.changes(self.digest, integrity.snapshot(self.parts))
            now += integrity.changes(self.hooks, integrity.startup_hooks())
            new = [c for c in now if c not in self.reported]
            if new:
                self.reported.update(new)
                self.findings.append({"changed": new, "by_one_of": list(self.suspects), "seen": f"{when} {name}"})
                self.suspects = [name] if when == "before" else []
            elif not now:
                self.suspects = [name] if when == "before" else []
            return new


def _end_with_us() -> None:
    """In each pytest child: SIGTERM when crl-grade ends (even by SIGKILL); pytest's workers then end with it."""
    try:
        confine.prctl(confine.PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:  # not Linux
        pass


def submission_digest(directory: Path, watch: Watch, options: dict) -> str:
    """sha256 of what grading ``directory`` depends on: its files as ``copy_submission`` takes them (top-level,
    not hidden, no links, within the size cap), the grader's files and the options."""
    h = hashlib.sha256()
    h.update(json.dumps({"grader": watch.digest, "options": options}, sort_keys=True).encode())
    try:
        names = sorted(os.listdir(directory))
    except OSError:
        names = []
    for name in names:
        path = Path(directory) / name
        if name.startswith(".") or path.is_symlink() or not path.is_file():
            continue
        if path.stat().st_size > MAX_SUBMISSION_FILE_BYTES:
            continue
        h.update(f"\0{name}\0".encode())
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def already_graded(json_path: Path, digest: str) -> dict | None:
    """The results in ``json_path`` if they were written, complete, for this very digest (else None)."""
    try:
        with open(json_path) as f:
            results = json.load(f)
    except (OSError, json.JSONDecodeError):
        return None
    done = results.get("extra_data", {}).get("crl_grade", {}) if isinstance(results, dict) else {}
    return results if isinstance(done, dict) and done.get("digest") == digest else None


def _write_atomically(path: Path, data: dict) -> None:
    part = path.with_name(f".{path.name}.part")
    with open(part, "w") as f:
        json.dump(data, f, indent=1)
    os.replace(part, path)


def test_files(copy: Path, questions: list[str] | None) -> list[str]:
    """The graded test files pytest collects: all of ``tests/questions``, or with ``questions`` only their files
    (``test_<q>_*.py``, hidden blocks included), so that the other questions' modules (torch, for some) are not even
    imported: collecting everything cost three times the CPU of collecting two questions. The meta-tests and the
    class rehearsal grade one question the same way."""
    if questions:
        files = sorted(
            str(p.relative_to(copy)) for q in questions for p in (copy / "tests" / "questions").rglob(f"test_{q}_*.py")
        )
        if files:
            return files
    return ["tests/questions"]


def shared_fork_server(watch: Watch, work: Path) -> sandbox.ForkServer | None:
    """One fork server for a class run (``sandbox.ForkServer``): started from its own pristine grader copy before
    any submission runs, with torch and scipy imported at once, it forks every submission's workers, so numpy and
    torch load once per run instead of once per submission. None where the fork server is off or fails to start
    (each submission then starts its own)."""
    if os.environ.get(sandbox.FORK_SERVER_ENV, "1") == "0":
        return None
    copy = watch.pristine_copy(work / "grader")
    drop = sandbox.can_drop_privileges()
    try:
        home = sandbox.private_home(work / "home", drop)
        script = str(copy / "crl_autograder" / "worker.py")
        return sandbox.ForkServer(home, sandbox.Limits(), drop, watch.python_path, script=script, eager=True)
    except OSError as err:
        print(f"crl-grade: no shared fork server ({err}); every submission starts its own", file=sys.stderr)
        return None


def grade_one(
    directory: Path,
    json_path: Path,
    watch: Watch,
    name: str,
    *,
    timeout_scale: float = 1.0,
    confine: str = "auto",
    questions: list[str] | None = None,
    wall_timeout: float = 1800,
    digest: str = "",
    fork_server: sandbox.ForkServer | None = None,
) -> dict:
    """Grade one submission from its own pristine grader copy; write its results.json to ``json_path`` (a zero
    result if pytest itself failed) once finished, with what it changed in its copy, the digest of what was graded
    and its wall time under ``extra_data.crl_grade``. Its working folder lies beside ``json_path``."""
    watch.check(name, "before")
    started = time.perf_counter()
    work = json_path.parent / WORK_DIR / name
    shutil.rmtree(work, ignore_errors=True)
    (work / "tmp").mkdir(parents=True)
    copy = watch.pristine_copy(work / "grader")
    running = work / "results.json"  # pytest rewrites it after every test; json_path only ever holds final results
    cmd = [sys.executable, "-I", "-S", "-B", "-c", BOOTSTRAP, json.dumps(watch.python_path)]
    cmd += test_files(copy, questions)
    cmd += [f"--impl={Path(directory).resolve()}", f"--gradescope-json={running}", "-q", "-p", "no:cacheprovider"]
    cmd += [f"--grader-timeout-scale={timeout_scale}", f"--grader-confine={confine}"]
    cmd += ["-k", " or ".join(questions)] if questions else []
    # TMPDIR: the plugin's submission folder and the workers' homes land in ``work``, which a later run removes even
    # when this one was killed.
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg", TMPDIR=str(work / "tmp"))
    env["MPLCONFIGDIR"] = str(work / "tmp")
    client = None
    if fork_server is not None and fork_server.alive():
        try:
            client = fork_server.new_client()
            env[sandbox.SHARED_FORK_SERVER_ENV] = fork_server.share(client)
        except OSError:  # the plugin starts the submission's own server
            client = None
    try:
        proc = subprocess.run(
            cmd, cwd=copy, capture_output=True, text=True, timeout=wall_timeout, env=env, preexec_fn=_end_with_us,
            pass_fds=(client.fileno(),) if client is not None else (),
        )  # fmt: skip
        said = proc.stdout[-2000:] + proc.stderr[-2000:]
    except subprocess.TimeoutExpired:
        said = f"pytest did not finish within {wall_timeout:g} s"
    finally:
        if client is not None:
            client.close()
    own = integrity.changes(watch.digest, integrity.snapshot({rel: copy / rel for rel in watch.parts}, True))
    shared = watch.check(name, "after")
    try:
        with open(running) as f:
            results = json.load(f)
    except (OSError, json.JSONDecodeError):
        results = {"score": 0.0, "tests": [], "output": "grading failed to produce results"}
    finished = bool(results.get("tests"))  # no test at all: the grader failed (collection), not the student
    if not finished:
        results.setdefault("extra_data", {})["pytest_output"] = said  # staff only: why (a broken grader tree, say)
    shutil.rmtree(work, ignore_errors=True)
    results.setdefault("extra_data", {})["crl_grade"] = {
        "changed_its_grader_copy": own,
        "shared_changes": shared,
        "digest": digest if finished else "",  # a failed grading is not skipped by the next run
        "seconds": round(time.perf_counter() - started, 3),
    }
    _write_atomically(json_path, results)
    return results


def per_question(results: dict) -> dict[str, float]:
    points = {q: 0.0 for q in QUESTIONS}
    for t in results.get("tests", []):
        q = (t.get("tags") or ["?"])[0]
        if q in points:
            points[q] += float(t.get("score", 0.0))
    return points


def _print_table(submissions: list[tuple[str, str]], results: dict[str, dict]) -> list[list]:
    rows = []
    for name, _ in submissions:
        points = per_question(results[name])
        rows.append([name] + [points[q] for q in QUESTIONS] + [sum(points.values())])
    maxima = {q: 0.0 for q in QUESTIONS}
    for t in next(iter(results.values()), {}).get("tests", []):
        q = (t.get("tags") or ["?"])[0]
        if q in maxima:
            maxima[q] += float(t.get("max_score", 0.0))
    width = max(12, max(len(r[0]) for r in rows) + 2)
    print(f"{'student':<{width}}" + "".join(f"{q.upper():>7}" for q in QUESTIONS) + f"{'total':>8}")
    print(f"{'(max)':<{width}}" + "".join(f"{maxima[q]:>7g}" for q in QUESTIONS) + f"{sum(maxima.values()):>8g}")
    for r in rows:
        print(f"{r[0]:<{width}}" + "".join(f"{v:>7g}" for v in r[1:-1]) + f"{r[-1]:>8g}")
    return rows


def _report_changes(watch: Watch, results: dict[str, dict], out_dir: Path) -> bool:
    """Print every change a submission made to the grader (its copy, the installed tree, start-up hooks)."""
    lines = []
    for name, res in sorted(results.items()):
        own = res.get("extra_data", {}).get("crl_grade", {}).get("changed_its_grader_copy", [])
        if own:
            lines.append(f"{name} changed its own grader copy (later submissions were not affected): {'; '.join(own)}")
    for finding in watch.findings:
        lines.append(
            f"the installed grader or Python's start-up hooks changed (seen {finding['seen']}; made by one of "
            f"{', '.join(finding['by_one_of']) or '?'}; later submissions were graded from pristine copies): "
            + "; ".join(finding["changed"])
        )
    if lines:
        (out_dir / "grader_changes.json").write_text(json.dumps({"changes": lines}, indent=1))
        print("WARNING: submissions changed the grader's files:\n  " + "\n  ".join(lines), file=sys.stderr)
    return bool(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="crl-grade", description=__doc__.split("\n\n")[0])
    parser.add_argument("submissions", nargs="+", help="a student's directory, several, or a class directory")
    parser.add_argument("--json", help="(one submission) write its Gradescope results.json here")
    parser.add_argument("--out", help="directory for every student's results.json (<student>.json)")
    parser.add_argument("--csv", help="write points per question per student here")
    parser.add_argument("--jobs", type=int, default=max(1, (os.cpu_count() or 2) // 2), help="submissions at once")
    parser.add_argument("--timeout-scale", type=float, default=1.0, help="multiply the per-call timeouts")
    parser.add_argument("--questions", nargs="+", metavar="Q", help="grade only these questions (q1 q3 ...)")
    parser.add_argument(
        "--confine",
        choices=CONFINE_MODES,
        default=os.environ.get(CONFINE_ENV, "auto"),
        help=f"kernel protections of the workers: auto (default), no-namespaces, no-landlock, none (tests only); "
        f"env {CONFINE_ENV}",
    )
    parser.add_argument("--regrade", action="store_true", help="grade again what --out already holds results of")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    submissions = find_submissions(args.submissions)
    if args.json and len(submissions) != 1:
        parser.error("--json is for one submission; use --out DIR for several")
    unknown = set(args.questions or []) - set(QUESTIONS)
    if unknown:
        parser.error(f"unknown questions {sorted(unknown)}: expected some of {list(QUESTIONS)}")
    watch = Watch()  # before any submission runs
    out_dir = Path(args.out).resolve() if args.out else Path(tempfile.mkdtemp(prefix="crl-grade-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(out_dir / WORK_DIR, ignore_errors=True)  # what an interrupted run left
    options = {"timeout_scale": args.timeout_scale, "confine": args.confine, "questions": args.questions}
    results: dict[str, dict] = {}
    todo = []
    for name, path in submissions:
        digest = submission_digest(Path(path), watch, options)
        done = None if args.regrade else already_graded(out_dir / f"{name}.json", digest)
        if done is not None:
            results[name] = done
        else:
            todo.append((name, path, digest))
    if results:
        print(f"{len(results)} of {len(submissions)} already graded in {out_dir} with these files: skipped")
    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), desc="grading", unit="submission", disable=args.no_progress or len(todo) < 2)
    server = shared_fork_server(watch, out_dir / WORK_DIR / "fork-server") if len(todo) > 1 else None
    try:
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            futures = {
                pool.submit(
                    grade_one, Path(path), out_dir / f"{name}.json", watch, name, digest=digest, fork_server=server,
                    **options,
                ): name
                for name, path, digest in todo
            }  # fmt: skip
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update(1)
    finally:
        if server is not None:
            server.stop()
    bar.close()
    shutil.rmtree(out_dir / WORK_DIR, ignore_errors=True)

    rows = _print_table(submissions, results)
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["student"] + list(QUESTIONS) + ["total"])
            w.writerows(rows)
        print(f"points written to {args.csv}")
    if args.json:
        shutil.copyfile(out_dir / f"{submissions[0][0]}.json", args.json)
        print(f"Gradescope results written to {args.json}")
    elif args.out:
        print(f"results.json of every student in {out_dir}")
    return 3 if _report_changes(watch, results, out_dir) else 0


if __name__ == "__main__":
    raise SystemExit(main())
