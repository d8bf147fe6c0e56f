"""``crl-release --out DIR [--hints contract|guided|full]``: the student release and the Gradescope bundle.

Writes

- ``DIR/student/``: a repository that stands alone (it can be a GitHub Classroom template): its own ``README.md``
  (setup in one line, the test command, links that resolve inside it), a ``.gitignore``, a student
  ``pyproject.toml`` (no staff scripts; ``crl-compare`` from ``crl_compare/`` when that package exists),
  ``assignment/`` (stubs generated at the chosen hint level, plus the handout), ``scaffolding/`` (the given code),
  ``gridworlds/``, ``crl_autograder/``, ``lecture_notes/`` (text and figures), the visible graded tests and the
  gridworlds tests (each question's test file with its hidden block cut out: ``crl_autograder.hidden_blocks``). No
  ``solutions/``, no hidden tests, no meta-tests, no staff tools.
- ``DIR/autograder.zip``: Gradescope's bundle: ``setup.sh`` (installs the pinned dependencies of
  ``requirements.txt`` into ``/autograder/venv``), ``run_autograder`` (grades ``$AUTOGRADER_ROOT/submission``,
  default root ``/autograder``, into ``$AUTOGRADER_ROOT/results/results.json``), ``gridworlds/``, ``scaffolding/``,
  ``pyproject.toml`` and every graded test file whole, hidden blocks included. It holds no ``solutions/`` either.
- ``DIR/staff/``: the written report's rubric (``report_rubric.md``, one entry per item) and the reference figures,
  for the course's Gradescope assignment of the written part. The student release has the template (``REPORT.md``)
  and the script that makes the figures from the student's own code (``report/figures.py``), never the rubric.

The release is checked before it is written: no file may contain a solution marker, no path may be a solution, no
student file a hidden block or a ``hidden`` mark, and the student release may not name what it does not ship
(``check_names``).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import re
import shutil
import stat
import sys
import zipfile
from pathlib import Path

from crl_autograder import hidden_blocks, manifest
from crl_autograder.submission import course_root, package_dir

#: Packages of the course (``crl_autograder.manifest`` says which tree ships each); everything else (tests, notes,
#: top-level files) is found under ``course_root()``.
PACKAGES = tuple(manifest.PACKAGES)


def _src(name: str) -> Path:
    """Where the course's ``name`` (a package or a path relative to the repository) is in this installation: the
    repository in a checkout; site-packages and ``<prefix>/share/contrastive-rl-assignment`` in a wheel install."""
    if name in PACKAGES:
        try:
            return package_dir(name)
        except FileNotFoundError:
            pass  # not installed: the path below does not exist either, and callers check
    return course_root() / name


IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", ".ruff_cache", "*.egg-info")
#: Distributions pinned in the bundle's requirements.txt, at the versions installed here.
PINNED = ("numpy", "scipy", "torch", "gymnasium", "matplotlib", "tqdm", "pytest")
SOLUTION_MARKERS = ("BEGIN SOLUTION", "END SOLUTION")

SETUP_SH = """#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder image.
set -euo pipefail
cd /autograder/source
if ! command -v python3 >/dev/null; then
    apt-get install -y python3 python3-venv python3-pip
fi
python3 -m venv /autograder/venv
/autograder/venv/bin/pip install --upgrade pip
/autograder/venv/bin/pip install --extra-index-url https://download.pytorch.org/whl/cpu -r requirements.txt
# Student code runs as `nobody` (crl_autograder/sandbox.py): it must be able to read the interpreter and the
# grader's package, and must not be able to write them.
chmod -R a+rX,go-w /autograder/venv /autograder/source
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission. AUTOGRADER_ROOT (default /autograder) makes it runnable locally:
#   AUTOGRADER_ROOT=/tmp/ag AUTOGRADER_PYTHON=$(which python) /tmp/ag/source/run_autograder
set -uo pipefail
ROOT="${AUTOGRADER_ROOT:-/autograder}"
PY="${AUTOGRADER_PYTHON:-$ROOT/venv/bin/python}"
[ -x "$PY" ] || PY="$(command -v python3)"
mkdir -p "$ROOT/results"
chmod 755 "$ROOT/results"
chmod -R a+rX "$ROOT/submission" 2>/dev/null || true
cd "$ROOT/source"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONDONTWRITEBYTECODE=1 MPLBACKEND=Agg
# The plugin writes results.json at the start, after every test and at the end, atomically; the outer timeout
# only guards against the grader itself hanging.
timeout "${AUTOGRADER_TIMEOUT:-1500}" "$PY" -m pytest tests/questions \\
    --impl="$ROOT/submission" --gradescope-json="$ROOT/results/results.json" -p no:cacheprovider -q -rN
