"""make_figures.py runs as one command and writes its PNGs (a fast subset here; the full run is the README's command).
Package tests: no points.

The script runs in a subprocess with one BLAS/OpenMP thread, as the README runs it: inside a pytest process whose
numpy already started a thread pool, the many small solves of policy iteration get several times slower on a shared
machine.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "lecture_notes" / "make_figures.py"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FAST = ("occupancy", "policy_iteration")  # the figures that train nothing
ROOT = SCRIPT.parents[1]
#: Figures made by a benchmark script instead of make_figures.py (it writes them to lecture_notes/figures/ as well as
#: to benchmarks/results/): name -> the script, relative to the repository.
BENCHMARK_FIGURES = {
    "observation_geometry": "benchmarks/observation_geometry.py",
    "observation_critics": "benchmarks/observation_geometry.py",  # --learned: redrawn from observations.json
}


def _run(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, env=env, timeout=300, check=False
    )


def _figure_names() -> set[str]:
    """The names in make_figures.FIGURES, read from the script's text (importing it would start torch here)."""
    block = SCRIPT.read_text(encoding="utf-8").split("FIGURES: dict", 1)[1].split("}", 1)[0]
    return set(re.findall(r'"([\w-]+)":\s*figure_', block))


def test_every_figure_in_the_notes_is_made_by_the_script_and_committed() -> None:
    referenced = set()
    for md in SCRIPT.parent.glob("*.md"):
        referenced |= set(re.findall(r"\(figures/([\w-]+)\.png\)", md.read_text(encoding="utf-8")))
    assert len(referenced) >= 5, f"expected at least 5 figures referenced in the notes, found {sorted(referenced)}"
    missing = sorted(referenced - _figure_names() - set(BENCHMARK_FIGURES))
    assert not missing, f"figures referenced in the notes but not made by make_figures.py: {missing}"
    for name, script in BENCHMARK_FIGURES.items():
        text = (ROOT / script).read_text(encoding="utf-8")
        assert f'"lecture_notes" / "figures" / "{name}.png"' in text, f"{script} does not write figures/{name}.png"
    committed = {p.stem for p in (SCRIPT.parent / "figures").glob("*.png")}
    uncommitted = sorted(referenced - committed)
    assert not uncommitted, f"figures referenced but missing from lecture_notes/figures: {uncommitted}"


@functools.cache
def _in_process():
    """make_figures.py imported here (the notes' conftest pins one BLAS thread, as its own run has); the thread
    variables its import sets by default are taken back, so that later tests' subprocesses do not inherit them."""
    before = set(os.environ)
    spec = importlib.util.spec_from_file_location("make_figures_under_test", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name in set(os.environ) - before:
        del os.environ[name]
    return module


@pytest.mark.slow  # runs make_figures.py as a command
def test_fast_figures_are_written_and_deterministic(tmp_path: Path) -> None:
    """The command writes its PNGs; the same figure drawn again, in this other process, is the same file."""
    first = _run("--out", str(tmp_path / "a"), "--only", *FAST)
    assert first.returncode == 0, f"make_figures.py --only {' '.join(FAST)} failed:\n{first.stdout}\n{first.stderr}"
    for name in FAST:
        png = tmp_path / "a" / f"{name}.png"
        assert png.exists(), f"make_figures.py --only {name} wrote no {png.name}"
        data = png.read_bytes()
        assert data[:8] == PNG_MAGIC, f"{png} is not a PNG"
        assert len(data) > 10_000, f"{png} is suspiciously small ({len(data)} bytes)"
    again = _in_process().FIGURES["policy_iteration"](tmp_path / "b")
    a = tmp_path / "a" / "policy_iteration.png"
    assert again == tmp_path / "b" / a.name
    assert a.read_bytes() == again.read_bytes(), "two runs of make_figures.py gave different policy_iteration.png files"


def test_bad_figure_name_is_rejected(capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        _in_process().main(["--only", "no_such_figure"])
    assert exit_.value.code == 2 and "invalid choice" in capsys.readouterr().err
