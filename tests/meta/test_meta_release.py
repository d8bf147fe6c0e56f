"""Meta-tests: crl-release writes a student release that runs without solutions/, and a Gradescope bundle that
grades a correct and a broken submission on a simulated /autograder root."""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from concurrent.futures import Future
from pathlib import Path

import pytest
from meta_catalogue import SOLUTIONS
from meta_harness import REPO, RUN_DIR, Grading, background, graded, run, submission_path

from crl_autograder import QUESTION_POINTS, hidden_blocks

pytestmark = pytest.mark.meta
ENV = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
REPO_PATH = Path(REPO)
OTHER_OWNERS = ("lecture_notes/", "crl_compare/")


def _build_release() -> Path:
    out = RUN_DIR / "release"
    run(
        [sys.executable, "-m", "instructor.release", "--out", str(out), "--hints", "guided"],
        cwd=REPO,
        check=True,
        capture_output=True,
        env=ENV,
    )
    return out


def _release() -> Path:
    """The release of this run (``--hints guided``), built once."""
    return background("release", _build_release).result()


def _start_runs() -> dict[str, Future]:
    """The slow runs of this module: the README's commands and the bundle on a correct and a broken submission,
    each in a thread whose subprocesses take lanes (started when collection ends: ``planned_runs``)."""
    base = RUN_DIR / "release-runs"
    return {
        "correct": background("bundle-correct", lambda: _bundle_run(_release(), base / "correct", "correct")),
        "broken": background("bundle-broken", lambda: _bundle_run(_release(), base / "broken", "broken")),
        "readme": background("readme", lambda: _readme_runs(_release(), base / "clone")),
    }


def planned_runs(item: pytest.Item) -> list:
    return [_start_runs] if "started" in getattr(item, "fixturenames", ()) else []


@pytest.fixture(scope="module")
def release() -> Path:
    return _release()


@pytest.fixture(scope="module")
def started() -> dict[str, Future]:
    return _start_runs()


def test_meta_release_has_no_solutions_and_no_hidden_tests(release):
    student = release / "student"
    paths = [p.relative_to(student).as_posix() for p in student.rglob("*")]
    assert "assignment/sampling.py" in paths and "tests/questions/test_q1_sampling.py" in paths
    assert not any(p.startswith(("solutions", "tests/meta")) or "hidden" in p.split("/") for p in paths)
    with zipfile.ZipFile(release / "autograder.zip") as zf:
        names = zf.namelist()
    assert {"setup.sh", "run_autograder", "requirements.txt"} <= set(names)
    with zipfile.ZipFile(release / "autograder.zip") as zf:  # the bundle keeps every hidden block, the student none
        for path in sorted((student / "tests" / "questions").glob("test_q*.py")):
            bundled = zf.read(f"tests/questions/{path.name}").decode()
            assert hidden_blocks.spans(bundled) and hidden_blocks.without_hidden(bundled) == path.read_text(), path.name
    assert not any(n.startswith(("solutions/", "assignment/", "tests/meta/")) for n in names)


def _points(json_path) -> dict:
    with open(json_path) as f:
        res = json.load(f)
    per: dict = {}
    for t in res["tests"]:
        row = per.setdefault(t["tags"][0], [0.0, 0.0])
        row[0] += t["score"]
        row[1] += t["max_score"]
    return res, per


def test_meta_student_release_runs_its_visible_tests_without_solutions(started):
    """The visible tests of the release, run by the README's commands (``_readme_runs``): the reference dropped into
    the release's assignment/ (no solutions/ anywhere) gets full marks on every question, the stubs as shipped 0, and
    both runs hold the same visible tests."""
    runs = started["readme"].result()
    assert runs["installed"].returncode == 0, runs["installed"].stdout[-2000:] + runs["installed"].stderr[-2000:]
    proc = runs["solved"]
    res, per = _points(runs["solved_json"])
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert all(t["visibility"] == "visible" for t in res["tests"])
    assert all(score == full for score, full in per.values()), per
    res2, _ = _points(runs["stubs_json"])
    assert res2["score"] == 0 and len(res2["tests"]) == len(res["tests"])


