"""The lecture notes' cross-links resolve: every relative Markdown link names an existing file, and every #anchor an
existing heading (GitHub's slug rules) or an explicit <a id="..."> in that file. Package tests: no points."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTES_DIR = ROOT / "lecture_notes"
_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
_HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*$", re.MULTILINE)
_ANCHOR = re.compile(r'<a\s+id="([^"]+)"')
_FENCE = re.compile(r"^```.*?^```", re.MULTILINE | re.DOTALL)


def github_slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation other than '-' and '_' removed, spaces to '-'."""
    text = heading.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors_of(path: Path) -> set[str]:
    text = _FENCE.sub("", path.read_text(encoding="utf-8"))
    slugs: dict[str, int] = {}
    anchors = set(_ANCHOR.findall(text))
    for heading in _HEADING.findall(text):
        slug = github_slug(heading)
        n = slugs.get(slug, 0)
        anchors.add(slug if n == 0 else f"{slug}-{n}")
        slugs[slug] = n + 1
    return anchors


def test_slug_rules() -> None:
    assert github_slug("2.5 InfoNCE and its per-$(s, a)$ constant") == "25-infonce-and-its-per-s-a-constant"
    assert github_slug("Q1. Future states (15 points)") == "q1-future-states-15-points"


def _links() -> list[tuple[str, str]]:
    found = []
    for path in sorted(NOTES_DIR.glob("*.md")):
        text = _FENCE.sub("", path.read_text(encoding="utf-8"))
        for target in _LINK.findall(text):
            if not re.match(r"^[a-z]+://", target):
                found.append((path.name, target))
    return found


LINKS = _links()


def test_notes_are_cross_linked() -> None:
    names = {p.name for p in NOTES_DIR.glob("*.md")}
    expected = {
        "README.md",
        "01_occupancy.md",
        "02_classifier.md",
        "03_policy_extraction.md",
        "04_l2_geometry.md",
        "05_rewards.md",
        "errata.md",
        "exercises.md",
        "key_equations.md",
        "references.md",
    }
    assert expected <= names, f"missing notes files: {sorted(expected - names)}"
    for name in expected:
        targets = {t.split("#")[0] for source, t in LINKS if source == name}
        assert "../assignment/README.md" in targets or name == "errata.md", f"{name} does not link to the handout"
        assert "exercises.md" in targets or name in ("errata.md", "exercises.md"), (
            f"{name} does not link to the exercises"
        )


@pytest.mark.parametrize(("source", "target"), LINKS, ids=[f"{s}->{t}" for s, t in LINKS])
def test_link_resolves(source: str, target: str) -> None:
    file_part, _, anchor = target.partition("#")
    path = (NOTES_DIR / file_part).resolve() if file_part else NOTES_DIR / source
    assert path.exists(), f"lecture_notes/{source} links to {target!r}, but {path.relative_to(ROOT)} does not exist"
    if anchor and path.suffix == ".md":
        assert anchor in anchors_of(path), (
            f"lecture_notes/{source} links to {target!r}, but {path.name} has no heading or <a id> with anchor "
            f"{anchor!r}"
        )


def test_exercise_points_match_the_registry() -> None:
    """The exercises' table and headings give each question the registry's title, module and points."""
    from crl_autograder.registry import COURSE_POINTS, QUESTIONS

    text = (NOTES_DIR / "exercises.md").read_text(encoding="utf-8")
    for q in QUESTIONS:
        number = q.id[1:]
        suffix = ", extra credit" if q.extra_credit else ""
        heading = re.search(rf"^## Q{number}\. {re.escape(q.title)} \((\d+) points{suffix}\)$", text, re.MULTILINE)
        assert heading, f"exercises.md has no heading '## Q{number}. {q.title} (N points{suffix})'"
        assert int(heading.group(1)) == q.points, (
            f"exercises.md gives Q{number} {heading.group(1)} points in its heading, the registry {q.points}"
        )
        row = re.search(
            rf"^\| \[Q{number}\]\(#q{number}\) {re.escape(q.title)}[^|]*\| `{q.module}` \| (\d+) \|",
            text,
            re.MULTILINE | re.IGNORECASE,
        )
        assert row, f"exercises.md's table has no row for Q{number} titled {q.title!r} with module `{q.module}`"
        assert int(row.group(1)) == q.points, (
            f"exercises.md's table gives Q{number} {row.group(1)} points, not {q.points}"
        )
    assert f"**{COURSE_POINTS}**" in text, f"exercises.md's table does not total {COURSE_POINTS}"


def test_the_exercises_table_is_written_from_the_registry():
    """The exercises' table (rows, total, the sentences counting the questions and naming the short anchors) is the
    assignment generator's: a hand edit is stale (run ``python -m instructor.generate_assignment``)."""
    from instructor import generate_assignment as gen

    text = (NOTES_DIR / "exercises.md").read_text(encoding="utf-8")
    assert gen.exercises(text) == text, "exercises.md's table is stale: run python -m instructor.generate_assignment"
    edited = text.replace("| `bayes` | 15 |", "| `bayes` | 16 |", 1)
    assert edited != text and gen.exercises(edited) == text
    with pytest.raises(gen.MarkerError, match="exercises.md needs the markers"):
        gen.exercises(text.replace(gen.EXERCISES_END, ""))
