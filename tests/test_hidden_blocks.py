"""The marked source of the graded tests (``crl_autograder.hidden_blocks``): the markers' rules, and every question's
test file cut for the student tree: it compiles and imports, keeps every visible test, loses every hidden one, and
uses no name that only its hidden block defines."""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path

import pytest

from crl_autograder import hidden_blocks
from crl_autograder.registry import QUESTIONS

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "# ==================== BEGIN HIDDEN TESTS ===================="
END = "# ==================== END HIDDEN TESTS ======================"


def test_spans_and_strip_follow_the_markers():
    lines = ["a = 1", BEGIN, "b = 2", END, "c = 3", "#  begin hidden tests", "#== BEGIN  HIDDEN TESTS", "d", END]
    text = "\n".join(lines)
    assert hidden_blocks.spans(text) == [(2, 4), (7, 9)]  # case matters; '#', '=' and spacing do not
    assert hidden_blocks.without_hidden(text) == "a = 1\nc = 3\n#  begin hidden tests\n"
    assert hidden_blocks.without_hidden("x = 1\n") == "x = 1\n"


@pytest.mark.parametrize(
    "text, words",
    [
        (f"{BEGIN}\nx\n", "f.py:1: BEGIN HIDDEN TESTS is never closed"),
        (f"x\n{END}\n", "f.py:2: END HIDDEN TESTS without a BEGIN"),
        (f"{BEGIN}\n{BEGIN}\n{END}\n", "f.py:2: BEGIN HIDDEN TESTS inside the block opened on line 1"),
    ],
)
def test_bad_markers_are_a_clear_error(text, words):
    with pytest.raises(ValueError, match=words):
        hidden_blocks.without_hidden(text, "f.py")


def _defined(nodes: list[ast.stmt]) -> set[str]:
    names = set()
    for node in nodes:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
    return names


def _tests(tree: ast.Module) -> set[str]:
    return {n.name for n in tree.body if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")}


@pytest.mark.parametrize("q", QUESTIONS, ids=lambda q: q.id)
def test_the_student_copy_of_each_question_file_stands_alone(q, tmp_path):
    (path,) = sorted((ROOT / "tests" / "questions").glob(f"test_{q.id}_*.py"))
    full = path.read_text()
    assert len(hidden_blocks.spans(full, path.name)) == 1, f"{path.name}: one hidden block per question file"
    student = hidden_blocks.without_hidden(full, path.name)
    full_tree, student_tree = ast.parse(full), ast.parse(student)
    hidden = _tests(full_tree) - _tests(student_tree)
    assert hidden, f"{path.name}: its hidden block holds no test"
    assert all(hidden_blocks.in_block(path, n.lineno) for n in full_tree.body if getattr(n, "name", "") in hidden)
    only_hidden = _defined(full_tree.body) - _defined(student_tree.body)
    used = {n.id for n in ast.walk(student_tree) if isinstance(n, ast.Name)}
    assert not used & only_hidden, f"{path.name}: outside its hidden block it uses {sorted(used & only_hidden)}"
    assert "mark.hidden" not in student and "UNDERSTANDING_CASES" not in student
    imported = _defined([n for n in student_tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]) - {"annotations"}
    assert imported <= used, f"{path.name}: the student's copy imports {sorted(imported - used)} without using it"
    # and the cut file imports (its module-level code runs) on its own
    copy = tmp_path / path.name  # pytest removes it with its other temporary folders (mkdtemp left one per run)
    copy.write_text(student)
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        spec = importlib.util.spec_from_file_location(f"_student_{path.stem}", copy)
        spec.loader.exec_module(importlib.util.module_from_spec(spec))
    finally:
        sys.path.remove(str(ROOT / "tests"))
