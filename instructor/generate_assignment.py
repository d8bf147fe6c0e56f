"""Generate the student version ``assignment/`` from the reference solution ``solutions/``.

One source of truth: every student part is written once, in ``solutions/``, with its answer between markers and up
to three kinds of hint in front of the code::

    def f(x):
        \"\"\"Docstring (kept).\"\"\"
        check_inputs(x)                    # kept: given code
        # BEGIN SOLUTION
        # contract: shapes, dtypes, edge cases, the law the result must follow   (required)
        # guided: what to compute, which equation, which pitfall; no code        (required)
        # full: the full hint, code allowed                                      (optional)
        answer = ...                       # removed
        return answer                      # removed
        # END SOLUTION

Each kind may take several lines; consecutive lines of one kind form one paragraph, re-wrapped. The generator
replaces each block by a ``# TODO`` comment holding the hints of the chosen level and a
``raise NotImplementedError("Q<n> <part> is not implemented yet: see the TODO above")``. Levels (``--hints``):
``contract`` (the contract only), ``guided`` (contract and guided hint; the committed ``assignment/``), ``full``
(all three). Everything outside the markers is copied unchanged. Markers come in pairs and do not nest, and the
blocks of each module must be exactly the student parts that ``crl_autograder.registry`` lists for it.

The question list, the modules and the parts come from ``crl_autograder.registry``. When writing, the generator
prints the student-line share per file: the code lines inside solution blocks over all code lines of the solved
file (docstrings, comments and blank lines not counted).

Usage::

    python -m instructor.generate_assignment                  # (re)write assignment/ (guided hints)
    python -m instructor.generate_assignment --hints full --out /tmp/full   # another level, elsewhere
    python -m instructor.generate_assignment --check          # exit 1 with a diff summary if assignment/ is stale

``assignment/README.md`` (the handout) is written by hand, except three generated blocks between HTML comments: the
points table (from the registry), the paragraph saying what the TODOs hold at the hint level (``hint_paragraph``;
the committed handout has the ``guided`` one, ``crl-release --hints LEVEL`` writes that level's) and the list of
what each question asks (``question_paragraphs``, from ``Question.handout``). Two files outside ``assignment/`` have
a generated block too: the question table of the repository's ``README.md``, and in ``lecture_notes/exercises.md``
the table (``exercises_table``, from ``Question.theory``) and the exercises, each question's copied from the end of
its notes page (``exercise_sections``: a question's exercises are written beside its theory, once). ``--check``
compares every generated block with a fresh generation and fails when one is stale or its markers are missing.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import io
import re
import sys
import textwrap
import tokenize
from dataclasses import dataclass
from pathlib import Path

from crl_autograder import registry

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "solutions"
TARGET = ROOT / "assignment"
#: Files of assignment/ that are not generated.
HANDWRITTEN = ("README.md",)
LEVELS = ("contract", "guided", "full")
DEFAULT_LEVEL = "guided"
KINDS = {"contract": "Contract", "guided": "Guide", "full": "Hint"}  # marker kind -> label in the TODO

BEGIN = re.compile(r"^(?P<indent>[ \t]*)# BEGIN SOLUTION\s*$")
END = re.compile(r"^[ \t]*# END SOLUTION\s*$")
HINT = re.compile(r"^[ \t]*# (?P<kind>contract|guided|full):\s?(?P<text>.*)$")
OLD_HINT = re.compile(r"^[ \t]*# hint:")
DEF = re.compile(r"^[ \t]*(?:async\s+)?def\s+(?P<name>\w+)")
CLASS = re.compile(r"^(?P<indent>[ \t]*)class\s+(?P<name>\w+)")
WIDTH = 120


class MarkerError(ValueError):
    """A malformed solution block; the message names the file and line."""


@dataclass
class Block:
    """One solution block: its part name, first and last line (0-based, markers included) and its hints by kind."""

    name: str
    begin: int
    end: int
    indent: str
    hints: dict[str, list[str]]


def _indent_of(line: str) -> int:
    return len(line) - len(line.lstrip())


def _enclosing_name(lines: list[str], index: int, indent: str) -> str:
    """``Class.method`` or ``function`` enclosing line ``index`` (the nearest less-indented ``def`` above)."""
    for j in range(index - 1, -1, -1):
        match = DEF.match(lines[j])
        if match and _indent_of(lines[j]) < len(indent):
            function, def_indent = match.group("name"), _indent_of(lines[j])
            for k in range(j - 1, -1, -1):
                cls = CLASS.match(lines[k])
                if cls and len(cls.group("indent")) < def_indent:
                    return f"{cls.group('name')}.{function}"
                if lines[k].strip() and _indent_of(lines[k]) == 0 and not cls:
                    break
            return function
    return "<module>"


def find_blocks(lines: list[str], filename: str) -> list[Block]:
    """The solution blocks of a module's lines, checked (pairs, no nesting, a contract and a guided hint each)."""
    blocks: list[Block] = []
    i = 0
    while i < len(lines):
        if END.match(lines[i]):
            raise MarkerError(f"{filename}:{i + 1}: '# END SOLUTION' without a matching '# BEGIN SOLUTION'")
        if OLD_HINT.match(lines[i]):
            raise MarkerError(f"{filename}:{i + 1}: '# hint:' is gone; use '# contract:', '# guided:' or '# full:'")
        begin = BEGIN.match(lines[i])
        if not begin:
            i += 1
            continue
        indent = begin.group("indent")
        name = _enclosing_name(lines, i, indent + " ")
        hints: dict[str, list[str]] = {kind: [] for kind in KINDS}
        j = i + 1
        while j < len(lines) and not END.match(lines[j]):
            if BEGIN.match(lines[j]):
                raise MarkerError(f"{filename}:{j + 1}: nested '# BEGIN SOLUTION' (block opened at line {i + 1})")
            if OLD_HINT.match(lines[j]):
                raise MarkerError(f"{filename}:{j + 1}: '# hint:' is gone; use '# contract:', '# guided:', '# full:'")
            hint = HINT.match(lines[j])
            if hint:
                hints[hint.group("kind")].append(hint.group("text").strip())
            j += 1
        if j == len(lines):
            raise MarkerError(f"{filename}:{i + 1}: '# BEGIN SOLUTION' is never closed by '# END SOLUTION'")
        for kind in ("contract", "guided"):
            if not any(hints[kind]):
                raise MarkerError(f"{filename}:{i + 1}: the solution block of {name} has no '# {kind}:' line")
        blocks.append(Block(name, i, j, indent, hints))
        i = j + 1
    return blocks


