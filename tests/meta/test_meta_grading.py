"""Meta-tests: the grader grades right. The solution scores full marks, the stubs zero, every catalogued mistake
loses points on its own question and only there, and grading is deterministic.

Each test runs the graded suite in a fresh pytest process (``meta_harness.grade``) and reads its results.json.
"""

from __future__ import annotations

import os
import shutil
import time

import pytest
from meta_catalogue import ALTERNATIVES, CATALOGUE, SOLUTIONS, build
from meta_harness import REPO, grade

from crl_autograder import QUESTION_POINTS, QUESTIONS

pytestmark = pytest.mark.meta


def test_meta_solution_scores_full_marks():
    start = time.perf_counter()
    res = grade("solutions")
    seconds = time.perf_counter() - start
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
    res = grade("assignment")
    assert res["score"] == 0, [(t["name"], t["score"]) for t in res["tests"] if t["score"]]
    assert len(res["tests"]) >= 30 and all(t["status"] == "failed" for t in res["tests"])
    assert all(t["output"] and "Internal grader error" not in t["output"] for t in res["tests"]), [
        t["output"] for t in res["tests"] if "Internal grader error" in t["output"]
    ]


@pytest.mark.parametrize("mutant", CATALOGUE, ids=[m.id for m in CATALOGUE])
def test_meta_catalogued_mistake_loses_points_on_its_question(mutant, tmp_path):
    sub = build(mutant, str(tmp_path / "sub"))
    res = grade(sub, questions=[mutant.question])
    score, full = res["_per_question"][mutant.question]
    assert full == QUESTION_POINTS[mutant.question]
    assert score < full, f"{mutant.id} ({mutant.description}) kept all {full} points"
    lost = [t for t in res["tests"] if t["status"] == "failed"]
    for t in lost:
        assert "Checked:" in t["output"] or "raised" in t["output"] or "your module" in t["output"], t["output"]
        assert "Internal grader error" not in t["output"], t["output"]
    # the feedback names the real cause: the mutant's key phrase appears in what the student reads
    feedback = "\n".join(t["output"] for t in lost)
    assert mutant.cause.lower() in feedback.lower(), (
        f"{mutant.id}: no failing test's feedback says {mutant.cause!r}; the student read:\n{feedback[:3000]}"
    )


def test_meta_mistakes_cost_only_their_own_question(tmp_path):
    """Two mistakes in two modules: those two questions lose points, the four others keep all of theirs."""
    by_id = {m.id: m for m in CATALOGUE}
    sub = build(by_id["q1-clip-at-end"], str(tmp_path / "sub"))
    second = build(by_id["q6-missing-exponent"], str(tmp_path / "tmp6"))
    shutil.copyfile(os.path.join(second, "rewards.py"), os.path.join(sub, "rewards.py"))
    res = grade(sub)
    per = res["_per_question"]
    assert per["q1"][0] < per["q1"][1] and per["q6"][0] < per["q6"][1], per
    for q in ("q2", "q3", "q4", "q5"):
        assert per[q][0] == per[q][1] == QUESTION_POINTS[q], (q, per)


def test_meta_grading_is_deterministic(tmp_path):
    by_id = {m.id: m for m in CATALOGUE}
    sub = build(by_id["q2-uniform-marginal"], str(tmp_path / "sub"))
    runs = [grade(sub, questions=["q1", "q2", "q5"]) for _ in range(2)]
    strip = [[(t["name"], t["score"], t["output"]) for t in r["tests"]] for r in runs]
    assert strip[0] == strip[1]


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
def test_meta_independent_correct_implementation_keeps_full_marks(variant, tmp_path):
    res = grade(build(variant, str(tmp_path / "sub")), questions=[variant.question])
    score, full = res["_per_question"][variant.question]
    lost = [t["name"] + "\n" + t["output"] for t in res["tests"] if t["status"] != "passed"]
    assert score == full == QUESTION_POINTS[variant.question], "\n\n".join(lost)
