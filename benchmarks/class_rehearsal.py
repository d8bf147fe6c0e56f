"""Class rehearsal: ``crl-grade`` grades a synthetic class and every score is checked against the one expected.

The class (``--size`` students, 300 by default, drawn with a fixed seed) mixes, per question module: the reference,
the catalogue's ``ALTERNATIVES`` (full marks), every catalogued mistake (``MUTANTS``), the hostile modules of
``tests/meta/test_meta_hostile.py`` (hangs, ``os._exit``, segfaults, floods, a results-file overwrite, a memory
hog, a pickle bomb), syntax and import errors, the untouched stubs and missing files; whole submissions that are
empty, stubs only, or half finished (some questions done, the others stubs or absent).

What a student should get is known question by question: the registry's points for the reference and the
alternatives, 0 for stubs, missing files, broken and hostile modules, and for a mistake the points that a plain
``pytest --impl=<that mistake> -k <question>`` of the same grader gives it (the calibration: no pristine copy, no
parallel class, no neighbours). Every submission's expected total is the sum over its questions.

Steps (all inside ``--out``, default a new temporary folder; nothing else is written):

1. a snapshot of the course tree (the grader, the solution, the stubs, the catalogue), so that edits made to the
   working tree meanwhile do not mix two graders;
2. the calibration of the mistakes used;
3. ``crl-grade --jobs J`` on the class, killed with SIGKILL once about half the class is graded (``--kill-at``);
4. a check that nothing of the killed run is still running, then the rerun into the same ``--out``: it must skip
   exactly the submissions finished before the kill (their files untouched) and grade all the others once;
5. the checks: every score as expected, no file written outside ``--out`` (``TMPDIR`` and ``HOME`` of the runs point
   at empty folders that must stay empty; the class's files and the snapshot are unchanged), no process left.

The report (``report.json`` in ``--out``, printed, and written to ``--report`` if given) has the submissions per
minute per core (wall time of both runs over the submissions graded, times the jobs), the CPU seconds per
submission (every process of the grading tree, sampled from ``/proc`` each 0.5 s), the peak memory of the whole
tree and of one process, the slowest submission, the load average, and every mismatch.

Run (Linux only: ``/proc``)::

    OMP_NUM_THREADS=1 python benchmarks/class_rehearsal.py --size 300 --jobs 2 \
        --report benchmarks/results/class_rehearsal.json
    python benchmarks/class_rehearsal.py --size 30 --questions q2 q6     # the meta suite's version (about a minute)
"""

from __future__ import annotations

import argparse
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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

COURSE = Path(__file__).resolve().parents[1]
#: What the snapshot copies from the course tree (the grader, the reference, the stubs, the catalogue, crl-grade).
SNAPSHOT = ("crl_autograder", "crl_compare", "gridworlds", "scaffolding", "instructor", "solutions", "assignment")
SNAPSHOT_FILES = ("tests", "pyproject.toml")
#: How likely a half-finished submission has each question done (later questions less often; Q7 is extra credit).
DONE_PROBABILITY = {"q1": 0.9, "q2": 0.85, "q3": 0.6, "q4": 0.6, "q5": 0.5, "q6": 0.5, "q7": 0.25}
SEED = 20
SYNTAX_ERROR = "def broken(:\n    return 0\n"
#: Catalogue entries whose edits no longer apply to the snapshot's solution (the catalogue's own meta-test fails too).
UNBUILDABLE: list[str] = []
IMPORT_ERROR = "import numpy as np\n\nraise RuntimeError('this module fails when it is imported')\n"


