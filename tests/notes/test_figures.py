"""make_figures.py runs and writes its PNGs (a fast subset here; the full run is the README's one command).
Package tests: no points."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "lecture_notes" / "make_figures.py"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _load():
    spec = importlib.util.spec_from_file_location("notes_make_figures", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def make_figures():
    return _load()


def test_every_figure_in_the_notes_is_made_by_the_script(make_figures) -> None:
    import re

    referenced = set()
    for md in SCRIPT.parent.glob("*.md"):
        referenced |= set(re.findall(r"\(figures/([\w-]+)\.png\)", md.read_text(encoding="utf-8")))
    assert referenced, "the notes reference no figures"
    missing = sorted(referenced - set(make_figures.FIGURES))
    assert not missing, f"figures referenced in the notes but not made by make_figures.py: {missing}"
    committed = {p.stem for p in (SCRIPT.parent / "figures").glob("*.png")}
    uncommitted = sorted(referenced - committed)
    assert not uncommitted, f"figures referenced but missing from lecture_notes/figures: {uncommitted}"


@pytest.mark.parametrize("name", ["occupancy", "policy_iteration"])
def test_fast_figures_are_written_and_deterministic(make_figures, name: str, tmp_path: Path) -> None:
    first = make_figures.main(["--out", str(tmp_path / "a"), "--only", name])
    second = make_figures.main(["--out", str(tmp_path / "b"), "--only", name])
    assert first == second == 0
    a, b = (tmp_path / d / f"{name}.png" for d in ("a", "b"))
    assert a.read_bytes()[:8] == PNG_MAGIC, f"{a} is not a PNG"
    assert a.stat().st_size > 10_000, f"{a} is suspiciously small ({a.stat().st_size} bytes)"
    assert a.read_bytes() == b.read_bytes(), f"two runs of make_figures.py --only {name} gave different files"


def test_bad_figure_name_is_rejected(make_figures) -> None:
    with pytest.raises(SystemExit):
        make_figures.main(["--only", "no_such_figure"])
