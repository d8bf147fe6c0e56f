"""The course registry: every fact about a question, in one place.

Each question has an id, a title, the student module it grades, its points, a one-line summary (the README tables)
and its student parts: the functions (or ``Class.method``) whose bodies students write. The plugin, the assignment
generator, ``crl-grade``, ``crl-release`` and the handout's points table all read this; a test checks the README
tables against it. Adding a question means five files: a solution module, one entry here, its test file
(``tests/questions/test_qN_*.py``: the visible tests, then the hidden ones in a marked block), its catalogued mistakes
(``tests/meta/mutants/qN.py``) and its notes page (the first page ``theory`` links), which ends with the question's
exercises between two markers. The generated text that restates an entry (the README's question
table, the handout's points table and per-question paragraphs, ``lecture_notes/exercises.md``) is rewritten by
``python -m instructor.generate_assignment``.

Extra-credit questions (``extra_credit=True``) are graded like the others but are not part of the course total.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Question:
    """One graded question."""

    id: str  #: ``"q1"``: the marker value, the test-name prefix, ``pytest -k q1``
    title: str  #: short title, without the module
    module: str  #: the student module under ``assignment/`` (``sampling`` for ``sampling.py``)
    points: int  #: the full marks of the question
    summary: str  #: what students build, one line (the README's question table, written by the assignment generator)
    parts: tuple[str, ...]  #: the student parts: functions (or ``Class.method``) with a solution block
    #: the understanding parts among ``parts``: derivations or constructions whose answer no shipped text prints
    #: (``tests/test_registry.py`` checks the reference values on the graded inputs against every shipped text)
    understanding: tuple[str, ...] = ()
    #: the course's truth each part may call while graded (``{"ratio_step": ("gridworlds.exact.goal_values",)}``);
    #: every other call from a student file into ``gridworlds.exact``, ``crl_autograder`` or ``crl_compare`` is refused
    #: (``crl_autograder/delegation.py``). Name the helper as ``gridworlds.exact.NAME`` (or its full dotted name).
    allowed_helpers: dict[str, tuple[str, ...]] = field(default_factory=dict, hash=False)
    extra_credit: bool = False  #: graded, but outside the course total
    #: sibling modules the grader supplies while this question is graded (``{"sampling": "crl_autograder.given_q1"}``):
    #: a part that reuses an earlier question's function gets the grader's reference-free one, so a wrong earlier
    #: question costs only its own points
    given_siblings: dict[str, str] = field(default_factory=dict, hash=False)
    minutes: int = 0  #: course staff's estimate of the working time for a student who knows RL (the handout)
    #: the "theory" cell of the exercises' table (``lecture_notes/exercises.md``): links to the notes' sections,
    #: relative to ``lecture_notes/``
    theory: str = ""
    #: the question's paragraph in the handout's list "What each question asks" (``assignment/README.md``), Markdown
    #: without the leading ``- ``; its line breaks are kept and the assignment generator indents the lines after the
    #: first, so write it wrapped as it should read in the handout
    handout: str = ""

    @property
    def number(self) -> str:
        """``"Q1"``: the label in TODOs, messages and the handout."""
        return self.id.upper()

    @property
    def filename(self) -> str:
        return f"{self.module}.py"

    @property
    def heading(self) -> str:
        """``"Future states (sampling.py)"``: the row label of the points table."""
        return f"{self.title} ({self.filename})"


QUESTIONS: tuple[Question, ...] = (
    Question(
        "q1",
        "Future states",
        "sampling",
        15,
        "geometric offsets, positive pairs, a Monte Carlo occupancy",
        (
            "sample_future_offsets",
            "sample_positive_pairs",
            "occupancy_from_pairs",
            "monte_carlo_occupancy",
            "trajectory_end_bias",
        ),
        understanding=("trajectory_end_bias",),
        minutes=60,
        theory="[1](01_occupancy.md)",
        handout="""\
