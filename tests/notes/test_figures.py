"""make_figures.py runs and writes its PNGs (a fast subset here; the full run is the README's one command).
Package tests: no points."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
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


def test_occupancy_figure_is_written_and_deterministic(make_figures, tmp_path: Path) -> None:
    assert make_figures.main(["--out", str(tmp_path / "a"), "--only", "occupancy"]) == 0
    assert make_figures.main(["--out", str(tmp_path / "b"), "--only", "occupancy"]) == 0
    a, b = (tmp_path / d / "occupancy.png" for d in ("a", "b"))
    assert a.read_bytes()[:8] == PNG_MAGIC, f"{a} is not a PNG"
    assert a.stat().st_size > 10_000, f"{a} is suspiciously small ({a.stat().st_size} bytes)"
    assert a.read_bytes() == b.read_bytes(), "two runs of make_figures.py --only occupancy gave different files"


def test_policy_iteration_figure_reaches_the_optimum(make_figures, tmp_path: Path) -> None:
    import gridworlds
    from gridworlds import exact

    base = gridworlds.make(make_figures.LAYOUT, slip=make_figures.SLIP).unwrapped
    tables, values = make_figures.exact_policy_iteration(base.P, make_figures.GAMMA)
    assert np.allclose(values[-1], exact.optimal_goal_values(base.P, make_figures.GAMMA), atol=1e-9)
    assert all(np.all(b >= a - 1e-12) for a, b in zip(values, values[1:], strict=False)), "values must not decrease"
    assert make_figures.main(["--out", str(tmp_path), "--only", "policy_iteration"]) == 0
    assert (tmp_path / "policy_iteration.png").read_bytes()[:8] == PNG_MAGIC


def test_bad_figure_name_is_rejected(make_figures) -> None:
    with pytest.raises(SystemExit):
        make_figures.main(["--only", "no_such_figure"])
