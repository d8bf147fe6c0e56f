"""Finding a submission, copying it, and finding the course's own files: one rule for every tool.

``pytest --impl=X``, ``crl-compare --impl X`` and ``crl-grade X`` all call ``resolve_submission(X, root)``:

1. ``X`` (or ``root/X``) is a directory: the submission is that directory, or, when it holds none of the
   question modules (``sampling.py``, ...), the one folder up to two levels below that does (an uploaded
   ``assignment/`` folder, say). Several such folders: the directory itself (``crl-grade`` then treats each
   folder as a student, see ``find_submissions``).
2. Otherwise ``X`` is an importable package name (``solutions``, ``assignment``): its directory, found without
   importing it, so a broken ``__init__`` cannot run in the grader.
3. Otherwise the submission is missing: every question scores 0 and says so.

``course_root()`` finds the course's sources (tests, lecture notes, ``pyproject.toml``) in an editable checkout and
in an installed wheel; ``grader_tree(root)`` lists the parts of it the grader runs (what a pristine copy holds).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sysconfig
from dataclasses import dataclass
from pathlib import Path

from . import manifest

#: Largest file the submission copy may hold, and the most files copied.
MAX_SUBMISSION_FILE_BYTES = 2 * 1024 * 1024
MAX_SUBMISSION_FILES = 200
#: Where a wheel installs the course's non-package files (``[tool.setuptools.data-files]`` in pyproject.toml).
DATA_DIR_NAME = "share/contrastive-rl-assignment"
#: The grader proper (``manifest``): the packages the graded tests import and the files relative to the course root.
#: What ``crl-grade`` copies for each submission and ``integrity`` watches.
GRADER_PACKAGES = manifest.packages("grader")
GRADER_FILES = manifest.GRADER_FILES


@dataclass(frozen=True)
class Resolved:
    """Where a submission's modules are (``directory``), what the user typed (``label``) and how it was found
    (``"directory"``, ``"package"`` or ``"missing"``)."""

    directory: str
    label: str
    how: str


def module_files() -> set[str]:
    """File names of the question modules (``sampling.py``, ...), from the registry."""
    from . import QUESTION_MODULES

    return {m + ".py" for m in QUESTION_MODULES.values()}


def _has_modules(directory: str) -> bool:
    try:
        return bool(module_files() & set(os.listdir(directory)))
    except OSError:
        return False


def find_module_directory(directory: str) -> str:
    """The folder that holds the student's modules: ``directory`` itself, or the one folder up to two levels below
    that does (``directory`` itself when there are none or several)."""
    if _has_modules(directory):
        return directory
    found = []
    for root, dirs, _files in os.walk(directory):
        dirs[:] = sorted(d for d in dirs if not d.startswith((".", "__")))
        if root != directory and _has_modules(root):
            found.append(root)
        if root.count(os.sep) - directory.count(os.sep) >= 2:
            dirs[:] = []
    return found[0] if len(found) == 1 else directory


def resolve_submission(impl: str, root: str | os.PathLike | None = None) -> Resolved:
    """Apply the one rule (module docstring) to ``impl``; ``root`` is where relative names are also tried."""
    for candidate in [impl] + ([os.path.join(os.fspath(root), impl)] if root is not None else []):
        if os.path.isdir(candidate):
            return Resolved(find_module_directory(os.path.abspath(candidate)), impl, "directory")
    if all(part.isidentifier() for part in impl.split(".")):
        try:
            spec = importlib.util.find_spec(impl)
        except (ImportError, ValueError):
            spec = None
        if spec is not None and spec.submodule_search_locations:
            return Resolved(os.path.abspath(list(spec.submodule_search_locations)[0]), impl, "package")
    return Resolved(os.path.abspath(impl), impl, "missing")


def find_submissions(paths: list[str]) -> list[tuple[str, str]]:
    """``(student, directory)`` pairs for ``crl-grade``: a path that resolves to a folder of modules is one
    submission; otherwise each of its folders that does is a student; a path with neither is graded anyway (every
    question scores 0 and says why). Duplicate names get a ``-<i>`` suffix."""
    found: list[tuple[str, str]] = []
    for raw in paths:
        path = os.path.abspath(raw)
        if not os.path.isdir(path):
            raise SystemExit(f"crl-grade: {raw} is not a directory")
        own = find_module_directory(path)
        students = []
        if not _has_modules(own):
            for name in sorted(os.listdir(path)):
                sub = os.path.join(path, name)
                if not name.startswith(".") and os.path.isdir(sub) and _has_modules(find_module_directory(sub)):
                    students.append((name, find_module_directory(sub)))
        found.extend(students or [(os.path.basename(path), own)])
    names = [n for n, _ in found]
    if len(set(names)) != len(names):
        found = [(f"{n}-{i}", p) for i, (n, p) in enumerate(found)]
    return found


def copy_submission(src: str, dst_root: str) -> str:
    """Copy the top-level files of a submission directory into ``dst_root/submission`` (world-readable, so a
    worker running as ``nobody`` can read it); skip hidden files, links, folders and files over the size cap."""
    dst = os.path.join(dst_root, "submission")
    os.makedirs(dst)
    count = 0
    for name in sorted(os.listdir(src)):
        path = os.path.join(src, name)
        if name.startswith(".") or not os.path.isfile(path) or os.path.islink(path):
            continue
        if os.path.getsize(path) > MAX_SUBMISSION_FILE_BYTES:
            continue
        count += 1
        if count > MAX_SUBMISSION_FILES:
            break
        shutil.copyfile(path, os.path.join(dst, name))
        os.chmod(os.path.join(dst, name), 0o644)
    os.chmod(dst, 0o755)
    os.chmod(dst_root, 0o755)
    return dst


# -- the course's own files -------------------------------------------------------------------------------------------
def _package_parent() -> Path:
    return Path(__file__).resolve().parent.parent


def course_root() -> Path:
    """The folder holding the course's sources in the repository's layout (``tests/questions``, ``gridworlds``,
    ``lecture_notes``, ``pyproject.toml``, ...).

    In a checkout (editable install, or run from the repository) it is the repository. In a wheel install the
    packages sit in site-packages and the rest in ``<prefix>/share/contrastive-rl-assignment``; the latter is
    returned, and ``package_dir(name)`` gives a package's folder in either case.
    """
    here = _package_parent()
    if (here / "tests" / "questions").is_dir():
        return here
    data = Path(sysconfig.get_path("data")) / DATA_DIR_NAME
    if (data / "tests" / "questions").is_dir():
        return data
    raise FileNotFoundError(
        f"the course's tests were found neither next to {here / 'crl_autograder'} (a checkout) nor in {data} "
        "(a wheel install): reinstall with `pip install .` from the repository"
    )


def package_dir(name: str) -> Path:
    """The folder of the course package ``name`` (``gridworlds``, ``solutions``, ...) of this installation."""
    here = _package_parent() / name
    if (here / "__init__.py").is_file():
        return here
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(f"the package {name!r} is not installed")
    return Path(list(spec.submodule_search_locations)[0])


def grader_tree() -> dict[str, Path]:
    """Each part of the grader (``GRADER_PACKAGES``, ``GRADER_FILES``) and where it is in this installation."""
    root = course_root()
    parts = {}
    for name in GRADER_PACKAGES:
        try:
            parts[name] = package_dir(name)
        except FileNotFoundError:
            pass
    parts.update({rel: root / rel for rel in GRADER_FILES if (root / rel).exists()})
    return parts