**Q1 (Eq. 5 and the conventions).** ([exercise](../lecture_notes/exercises.md#q1-future-states-15-points))
Draw geometric offsets `Delta >= 1`; sample positive triples `(s_t, a_t, s_{t+Delta})` from a dataset of
trajectories, vectorised, whose law is stated in the docstring of `sample_positive_pairs` (including what happens
near the end of a trajectory); count the empirical occupancy; estimate `M` by simulation; and compute exactly how
much clipping and redrawing at trajectory ends distort the pairs in a dataset of trajectories of unequal lengths
(`trajectory_end_bias`).""",
    ),
    Question(
        "q2",
        "Bayes-optimal ratio",
        "bayes",
        15,
        "`R = M / m`, `C* = R / (1 + R)`, the exact expected loss",
        ("future_marginal", "density_ratio", "bayes_optimal_classifier", "expected_bce", "sampled_negatives_optimum"),
        understanding=("sampled_negatives_optimum",),
        minutes=40,
        theory="[2.1-2.4](02_classifier.md)",
        handout="""\
**Q2 (Eq. 7-10).** ([exercise](../lecture_notes/exercises.md#q2-bayes-optimal-ratio-15-points)) The marginal, the
ratio `R`, the Bayes-optimal classifier and the exact expected loss of any table of logits; then the optimum of a
loss with `k` negatives per positive, sampled from the batch, and unequal class weights
(`sampled_negatives_optimum`).""",
    ),
    Question(
        "q3",
        "Contrastive critic",
        "critic",
        22,
        "binary NCE and InfoNCE losses, three critic parametrisations, training",
        (
            "binary_nce_loss",
            "infonce_loss",
            "Critic.pairwise",
            "Critic.forward",
            "contrastive_step_loss",
            "infonce_offset",
            "infonce_log_ratio",
        ),
        understanding=("infonce_log_ratio",),
        minutes=90,
        theory="[2](02_classifier.md), [4.1](04_l2_geometry.md#41-the-l2-critic-needs-a-bias)",
        handout="""\
**Q3 (Eq. 9, Sec. 3.2).** ([exercise](../lecture_notes/exercises.md#q3-contrastive-critic-22-points)) The binary
NCE loss on a `(B, B)` logit matrix whose diagonal holds the positives, the InfoNCE loss with its logsumexp
penalty, the critic's logits for the `inner_product` and `l2` parametrisations, the loss of one batch,
InfoNCE's per-`(s, a)` constant (`infonce_offset`), and `log R` recovered from an InfoNCE critic whose negatives
were drawn from another distribution `q` (`infonce_log_ratio`). The training loop is given
(`scaffolding.training`); with its defaults on `four_rooms` your critic should learn `log R` closely.""",
    ),
    Question(
        "q4",
        "Policy extraction",
        "policy",
        18,
        "greedy policies, the ratio step of policy iteration, the collect-refit loop",
        (
            "greedy_policy",
            "rollout_goal_reaching",
            "ratio_step",
            "collect_with_extracted_policy",
            "deterministic_goal_values",
            "two_step_mdp",
        ),
        understanding=("two_step_mdp",),
        allowed_helpers={"ratio_step": ("gridworlds.exact.goal_values",)},
        minutes=80,
        theory="[3](03_policy_extraction.md)",
        handout="""\
**Q4 (Sec. 3.1).** ([exercise](../lecture_notes/exercises.md#q4-policy-extraction-18-points)) Extract the greedy
goal-conditioned policy, roll it out, compute the ratio step of goal-conditioned policy iteration (`ratio_step`;
the given `exact_ratio_iteration` then reaches the optimal policy), collect data with the extracted policy plus
exploration (the step of the given `contrastive_rl_loop`), the closed-form goal values of a deterministic
gridworld, and a construction: an MDP on which one step of goal-conditioned policy improvement from the uniform
policy is not optimal but two are (`two_step_mdp`).""",
    ),
    Question(
        "q5",
        "L2 geometry",
        "l2",
        15,
        "pairwise L2 logits, planning in representation space, waypoints",
        (
            "l2_logits",
            "greedy_action_in_representation",
            "l2_as_inner_product",
            "l2_embedding",
            "interpolate",
            "nearest_states",
        ),
        understanding=("l2_embedding",),
        minutes=55,
        theory="[4](04_l2_geometry.md)",
        handout="""\
**Q5 (Eq. 11-12, Sec. 3.2).** ([exercise](../lecture_notes/exercises.md#q5-l2-geometry-15-points)) Pairwise L2
logits (numpy and torch), the greedy action in representation space, the L2 critic rewritten as an inner product,
an exact L2 embedding `(phi, psi, b)` of a given logit table in a small dimension (`l2_embedding`), and waypoints
by interpolating between two goal representations.""",
    ),
    Question(
        "q6",
        "Beyond one goal",
        "rewards",
        15,
        "Q functions for reward-labelled states, goal sets, good and bad outcomes",
        ("goal_set_rewards", "outcome_rewards", "q_from_samples", "q_standard_error", "self_normalised_standard_error"),
        understanding=("self_normalised_standard_error",),
        minutes=50,
        theory="[5](05_rewards.md)",
        handout="""\
**Q6 (Eq. 13-16).** ([exercise](../lecture_notes/exercises.md#q6-beyond-one-goal-15-points)) Rewards for goal
sets and for good (`+1`) and bad (`-1`) outcomes, Q-values from reward-labelled states with the exponentiated
logit, the exact standard error of that estimate, and the standard error of its self-normalised version
(`self_normalised_standard_error`).""",
    ),
    Question(
        "q7",
        "Temporal-difference contrastive learning",
        "td",
        15,
        "the TD loss, the target policy's next action, the successor representation by TD",
        ("next_actions", "td_loss", "sr_td_update", "critical_noise_std"),
        understanding=("critical_noise_std",),
        extra_credit=True,
        minutes=75,
        theory="[6](06_td.md)",
        handout="""\
**Q7 (optional, extra credit; notes Sec. 6).** The TD loss of a contrastive critic, the target policy's next
action, the successor representation by TD, and the noise level at which the greedy bootstrap over tied actions
stops contracting (`critical_noise_std`).""",
    ),
    Question(
        "q8",
        "Unseen goals",
        "generalisation",
        10,
        "positives that avoid held-out goals, the optimum a critic extends to them, a map on which coordinates mislead",
        ("sample_pairs_avoiding", "held_out_log_ratio", "misleading_map"),
        understanding=("misleading_map",),
        allowed_helpers={
            "sample_pairs_avoiding": (
                "crl_autograder.given_q1.sample_positive_pairs",
                "crl_autograder.given_q1.sample_future_offsets",
            )
        },
        given_siblings={"sampling": "crl_autograder.given_q1"},
        extra_credit=True,
        minutes=60,
        theory="[7](07_observations.md)",
        handout="""\
**Q8 (optional, extra credit; notes Sec. 7).** ([exercise](../lecture_notes/exercises.md#q8-unseen-goals-10-points-extra-credit))
Positive pairs whose future is never one of a set of held-out goals (`sample_pairs_avoiding`, which
`crl-compare --held-out-goals K` trains with), the Bayes-optimal logit of a critic trained on such pairs and its
extension to the held-out goals (`held_out_log_ratio`), and a construction: a small map on which the geometry of
the coordinates misleads an L2 critic (`misleading_map`; the test states the criterion).""",  # noqa: E501
    ),
)

#: ``{"q1": Question, ...}`` in handout order.
BY_ID: dict[str, Question] = {q.id: q for q in QUESTIONS}
#: The course total (extra credit excluded): the handout says 100.
COURSE_POINTS: int = sum(q.points for q in QUESTIONS if not q.extra_credit)


def question(qid: str) -> Question:
    """The question with id ``qid``; a ``KeyError`` naming the known ids otherwise."""
    try:
        return BY_ID[qid]
    except KeyError:
        raise KeyError(f"unknown question {qid!r}; the registry has {', '.join(BY_ID)}") from None


def module_files() -> set[str]:
    """The student files a submission may hold (``{"sampling.py", ...}``)."""
    return {q.filename for q in QUESTIONS}
