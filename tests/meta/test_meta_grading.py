"""Meta-tests: the grader grades right. The solution scores full marks, the stubs zero, every catalogued mistake
loses points on its own question and only there, and grading is deterministic.

Each grading is a ``meta_harness.Grading``: ``planned_gradings`` names the ones each test needs, the harness grades
them all in one warm driver process (a fresh pytest session per submission, two at a time on two cores) while the
other meta-tests run, and the tests read the results.json of each.
"""

from __future__ import annotations

import functools
import os
import shutil

import pytest
from meta_catalogue import ALTERNATIVES, CATALOGUE, SOLUTIONS, build
from meta_harness import REPO, RUN_DIR, Grading, graded, submission_path

from crl_autograder import QUESTION_POINTS, QUESTIONS

pytestmark = pytest.mark.meta
BY_ID = {m.id: m for m in CATALOGUE + ALTERNATIVES}
SOLUTION = Grading(impl=submission_path("solutions"))
STUBS = Grading(impl=submission_path("assignment"))
#: The questions that ``test_meta_mistakes_cost_only_their_own_question`` checks: all but Q7, whose training is most
#: of a run (a question added to the registry joins by itself).
TWO_MISTAKES_QUESTIONS = tuple(q for q in QUESTION_POINTS if q != "q7")
#: The two questions of that test's submission that carry a mistake.
TWO_MISTAKES_WRONG = ("q1", "q6")
DETERMINISM_MUTANT, DETERMINISM_QUESTIONS = "q2-uniform-marginal", ("q1", "q2", "q5")
#: The reference with torch at 2 threads: in the grader (OMP/MKL/OPENBLAS) and in each torch module's worker.
TWO_THREADS = (("MKL_NUM_THREADS", "2"), ("OMP_NUM_THREADS", "2"), ("OPENBLAS_NUM_THREADS", "2"))


@functools.cache
def built(mutant_id: str) -> str:
    """The submission of catalogue entry ``mutant_id``, written once per run."""
    return build(BY_ID[mutant_id], str(RUN_DIR / "submissions" / mutant_id))


CATALOGUE_IDS = {m.id for m in CATALOGUE}


def of_mutant(mutant_id: str, questions: tuple[str, ...] | None = None, tag: str = "") -> Grading:
    """A catalogued mistake on its own question is graded until a failing test names its cause (the graded suite
    runs its trainings last, so most stop within seconds); if none does, to the end, and the test below fails. The
    alternatives and every other grading run to the end."""
    stop = BY_ID[mutant_id].cause if questions is None and mutant_id in CATALOGUE_IDS else ""
    return Grading(impl=built(mutant_id), questions=questions or (BY_ID[mutant_id].question,), tag=tag, stop_when=stop)


def ran_and_failed(res: dict) -> list[dict]:
    """The tests that ran and failed (a grading stopped early lists the others as not run)."""
    return [t for t in res["tests"] if t["status"] == "failed" and not t["output"].startswith("not run")]


@functools.cache
def two_mistakes() -> str:
    """The reference with one mistake in sampling.py (Q1) and one in rewards.py (Q6)."""
    sub = RUN_DIR / "submissions" / "two-mistakes"
    shutil.copytree(built("q1-clip-at-end"), sub)
    shutil.copyfile(os.path.join(built("q6-missing-exponent"), "rewards.py"), sub / "rewards.py")
    return str(sub)


@functools.cache
def two_threads() -> str:
    """The reference whose torch modules set 2 torch threads when imported (the worker itself pins 1)."""
    sub = RUN_DIR / "submissions" / "two-threads"
    shutil.copytree(SOLUTIONS, sub, ignore=shutil.ignore_patterns("__pycache__"))
    for path in sub.glob("*.py"):
        text = path.read_text()
        if "import torch" in text:
            head = "from __future__ import annotations\n"
            assert head in text, path
            path.write_text(text.replace(head, head + "import torch\ntorch.set_num_threads(2)\n", 1))
    return str(sub)


def planned_gradings(item: pytest.Item) -> list[Grading]:
    """The gradings ``item`` reads (``tests/meta/conftest.py`` starts them all when collection ends)."""
    name = getattr(item, "originalname", item.name)
    params = getattr(getattr(item, "callspec", None), "params", {})
    if "mutant" in params or "variant" in params:
        return [of_mutant((params.get("mutant") or params.get("variant")).id)]
    return {
        "test_meta_solution_scores_full_marks": [SOLUTION],
        "test_meta_stubs_score_zero_and_the_run_completes": [STUBS],
        "test_meta_mistakes_cost_only_their_own_question": [Grading(two_mistakes(), TWO_MISTAKES_QUESTIONS)],
        "test_meta_grading_is_deterministic": [
            of_mutant(DETERMINISM_MUTANT, DETERMINISM_QUESTIONS, tag=str(k)) for k in (1, 2)
        ],
        "test_meta_scores_are_identical_in_a_fresh_process_with_two_threads": [
            SOLUTION,
            Grading(two_threads(), env=TWO_THREADS, fresh=True),
        ],
    }.get(name, [])


