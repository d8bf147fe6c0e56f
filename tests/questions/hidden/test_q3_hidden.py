"""Q3 hidden tests: training is deterministic in its seed; InfoNCE's constant and the log ratio behind negatives from
q are recovered without overflow and with -inf entries; pairwise takes B' != B goals and forward costs O(B)."""

from __future__ import annotations

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb

pytestmark = [pytest.mark.question("q3"), pytest.mark.hidden]


def _visible_q3():
    """The visible Q3 module (its problems and helpers)."""
    return problems.visible_test_module(__file__, "test_q3_critic")


def _log_ratio_cases() -> list[tuple[str, tuple]]:
    """The hidden inputs of ``infonce_log_ratio``, with what the feedback calls them."""
    visible = _visible_q3()
    return [
        (
            "3x3 open grid (gamma=0.7, random p_sa), q random, row constants c ~ N(0, 400^2) (exp overflows)",
            visible.log_ratio_case(400.0, seed=77),
        ),
        (
            "a random 8-state MDP (gamma=0.7, random p_sa) where state 1 is absorbing (-inf logits where M = 0) and "
            "no action leads into state 0 (m[0] = 0 < q[0]; its logits are +inf, 1e3 or -5), q random, c ~ N(0, 4)",
            visible.log_ratio_case(2.0, seed=78, sparse=True),
        ),
    ]


#: The graded inputs of Q3's understanding part (positional arguments), visible tests' and hidden tests' alike: the
#: leak test computes the reference answers from them and looks for those in every shipped text.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {
    "infonce_log_ratio": [
        args
        for args, _ in [
            _visible_q3().log_ratio_case(2.0, seed=74, uniform_q=True),
            _visible_q3().log_ratio_case(2.0, seed=75),
            *(case for _, case in _log_ratio_cases()),
        ]
    ]
}


@pytest.mark.points(1)
@pytest.mark.trains
def test_q3_training_is_deterministic(student):
    """train_critic with the same dataset and seed twice gives the same logit table."""
    train = _visible_q3().train

    shown, first, _, _, _ = train(student, "inner_product", seed=3, n_steps=60)
    _, second, _, _, _ = train(student, "inner_product", seed=3, n_steps=60)
    if not np.allclose(first, second, atol=1e-6, rtol=0):
        k = np.unravel_index(np.argmax(np.abs(first - second)), first.shape)
        raise fb.fail(
            f"{shown} run twice",
            expected="the same logit table (seeded initial weights and batches)",
            got=f"tables differing by up to {np.abs(first - second).max():.3g} (at {tuple(int(i) for i in k)})",
            hint="seed torch (torch.manual_seed(seed)) and numpy (np.random.default_rng(seed)) from `seed`",
        )


@pytest.mark.points(1)
def test_q3_infonce_offset_large_constants(student):
    """infonce_offset stays exact for offsets of several hundred (no overflow of exp)."""
    table, m, c = _visible_q3().offset_case(400.0, seed=72)
    shown = "infonce_offset(log R + c, m) with c ~ N(0, 400^2) (offsets of several hundred)"
    hint = "exp overflows above about 709 (and underflows below -745): subtract the row maximum first (logsumexp)"
    got = student.call("infonce_offset", table, m, shown=shown)
    got = fb.array(got, checked=shown, name="c", shape=c.shape, hint=hint)
    fb.close(got, c, checked=shown, name="c", labels=("s", "a"), atol=1e-7, rtol=1e-9, hint=hint)


@pytest.mark.points(1)
def test_q3_infonce_log_ratio_overflow_and_infinite_logits(student):
    """infonce_log_ratio stays exact for row constants of several hundred, -inf logits and goals with m = 0."""
    for where, case in _log_ratio_cases():
        _visible_q3().check_log_ratio(student, case, where)


@pytest.mark.points(1)
def test_q3_critic_takes_other_goals_and_forward_is_linear(student):
    """pairwise of B pairs against B' != B goals is (B, B') and matches forward; forward on 30 000 aligned triples
    needs no (B, B) matrix (O(B) work, the contract)."""
    rng = np.random.default_rng(48)
    pairs = {"states": rng.integers(7, size=5), "actions": rng.integers(3, size=5)}
    goals = rng.integers(7, size=3)
    long_size = 30_000  # a (B, B) float32 matrix of this size takes 3.6 GB, above the worker's memory limit
    for parametrisation in ("inner_product", "l2", "mlp"):
        shown = f"Critic(7, 3, parametrisation={parametrisation!r}, repr_dim=8, hidden=16)"
        out = student.probe(
            "critic_batches",
            shown=shown,
            parametrisation=parametrisation,
            seed=1,
            pairs=pairs,
            goals=goals,
            long_size=long_size,
        )
        inputs = f"states={pairs['states'].tolist()}, actions={pairs['actions'].tolist()}, goals={goals.tolist()}"
        values = {}
        for key, what, shape in (
            ("pairwise", "pairwise(states, actions, goals) with 5 pairs and 3 goals", (5, 3)),
            ("forward", "forward on each of the 5 x 3 (pair, goal) combinations", (15,)),
            ("long", f"forward on {long_size} aligned triples", (long_size,)),
        ):
            piece = out.get(key, {})
            if not piece.get("ok"):
                err = piece.get("error", {})
                hint = (
                    "forward scores aligned triples in O(B) work: pair phi_b with psi_b directly, never through the "
                    "(B, B) matrix of pairwise"
                    if key == "long"
                    else "pairwise pairs every (s_i, a_i) with every goal g_j, and the numbers of pairs and goals "
                    "may differ"
                )
                raise fb.fail(
                    f"{shown}.{what}",
                    inputs=inputs,
                    got=f"{err.get('type')}: {err.get('message')}\n{err.get('traceback', '')}",
                    hint=hint,
                )
            values[key] = fb.array(
                piece["value"], checked=f"{shown}.{what}", name=key, shape=shape, allow_torch=True, inputs=inputs
            )
        fb.close(
            values["pairwise"],
            values["forward"].reshape(5, 3),
            checked=f"{shown}: pairwise[i, j] equals critic(s_i, a_i, g_j) with 5 pairs and 3 goals",
            name="pairwise",
            labels=("i", "j"),
            atol=1e-5,
            rtol=1e-4,
            inputs=inputs,
            hint="pairwise is (B, B') for B pairs and B' goals: do not assume as many goals as pairs",
        )


#: How a correct submission's chance failures are bounded (``problems.FalseNegativeDesign``; read by
#: ``benchmarks/false_negative_design.py``, not by grading).
FALSE_NEGATIVE_DESIGNS = [
    problems.exact_design(
        "test_q3_critic_takes_other_goals_and_forward_is_linear", "identities of a seeded critic's logits"
    ),
]
