"""Generate the student version ``assignment/`` from the reference solution ``solutions/``.

One source of truth: every student function is written once, in ``solutions/``, with its answer between markers::

    def f(x):
        \"\"\"Docstring (kept).\"\"\"
        check_inputs(x)                    # kept: scaffolding students are given
        # BEGIN SOLUTION
        # hint: what to compute, in the lecture's symbols, which equation, the shapes
        # hint: (as many hint lines as needed)
        answer = ...                       # removed
        return answer                      # removed
        # END SOLUTION
        return something_given             # kept (unreachable in the stub, reached once the student fills it in)

The generator replaces each marked block by ``# TODO`` comments holding the hints and a
``raise NotImplementedError("Q<n> <function>: <hints>")`` at the block's indentation. Everything outside the
markers is copied unchanged. Markers must come in pairs, not nest, and every block needs at least one ``# hint:`` line.

Usage::

    python -m instructor.generate_assignment            # (re)write assignment/ from solutions/
    python -m instructor.generate_assignment --check    # exit 1 with a diff summary if assignment/ is stale

``assignment/README.md`` (the handout) is written by hand: the generator never touches it, and ``--check`` only
requires that it exists.
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "solutions"
TARGET = ROOT / "assignment"

#: Student modules and the question each belongs to, in handout order.
QUESTIONS: dict[str, str] = {
    "sampling": "Q1",
    "bayes": "Q2",
    "critic": "Q3",
    "policy": "Q4",
    "l2": "Q5",
    "rewards": "Q6",
}
#: Files of assignment/ that are not generated.
HANDWRITTEN = ("README.md",)

BEGIN = re.compile(r"^(?P<indent>[ \t]*)# BEGIN SOLUTION\s*$")
END = re.compile(r"^[ \t]*# END SOLUTION\s*$")
HINT = re.compile(r"^[ \t]*# hint:\s?(?P<text>.*)$")
DEF = re.compile(r"^[ \t]*(?:async\s+)?def\s+(?P<name>\w+)")
CLASS = re.compile(r"^(?P<indent>[ \t]*)class\s+(?P<name>\w+)")
MESSAGE_WIDTH = 100


class MarkerError(ValueError):
    """A malformed solution block; the message names the file and line."""


def _enclosing_name(lines: list[str], index: int, indent: str) -> str:
    """``Class.method`` or ``function`` enclosing line ``index`` (the nearest less-indented ``def`` above)."""
    function = None
    for j in range(index - 1, -1, -1):
        match = DEF.match(lines[j])
        if match and len(lines[j]) - len(lines[j].lstrip()) < len(indent):
            function = match.group("name")
            def_indent = len(lines[j]) - len(lines[j].lstrip())
            for k in range(j - 1, -1, -1):
                cls = CLASS.match(lines[k])
                if cls and len(cls.group("indent")) < def_indent:
                    return f"{cls.group('name')}.{function}"
                if lines[k].strip() and len(lines[k]) - len(lines[k].lstrip()) == 0 and not cls:
                    break
            return function
    return function or "<module>"


def _quote(text: str) -> str:
    """A string literal for ``text`` in the quotes ``ruff format`` prefers (double, unless that needs escapes)."""
    if '"' in text and "'" not in text:
        return "'" + text.replace("\\", "\\\\") + "'"
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _stub(indent: str, question: str, name: str, hints: list[str]) -> list[str]:
    """The lines that replace one solution block."""
    out = [f"{indent}# TODO ({question} {name}): fill in this block, then delete the raise below."]
    out += [f"{indent}# {hint}" if hint else f"{indent}#" for hint in hints]
    message = f"{question} {name} is not implemented yet. " + " ".join(h.strip() for h in hints if h.strip())
    pieces = textwrap.wrap(message, MESSAGE_WIDTH, drop_whitespace=False, break_on_hyphens=False)
    out.append(f"{indent}raise NotImplementedError(")
    out += [f"{indent}    {_quote(piece)}" for piece in pieces]
    out.append(f"{indent})")
    return out


def strip_solutions(source: str, question: str, filename: str = "<source>") -> str:
    """The student version of one module's source text (see the module docstring for the marker syntax)."""
    lines = source.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        begin = BEGIN.match(lines[i])
        if END.match(lines[i]):
            raise MarkerError(f"{filename}:{i + 1}: '# END SOLUTION' without a matching '# BEGIN SOLUTION'")
        if not begin:
            out.append(lines[i])
            i += 1
            continue
        indent = begin.group("indent")
        name = _enclosing_name(lines, i, indent + " ")
        hints: list[str] = []
        j = i + 1
        while j < len(lines) and not END.match(lines[j]):
            if BEGIN.match(lines[j]):
                raise MarkerError(f"{filename}:{j + 1}: nested '# BEGIN SOLUTION' (block opened at line {i + 1})")
            hint = HINT.match(lines[j])
            if hint:
                hints.append(hint.group("text").rstrip())
            j += 1
        if j == len(lines):
            raise MarkerError(f"{filename}:{i + 1}: '# BEGIN SOLUTION' is never closed by '# END SOLUTION'")
        if not hints:
            raise MarkerError(f"{filename}:{i + 1}: the solution block of {name} has no '# hint:' line")
        out += _stub(indent, question, name, hints)
        i = j + 1
    return "\n".join(out) + "\n"


