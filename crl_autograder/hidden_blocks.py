"""A question's graded tests are one marked source: ``tests/questions/test_qN_*.py`` holds its visible tests and,
between two marker lines, its hidden ones (nbgrader's and otter-grader's way).

    # ==================== BEGIN HIDDEN TESTS ====================
    @pytest.mark.points(1)
    def test_q5_...(student): ...
    # ==================== END HIDDEN TESTS ======================

A marker line is a comment whose text, with ``#``, ``=`` and spaces taken away, is ``BEGIN HIDDEN TESTS`` or
``END HIDDEN TESTS``. The plugin marks every graded test defined inside a block ``hidden`` (results.json's
``"visibility": "hidden"``: Gradescope never shows it to the student; ``@pytest.mark.hidden`` still works anywhere),
and ``crl-release`` writes the student tree's copy with the blocks cut out (``without_hidden``). So a block may use
everything above it, and nothing outside a block may use a name that a block defines: the student's copy must run
without it (``tests/test_hidden_blocks.py`` checks every question's file).
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

BEGIN = "BEGIN HIDDEN TESTS"
END = "END HIDDEN TESTS"


def _marker(line: str) -> str | None:
    stripped = line.strip()
    if not stripped.startswith("#"):
        return None
    words = " ".join(stripped.strip("#= \t").split())
    return words if words in (BEGIN, END) else None


def spans(text: str, name: str = "<source>") -> list[tuple[int, int]]:
    """The hidden blocks of ``text`` as 1-based line ranges ``(begin, end)``, marker lines included. Raises
    ``ValueError`` naming ``name`` and the line for a block that is not closed, nested, or an END without BEGIN."""
    out: list[tuple[int, int]] = []
    start = None
    for number, line in enumerate(text.splitlines(), start=1):
        marker = _marker(line)
        if marker == BEGIN:
            if start is not None:
                raise ValueError(f"{name}:{number}: {BEGIN} inside the block opened on line {start} (no nesting)")
            start = number
        elif marker == END:
            if start is None:
                raise ValueError(f"{name}:{number}: {END} without a {BEGIN} above it")
            out.append((start, number))
            start = None
    if start is not None:
        raise ValueError(f"{name}:{start}: {BEGIN} is never closed by an {END} line")
    return out


def without_hidden(text: str, name: str = "<source>") -> str:
    """``text`` without its hidden blocks (marker lines included): the student tree's copy of a test file."""
    lines = text.splitlines(keepends=True)
    drop = {n for begin, end in spans(text, name) for n in range(begin, end + 1)}
    kept = "".join(line for number, line in enumerate(lines, start=1) if number not in drop)
    return kept.rstrip("\n") + "\n"


@cache
def _file_spans(path: str) -> tuple[tuple[int, int], ...]:
    return tuple(spans(Path(path).read_text(), path))


def in_block(path: str | Path, line: int) -> bool:
    """Whether 1-based ``line`` of the file at ``path`` lies inside one of its hidden blocks."""
    return any(begin < line < end for begin, end in _file_spans(str(path)))
