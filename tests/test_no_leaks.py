"""No shipped text prints the answer of a graded understanding part.

The registry names the understanding parts (``Question.understanding``); each question's hidden test module declares
their graded inputs as ``UNDERSTANDING_CASES = {"part": [(args...), ...]}`` (an empty list for a construction, whose
answers are many). This test computes the reference values with ``solutions/`` on those inputs and looks for every
one of them, in the forms people print numbers, in every text a student gets: the student release as
``crl-release`` writes it (handout, stubs with their hints, notes, conventions, README, the visible tests and their
messages, the shipped code's docstrings), the stubs at the other two hint levels, and the repository's README.

The forms of a value ``x`` searched for (``printed_forms``): ``|x|`` rounded and truncated to 3-10 significant
digits and to 2-6 decimals, keeping only forms with at least 3 significant digits, in plain and exponent notation,
and ``p/q`` when ``x`` is a fraction with ``q <= 64``. A form matches only a whole printed number (no digit or point
directly before it, no digit after). A table (an answer of more than 4 numbers) is searched at 4 significant digits
or more: one entry of hundreds printed to 3 digits is a coincidence, not the answer.

Trivial values are not searched: ``x`` that is not finite, ``|x| < 1e-9``, or exactly a number of at most two
significant digits (``0``, ``1``, ``0.5``, ``0.25``, ``-2``, ``12``, ``0.05``): those are printed everywhere as
parameters, and an answer that simple would not be a derivation.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import re
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from crl_autograder.registry import QUESTIONS

ROOT = Path(__file__).resolve().parents[1]
QUESTION_TESTS = ROOT / "tests" / "questions"
TEXT_SUFFIXES = {".md", ".py", ".txt", ".toml", ".cfg", ".sh", ".html", ".js", ".json", ".rst", ".ipynb"}
#: A value must show at least this many significant digits to be searched for (see the module docstring).
MIN_DIGITS = 3
#: A result with more numbers than this is a table, searched for at ``TABLE_DIGITS`` significant digits or more.
SCALAR_SIZE = 4
TABLE_DIGITS = 4


# -- the forms of a number --------------------------------------------------------------------------------------------
def trivial(x: float) -> bool:
    """Not searched: not finite, about zero, or exactly a number of at most two significant digits."""
    return not math.isfinite(x) or abs(x) < 1e-9 or float(f"{x:.2g}") == x


def _significant_digits(form: str) -> int:
    mantissa = form.split("e")[0].replace(".", "").lstrip("0")
    return len(mantissa)


def _truncated(x: float, digits: int) -> str:
    """``x`` (positive) cut, not rounded, to ``digits`` significant digits, in plain notation."""
    exponent = math.floor(math.log10(x))
    scale = 10 ** (digits - 1 - exponent)
    cut = math.floor(x * scale + 1e-9) / scale
    decimals = max(0, digits - 1 - exponent)
    return f"{cut:.{decimals}f}"


def printed_forms(x: float, min_digits: int = MIN_DIGITS) -> set[str]:
    """The strings a document might print for ``x`` with at least ``min_digits`` significant digits (its sign left
    out: ``-0.69`` contains ``0.69``)."""
    if trivial(x):
        return set()
    a = abs(float(x))
    forms: set[str] = set()
    for digits in range(min_digits, 11):
        forms.add(f"{a:.{digits}g}")
        forms.add(_truncated(a, digits))
        forms.add(f"{a:.{digits - 1}e}")
    for decimals in range(2, 7):
        forms.add(f"{a:.{decimals}f}")
    more = set()
    for form in forms:
        if "e" in form:
            mantissa, exponent = form.split("e")
            more.add(f"{mantissa}e{int(exponent)}")  # 1.23e-05 and 1.23e-5
    forms |= more
    forms = {f for f in forms if _significant_digits(f) >= min_digits}
    fraction = Fraction(a).limit_denominator(64)
    if fraction.denominator > 1 and abs(float(fraction) - a) < 1e-12 * max(1.0, a):
        forms.add(f"{fraction.numerator}/{fraction.denominator}")
    return forms


def numbers(value) -> list[float]:
    """Every number in a part's result (a float, an array, a tuple of them, a torch tensor)."""
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    if isinstance(value, (tuple, list)):
        return [x for item in value for x in numbers(item)]
    if isinstance(value, dict):
        return [x for item in value.values() for x in numbers(item)]
    array = np.asarray(value)
    if array.dtype.kind in "biuf":
        return [float(x) for x in array.ravel()]
    return []


NUMBER = re.compile(r"(?<![\d.])\d+(?:\.\d+)?(?:[eE][-+]?\d+)?(?:/\d+)?(?![\d])")


def number_tokens(texts: dict[str, str]) -> dict[str, list[str]]:
    """``{token: ["where:line", ...]}``: every number printed in the texts, as printed (``0.668``, ``1.2e-5``,
    ``3/8``), found once so that each value's forms are looked up rather than searched for."""
    found: dict[str, list[str]] = {}
    for where, text in texts.items():
        for match in NUMBER.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            found.setdefault(match.group(0), []).append(f"{where}:{line}")
    return found