if [ ! -s "$ROOT/results/results.json" ]; then
    echo '{"score": 0, "output": "The autograder could not start; please tell the course staff.", "tests": []}' \\
        > "$ROOT/results/results.json"
fi
exit 0
"""


def _copy(src: Path, dst: Path) -> None:
    if src.is_dir():
        shutil.copytree(src, dst, ignore=IGNORE)
    else:
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, dst)


def _copy_grader(dst: Path, hidden: bool) -> None:
    tests = _src("tests")
    _copy(tests / "conftest.py", dst / "tests" / "conftest.py")
    _copy(tests / "problems.py", dst / "tests" / "problems.py")
    _copy(_src("crl_autograder"), dst / "crl_autograder")
    if not hidden:  # the student tree
        for rel in manifest.STUDENT_LEFT_OUT:
            (dst / rel).unlink()
    shutil.copytree(tests / "questions", dst / "tests" / "questions", ignore=IGNORE)
    if not hidden:  # the student's copy of each question's tests: the file without its hidden block
        for path in sorted((dst / "tests" / "questions").rglob("*.py")):
            path.write_text(hidden_blocks.without_hidden(path.read_text(), str(path.relative_to(dst))))


def check_tree(root: Path, *, allow_hidden: bool) -> None:
    """Refuse a release that would leak the solution (or, for students, the hidden tests)."""
    for path in root.rglob("*"):
        rel = path.relative_to(root)
        if rel.parts and rel.parts[0] == "solutions":
            raise SystemExit(f"crl-release: {rel} would ship the solution")
        if not allow_hidden and rel.parts[:2] == ("tests", "questions") and path.suffix == ".py":
            text = path.read_text()
            if hidden_blocks.spans(text, str(rel)) or "mark.hidden" in text:
                raise SystemExit(f"crl-release: {rel} holds hidden tests (a hidden block or a hidden mark)")
        if "RUBRIC" in path.name.upper() or rel.as_posix().startswith(REPORT_REFERENCE):
            raise SystemExit(f"crl-release: {rel} is the report's rubric or reference figures (staff only)")
        if path.is_file() and path.suffix in (".py", ".md", ".txt", ".toml"):
            text = path.read_text(errors="replace")
            if any(m in text for m in SOLUTION_MARKERS) and rel.parts[:1] != ("crl_autograder",):
                raise SystemExit(f"crl-release: {rel} contains a solution marker")


#: Names a student file must not contain because the release does not ship what they refer to (or they are staff
#: talk): (pattern, what it refers to).
UNSHIPPED = (
    (r"\bSPEC\b", "the staff's SPEC document"),
    (r"solutions[./]", "the reference solution"),
    (r"\bmake_figures\.py\b", "the notes' figure script"),
    (r"tests/notes\b", "the notes' tests"),
    (r"tests/meta\b", "the grader's meta-tests"),
    (r"\binstructor[./]", "the staff tools"),
    (r"Course staff: generated", "a staff header"),
    (r"2-core machine", "a staff benchmark remark"),
    (r"\bcrl-(grade|release)\b", "a staff command"),
)

STUDENT_README = """# Contrastive RL assignment

Goal-conditioned reinforcement learning by contrastive learning: you build the method question by question, and
every learned quantity is checked against exact answers on small gridworlds.

## Setup (once)

```bash
python3 -m venv .venv && . .venv/bin/activate && pip install -e .
```

## Test your work

```bash
pytest
```

Run this from the repository's root. It grades `assignment/` with the visible tests and ends with your points per
question (`pytest -k q1` runs one question). Hidden tests add more checks when you submit.

## What to do

Read the handout, [assignment/README.md](assignment/README.md): the questions, their points, the time each should
take, and what to submit. Fill in the blocks marked `TODO` in `assignment/*.py`; keep the names and signatures.
The course notes are in [lecture_notes/](lecture_notes/README.md).

{compare}## What is here

| path | what |
| --- | --- |
| `assignment/` | your files (the only ones you edit) and the handout |
| `scaffolding/` | given code your functions plug into (training loop, outer loops, input checks): read, do not edit |
| `gridworlds/` | the gridworlds and their exact answers (occupancy, optimal values) |
| `lecture_notes/` | the notes: derivations, errata of the lecture, exercises |
| `tests/questions/` | the visible graded tests |
| `REPORT.md`, `report/figures.py` | the written report: its template and the script that makes its figures |
| `crl_autograder/` | the grader (runs your code in a separate process) |
"""

COMPARE_SECTION = """## Compare your critic with the exact ratio

Once questions 1-3 pass, train your critic on a gridworld and compare it with the exact `log R`:

```bash
crl-compare --impl assignment --out compare --html
```

