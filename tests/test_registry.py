"""The course registry (``crl_autograder.registry``) against the tables that restate it for readers.

The README's and the handout's question tables are written for people; this test keeps them equal to the registry
(ids, titles, modules, points, the course total), so a change of points or modules is made in one place.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from crl_autograder.registry import COURSE_POINTS, QUESTIONS, question

ROOT = Path(__file__).resolve().parents[1]
#: The documents with a question table, and which of the registry's questions each must list.
TABLES = {"README.md": QUESTIONS, "assignment/README.md": QUESTIONS}


def _question_table(path: Path) -> list[dict[str, str]]:
    """The rows of the first Markdown table whose header has a ``question`` and a ``points`` column."""
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        cells = [c.strip().lower() for c in line.strip().strip("|").split("|")]
        if line.lstrip().startswith("|") and "question" in cells and "points" in cells:
            rows = []
            for row in lines[i + 2 :]:
                if not row.lstrip().startswith("|"):
                    break
                values = [c.strip() for c in row.strip().strip("|").split("|")]
                rows.append(dict(zip(cells, values, strict=True)))  # a row with a cell too many or too few is an error
            return rows
    raise AssertionError(f"{path.relative_to(ROOT)} has no table with 'question' and 'points' columns")


@pytest.mark.parametrize("document", sorted(TABLES))
def test_question_tables_match_the_registry(document):
    rows = _question_table(ROOT / document)
    listed = {}
    for row in rows:
        match = re.match(r"\*{0,2}(Q\d+)\b", row["question"])
        assert match, f"{document}: a row of the question table does not start with its id: {row['question']!r}"
        listed[match.group(1).lower()] = row
    expected = [q.id for q in TABLES[document]]
    assert sorted(listed) == sorted(expected), f"{document} lists {sorted(listed)}, the registry has {expected}"
    for qid, row in listed.items():
        q = question(qid)
        points = re.sub(r"[^0-9]", "", row["points"])
        assert points == str(q.points), (
            f"{document}: {qid} is worth {row['points']!r} there, {q.points} in the registry"
        )
        module_cell = row.get("module") or row.get("file you edit") or row.get("file") or ""
        assert f"`{q.filename}`" in module_cell, f"{document}: {qid}'s file is {module_cell!r}, not `{q.filename}`"
        assert q.title.lower() in row["question"].lower(), f"{document}: {qid} is titled {row['question']!r}"


def test_course_total_is_stated_where_the_handout_says_it():
    handout = (ROOT / "assignment/README.md").read_text()
    assert f"({COURSE_POINTS} in total)" in handout, f"the handout does not state the course total {COURSE_POINTS}"


def test_registry_is_well_formed():
    ids = [q.id for q in QUESTIONS]
    assert ids == [f"q{i}" for i in range(1, len(ids) + 1)], ids
    assert len({q.module for q in QUESTIONS}) == len(QUESTIONS), "two questions grade the same module"
    assert all(q.parts and q.points > 0 for q in QUESTIONS)
    assert COURSE_POINTS == 100


@pytest.mark.parametrize("level", ["contract", "guided", "full"])
def test_the_handout_promises_what_the_hint_level_gives(level):
    """At the contract level the TODOs hold no guide, so the handout the release writes must not promise one."""
    from instructor import generate_assignment

    handout = generate_assignment.handout((ROOT / "assignment/README.md").read_text(), level)
    promises_guide = "**guide**" in handout
    paragraph = generate_assignment.hint_paragraph(level)
    assert promises_guide == (level != "contract"), f"at the {level} level the handout says: {paragraph}"
    stubs = generate_assignment.generate(level)
    has_guide = any("# Guide:" in text for text in stubs.values())
    assert has_guide == promises_guide, f"the {level} stubs {'have' if has_guide else 'lack'} guides"


def test_the_handout_names_every_question_in_its_ranges():
    """A range "q1 ... q6" went stale when Q7 arrived: every such range must end at the registry's last question."""
    last = QUESTIONS[-1].id
    for document in ("assignment/README.md", "README.md"):
        for match in re.finditer(r"\bq1 \.\.\. (q\d+)", (ROOT / document).read_text()):
            assert match.group(1) == last, f"{document} says 'q1 ... {match.group(1)}'; the registry ends at {last}"


def test_the_release_readme_states_the_default_data_size():
    from crl_compare.cli import CompareSettings
    from instructor import release

    settings = CompareSettings()
    transitions = settings.n_trajectories * settings.length
    words = {1_000_000: "a million", 3_000_000: "3 million"}.get(transitions, f"{transitions:,}")
    assert words in release.COMPARE_SECTION, f"the default run has {transitions:,} transitions ({words!r})"
    assert "a million" not in release.COMPARE_SECTION or transitions == 1_000_000


def test_the_handout_lists_what_each_question_asks_from_the_registry():
    """The handout's list "What each question asks" is the generator's, from ``Question.handout``: a hand edit is
    stale, and the markers around it must be there."""
    from instructor import generate_assignment as gen

    text = (ROOT / "assignment/README.md").read_text()
    assert gen.handout(text) == text, "the handout is stale: run python -m instructor.generate_assignment"
    for q in QUESTIONS:
        assert q.handout.strip(), f"{q.id} has no handout paragraph (Question.handout in crl_autograder/registry.py)"
        assert f"\n- {q.handout.splitlines()[0]}\n" in text, f"the handout has no paragraph starting {q.id}'s"
    edited = text.replace("(`trajectory_end_bias`).", "(`trajectory_end_bias`), edited by hand.", 1)
    assert edited != text and gen.handout(edited) == text
    with pytest.raises(gen.MarkerError, match="needs the markers"):
        gen.handout(text.replace(gen.QUESTIONS_END, ""))


def test_check_fails_on_a_stale_generated_block_outside_assignment(tmp_path, monkeypatch):
    """``--check`` names a stale exercises table, an exercise edited in exercises.md instead of its notes page, and a
    file whose markers are missing, instead of passing."""
    from instructor import generate_assignment as gen

    text = gen.EXERCISES.read_text()
    stale, edited, unmarked = tmp_path / "stale.md", tmp_path / "edited.md", tmp_path / "unmarked.md"
    stale.write_text(text.replace("| `sampling` | 15 |", "| `sampling` | 14 |", 1))
    assert "sums to 1." in text.split(gen.EXERCISE_SECTIONS_BEGIN, 1)[1]
    edited.write_text(text.replace("sums to 1.", "sums to one.", 1))
    unmarked.write_text(text.replace(gen.EXERCISES_BEGIN, ""))
    files = gen.generate()
    monkeypatch.setattr(gen, "EXERCISES", stale)
    assert any("stale.md: its table or its exercises" in p for p in gen.check(files))
    assert gen.main(["--check"]) == 1
    monkeypatch.setattr(gen, "EXERCISES", edited)
    assert any("edited.md: its table or its exercises" in p for p in gen.check(files))
    monkeypatch.setattr(gen, "EXERCISES", unmarked)
    assert any("needs the markers" in p for p in gen.check(files))