def _quote(text: str) -> str:
    """A string literal for ``text`` in the quotes ``ruff format`` prefers (double, unless that needs escapes)."""
    if '"' in text and "'" not in text:
        return "'" + text.replace("\\", "\\\\") + "'"
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _paragraphs(texts: list[str]) -> list[str]:
    """Consecutive hint lines joined into paragraphs (an empty hint line separates paragraphs)."""
    out, current = [], []
    for text in texts + [""]:
        if text:
            current.append(text)
        elif current:
            out.append(" ".join(current))
            current = []
    return out


def _stub(block: Block, question: str, level: str) -> list[str]:
    """The lines that replace one solution block at hint level ``level``."""
    indent = block.indent
    out = [f"{indent}# TODO ({question} {block.name}): write this block, then delete the raise below."]
    kinds = LEVELS[: LEVELS.index(level) + 1]
    for kind in kinds:
        for paragraph in _paragraphs(block.hints[kind]):
            wrapped = textwrap.wrap(
                f"{KINDS[kind]}: {paragraph}",
                WIDTH - len(indent) - 2,
                subsequent_indent="  ",
                break_long_words=False,
                break_on_hyphens=False,
            )
            out += [f"{indent}# {piece}" for piece in wrapped]
    message = f"{question} {block.name} is not implemented yet: see the TODO above"
    out.append(f"{indent}raise NotImplementedError({_quote(message)})")
    return out


def strip_solutions(source: str, question: str, filename: str = "<source>", level: str = DEFAULT_LEVEL) -> str:
    """The student version of one module's source text (see the module docstring for the marker syntax)."""
    if level not in LEVELS:
        raise ValueError(f"hint level must be one of {LEVELS}, got {level!r}")
    lines = source.splitlines()
    out: list[str] = []
    previous = 0
    for block in find_blocks(lines, filename):
        out += lines[previous : block.begin] + _stub(block, question, level)
        previous = block.end + 1
    out += lines[previous:]
    return "\n".join(out) + "\n"


