"""Designed false-negative rates of the statistical graded tests, and the table of designed against measured rates.

Each graded test that hands the student's code a seed declares, in its own test module, how often a correct
submission can fail it by chance: a module-level ``FALSE_NEGATIVE_DESIGNS`` list of ``problems.FalseNegativeDesign``
(``tests/problems.py``) holding the statistic, its law for a correct implementation, the threshold and the designed
rate, computed from the test's own problems and its module's ``Z``, so a changed test parameter changes the number.
Training tests, whose learned table has no closed-form law, declare their pass criteria instead, and the benchmark
reports each criterion's margin across seeds. This module imports the test modules of the registry's questions
(``tests/questions/test_qN_*.py``, hidden blocks included) and collects the declarations
(``declared``); a statistical test without one is reported as "no design". Every check is written as a union over
cells, so a rate is an upper bound (``sum`` over cells of each cell's exact binomial tail); a count that is normal
only asymptotically is named as such.

``notes_table(runs)`` combines the designs with the measurements of ``benchmarks/false_negatives.py``;
``write_notes`` puts the table into ``tests/GRADER_NOTES.md`` between its two markers.
"""

from __future__ import annotations

import importlib.util
import sys
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
from scipy import stats

if TYPE_CHECKING:
    from problems import FalseNegativeDesign

COURSE = Path(__file__).resolve().parents[1]
QUESTIONS = COURSE / "tests" / "questions"
START, END = "<!-- false-negative table: start -->", "<!-- false-negative table: end -->"
#: Training tests: no closed form for the law of the learned table; measured only (see the notes below the table).
TRAINING_WORDS = ("learns", "stitching", "converges", "training_is_deterministic")


def _on_path() -> None:
    """The folders a test module imports from outside pytest: ``tests/`` (``problems``), the questions, the course."""
    for folder in (COURSE / "tests", QUESTIONS, COURSE):
        if str(folder) not in sys.path:
            sys.path.insert(0, str(folder))


def _module(name: str) -> ModuleType:
    """A graded test module, imported outside pytest (its helpers and parameters)."""
    _on_path()
    if name in sys.modules:
        return sys.modules[name]
    path = next(QUESTIONS.rglob(f"{name}.py"))
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def graded_test_modules() -> list[ModuleType]:
    """The graded test modules of every question in ``crl_autograder.registry``."""
    _on_path()
    from crl_autograder.registry import QUESTIONS as REGISTRY

    paths = []
    for q in REGISTRY:
        paths += sorted(QUESTIONS.glob(f"test_{q.id}_*.py"))
    return [_module(path.stem) for path in paths]


@cache
def declared() -> dict[str, FalseNegativeDesign]:
    """``{test name: its design}`` from the ``FALSE_NEGATIVE_DESIGNS`` of every graded test module. A design must
    name a test of its own module, once."""
    found: dict[str, FalseNegativeDesign] = {}
    for module in graded_test_modules():
        for entry in getattr(module, "FALSE_NEGATIVE_DESIGNS", ()):
            if not callable(getattr(module, entry.test, None)):
                raise ValueError(f"{module.__name__} declares a design for {entry.test}, a test it does not define")
            if entry.test in found:
                raise ValueError(f"two designs declared for {entry.test}")
            found[entry.test] = entry
    return found


def design(test: str) -> tuple[str, str, float | None]:
    """``(statistic and its law, threshold, designed rate)`` of ``test``; the rate is ``None`` when none is designed."""
    entry = declared().get(test)
    if entry is not None and entry.compute is not None:
        try:
            return entry.compute()
        except Exception as err:  # a test changed its helpers: say so rather than guess
            return (f"design out of date ({type(err).__name__}: {err})", "", None)
    if any(w in test for w in TRAINING_WORDS):
        return ("training outcome (correlation, offset, loss, reach) over seeds: no closed form", "see below", None)
    return ("no design written", "", None)


def _upper(failures: int, runs: int) -> float:
    """One-sided 95% Clopper-Pearson upper bound on a rate from ``failures`` in ``runs``."""
    return float(stats.beta.ppf(0.95, failures + 1, runs - failures)) if runs > failures else 1.0