It writes `compare/metrics.json`, `compare/comparison.png`, `compare/tables.npz` and `compare/explorer.html` (open it
in a browser: click a cell, pick an action and a goal). The default run trains on 3 million transitions (30,000
trajectories of 100 steps): measured on the course's 2-core, no-GPU machine, it took 37-49 s there, shared with
other jobs (`benchmarks/results/main_job.json` in the course repository; expect several times longer on a busy
machine). `--n-trajectories 3000 --n-steps 700 --batch-size 256 --lr 0.006` gives a rough answer (excess loss
6.4-6.6% over three seeds) in 8-10 s of CPU time. Both use one torch thread; no GPU is needed.
The figures of the written report come from a default and a quick run (see `REPORT.md`).
`crl-compare --help` lists the settings (the training settings are the fields of
`scaffolding.config.TrainingConfig`). Once Q7 works, `crl-compare --impl assignment --method td` does the same for
your TD critic.

"""

GITIGNORE = """__pycache__/
*.py[cod]
*.egg-info/
.venv/
venv/
.pytest_cache/
.ruff_cache/
build/
dist/
results.json
compare/
.ipynb_checkpoints/
.DS_Store
"""


def student_pyproject(with_compare: bool) -> str:
    """The release's ``pyproject.toml``: the course's dependencies and pytest settings, no staff scripts."""
    import tomllib

    project = tomllib.loads((_src("pyproject.toml")).read_text())["project"]
    deps = "\n".join(f'    "{d}",' for d in project["dependencies"])
    packages = [f"{name}*" for name in manifest.packages("student") if name != "crl_compare" or with_compare]
    scripts = '\n[project.scripts]\ncrl-compare = "crl_compare.cli:main"\n' if with_compare else ""
    return f"""[build-system]
requires = ["setuptools>=64"]
build-backend = "setuptools.build_meta"

[project]
name = "contrastive-rl-assignment-student"
version = "{project["version"]}"
description = "Goal-conditioned RL by contrastive learning: the student release of the course assignment."
readme = "README.md"
requires-python = "{project["requires-python"]}"
dependencies = [
{deps}
]
{scripts}
[tool.setuptools.packages.find]
include = {packages!r}

[tool.setuptools.package-data]
"*" = ["*.npz", "*.json", "*.md", "*.js", "*.css", "*.html"]

[tool.pytest.ini_options]
testpaths = ["tests"]
addopts = "-ra"
""".replace("'", '"')  # no markers list: the grader's plugin registers them (plugin.marker_lines, from the registry)


def _write_assignment(dst: Path, hints: str) -> None:
    """``assignment/`` at hint level ``hints``, generated fresh from the solutions, plus the handout."""
    from instructor import generate_assignment

    target = dst / "assignment"
    target.mkdir(parents=True)
    for name, content in generate_assignment.generate(hints).items():
        (target / name).write_text(content)
    handout = _src("assignment") / "README.md"
    if handout.exists():  # with the paragraph on what the TODOs hold at this hint level
        (target / "README.md").write_text(generate_assignment.handout(handout.read_text(), hints))


#: The written part (``report/``): the student's template and figure script, and the staff's rubric and figures.
REPORT_TEMPLATE, REPORT_SCRIPT = "report/TEMPLATE.md", "report/figures.py"
REPORT_RUBRIC, REPORT_REFERENCE = "report/RUBRIC.md", "report/reference"


def _write_report_template(dst: Path) -> None:
    """``REPORT.md`` (the template: which figure goes where, the questions) and ``report/figures.py``."""
    if _src(REPORT_TEMPLATE).exists():
        shutil.copyfile(_src(REPORT_TEMPLATE), dst / "REPORT.md")
        _copy(_src(REPORT_SCRIPT), dst / REPORT_SCRIPT)


def write_staff(out: Path) -> Path | None:
    """``DIR/staff/``: the report's rubric (one entry per item, for Gradescope's rubric) and the reference figures
    (``report/reference``, made by ``report/figures.py --impl solutions`` and ``crl-compare``). Never in the student
    release (``check_tree`` refuses them there) nor in the autograder bundle."""
    if not _src(REPORT_RUBRIC).exists():
        return None
    staff = out / "staff"
    if staff.exists():
        shutil.rmtree(staff)
    staff.mkdir(parents=True)
    shutil.copyfile(_src(REPORT_RUBRIC), staff / "report_rubric.md")
    if _src(REPORT_REFERENCE).exists():
        _copy(_src(REPORT_REFERENCE), staff / "reference_figures")
    return staff


def check_names(root: Path) -> list[str]:
    """Lines of the release's text files that name something the release does not ship (``UNSHIPPED``)."""
    problems = []
    for path in sorted(root.rglob("*")):
        if not path.is_file() or path.suffix not in (".py", ".md", ".txt", ".toml", ".cfg", ".sh"):
            continue
        rel = path.relative_to(root).as_posix()
        if rel.startswith(("crl_autograder/", "tests/test_gridworlds/")):
            continue  # the grader and the gridworlds tests are shipped as they are; they name staff paths in comments
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
            for pattern, what in UNSHIPPED:
                if re.search(pattern, line):
                    problems.append(f"{rel}:{number}: names {what}: {line.strip()[:100]}")
    return problems