def code_lines(source: str) -> set[int]:
    """1-based numbers of the lines holding code: not blank, not only a comment, not part of a docstring."""
    docstrings: set[int] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if (
                isinstance(first, ast.Expr)
                and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)
            ):
                docstrings.update(range(first.lineno, first.end_lineno + 1))
    lines: set[int] = set()
    skip = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT, tokenize.ENDMARKER}
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type not in skip:
            lines.update(range(token.start[0], token.end[0] + 1))
    return lines - docstrings


def student_share(source: str, filename: str = "<source>") -> tuple[int, int]:
    """``(student code lines, all code lines)`` of a solved module: code inside solution blocks over all code."""
    lines = source.splitlines()
    inside: set[int] = set()
    for block in find_blocks(lines, filename):
        inside.update(range(block.begin + 1, block.end + 2))
    code = code_lines(source)
    return len(code & inside), len(code)


def _header(question: str) -> str:
    return (
        f"# {question} student file. Fill in every block marked TODO; keep the names, signatures and docstrings.\n"
        "# ruff: noqa: F401, F841\n"
    )


def _check_parts(q: registry.Question, blocks: list[Block], filename: str) -> None:
    """The blocks are exactly the registry's parts, and an understanding part carries no ``# full:`` hint: its
    answer is what the student must derive, so no hint level may print it (the full level shows its guide)."""
    names = [block.name for block in blocks]
    if sorted(names) != sorted(q.parts):
        raise MarkerError(
            f"{filename}: the solution blocks are {names}, but crl_autograder.registry lists the parts "
            f"{list(q.parts)} for module {q.module!r}; make them agree"
        )
    for block in blocks:
        if block.name in q.understanding and any(block.hints["full"]):
            raise MarkerError(
                f"{filename}:{block.begin + 1}: {block.name} is an understanding part (crl_autograder.registry); "
                "it may not carry a '# full:' hint, which would print its answer at --hints full"
            )


def generate(level: str = DEFAULT_LEVEL) -> dict[str, str]:
    """``{file name: content}`` of every generated file of ``assignment/`` at hint level ``level``."""
    files: dict[str, str] = {}
    for q in registry.QUESTIONS:
        path = SOURCE / q.filename
        filename = str(path.relative_to(ROOT))
        source = path.read_text()
        _check_parts(q, find_blocks(source.splitlines(), filename), filename)
        text = strip_solutions(source, q.number, filename, level)
        if "BEGIN SOLUTION" in text or HINT.search(text):
            raise MarkerError(f"{path}: marker text left in the student version")
        files[q.filename] = _header(q.number) + text
    numbers = f"{registry.QUESTIONS[0].number}-{registry.QUESTIONS[-1].number}"
    files["__init__.py"] = (
        f'"""The contrastive RL assignment: your implementation of questions {numbers} (see README.md).\n\n'
        "Each module holds one question; fill in the blocks marked TODO. Modules import each other lazily (inside\n"
        'functions), so an unfinished module does not stop the others from importing."""\n'
    )
    return files


def shares() -> dict[str, tuple[int, int]]:
    """``{file name: (student code lines, all code lines)}`` of every solution module in the registry."""
    return {q.filename: student_share((SOURCE / q.filename).read_text(), q.filename) for q in registry.QUESTIONS}


def share_table() -> str:
    """The student-line share per file, as printed when generating."""
    rows = shares()
    out = ["student code lines per file (code inside solution blocks / all code lines of the solved file):"]
    for name, (student, total) in rows.items():
        out.append(f"  {name:<14} {student:4d} of {total:4d}  {student / max(total, 1):6.1%}")
    student, total = sum(s for s, _ in rows.values()), sum(t for _, t in rows.values())
    out.append(f"  {'all files':<14} {student:4d} of {total:4d}  {student / max(total, 1):6.1%}")
    return "\n".join(out)


