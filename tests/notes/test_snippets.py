"""Run every ```python block of the lecture notes, each in a fresh namespace.

The notes' snippets assert the facts they demonstrate (rows of M sum to one, the Bayes-optimal logit is log R, ...),
so a snippet that stops being true fails here, named by file and block index. Package tests: no points.
"""

from __future__ import annotations

import os
import re
import traceback
from pathlib import Path

import pytest

NOTES_DIR = Path(__file__).resolve().parents[2] / "lecture_notes"
# A fenced block opened by ```python at the start of a line and closed by the next ``` line.
_BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def extract_blocks(text: str) -> list[tuple[int, str]]:
    """Return ``(line_number, source)`` for every ```python block in a Markdown text (line numbers from 1)."""
    blocks = []
    for match in _BLOCK.finditer(text):
        line = text.count("\n", 0, match.start(1)) + 1
        blocks.append((line, match.group(1)))
    return blocks


def _collect() -> list[tuple[str, int, int, str]]:
    cases = []
    for path in sorted(NOTES_DIR.glob("*.md")):
        for index, (line, source) in enumerate(extract_blocks(path.read_text(encoding="utf-8"))):
            cases.append((path.name, index, line, source))
    return cases


CASES = _collect()


def test_notes_have_snippets() -> None:
    """The notes exist and carry code; an empty collection would make the test below vacuous."""
    assert NOTES_DIR.is_dir(), f"expected the lecture notes in {NOTES_DIR}"
    files = {name for name, *_ in CASES}
    assert len(CASES) >= 10, f"expected at least 10 python snippets in lecture_notes/*.md, found {len(CASES)}"
    assert len(files) >= 4, f"expected snippets in at least 4 notes files, found them in {sorted(files)}"


def test_extractor_finds_blocks_and_ignores_other_fences() -> None:
    text = "intro\n```python\nx = 1\n```\n```text\nnot code\n```\n```python\ny = 2\nz = 3\n```\n"
    assert extract_blocks(text) == [(3, "x = 1\n"), (9, "y = 2\nz = 3\n")]


@pytest.mark.parametrize(
    ("filename", "index", "line", "source"),
    CASES,
    ids=[f"{name}-block{index}" for name, index, _, _ in CASES],
)
def test_snippet_runs(filename: str, index: int, line: int, source: str) -> None:
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a declared dependency
        pass
    namespace: dict = {"__name__": f"notes_snippet_{index}"}
    code = compile(source, f"lecture_notes/{filename} (block {index}, line {line})", "exec")
    try:
        exec(code, namespace)
    except Exception:  # noqa: BLE001 - report any failure with its place in the notes
        pytest.fail(
            f"lecture_notes/{filename}, python block {index} (starting at line {line}) failed:\n"
            f"{traceback.format_exc()}",
            pytrace=False,
        )


def test_snippets_do_not_need_the_reference_solution() -> None:
    """The student release ships the notes without ``solutions/``: every snippet must run on numpy and gridworlds."""
    offenders = [
        f"lecture_notes/{name} block {index} (line {line})"
        for name, index, line, source in CASES
        if re.search(r"^\s*(from|import)\s+(solutions|instructor)\b", source, re.MULTILINE)
    ]
    assert not offenders, f"these snippets import the reference solution or instructor tools: {offenders}"
