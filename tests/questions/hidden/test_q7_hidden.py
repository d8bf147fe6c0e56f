"""Q7 hidden tests: a goal-conditioned target policy, and the successor representation by TD against the exact M."""

from __future__ import annotations

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb
from gridworlds import exact

pytestmark = [pytest.mark.question("q7"), pytest.mark.hidden]

#: The graded inputs of the understanding part (positional arguments): several tied actions, at discounts the notes
#: print no number for (they may print the single-action closed form and numbers at gamma = 0.9).
UNDERSTANDING_CASES: dict[str, list[tuple]] = {
    "critical_noise_std": [(0.8, 2), (0.8, 5), (0.5, 3), (0.95, 4), (0.97, 10), (0.5, 8)],
}


def _visible_q7():
    """The visible Q7 module (its problems and helpers)."""
    return problems.visible_test_module(__file__, "test_q7_td")


warm_worker = _visible_q7().warm_worker  # the visible module's autouse fixture: td.py imported once, with time


@pytest.mark.points(0.5)
def test_q7_next_actions_goal_conditioned_policy(student):
    """A (S, G, A) policy table: a'_i ~ pi(. | s'_i, g_i) (deterministic rows here, so exactly)."""
    S, A = 3, 4
    choice = np.array([[0, 1, 2], [3, 0, 1], [2, 3, 0]])  # [s', g] -> action
    pi = np.eye(A)[choice]
    s_next = np.array([0, 0, 1, 2, 2, 1])
    g = np.array([1, 2, 0, 0, 1, 2])
    shown = "next_actions(table, next_states, goals, data_actions, target=pi (3, 3, 4) with one-hot rows)"
    got = fb.array(
        student.call(
            "next_actions",
            _visible_q7()._random_table(S, A, 4),
            s_next,
            g,
            np.zeros(6, dtype=np.int64),
            pi,
            {"__rng__": 6},
            shown=shown,
        ),
        checked=shown,
        name="a'",
        shape=(6,),
        kind="i",
    )
    fb.equal(
        got,
        choice[s_next, g],
        checked=shown,
        name="a'",
        labels=("i",),
        hint="a goal-conditioned table is indexed [s'_i, g_i]",
    )


@pytest.mark.points(0.5)
def test_q7_sr_by_td_converges_to_the_exact_occupancy(student):
    """The given SR loop with your sr_td_update on uniform data: close to the exact M of the data policy."""
    V = _visible_q7()
    env, P, pi, d = V.open_problem(2)
    shown = "the given SR loop (scaffolding.td.sr_by_td) with your sr_td_update, 1000 batches of 256, lr 0.5 -> 0"
    try:
        out = student.probe(
            "td_train",
            shown=shown,
            timeout=V.TRAIN_TIMEOUT,
            dataset=V.dataset_arg(d),
            gamma=V.GAMMA,
            kind="sr",
            options={"n_steps": 1000, "batch_size": 256, "lr": 0.5, "seed": 0},
        )
    except fb.Feedback as e:
        raise fb.fail(shown, got=str(e), hint="the loop calls your sr_td_update once per batch") from None
    S, A = env.n_states, env.n_actions
    M_hat = fb.array(out["table"], checked=shown, name="the SR estimate", shape=(S, A, S))
    M = exact.discounted_occupancy(P, pi, V.GAMMA)
    p_sa = V.engine.sa_distribution(d)
    tv = float((p_sa * 0.5 * np.abs(M_hat - M).sum(axis=-1)).sum())
    if tv > 0.06:
        raise fb.fail(
            shown,
            inputs="open 3x3, uniform data (400 x 20), gamma 0.9",
            expected="mean total-variation distance to the exact M (weights p_sa) <= 0.06 (the reference: 0.027)",
            got=f"{tv:.4f}; row sums of your estimate in [{M_hat.sum(-1).min():.4f}, {M_hat.sum(-1).max():.4f}]",
            hint="the TD target of M[s, a] is (1 - gamma) onehot(s') + gamma M[s', a']: rows keep summing to 1",
        )