def test_meta_solution_scores_full_marks():
    res = graded(SOLUTION)
    seconds = res["_seconds"]
    failed = [t["name"] + "\n" + t["output"] for t in res["tests"] if t["status"] != "passed"]
    assert not failed, "\n\n".join(failed)
    assert res["_per_question"] == {q: (float(p), float(p)) for q, p in QUESTION_POINTS.items()}, res["_per_question"]
    assert res["score"] == sum(QUESTION_POINTS.values())
    assert any(t["visibility"] == "hidden" for t in res["tests"]) and any(
        t["visibility"] == "visible" for t in res["tests"]
    )
    for t in res["tests"]:
        assert set(t) >= {"name", "number", "score", "max_score", "status", "output", "visibility"}
    assert seconds < 90, f"the graded suite took {seconds:.1f} s against the solution (budget 60 s, +50% contention)"


def test_meta_stubs_score_zero_and_the_run_completes():
    res = graded(STUBS)
    assert res["score"] == 0, [(t["name"], t["score"]) for t in res["tests"] if t["score"]]
    assert len(res["tests"]) >= 30 and all(t["status"] == "failed" for t in res["tests"])
    assert all(t["output"] and "Internal grader error" not in t["output"] for t in res["tests"]), [
        t["output"] for t in res["tests"] if "Internal grader error" in t["output"]
    ]


@pytest.mark.parametrize("mutant", CATALOGUE, ids=[m.id for m in CATALOGUE])
def test_meta_catalogued_mistake_loses_points_on_its_question(mutant):
    res = graded(of_mutant(mutant.id))
    score, full = res["_per_question"][mutant.question]
    assert full == QUESTION_POINTS[mutant.question]
    assert score < full, f"{mutant.id} ({mutant.description}) kept all {full} points"
    lost = ran_and_failed(res)
    assert lost, f"{mutant.id}: no test ran and failed"
    for t in lost:
        assert "Checked:" in t["output"] or "raised" in t["output"] or "your module" in t["output"], t["output"]
        assert "Internal grader error" not in t["output"], t["output"]
    # the feedback names the real cause: the mutant's key phrase appears in what the student reads
    feedback = "\n".join(t["output"] for t in lost)
    assert mutant.cause.lower() in feedback.lower(), (
        f"{mutant.id}: no failing test's feedback says {mutant.cause!r}; the student read:\n{feedback[:3000]}"
    )


def test_meta_mistakes_cost_only_their_own_question():
    """Two mistakes in two modules: those two questions lose points, the five others keep all of theirs. Q8 reuses
    Q1's sampler, and the grader supplies its own while Q8 is graded, so the wrong Q1 must not cost Q8 anything (the
    class rehearsal of 17 Dec found that it did). Q7, the extra credit that trains for most of a run, is left out."""
    res = graded(Grading(two_mistakes(), TWO_MISTAKES_QUESTIONS))
    per = res["_per_question"]
    assert all(per[q][0] < per[q][1] for q in TWO_MISTAKES_WRONG), per
    for q in set(TWO_MISTAKES_QUESTIONS) - set(TWO_MISTAKES_WRONG):
        assert per[q][0] == per[q][1] == QUESTION_POINTS[q], (q, per)


def _scores(res: dict) -> list[tuple]:
    return [(t["name"], t["score"], t["status"], t["output"]) for t in res["tests"]]


def test_meta_grading_is_deterministic():
    """A wrong submission graded twice: the same tests, scores and feedback (which prints measured numbers)."""
    runs = [graded(of_mutant(DETERMINISM_MUTANT, DETERMINISM_QUESTIONS, tag=str(k))) for k in (1, 2)]
    assert _scores(runs[0]) == _scores(runs[1])
    assert 0 < runs[0]["score"] < sum(QUESTION_POINTS[q] for q in DETERMINISM_QUESTIONS)


def test_meta_scores_are_identical_in_a_fresh_process_with_two_threads():
    """The reference graded by the harness's warm driver (a forked pytest session, 1 thread) and again in a fresh
    pytest process with 2 threads (OMP/MKL/OPENBLAS in the grader, ``torch.set_num_threads(2)`` at the import of each
    torch module in the workers): every test's score, status and feedback are identical."""
    first, again = graded(SOLUTION), graded(Grading(two_threads(), env=TWO_THREADS, fresh=True))
    assert again["_returncode"] == 0, again["_stdout"][-3000:]
    assert _scores(first) == _scores(again)
    assert first["score"] == again["score"] == sum(QUESTION_POINTS.values())


def test_meta_catalogue_has_three_mistakes_per_question():
    for q in QUESTION_POINTS:
        assert sum(m.question == q for m in CATALOGUE) >= 3, q
    assert os.path.isdir(SOLUTIONS) and os.path.isdir(os.path.join(REPO, "tests", "questions"))


def test_meta_catalogue_covers_every_student_part():
    """Every student part of the registry has at least one catalogued mistake, and every mistake names its cause."""
    covered = {(m.question, target) for m in CATALOGUE for target in m.parts}
    missing = sorted((q.id, part) for q in QUESTIONS for part in q.parts if (q.id, part) not in covered)
    assert not missing, f"student parts without a catalogued mistake: {missing}"
    assert all(m.cause.strip() for m in CATALOGUE), [m.id for m in CATALOGUE if not m.cause.strip()]
    assert len({m.id for m in CATALOGUE}) == len(CATALOGUE)


@pytest.mark.parametrize("variant", ALTERNATIVES, ids=[m.id for m in ALTERNATIVES])
def test_meta_independent_correct_implementation_keeps_full_marks(variant):
    res = graded(of_mutant(variant.id))
    score, full = res["_per_question"][variant.question]
    lost = [t["name"] + "\n" + t["output"] for t in res["tests"] if t["status"] != "passed"]
    assert score == full == QUESTION_POINTS[variant.question], "\n\n".join(lost)
