"""Who ships what: every package of the course and the grader's files, written once.

Three trees are built from the course:

* ``grader``: what grades a submission, i.e. the Gradescope bundle (``crl-release``), the pristine copy
  ``crl-grade`` makes for each submission and what ``integrity`` watches;
* ``student``: the release students get (``crl-release``); ``assignment`` is regenerated into it from ``solutions``;
* staff only (neither): the reference solution and the staff tools.

The layers (``gridworlds`` < ``scaffolding`` < the grader and ``solutions`` < ``crl_compare`` and ``instructor``)
decide it: the grader needs only what the graded tests import, so ``crl_compare`` (the instructor comparison, its
figures and the explorer, which students may run on their own critic) ships to students but not in the bundle.
"""

from __future__ import annotations

#: ``{package: trees it ships in}``, every package of the course.
PACKAGES: dict[str, tuple[str, ...]] = {
    "gridworlds": ("student", "grader"),
    "scaffolding": ("student", "grader"),
    "crl_autograder": ("student", "grader"),
    "assignment": ("student",),
    "crl_compare": ("student",),
    "instructor": (),
    "solutions": (),
}
#: The grader's files outside its packages, relative to the course root (the student tree's copies of
#: ``tests/questions`` leave out each file's hidden block).
GRADER_FILES = ("tests/conftest.py", "tests/problems.py", "tests/questions", "pyproject.toml")
#: Grader files the student tree leaves out: they hold an earlier question's answer (``given_q1``: Q1's samplers,
#: which the grader supplies while Q8 is graded). Without them a student's local run uses the student's own Q1.
STUDENT_LEFT_OUT = ("crl_autograder/given_q1.py",)


def packages(tree: str) -> tuple[str, ...]:
    """The packages of ``tree`` (``"grader"`` or ``"student"``), in ``PACKAGES``' order."""
    if tree not in ("grader", "student"):
        raise ValueError(f"tree must be 'grader' or 'student', got {tree!r}")
    return tuple(name for name, trees in PACKAGES.items() if tree in trees)