# -- the understanding part, exactly ----------------------------------------------------------------------------------
def _log_inflation(sigma: float, n_ties: int) -> float:
    """``log E[exp(sigma Y)]`` for ``Y`` the largest of ``n_ties`` standard normals, from the survival function
    (a different route from the reference's density on a grid): ``E[exp(sigma Y)] = int sigma exp(sigma y) P(Y > y)
    dy`` with ``P(Y > y) = 1 - Phi(y)^n_ties``; below 0 it is written as ``1 - int_{-inf}^0 sigma exp(sigma y)
    Phi(y)^n_ties dy`` so that both integrands decay like a Gaussian (adaptive quadrature)."""
    from scipy import integrate, special

    def below(y: float) -> float:
        return float(sigma * np.exp(sigma * y + n_ties * special.log_ndtr(y)))

    def above(y: float) -> float:
        return float(sigma * np.exp(sigma * y) * -np.expm1(n_ties * special.log_ndtr(y)))

    low = integrate.quad(below, -40.0, 0.0, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    high = integrate.quad(above, 0.0, 40.0, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    return float(np.log1p(high - low))


def _first_order(gamma: float, n_ties: int) -> float:
    from scipy import integrate, special

    mean_max = integrate.quad(
        lambda y: y * n_ties * np.exp(-0.5 * y * y + (n_ties - 1) * special.log_ndtr(y)) / np.sqrt(2 * np.pi),
        -40,
        40,
    )[0]
    return (1 - gamma) / (gamma * mean_max)


@pytest.mark.points(1.5)
def test_q7_critical_noise_std_exact_with_ties(student):
    """critical_noise_std(gamma, n_ties) is the exact root of gamma * E[exp(sigma Y)] = 1 (Y the largest of n_ties
    standard normals) to a relative 1e-6, on the graded inputs."""
    from scipy import optimize

    V = _visible_q7()
    for gamma, n_ties in UNDERSTANDING_CASES["critical_noise_std"]:
        got = V._noise_std(student, gamma, n_ties)
        want = optimize.brentq(
            lambda s, n=n_ties, g=gamma: np.log(g) + _log_inflation(s, n), 1e-9, np.sqrt(2 * np.log(1 / gamma))
        )
        if abs(got - want) <= 1e-6 * want:
            continue
        growth = gamma * float(np.exp(_log_inflation(got, n_ties)))
        single = float(np.sqrt(2 * np.log(1 / gamma)))
        if abs(got - single) <= 1e-6 * single:
            hint = (
                "that is the single-action value: with tied actions the greedy target reads the weight at the "
                "largest noisy logit, which inflates the bootstrap more than one noisy action does"
            )
        elif abs(got - _first_order(gamma, n_ties)) <= 1e-3 * got:
            hint = (
                "that is the first-order threshold (1 - gamma) / (gamma E[Y]): the exact root keeps every order "
                "of sigma in E[exp(sigma Y)]"
            )
        else:
            hint = (
                "compute E[exp(sigma Y)] exactly (numerical integration against the law of the largest of n_ties "
                "normals), not by a first-order expansion, a Gaussian approximation of the max or a Monte Carlo mean, "
                "and solve for sigma to full precision"
            )
        raise fb.fail(
            f"critical_noise_std({gamma}, n_ties={n_ties}) against the exact root (relative tolerance 1e-6)",
            expected="gamma * E[exp(sigma Y)] = 1 at the returned sigma",
            got=f"sigma = {got:.8g}, at which gamma * E[exp(sigma Y)] = {growth:.8f} (by quadrature here)",
            hint=hint,
        )


# -- false-negative designs (read by benchmarks/false_negative_design.py, not by grading) -----------------------------
def _criteria_sr(tables: list[np.ndarray]) -> dict[str, tuple[float, float, int]]:
    V = _visible_q7()
    _, P, pi, d = V.open_problem(2)
    M = exact.discounted_occupancy(P, pi, V.GAMMA)
    p_sa = V.engine.sa_distribution(d)
    return {"mean TV to M": (float((p_sa * 0.5 * np.abs(tables[0] - M).sum(axis=-1)).sum()), 0.06, -1)}


FALSE_NEGATIVE_DESIGNS = [
    problems.exact_design(
        "test_q7_next_actions_goal_conditioned_policy", "one-hot policy rows: every draw is determined"
    ),
    problems.FalseNegativeDesign("test_q7_sr_by_td_converges_to_the_exact_occupancy", criteria=_criteria_sr),
]
