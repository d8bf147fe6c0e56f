"""The package layers (issue 18): ``gridworlds`` < ``scaffolding`` < the grader and the student files <
``crl_compare`` and ``instructor``. No module imports from a package above its own, and packages of one layer do not
import each other: the grader never imports the reference or the student files, nor the instructor comparison."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: The layer of each package of the course.
LAYERS = {
    "gridworlds": 0,
    "scaffolding": 1,
    "crl_autograder": 2,
    "solutions": 2,
    "assignment": 2,
    "crl_compare": 3,
    "instructor": 3,
}


def _imported_packages(path: Path) -> set[str]:
    """The top-level course packages a file imports (absolute imports; relative ones stay in their package)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found.update(name.split(".")[0] for name in names if name.split(".")[0] in LAYERS)
    return found


@pytest.mark.parametrize("package", sorted(LAYERS))
def test_no_import_from_a_higher_or_sibling_layer(package):
    wrong = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for other in _imported_packages(path) - {package}:
            if LAYERS[other] >= LAYERS[package]:
                wrong.append(f"{path.relative_to(ROOT)} imports {other} (layer {LAYERS[other]} >= {LAYERS[package]})")
    assert not wrong, "\n".join(wrong)


def test_the_check_sees_an_upward_import(tmp_path):
    """The parser finds both import forms (so the test above can fail)."""
    bad = tmp_path / "bad.py"
    bad.write_text("import crl_compare.td\nfrom solutions import bayes\nfrom . import sibling\n")
    assert _imported_packages(bad) == {"crl_compare", "solutions"}