def find_leaks(values: dict[str, list[float]], tokens: dict[str, list[str]]) -> list[str]:
    """``"where:line: 'form' (the part, its value)"`` for every printed form of a value among the texts' numbers.
    A table (more than ``SCALAR_SIZE`` numbers) is searched at ``TABLE_DIGITS`` significant digits or more: one of
    hundreds of entries printed to 3 digits is a coincidence, not the answer."""
    leaks = []
    for label, xs in values.items():
        digits = MIN_DIGITS if len(xs) <= SCALAR_SIZE else TABLE_DIGITS
        for x in xs:
            for form in sorted(printed_forms(x, digits)):
                for where in tokens.get(form, ()):
                    leaks.append(f"{where}: {form!r} ({label} = {x!r})")
    return sorted(set(leaks))


# -- the values and the texts -----------------------------------------------------------------------------------------
def _question_module(qid: str):
    """The question's graded test module, hidden block included (its ``UNDERSTANDING_CASES`` live there)."""
    paths = sorted(QUESTION_TESTS.glob(f"test_{qid}_*.py"))
    if not paths:
        return None
    sys.path.insert(0, str(ROOT / "tests"))  # the test modules import ``problems``
    try:
        spec = importlib.util.spec_from_file_location(f"_leaks_{paths[0].stem}", paths[0])
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / "tests"))
    return module


def _cases(q) -> dict[str, list[tuple]]:
    module = _question_module(q.id)
    declared = getattr(module, "UNDERSTANDING_CASES", None) if module is not None else None
    if declared is None:
        pytest.fail(
            f"{q.id}: its test module (tests/questions/test_{q.id}_*.py) declares no UNDERSTANDING_CASES; add "
            f"UNDERSTANDING_CASES = {{part: [(args...), ...]}} inside its hidden block for "
            f"{', '.join(q.understanding)} (an empty list for a construction), the graded inputs this test computes "
            "the answers on"
        )
    missing = [part for part in q.understanding if part not in declared]
    assert not missing, f"{q.id}: UNDERSTANDING_CASES has no entry for the understanding part(s) {missing}"
    return declared


def reference_values(q) -> dict[str, list[float]]:
    """``{"q1 trajectory_end_bias(case 0)": [numbers]}``: the solution's answers on the graded inputs."""
    solution = importlib.import_module(f"solutions.{q.module}")
    values = {}
    for part, cases in _cases(q).items():
        fn = getattr(solution, part)
        for i, args in enumerate(cases):
            values[f"{q.id} {part} (case {i})"] = numbers(fn(*args))
    return values


@pytest.fixture(scope="module")
def shipped_numbers(tmp_path_factory) -> dict[str, list[str]]:
    """The numbers printed in every text file of the student release (guided hints), in the stubs at the other hint
    levels and in the README (``number_tokens``)."""
    from instructor import generate_assignment, release

    out = tmp_path_factory.mktemp("release")
    student = release.write_student_release(out, "guided")
    texts = {}
    for path in sorted(student.rglob("*")):
        if path.is_file() and path.suffix in TEXT_SUFFIXES:
            texts[f"release/{path.relative_to(student).as_posix()}"] = path.read_text(errors="replace")
    for level in ("contract", "full"):
        for name, content in generate_assignment.generate(level).items():
            texts[f"assignment at {level} hints/{name}"] = content
    texts["README.md"] = (ROOT / "README.md").read_text()
    return number_tokens(texts)


@pytest.mark.parametrize("q", [q for q in QUESTIONS if q.understanding], ids=lambda q: q.id)
def test_no_shipped_text_prints_an_understanding_answer(q, shipped_numbers):
    values = reference_values(q)
    leaks = find_leaks(values, shipped_numbers)
    assert not leaks, (
        f"{q.id}: a shipped text prints the answer of a graded understanding part on its graded input "
        f"(reword the text, or grade another input):\n  " + "\n  ".join(leaks[:20])
    )


# -- the check itself can fail ----------------------------------------------------------------------------------------
def test_printed_forms_cover_the_usual_roundings():
    x = -math.log(2) / 3  # -0.23104906...
    forms = printed_forms(x)
    assert {"0.231", "0.2310", "0.23105", "0.2310490", "0.23104906", "2.31e-1"} <= forms, sorted(forms)
    assert "0.23" not in forms  # two significant digits: too common to mean anything
    assert "3/8" in printed_forms(0.375) and "0.375" in printed_forms(0.375)
    assert printed_forms(0.5) == printed_forms(12.0) == printed_forms(0.05) == set()
    assert "1.234e-5" in printed_forms(1.2345e-5)


def test_a_planted_answer_is_found_and_a_near_miss_is_not():
    value = {"q0 part (case 0)": [math.sqrt(2 * math.log(1 / 0.8))]}  # 0.66804...
    texts = {
        "notes/a.md": "The threshold is\n sigma = 0.668 for gamma = 0.8.",
        "notes/b.md": "sigma = 0.66804 (five digits)",
        "notes/c.md": "gamma = 0.8, 10.668 steps, 0.6681, 0.66, 1.0668",
    }
    leaks = find_leaks(value, number_tokens(texts))
    assert [leak.split(":")[0] for leak in leaks] == ["notes/a.md", "notes/b.md"], leaks
    assert leaks[0].startswith("notes/a.md:2: '0.668'"), leaks
    table = {"q0 table (case 0)": [value["q0 part (case 0)"][0], *np.linspace(2, 3, 9)]}  # 3 digits are not enough
    assert [leak.split(":")[0] for leak in find_leaks(table, number_tokens(texts))] == ["notes/b.md"]