def _header(module: str, question: str) -> str:
    return (
        f"# {question} student file. Fill in every block marked TODO; keep the names, signatures and docstrings.\n"
        f"# (Course staff: generated from solutions/{module}.py by `python -m instructor.generate_assignment`;\n"
        "# edit the solution and regenerate instead of editing this file.)\n"
        "# ruff: noqa: F401, F841\n"
    )


def generate() -> dict[str, str]:
    """``{file name: content}`` of every generated file of ``assignment/``."""
    files: dict[str, str] = {}
    for module, question in QUESTIONS.items():
        path = SOURCE / f"{module}.py"
        text = strip_solutions(path.read_text(), question, str(path.relative_to(ROOT)))
        if "BEGIN SOLUTION" in text or "# hint:" in text:
            raise MarkerError(f"{path}: marker text left in the student version")
        files[f"{module}.py"] = _header(module, question) + text
    files["__init__.py"] = (
        '"""The contrastive RL assignment: your implementation of questions 1-6 (see README.md).\n\n'
        "Each module holds one question; fill in the blocks marked TODO. Modules import each other lazily (inside\n"
        'functions), so an unfinished module does not stop the others from importing."""\n'
    )
    return files


def check(files: dict[str, str]) -> list[str]:
    """Problems found comparing ``files`` with ``assignment/`` on disk (empty when up to date)."""
    problems = []
    for name, content in files.items():
        path = TARGET / name
        if not path.exists():
            problems.append(f"assignment/{name} is missing")
            continue
        current = path.read_text()
        if current != content:
            diff = list(
                difflib.unified_diff(
                    current.splitlines(),
                    content.splitlines(),
                    f"assignment/{name} (committed)",
                    f"assignment/{name} (fresh)",
                    lineterm="",
                    n=1,
                )
            )
            shown = "\n".join(diff[:30]) + (f"\n... ({len(diff) - 30} more diff lines)" if len(diff) > 30 else "")
            problems.append(f"assignment/{name} differs from a fresh generation:\n{shown}")
    for path in sorted(TARGET.glob("*.py")):
        if path.name not in files:
            problems.append(
                f"assignment/{path.name} is not generated from solutions/ (remove it or add it to QUESTIONS)"
            )
    for name in HANDWRITTEN:
        if not (TARGET / name).exists():
            problems.append(f"assignment/{name} (the handout, written by hand) is missing")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="do not write; exit 1 if assignment/ is stale")
    args = parser.parse_args(argv)
    files = generate()
    if args.check:
        problems = check(files)
        if problems:
            print("assignment/ is stale; run `python -m instructor.generate_assignment`:\n", file=sys.stderr)
            print("\n\n".join(problems), file=sys.stderr)
            return 1
        print(f"assignment/ is up to date ({len(files)} generated files).")
        return 0
    TARGET.mkdir(exist_ok=True)
    for name, content in files.items():
        (TARGET / name).write_text(content)
    print(f"wrote {len(files)} files to {TARGET.relative_to(ROOT)}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