def notes_table(runs: list[dict]) -> str:
    """The markdown table: each statistical test, its design and what every implementation measured."""
    measured: dict[str, dict[str, list[int]]] = {}
    margins: dict[str, dict] = {}
    for run in runs:
        for family, res in run["implementations"].items():
            for test, rec in res["tests"].items():
                if rec["statistical"]:
                    row = measured.setdefault(test, {})
                    f, n = row.get(family, [0, 0])
                    row[family] = [f + len(rec["failures"]), n + rec["runs"]]
                    m = rec.get("margins")
                    n_seeds = min((v["n"] for v in m.values()), default=0) if m and "error" not in m else 0
                    if family == "reference" and n_seeds > margins.get(test, {}).get("_n", 0):
                        margins[test] = dict(m, _n=n_seeds)  # the reference run with the most seeds
    families = sorted({f for row in measured.values() for f in row}, key=lambda f: (f != "reference", f))
    lines = [
        "| test | statistic and its law for a correct submission | threshold | designed FN | measured: failures / "
        "gradings (" + ", ".join(families) + ") | 95% bound from the measurement |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    total_design, total_fail, total_runs, undesigned = 0.0, 0, 0, []
    for test in sorted(measured):
        what, threshold, rate = design(test)
        if test in margins:  # a training test: its worst criterion, in seed-to-seed standard deviations
            criteria = {k: v for k, v in margins[test].items() if k != "_n"}
            name, m = min(criteria.items(), key=lambda kv: kv[1]["margin_sd"])
            what = "training outcome: " + ", ".join(
                f"{k} {'>=' if v.get('sign', 1) > 0 else '<='} {v['threshold']:.3g} (worst {v['worst']:.3g})"
                for k, v in criteria.items()
            )
            threshold = f"closest: {name}, {m['margin_sd']:.1f} sd from its threshold over {m['n']} seeds"
            tail = "0" if not np.isfinite(m["margin_sd"]) else f"{m['normal_tail']:.0e}"
            what += f"; normal tail of the margin {tail} (an assumption, see below)"
        what, threshold = what.replace("|", "\\|"), threshold.replace("|", "\\|")  # inside a markdown table
        row = measured[test]
        fails, n = sum(v[0] for v in row.values()), sum(v[1] for v in row.values())
        total_fail, total_runs = total_fail + fails, total_runs + n
        if rate is None:
            undesigned.append(test)
        else:
            total_design += rate
        shown = "-" if rate is None else ("0" if rate == 0 else f"{rate:.1e}")
        counts = ", ".join(f"{row[f][0]}/{row[f][1]}" if f in row else "-" for f in families)
        lines.append(f"| `{test}` | {what} | {threshold} | {shown} | {counts} | {_upper(fails, n):.1e} |")
    lines.append(
        f"| **whole submission** (sum over the tests above) | | | {total_design:.1e}"
        + (f" + the {len(undesigned)} measured-only tests" if undesigned else "")
        + f" | {total_fail} failures in {total_runs} test gradings | |"
    )
    return "\n".join(lines)


def write_notes(table: str, notes: Path) -> None:
    text = notes.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{notes} has no {START} ... {END} markers for the table")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    notes.write_text(f"{head}{START}\n{table}\n{END}{tail}")


def training_margins(test: str, tables_per_grading: list[list]) -> dict | None:
    """Per criterion of a training test: the values over the simulated gradings, the threshold, the worst value and
    the margin in standard deviations of the seed-to-seed spread ((mean - threshold) / sd, signed so that larger is
    safer) with the normal tail of that margin: the designed rate *if* the criterion were normal across seeds."""
    entry = declared().get(test)
    if entry is None or entry.criteria is None:
        return None
    values: dict[str, list[float]] = {}
    thresholds: dict[str, tuple[float, int]] = {}
    try:
        for tables in tables_per_grading:
            if not tables or tables[0] is None:
                continue
            for name, (value, threshold, sign) in entry.criteria([np.asarray(x) for x in tables]).items():
                values.setdefault(name, []).append(value)
                thresholds[name] = (threshold, sign)
    except Exception as err:  # the test's helpers changed
        return {"error": f"{type(err).__name__}: {err}"}
    out = {}
    for name, v in values.items():
        arr, (threshold, sign) = np.asarray(v), thresholds[name]
        sd = float(arr.std(ddof=1)) if arr.size > 1 else float("nan")
        margin = sign * (float(arr.mean()) - threshold) / sd if sd > 0 else float("inf")
        out[name] = {
            "threshold": threshold,
            "sign": sign,
            "mean": float(arr.mean()),
            "sd": sd,
            "worst": float(arr.min() if sign > 0 else arr.max()),
            "margin_sd": margin,
            "normal_tail": float(stats.norm.sf(margin)) if np.isfinite(margin) else 0.0,
            "n": int(arr.size),
        }
    return out