def _bundle_run(release: Path, tmp_path: Path, kind: str) -> Path:
    """The bundle's run_autograder on a simulated /autograder root holding a correct or a broken submission."""
    root = tmp_path / "autograder"
    (root / "source").mkdir(parents=True)
    (root / "submission").mkdir()
    with zipfile.ZipFile(release / "autograder.zip") as zf:
        zf.extractall(root / "source")
    for script in ("run_autograder", "setup.sh"):
        os.chmod(root / "source" / script, 0o755)
    if kind == "correct":
        # students upload a folder: the grader finds the modules one level down
        shutil.copytree(SOLUTIONS, root / "submission" / "assignment", ignore=shutil.ignore_patterns("__pycache__"))
    else:
        (root / "submission" / "sampling.py").write_text("import numpy as np\ndef sample_future_offsets(:\n")
        shutil.copyfile(os.path.join(SOLUTIONS, "bayes.py"), root / "submission" / "bayes.py")
    env = dict(ENV, AUTOGRADER_ROOT=str(root), AUTOGRADER_PYTHON=sys.executable)
    run([str(root / "source" / "run_autograder")], env=env, capture_output=True, timeout=300, check=True)
    return root / "results" / "results.json"


@pytest.mark.parametrize("kind", ["correct", "broken"])
def test_meta_bundle_grades_on_a_simulated_autograder_root(started, kind):
    res, per = _points(started[kind].result())
    if kind == "correct":
        assert res["score"] == sum(QUESTION_POINTS.values()), per
    else:
        assert per["q2"] == [QUESTION_POINTS["q2"]] * 2 and res["score"] == QUESTION_POINTS["q2"], per
        assert any(t["visibility"] == "hidden" for t in res["tests"])


def _code_blocks(markdown: str) -> list[str]:
    return re.findall(r"```bash\n(.*?)```", markdown, flags=re.S)


def test_meta_release_stands_alone(release):
    """README opens with the one-line setup and the test command; a .gitignore; no staff scripts; the student files
    name nothing the release does not ship, and their links resolve inside it."""
    from instructor.release import check_links, check_names

    student = release / "student"
    readme = (student / "README.md").read_text()
    blocks = _code_blocks(readme)
    assert "python3 -m venv .venv" in blocks[0] and "pip install -e ." in blocks[0], blocks[:1]
    assert blocks[1].strip() == "pytest", blocks[:2]
    assert (student / ".gitignore").is_file() and ".venv/" in (student / ".gitignore").read_text()
    pyproject = (student / "pyproject.toml").read_text()
    assert "instructor" not in pyproject and "crl-grade" not in pyproject and "crl-release" not in pyproject
    assert ("crl-compare" in pyproject) == (REPO_PATH / "crl_compare" / "cli.py").exists()
    assert not (student / "solutions").exists() and not (student / "instructor").exists()
    # lecture_notes/ and crl_compare/ belong to other owners: their findings are printed by crl-release as warnings
    # and listed in the lead's report; everything else must be clean.
    problems = [p for p in check_names(student) + check_links(student) if not p.startswith(OTHER_OWNERS)]
    assert not problems, "\n".join(problems)
    for name in ("sampling.py", "critic.py", "policy.py"):
        text = (student / "assignment" / name).read_text()
        assert "Guide:" in text and "Hint:" not in text, name  # the guided level


def _readme_runs(release: Path, clone: Path) -> dict:
    """The README's commands, in a copy of the release (as a student's clone of the template) at ``clone``: setup,
    pytest on the stubs, then on the reference dropped into assignment/, and crl-compare --help."""
    shutil.copytree(release / "student", clone)
    setup = _code_blocks((clone / "README.md").read_text())[0].strip()
    # The new venv sees this interpreter's installed libraries (torch, numpy, ...) as a student's machine with them
    # installed would, through a .pth file, instead of unpacking them again (48 CPU seconds, timed on 18 Dec 2026);
    # the rest is verbatim. pytest is left out so that the install puts the student's own `pytest` into .venv/bin.
    site = f".venv/lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"
    links = _preinstalled_libraries(clone.parent / f"{clone.name}-preinstalled")
    setup = setup.replace(
        "python3 -m venv .venv", f"{sys.executable} -m venv .venv && echo {links} > {site}/_preinstalled.pth"
    )

    # Later commands run as in the student's next shell: the venv activated, nothing installed again (repeating the
    # setup before each of the three cost 6.5 CPU seconds each, the first install 25, timed on 18 Dec 2026).
    assert ". .venv/bin/activate" in setup, setup

    def sh(command: str) -> subprocess.CompletedProcess:
        return run(
            ["bash", "-c", f". .venv/bin/activate && {command}" if command != setup else setup],
            cwd=clone,
            capture_output=True,
            text=True,
            env=ENV,
            timeout=900,
        )

    runs = {
        "installed": sh(setup),
        "clone": clone,
        "stubs_json": clone / "stubs.json",
        "solved_json": clone / "solved.json",
    }
    if runs["installed"].returncode != 0:
        return runs
    runs["stubs"] = sh(f"pytest -q -p no:cacheprovider tests/questions --gradescope-json={runs['stubs_json']}")
    for path in Path(SOLUTIONS).glob("*.py"):
        if (clone / "assignment" / path.name).exists():
            shutil.copyfile(path, clone / "assignment" / path.name)
    runs["solved"] = sh(f"pytest -q -p no:cacheprovider tests/questions --gradescope-json={runs['solved_json']}")
    runs["compare"] = sh("crl-compare --help")
    runs["which"] = sh("command -v pytest crl-compare")
    return runs