# -- the course snapshot and its catalogue ---------------------------------------------------------------------------
def snapshot(source: Path, destination: Path) -> Path:
    """Copy the parts of the course the rehearsal needs from ``source`` to ``destination``."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    for name in SNAPSHOT + SNAPSHOT_FILES:
        if (source / name).is_dir():
            shutil.copytree(source / name, destination / name, ignore=ignore)
        elif (source / name).exists():
            shutil.copyfile(source / name, destination / name)
    return destination


def tree_digest(path: Path) -> dict[str, str]:
    """sha256 of every file under ``path`` (bytecode left out: the runs use ``-B``)."""
    out = {}
    for dirpath, dirs, files in os.walk(path):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for name in files:
            full = Path(dirpath) / name
            out[str(full.relative_to(path))] = hashlib.sha256(full.read_bytes()).hexdigest()
    return out


def load_course(course: Path):
    """The snapshot's registry, catalogue and hostile modules (imported from the snapshot, not the working tree)."""
    sys.path[:0] = [str(course), str(course / "tests" / "meta")]
    import meta_catalogue  # noqa: PLC0415 - from the snapshot just put on the path

    from crl_autograder import QUESTION_MODULES, QUESTION_POINTS  # noqa: PLC0415

    try:
        import test_meta_hostile as hostile  # noqa: PLC0415

        hostile_modules = {
            "sampling": hostile.HOSTILE_SAMPLING,
            "bayes": hostile.HOSTILE_BAYES,
            "l2": hostile.HOSTILE_L2,
        }
    except (ImportError, AttributeError):  # the meta-tests were reorganised: the rehearsal keeps its other cases
        hostile_modules = {}
    return meta_catalogue, dict(QUESTION_MODULES), dict(QUESTION_POINTS), hostile_modules


# -- the variants of each question's module ----------------------------------------------------------------------------
def module_variants(course: Path, catalogue, modules: dict, hostile: dict, work: Path,
                    max_mistakes: int | None = None) -> dict[str, dict]:  # fmt: skip
    """``{question: {variant: source text or None (file absent)}}`` for every question (with ``max_mistakes``, only
    the first that many catalogued mistakes of each question: the meta suite's small class)."""
    out: dict[str, dict] = {}
    for q, module in modules.items():
        v = {
            "reference": (course / "solutions" / f"{module}.py").read_text(),
            "stub": (course / "assignment" / f"{module}.py").read_text(),
            "missing": None,
            "empty-file": "",
            "syntax-error": SYNTAX_ERROR,
            "import-error": IMPORT_ERROR,
        }
        if module in hostile:
            v["hostile"] = hostile[module]
        for kind, entries in (("alternative", catalogue.ALTERNATIVES), ("mistake", catalogue.CATALOGUE)):
            if kind == "mistake" and max_mistakes is not None:
                entries = [m for m in entries if m.question == q][:max_mistakes]
            for m in entries:
                if m.question == q:
                    try:
                        built = catalogue.build(m, str(work / f"{kind}-{m.id}"), base=str(course / "solutions"))
                    except KeyError as err:  # an entry that no longer fits the solution: reported, not graded
                        UNBUILDABLE.append(f"{m.id}: {err}")
                        continue
                    v[f"{kind}:{m.id}"] = Path(built, f"{module}.py").read_text()
        out[q] = v
    return out


def known_points(variant: str, question: str, points: dict) -> float | None:
    """The points a variant must get when no calibration is needed (None for a mistake)."""
    if variant == "reference" or variant.startswith("alternative:"):
        return float(points[question])
    if variant.startswith("mistake:"):
        return None
    return 0.0


