"""The default run's tiers (pyproject's addopts): it leaves out the slow package tests and the meta-tests, and
nothing graded may be in either. Package tests: no points."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _default_markexpr() -> str:
    # (read as text: tomllib is Python 3.11+, the package supports 3.10)
    addopts = re.search(r'^addopts = "([^"]*)"', (ROOT / "pyproject.toml").read_text(), re.M)
    assert addopts, "pyproject.toml has no addopts line"
    addopts = addopts.group(1)
    found = re.search(r"-m\s+'([^']*)'", addopts)
    assert found, f"pyproject's addopts sets no -m expression: {addopts!r}"
    return found.group(1)


def test_the_default_run_leaves_out_slow_and_meta_and_skips_collecting_tests_meta():
    markexpr = _default_markexpr()
    assert markexpr == "not meta and not slow", markexpr
    meta_conftest = (ROOT / "tests" / "meta" / "conftest.py").read_text()
    listed = re.search(r"WITHOUT_META = \(([^)]*)\)", meta_conftest)
    assert listed and f'"{markexpr}"' in listed.group(1), (
        f"tests/meta/conftest.py's WITHOUT_META must list the default -m {markexpr!r}, or the default run imports "
        "the meta-tests' modules to deselect them"
    )


def test_no_graded_test_is_slow_or_meta():
    """crl-grade runs the graded files from a copy of this tree, addopts included: a graded test marked ``slow``
    (or ``meta``) would be deselected there and its points lost."""
    marked = [
        f"{path.name}:{number}"
        for path in sorted((ROOT / "tests" / "questions").glob("*.py"))
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"\bmark\.(slow|meta)\b|pytestmark\s*=.*\b(slow|meta)\b", line)
    ]
    assert not marked, f"graded tests marked slow or meta: {marked}"


def test_every_slow_test_says_why():
    """Each ``slow`` mark carries its reason on the same line (a browser, a command, a training)."""
    unexplained = [
        f"{path.relative_to(ROOT)}:{number}"
        for path in sorted((ROOT / "tests").rglob("test_*.py"))
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if re.search(r"\bmark\.slow\b", line) and "#" not in line
    ]
    assert not unexplained, f"slow marks without a reason: {unexplained}"