#: What the student's install must put into its own venv (pytest's command, pip, the release itself), by name prefix.
_NOT_PREINSTALLED = ("pytest", "_pytest", "py.py", "pip", "setuptools", "pkg_resources", "_distutils_hack",
                     "distutils-precedence", "__editable__", "contrastive_rl_assignment", "__pycache__")  # fmt: skip


def _preinstalled_libraries(folder: Path) -> Path:
    """A folder of links to this interpreter's installed distributions, less ``_NOT_PREINSTALLED`` and .pth files."""
    folder.mkdir()
    installed = Path(sysconfig.get_paths()["purelib"])
    for entry in installed.iterdir():
        if not entry.name.lower().startswith(_NOT_PREINSTALLED) and entry.suffix != ".pth":
            (folder / entry.name).symlink_to(entry)
    return folder


def test_meta_release_installs_in_a_fresh_venv_and_runs_its_readme(started):
    """The README's commands, in a copy of the release (as a student's clone of the template): setup, pytest (the
    stubs score 0 and the run completes), then the reference dropped into assignment/ scores full marks, and
    crl-compare answers."""
    runs = started["readme"].result()
    installed = runs["installed"]
    assert installed.returncode == 0, installed.stdout[-2000:] + installed.stderr[-2000:]
    stubs = runs["stubs"]
    assert "points per question" in stubs.stdout and "Internal grader error" not in stubs.stdout, stubs.stdout[-3000:]
    assert re.search(r"total\s+0 / \d+", stubs.stdout), stubs.stdout[-2000:]
    solved = runs["solved"]
    assert solved.returncode == 0, solved.stdout[-3000:]
    compare = runs["compare"]
    assert compare.returncode == 0 and "--impl" in compare.stdout, compare.stdout[-2000:] + compare.stderr[-2000:]
    commands = runs["which"].stdout.split()  # the README's commands are the ones its install put into the venv
    assert len(commands) == 2 and all(c.startswith(f"{runs['clone']}/.venv/bin/") for c in commands), commands


HINT_LEVELS = ("contract", "guided", "full")


@functools.cache
def stubs_at(level: str) -> str:
    """The generated stubs of hint level ``level``, written once per run; ``assignment/`` itself where it holds exactly
    these files (the default level: then this is the grading ``test_meta_stubs_score_zero_and_the_run_completes``
    reads, graded once)."""
    from instructor import generate_assignment

    files = generate_assignment.generate(level)
    shipped = Path(submission_path("assignment"))
    if all((shipped / name).is_file() and (shipped / name).read_text() == text for name, text in files.items()):
        return str(shipped)
    sub = RUN_DIR / "submissions" / f"stubs-{level}"
    sub.mkdir(parents=True)
    for name, content in files.items():
        (sub / name).write_text(content)
    return str(sub)


def planned_gradings(item: pytest.Item) -> list[Grading]:
    """The hint levels' stubs are graded by the harness (started when collection ends)."""
    level = getattr(getattr(item, "callspec", None), "params", {}).get("level")
    return [Grading(stubs_at(level))] if level else []


@pytest.mark.parametrize("level", HINT_LEVELS)
def test_meta_stubs_score_zero_at_every_hint_level(level):
    """The stubs of every hint level score 0 (and the run completes); each level adds text to the previous one."""
    res = graded(Grading(stubs_at(level)))
    assert res["score"] == 0 and res["tests"], [(t["name"], t["score"]) for t in res["tests"] if t["score"]]
    assert all("Internal grader error" not in t["output"] for t in res["tests"])
    text = Path(stubs_at(level), "critic.py").read_text()
    assert ("Guide:" in text) == (level != "contract") and ("Hint:" in text) == (level == "full")
    assert "is not implemented yet: see the TODO above" in text