def compose_class(variants: dict, size: int, seed: int = SEED) -> dict[str, dict[str, str]]:
    """``{student: {question: variant}}``: every variant at least once, then half-finished submissions."""
    rng = np.random.default_rng(seed)
    questions = list(variants)
    ref = {q: "reference" for q in questions}
    klass: dict[str, dict[str, str]] = {"s000-reference": dict(ref)}
    for q in questions:  # one student per special module, the rest of the submission correct
        for name in variants[q]:
            if name != "reference":
                klass[f"s{len(klass):03d}-{q}-{name.replace(':', '-')}"] = dict(ref, **{q: name})
    if any("hostile" in variants[q] for q in questions):  # like test_meta_hostile's combination
        combo = {q: ("hostile" if "hostile" in variants[q] else "syntax-error") for q in questions}
        klass[f"s{len(klass):03d}-hostile-everywhere"] = combo
    for _ in range(max(1, size // 30)):  # created the files, wrote nothing; submitted the stubs
        klass[f"s{len(klass):03d}-empty"] = dict({q: "missing" for q in questions}, **{questions[0]: "empty-file"})
        klass[f"s{len(klass):03d}-stubs"] = {q: "stub" for q in questions}
    while len(klass) < size:
        student = {}
        for q in questions:
            if rng.random() < DONE_PROBABILITY.get(q, 0.5):
                pool = [n for n in variants[q] if n == "reference" or ":" in n]
                weights = np.array([6.0 if n == "reference" else 1.0 for n in pool])
                student[q] = str(rng.choice(pool, p=weights / weights.sum()))
            else:
                student[q] = "stub" if rng.random() < 0.8 else "missing"
        klass[f"s{len(klass):03d}-partial"] = student
    return klass


def write_class(klass: dict, variants: dict, modules: dict, course: Path, where: Path) -> None:
    for student, chosen in klass.items():
        folder = where / student
        folder.mkdir(parents=True)
        if int(student[1:4]) % 3 == 0:  # some upload the whole assignment folder, one level down
            folder = folder / "assignment"
            folder.mkdir()
            shutil.copyfile(course / "assignment" / "README.md", folder / "README.md")
            (folder / "__init__.py").write_text("")
        for q, variant in chosen.items():
            text = variants[q][variant]
            if text is not None:
                (folder / f"{modules[q]}.py").write_text(text)


# -- grading ----------------------------------------------------------------------------------------------------------
def _environment(scratch: Path) -> dict:
    """The environment of a run: one thread, and ``TMPDIR`` and ``HOME`` in ``scratch`` (checked empty after)."""
    for d in ("tmp", "home"):
        (scratch / d).mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    env.update(TMPDIR=str(scratch / "tmp"), HOME=str(scratch / "home"))
    return env


def calibrate(course: Path, mistakes: list[tuple[str, str]], variants: dict, modules: dict, work: Path,
              scratch: Path, jobs: int, cache: Path | None = None) -> dict[tuple[str, str], float]:  # fmt: skip
    """Points of each (question, mistake) from a plain ``pytest -k <question>`` on a folder with that module only."""
    from instructor.grade import test_files  # noqa: PLC0415 - from the snapshot that load_course put on the path

    def one(item: tuple[str, str]) -> tuple[tuple[str, str], float]:
        q, variant = item
        folder = work / f"{q}-{variant.replace(':', '-')}"
        folder.mkdir(parents=True)
        (folder / f"{modules[q]}.py").write_text(variants[q][variant])
        results = folder.parent / f"{folder.name}.json"
        if cache is not None and (cache / results.name).exists():  # calibrated before from the same snapshot
            results = cache / results.name
            tests = json.loads(results.read_text())["tests"]
            return item, float(sum(t["score"] for t in tests if t["tags"][0] == q))
        files = test_files(Path(course), [q])  # its file only, as crl-grade --questions collects
        cmd = [sys.executable, "-B", "-m", "pytest", *files, f"--impl={folder}", "-k", q, "-q"]
        cmd += [f"--gradescope-json={results}", "-p", "no:cacheprovider", "-p", "no:randomly"]
        subprocess.run(cmd, cwd=course, capture_output=True, env=_environment(scratch), timeout=900)
        tests = json.loads(results.read_text())["tests"]
        return item, float(sum(t["score"] for t in tests if t["tags"][0] == q))

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        return dict(pool.map(one, mistakes))


class TreeWatch(threading.Thread):
    """Samples every process descended from ``pid`` (``/proc``) each ``period`` seconds: the peak resident memory of
    the tree and of one process, and the CPU time of every process seen (its last sample)."""

    def __init__(self, pid: int, period: float = 0.5) -> None:
        super().__init__(daemon=True)
        self.pid, self.period = pid, period
        self.stop = threading.Event()
        self.cpu: dict[tuple[int, int], float] = {}  # (pid, start time) -> CPU seconds
        self.peak_tree_mb = self.peak_process_mb = 0.0
        self.seen: set[tuple[int, int]] = set()
        self.tick = os.sysconf("SC_CLK_TCK")
        self.page_mb = os.sysconf("SC_PAGE_SIZE") / 2**20

    @staticmethod
    def _stat(pid: str) -> list[str] | None:
        try:
            text = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return None
        return text[text.rindex(")") + 2 :].split()

    def sample(self) -> None:
        stats = {}
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                fields = self._stat(entry)
                if fields is not None:
                    stats[int(entry)] = fields
        children: dict[int, list[int]] = {}
        for pid, fields in stats.items():
            children.setdefault(int(fields[1]), []).append(pid)
        tree, todo = [], [self.pid]
        while todo:
            pid = todo.pop()
            if pid in stats:
                tree.append(pid)
            todo += children.get(pid, [])
        total = 0.0
        for pid in tree:
            f = stats[pid]  # fields from index 3 of stat(5): utime 11, stime 12, starttime 19, rss 21 (0-based here)
            key = (pid, int(f[19]))
            self.seen.add(key)
            self.cpu[key] = (int(f[11]) + int(f[12])) / self.tick
            rss = int(f[21]) * self.page_mb
            total += rss
            self.peak_process_mb = max(self.peak_process_mb, rss)
        self.peak_tree_mb = max(self.peak_tree_mb, total)

    def run(self) -> None:
        while not self.stop.is_set():
            self.sample()
            self.stop.wait(self.period)

    def alive(self) -> list[int]:
        """Processes seen in the tree that still exist (same pid and start time)."""
        out = []
        for pid, start in self.seen:
            fields = self._stat(str(pid))
            if fields is not None and int(fields[19]) == start and fields[0] != "Z":
                out.append(pid)
        return out


def crl_grade(course: Path, klass: Path, out: Path, scratch: Path, jobs: int, questions: list[str] | None,
              kill_at: int | None = None) -> dict:  # fmt: skip
    """Run ``crl-grade`` from the snapshot; with ``kill_at``, SIGKILL it once that many results are complete."""
    cmd = [sys.executable, "-B", "-m", "instructor.grade", str(klass), "--out", str(out), "--jobs", str(jobs)]
    cmd += ["--no-progress", "--csv", str(out / "grades.csv")] + (["--questions", *questions] if questions else [])
    log = open(out.parent / f"crl-grade-{'killed' if kill_at else 'rerun'}.log", "w")  # noqa: SIM115
    started = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=course, stdout=log, stderr=subprocess.STDOUT, env=_environment(scratch))
    watch = TreeWatch(proc.pid)
    watch.start()
    killed = False
    while proc.poll() is None:
        if kill_at is not None and len(complete_results(out)) >= kill_at:
            proc.send_signal(signal.SIGKILL)
            killed = True
            proc.wait()
            break
        time.sleep(1.0)
    seconds = time.perf_counter() - started
    watch.stop.set()
    watch.join()
    time.sleep(3.0)  # the pytest children hear of the kill (PR_SET_PDEATHSIG) and end, their workers with them
    log.close()
    return {
        "returncode": proc.returncode,
        "killed": killed,
        "seconds": seconds,
        "cpu_seconds": sum(watch.cpu.values()),
        "peak_tree_mb": watch.peak_tree_mb,
        "peak_process_mb": watch.peak_process_mb,
        "processes_seen": len(watch.seen),
        "still_running": watch.alive(),
    }


_PARSED: dict[tuple[str, int], tuple[int, str] | None] = {}


def complete_results(out: Path) -> dict[str, tuple[int, str]]:
    """``{student: (mtime_ns, sha256)}`` of the results files in ``out`` that hold a finished grading (each file
    version parsed once: this is polled while crl-grade runs)."""
    done = {}
    for path in out.glob("*.json"):
        try:
            mtime = path.stat().st_mtime_ns
        except OSError:
            continue
        key = (str(path), mtime)
        if key not in _PARSED:
            try:
                data = path.read_bytes()
                finished = json.loads(data).get("extra_data", {}).get("crl_grade", {}).get("digest")
                _PARSED[key] = (mtime, hashlib.sha256(data).hexdigest()) if finished else None
            except (OSError, json.JSONDecodeError, AttributeError):
                continue
        if _PARSED[key] is not None:
            done[path.stem] = _PARSED[key]
    return done


# -- the rehearsal ----------------------------------------------------------------------------------------------------
def rehearse(size: int, jobs: int, out: Path, questions: list[str] | None = None, kill_fraction: float = 0.5,
             course: Path | None = None, max_mistakes: int | None = None) -> dict:  # fmt: skip
    """The rehearsal (module docstring); ``course``: an earlier rehearsal's snapshot (and its calibration) to reuse."""
    out.mkdir(parents=True, exist_ok=True)
    scratch = out / "scratch"
    cache = course.parent / "calibration" if course is not None else None
    course = course if course is not None else snapshot(COURSE, out / "course")
    catalogue, modules, points, hostile = load_course(course)
    if questions:
        modules = {q: modules[q] for q in questions}
    variants = module_variants(course, catalogue, modules, hostile, out / "built", max_mistakes)
    klass = compose_class(variants, size)
    class_dir = out / "class"
    write_class(klass, variants, modules, course, class_dir)
    for i in range(2):  # folders with no module at all are not submissions: crl-grade gives them no row
        (class_dir / f"not-a-submission-{i}").mkdir()
        (class_dir / f"not-a-submission-{i}" / "README.md").write_text("nothing here yet\n")
    before = {"class": tree_digest(class_dir), "course": tree_digest(course)}

    used = sorted({(q, v) for chosen in klass.values() for q, v in chosen.items() if v.startswith("mistake:")})
    t0 = time.perf_counter()
    calibrated = calibrate(course, used, variants, modules, out / "calibration", out / "calibration", jobs, cache)
    calibration_seconds = time.perf_counter() - t0

    def expected(q: str, v: str) -> float:
        known = known_points(v, q, points)
        return calibrated[(q, v)] if known is None else known

    results_dir = out / "results"
    results_dir.mkdir()
    load_before = os.getloadavg()
    first = crl_grade(course, class_dir, results_dir, scratch, jobs, questions, kill_at=int(kill_fraction * size))
    at_kill = complete_results(results_dir)
    second = crl_grade(course, class_dir, results_dir, scratch, jobs, questions)
    load_after = os.getloadavg()
    final = complete_results(results_dir)

    mismatches, slowest = [], ("", 0.0)
    for student, chosen in klass.items():
        path = results_dir / f"{student}.json"
        if not path.exists():
            mismatches.append(f"{student}: no results")
            continue
        res = json.loads(path.read_text())
        got: dict[str, float] = {}
        for t in res.get("tests", []):
            got[t["tags"][0]] = got.get(t["tags"][0], 0.0) + float(t["score"])
        for q, v in chosen.items():
            if got.get(q, 0.0) != expected(q, v):
                mismatches.append(f"{student} {q} ({v}): expected {expected(q, v):g}, got {got.get(q, 0.0):g}")
        seconds = res.get("extra_data", {}).get("crl_grade", {}).get("seconds", 0.0)
        if seconds > slowest[1]:
            slowest = (student, seconds)
    regraded = sorted(s for s in at_kill if final.get(s) != at_kill[s])
    rerun_log = (out / "crl-grade-rerun.log").read_text()
    skipped_line = next((line for line in rerun_log.splitlines() if "already graded" in line), "")
    after = {"class": tree_digest(class_dir), "course": tree_digest(course)}
    outside = [str(p) for d in ("tmp", "home") for p in (scratch / d).rglob("*")]
    ignored = [p.stem for p in results_dir.glob("not-a-submission-*.json")]
    graded = size  # every submission exactly once over the two runs (checked below)
    wall = first["seconds"] + second["seconds"]
    cpu = first["cpu_seconds"] + second["cpu_seconds"]
    report = {
        "machine": f"{os.cpu_count()} cores, load average before {load_before[0]:.1f}, after {load_after[0]:.1f}",
        "size": size,
        "questions": questions or list(modules),
        "jobs": jobs,
        "composition": _composition(klass),
        "calibration": {"mistakes": len(used), "seconds": round(calibration_seconds, 1)},
        "wall_seconds": round(wall, 1),
        "submissions_per_minute_per_core": round(graded / (wall / 60) / jobs, 2),
        "cpu_seconds_per_submission": round(cpu / graded, 2),
        "peak_memory_mb": {
            "tree": round(max(first["peak_tree_mb"], second["peak_tree_mb"])),
            "one_process": round(max(first["peak_process_mb"], second["peak_process_mb"])),
        },
        "slowest": {"student": slowest[0], "seconds": slowest[1], "variants": klass.get(slowest[0])},
        "kill": {
            "killed": first["killed"],
            "complete_at_kill": len(at_kill),
            "left_running_after_kill": first["still_running"],
            "rerun_said": skipped_line,
            "regraded_after_kill": regraded,
            "complete_after_rerun": len(final),
        },
        "left_running": second["still_running"],
        "written_outside": outside + [p for p in ("/tmp/crl_pwned",) if os.path.exists(p)],
        "work_dir_left": (results_dir / ".crl-grade-work").exists(),
        "class_changed": before["class"] != after["class"],
        "course_changed": before["course"] != after["course"],
        "grader_changes_reported": (results_dir / "grader_changes.json").exists(),
        "graded_folders_without_modules": ignored,
        "catalogue_entries_not_applicable": UNBUILDABLE,
        "mismatches": mismatches,
        "runs": {"killed": first, "rerun": second},
    }
    report["ok"] = (
        first["killed"]
        and not mismatches
        and not regraded
        and len(final) == size
        and skipped_line.startswith(f"{len(at_kill)} of {size}")
        and not first["still_running"]
        and not second["still_running"]
        and not report["written_outside"]
        and not report["work_dir_left"]
        and not report["class_changed"]
        and not report["course_changed"]
    )
    (out / "report.json").write_text(json.dumps(report, indent=1))
    return report


def _composition(klass: dict) -> dict[str, int]:
    kinds: dict[str, int] = {}
    for student in klass:
        kind = student.split("-", 1)[1]
        kind = kind.split("-")[1] if kind.startswith("q") else kind
        kinds[kind] = kinds.get(kind, 0) + 1
    return kinds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=300, help="students in the class (at least every variant once)")
    parser.add_argument("--jobs", type=int, default=2, help="crl-grade --jobs")
    parser.add_argument("--questions", nargs="+", metavar="Q", help="only these questions (the class and crl-grade)")
    parser.add_argument("--out", help="folder for everything the rehearsal writes (default: a new temporary one)")
    parser.add_argument("--kill-at", type=float, default=0.5, help="SIGKILL crl-grade at this fraction graded")
    parser.add_argument("--report", help="also write the report (without the per-run details) here")
    parser.add_argument("--keep", action="store_true", help="keep --out (default: removed when the rehearsal passes)")
    parser.add_argument("--course", help="reuse this snapshot (an earlier rehearsal's OUT/course) and its calibration")
    parser.add_argument("--max-mistakes", type=int, help="only the first N catalogued mistakes of each question")
    args = parser.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="crl-rehearsal-"))
    course = Path(args.course).resolve() if args.course else None
    report = rehearse(args.size, args.jobs, out.resolve(), args.questions, args.kill_at, course, args.max_mistakes)
    shown = {k: v for k, v in report.items() if k != "runs"}
    print(json.dumps(shown, indent=1))
    if args.report:
        Path(args.report).write_text(json.dumps(shown, indent=1) + "\n")
    if report["ok"] and not args.keep:
        shutil.rmtree(out, ignore_errors=True)
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