#: The handout's points table sits between these markers (the time column comes from ``Question.minutes``).
TABLE_BEGIN = "<!-- points table: generated from the course registry (crl_autograder/registry.py); do not edit -->"
TABLE_END = "<!-- end of the points table -->"


def points_table() -> str:
    """The handout's points table, from the registry: points, file, parts and the expected time per question."""
    rows = ["| question | points | file you edit | what you implement | time |", "| --- | ---: | --- | --- | ---: |"]
    for q in registry.QUESTIONS:
        points = f"{q.points} extra credit" if q.extra_credit else str(q.points)
        parts = ", ".join(f"`{part}`" + (" (*understanding*)" if part in q.understanding else "") for part in q.parts)
        minutes = q.minutes
        time = (
            f"{minutes // 60} h {minutes % 60:02d}"
            if minutes and minutes >= 60
            else f"{minutes} min"
            if minutes
            else ""
        )
        title = q.title + (" (optional)" if q.extra_credit else "")
        rows.append(f"| {q.number} {title} | {points} | `{q.filename}` | {parts} | {time} |")
    total = sum(q.minutes for q in registry.QUESTIONS if not q.extra_credit)
    rows.append("")
    rows.append(
        f"In all {registry.COURSE_POINTS} points and about {total // 60} h {total % 60:02d} of work "
        "(optional questions aside)."
    )
    return "\n".join(rows)


#: The handout's paragraph on what a TODO holds sits between these markers (``hint_paragraph``).
LEVEL_BEGIN = "<!-- hint level: written by the assignment generator for the release's hint level; do not edit -->"
LEVEL_END = "<!-- end of the hint level -->"
_CONTRACT = (
    "The TODO comment states the **contract**: what the result must satisfy (shapes, dtypes, edge cases, the law it "
    "must follow, the cost)."
)
HINT_PARAGRAPHS = {
    "contract": f"{_CONTRACT} It gives no guide and no code: which equation to use, what to compute and in which "
    "order is yours to work out from the notes and the docstrings.",
    "guided": f"{_CONTRACT} It also gives a **guide** (what to compute, which equation, which pitfall), but no code: "
    "the unit of work is yours to design.",
    "full": f"{_CONTRACT} It also gives a **guide** (what to compute, which equation, which pitfall) and a **hint** "
    "that may show code.",
}


#: The repository README's question table sits between these markers (``readme``; ``--check`` fails when it is stale).
README_TABLE_BEGIN = (
    "<!-- question table: generated from the course registry (crl_autograder/registry.py); do not edit -->"
)
README_TABLE_END = "<!-- end of the question table -->"
README = TARGET.parent / "README.md"


def question_table() -> str:
    """The repository README's question table, from the registry: title, module, summary and points."""
    rows = ["| question | module | what students build | points |", "| --- | --- | --- | --- |"]
    for q in registry.QUESTIONS:
        title = f"{q.number} {q.title}"
        if q.extra_credit:
            title += " (optional)"
        points = f"{q.points} extra credit" if q.extra_credit else str(q.points)
        rows.append(f"| {title} | `{q.filename}` | {q.summary} | {points} |")
    return "\n".join(rows)


def readme(text: str) -> str:
    """The repository README ``text`` with its question table written fresh from the registry."""
    return _replace_between(text, README_TABLE_BEGIN, README_TABLE_END, question_table(), "README.md")


#: The handout's list of what each question asks sits between these markers (``question_paragraphs``).
QUESTIONS_BEGIN = (
    "<!-- question paragraphs: generated from the course registry (crl_autograder/registry.py); do not edit -->"
)
QUESTIONS_END = "<!-- end of the question paragraphs -->"


def question_paragraphs() -> str:
    """The handout's list "What each question asks": one item per question, its text the registry's
    ``Question.handout`` with its line breaks kept (the lines after the first indented under the item)."""
    items = []
    for q in registry.QUESTIONS:
        text = q.handout.strip("\n")
        if not text.strip():
            raise MarkerError(f"crl_autograder/registry.py: {q.id} has no handout paragraph (Question.handout)")
        first, *rest = text.split("\n")
        items.append("\n".join([f"- {first}", *(f"  {line}" if line else "" for line in rest)]))
    return "\n".join(items)