def check_links(root: Path) -> list[str]:
    """Relative markdown links of the release that do not resolve inside it."""
    problems = []
    for path in sorted(root.rglob("*.md")):
        for target in re.findall(r"\]\(([^)\s]+)\)", path.read_text(errors="replace")):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            resolved = (path.parent / target.split("#")[0]).resolve()
            if not resolved.exists() or root.resolve() not in (resolved, *resolved.parents):
                problems.append(f"{path.relative_to(root).as_posix()}: link {target!r} does not resolve in the release")
    return problems


def write_student_release(out: Path, hints: str = "guided", strict: bool = False) -> Path:
    dst = out / "student"
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    _write_assignment(dst, hints)
    with_compare = (_src("crl_compare") / "cli.py").exists()
    for name in manifest.packages("student"):  # assignment is generated above, crl_autograder copied below
        if name not in ("assignment", "crl_autograder") and (name != "crl_compare" or with_compare):
            _copy(_src(name), dst / name)
    if (_src("lecture_notes")).exists():
        # The notes' text and figures; their scripts import the solution and stay behind.
        shutil.copytree(
            _src("lecture_notes"), dst / "lecture_notes", ignore=shutil.ignore_patterns("*.py", "__pycache__", "*.pyc")
        )
    if (_src("tests") / "test_gridworlds").exists():
        _copy(_src("tests") / "test_gridworlds", dst / "tests" / "test_gridworlds")
    _copy_grader(dst, hidden=False)
    (dst / "pyproject.toml").write_text(student_pyproject(with_compare))
    (dst / "README.md").write_text(STUDENT_README.format(compare=COMPARE_SECTION if with_compare else ""))
    (dst / ".gitignore").write_text(GITIGNORE)
    if (_src("CONVENTIONS.md")).exists():  # the notes and the handout link to the conventions
        shutil.copyfile(_src("CONVENTIONS.md"), dst / "CONVENTIONS.md")
    _write_report_template(dst)
    check_tree(dst, allow_hidden=False)
    problems = check_names(dst) + check_links(dst)
    for problem in problems:
        print(f"crl-release: warning: {problem}", file=sys.stderr)
    if strict and problems:
        raise SystemExit(f"crl-release: {len(problems)} problems in the student release (see above)")
    return dst


def requirements() -> str:
    lines = []
    for dist in PINNED:
        try:
            version = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
        lines.append(f"{dist}=={version.split('+')[0]}")
    return "\n".join(lines) + "\n"


def write_bundle(out: Path) -> Path:
    stage = out / "autograder"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    for package in manifest.packages("grader"):  # crl_autograder comes with _copy_grader below
        if package != "crl_autograder" and (_src(package)).exists():
            _copy(_src(package), stage / package)
    _copy(_src("pyproject.toml"), stage / "pyproject.toml")
    _copy_grader(stage, hidden=True)
    (stage / "requirements.txt").write_text(requirements())
    (stage / "setup.sh").write_text(SETUP_SH)
    (stage / "run_autograder").write_text(RUN_AUTOGRADER)
    for script in ("setup.sh", "run_autograder"):
        mode = (stage / script).stat().st_mode
        (stage / script).chmod(mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    check_tree(stage, allow_hidden=True)
    zip_path = out / "autograder.zip"
    with zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(stage.rglob("*")):
            if path.is_file():
                info = zipfile.ZipInfo.from_file(path, str(path.relative_to(stage)))
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, path.read_bytes())  # files at the archive's root, modes kept
    shutil.rmtree(stage)
    return zip_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="crl-release", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument(
        "--hints",
        choices=("contract", "guided", "full"),
        default="guided",
        help="hint level of the stubs (%(default)s)",
    )
    parser.add_argument("--strict", action="store_true", help="fail when the release names what it does not ship")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    student = write_student_release(out, args.hints, args.strict)
    bundle = write_bundle(out)
    staff = write_staff(out)
    print(f"student release: {student}")
    print(f"Gradescope bundle: {bundle} ({os.path.getsize(bundle) // 1024} kB)")
    if staff is not None:
        print(f"staff only (the report's rubric and reference figures, for Gradescope's written part): {staff}")
    print("try it locally: unzip it into ROOT/source, put a submission in ROOT/submission, then")
    print(f"  AUTOGRADER_ROOT=ROOT AUTOGRADER_PYTHON={sys.executable} ROOT/source/run_autograder")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
