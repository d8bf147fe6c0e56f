"""The catalogue of wrong implementations, one module per question: ``qN.py`` holds ``MUTANTS`` (mistakes students
really make; each must lose points on question ``qN`` only, with feedback naming ``cause``) and ``ALTERNATIVES``
(correct implementations written differently from the reference; each must keep full marks).

A question added to ``crl_autograder.registry`` gets its own ``qN.py`` here; ``load`` finds it by the registry's id.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

from crl_autograder.registry import QUESTIONS


@dataclass(frozen=True)
class Mutant:
    """One wrong implementation (or, in ``ALTERNATIVES``, one correct variant). ``cause``: a key phrase that the
    failing feedback must contain, so that the student is told the real cause (``test_meta_grading`` asserts
    it, case-insensitively)."""

    id: str
    question: str
    module: str
    description: str
    replacements: dict[str, str] = field(default_factory=dict)  #: ``{"func" or "Class.method": new source}``
    cause: str = ""
    #: ``((part, old, new), ...)``: text edits to the reference, applied after the replacements; ``old`` must occur
    #: exactly once inside ``part`` (a function or ``Class.method``). The preferred form: a mistake written as a
    #: change to the solution, not a pasted body.
    edits: tuple[tuple[str, str, str], ...] = ()

    @property
    def parts(self) -> set[str]:
        """The student parts this entry changes."""
        return set(self.replacements) | {part for part, _, _ in self.edits}


def load(kind: str) -> list[Mutant]:
    """``kind`` (``"MUTANTS"`` or ``"ALTERNATIVES"``) of every question's module, in registry order. A module's
    entries must belong to its own question."""
    found: list[Mutant] = []
    for q in QUESTIONS:
        try:
            module = importlib.import_module(f"{__name__}.{q.id}")
        except ModuleNotFoundError as e:
            if e.name != f"{__name__}.{q.id}":
                raise
            continue
        entries = list(getattr(module, kind, []))
        wrong = [m.id for m in entries if m.question != q.id]
        if wrong:
            raise ValueError(f"{module.__name__}.{kind} holds entries of another question: {wrong}")
        found.extend(entries)
    return found