#: The exercises' table (``lecture_notes/exercises.md``) sits between these markers (``exercises``).
EXERCISES_BEGIN = (
    "<!-- exercises table: generated from the course registry (crl_autograder/registry.py); do not edit -->"
)
EXERCISES_END = "<!-- end of the exercises table -->"
EXERCISES = ROOT / "lecture_notes" / "exercises.md"
_NUMBER_WORDS = "no one two three four five six seven eight nine ten eleven twelve".split()


def _count(n: int, noun: str) -> str:
    """``"six questions"``, ``"one extra-credit question"``."""
    word = _NUMBER_WORDS[n] if n < len(_NUMBER_WORDS) else str(n)
    return f"{word} {noun}" + ("" if n == 1 else "s")


def _and(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def exercises_table() -> str:
    """The exercises' table, from the registry: a row per question (its short anchor, title, module, points and the
    notes' sections behind it), the course total after the graded questions, the extra-credit ones below it, with the
    sentences around it that count the questions and name the range of short anchors."""
    core = [q for q in registry.QUESTIONS if not q.extra_credit]
    extra = [q for q in registry.QUESTIONS if q.extra_credit]
    intro = f"The assignment has {_count(len(core), 'question')}, {registry.COURSE_POINTS} points in all"
    if extra:
        intro += f", and {_count(len(extra), 'extra-credit question')}, {_and([q.number for q in extra])}"
    rows = [intro + ":", "", "| question | module | points | theory |", "| --- | --- | ---: | --- |"]

    def row(q: registry.Question) -> str:
        title = q.title + (" (extra credit)" if q.extra_credit else "")
        return f"| [{q.number}](#{q.id}) {title} | `{q.module}` | {q.points} | {q.theory} |"

    rows += [row(q) for q in core] + [f"| | | **{registry.COURSE_POINTS}** | |"] + [row(q) for q in extra]
    first, last = registry.QUESTIONS[0].id, registry.QUESTIONS[-1].id
    rows += [
        "",
        "The headings keep their first anchors (`#q3-contrastive-critic-25-points`, ...) so that older links still "
        f"work; the\nshort anchors `#{first}` ... `#{last}` do not depend on the points.",
    ]
    return "\n".join(rows)


#: The exercises themselves follow the table, between these markers: each question's section is copied from the end
#: of its notes page (``exercise_home``), under a heading and anchors made from the registry (``exercise_sections``).
EXERCISE_SECTIONS_BEGIN = (
    "<!-- the exercises: generated, each question's copied from the end of its notes page; edit them there -->"
)
EXERCISE_SECTIONS_END = "<!-- end of the exercises -->"
#: The anchors of headings whose points have changed since they were first linked (older links still work).
OLDER_ANCHORS = {"q3": "q3-contrastive-critic-25-points", "q4": "q4-policy-extraction-15-points"}


def exercise_home(q: registry.Question) -> str:
    """The notes page that holds ``q``'s exercises: the first page its ``theory`` links (``"02_classifier.md"``)."""
    found = re.search(r"\]\(([^)#]+\.md)", q.theory)
    if found is None:
        raise MarkerError(f"crl_autograder/registry.py: {q.id}'s theory {q.theory!r} links no notes page")
    return found.group(1)


def exercise_section_heading(q: registry.Question) -> str:
    """The heading of ``q``'s exercises at the end of its notes page."""
    return f"## Exercises for {q.number}: {q.title}"


def exercise_begin(q: registry.Question) -> str:
    return f"<!-- exercises of {q.id}: copied into exercises.md when the assignment is regenerated -->"


def exercise_end(q: registry.Question) -> str:
    return f"<!-- end of the exercises of {q.id} -->"


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading (lower case, punctuation other than '-' and '_' dropped, spaces to '-')."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def exercise_sections() -> str:
    """Every question's exercises, in registry order: ``<a id="qN">`` (and the heading's own or older anchor), the
    heading ``## QN. Title (P points[, extra credit])`` and the text between its notes page's markers."""
    sections = []
    for q in registry.QUESTIONS:
        home = exercise_home(q)
        page = ROOT / "lecture_notes" / home
        text = page.read_text() if page.exists() else ""
        begin, end = exercise_begin(q), exercise_end(q)
        if begin not in text or end not in text:
            raise MarkerError(f"lecture_notes/{home} needs {q.id}'s exercises between {begin!r} and {end!r}")
        body = text.split(begin, 1)[1].split(end, 1)[0].strip("\n")
        title = f"{q.number}. {q.title} ({q.points} points" + (", extra credit)" if q.extra_credit else ")")
        anchor = OLDER_ANCHORS.get(q.id, _slug(title))
        sections.append(f'<a id="{q.id}"></a><a id="{anchor}"></a>\n## {title}\n\n{body}')
    return "\n\n".join(sections)


def exercises(text: str) -> str:
    """The exercises' ``text`` with its table written fresh from the registry and its sections from the notes."""
    name = "lecture_notes/exercises.md"
    text = _replace_between(text, EXERCISES_BEGIN, EXERCISES_END, exercises_table(), name)
    return _replace_between(text, EXERCISE_SECTIONS_BEGIN, EXERCISE_SECTIONS_END, exercise_sections(), name)


def hint_paragraph(level: str = DEFAULT_LEVEL) -> str:
    """The handout's sentences on what a TODO holds at hint level ``level``, wrapped to the handout's width."""
    if level not in LEVELS:
        raise ValueError(f"hint level must be one of {LEVELS}, got {level!r}")
    return "\n".join(textwrap.wrap(HINT_PARAGRAPHS[level], WIDTH - 4, break_on_hyphens=False))


def _replace_between(text: str, begin: str, end: str, content: str, name: str = "assignment/README.md") -> str:
    if begin not in text or end not in text:
        raise MarkerError(f"{name} needs the markers {begin!r} and {end!r}")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{content}\n{end}{tail}"


def handout(text: str, level: str = DEFAULT_LEVEL) -> str:
    """The handout ``text`` with its generated blocks written fresh: the points table, the paragraph on what the
    TODOs hold at hint level ``level`` and the list of what each question asks."""
    text = _replace_between(text, TABLE_BEGIN, TABLE_END, points_table())
    text = _replace_between(text, QUESTIONS_BEGIN, QUESTIONS_END, question_paragraphs())
    return _replace_between(text, LEVEL_BEGIN, LEVEL_END, hint_paragraph(level))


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
                f"assignment/{path.name} is not generated from solutions/ (remove it or add it to the registry)"
            )
    for name in HANDWRITTEN:
        if not (TARGET / name).exists():
            problems.append(f"assignment/{name} (the handout, written by hand) is missing")
    stale = {
        TARGET / "README.md": (handout, "its points table, question paragraphs or hint-level paragraph"),
        README: (readme, "its question table"),
        EXERCISES: (exercises, "its table or its exercises (copied from the notes pages)"),
    }
    for path, (fresh, what) in stale.items():
        if not path.exists():
            continue
        try:
            if fresh(path.read_text()) != path.read_text():
                shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
                problems.append(f"{shown}: {what} is stale (regenerate)")
        except MarkerError as err:
            problems.append(str(err))
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="do not write; exit 1 if assignment/ is stale")
    parser.add_argument("--hints", choices=LEVELS, default=DEFAULT_LEVEL, help="hint level (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=None, help="write the stubs here instead of assignment/")
    args = parser.parse_args(argv)
    files = generate(args.hints)
    if args.check:
        problems = check(files)
        if problems:
            print("assignment/ is stale; run `python -m instructor.generate_assignment`:\n", file=sys.stderr)
            print("\n\n".join(problems), file=sys.stderr)
            return 1
        print(f"assignment/ is up to date ({len(files)} generated files, {args.hints} hints).")
        return 0
    target = args.out or TARGET
    target.mkdir(parents=True, exist_ok=True)
    for name, content in files.items():
        (target / name).write_text(content)
    handout_path = TARGET / "README.md"
    if handout_path.exists() and args.out is None:
        handout_path.write_text(handout(handout_path.read_text()))
        for path, fresh in ((README, readme), (EXERCISES, exercises)):
            if path.exists():
                path.write_text(fresh(path.read_text()))
    print(f"wrote {len(files)} files to {target}/ ({args.hints} hints)")
    print(share_table())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
