"""Q4 (18 points): greedy policy extraction (argmax, ties to the lowest action) and goal-reaching rollouts.

Truths: argmax computed here on fixed tables with planted ties; for rollouts, the exact probability of reaching
the goal within the horizon (goal made absorbing, computed here by dynamic programming) with a 5-standard-error
Monte Carlo tolerance, and on a deterministic grid with the optimal policy of ``gridworlds.exact`` (where one step
too many or too few changes the answer); for the hidden test, ``gridworlds.exact.optimal_goal_values``.
"""

from __future__ import annotations

import numpy as np
import problems
import pytest

from crl_autograder import feedback as fb
from crl_autograder.sandbox import rng
from gridworlds import exact

pytestmark = pytest.mark.question("q4")
Z = 6.0  # standard errors allowed in Monte Carlo checks (tests/GRADER_NOTES.md: the false-negative design)


def _greedy(student, values: np.ndarray, shown: str, **kw) -> np.ndarray:
    S, A, G = values.shape
    out = student.call("greedy_policy", values, shown=shown, **kw)
    hint = "one action per (s, g): maximise over axis 1 (actions) of the (S, A, G) table"
    return fb.array(out, checked=shown, name="actions", shape=(S, G), kind="i", hint=hint)


@pytest.mark.points(2)
def test_q4_greedy_policy_is_argmax_over_actions(student):
    """greedy_policy(values) [s, g] = argmax_a values[s, a, g] on a random (S, A, G) table."""
    values = np.random.default_rng(51).normal(size=(6, 4, 6))
    shown = "greedy_policy(values) for values ~ N(0, 1) of shape (S=6, A=4, G=6) (seed 51)"
    got = _greedy(student, values, shown)
    fb.equal(
        got,
        values.argmax(axis=1),
        checked=shown,
        name="actions",
        labels=("s", "g"),
        hint="maximise over axis 1 (actions), not over goals; argmax, not argmin",
    )


@pytest.mark.points(1)
def test_q4_greedy_policy_ties_go_to_lowest_action(student):
    """Exact ties go to the lowest action index."""
    values = np.random.default_rng(52).integers(0, 3, size=(5, 5, 5)).astype(float)
    shown = "greedy_policy(values) for integer-valued values in {0, 1, 2} (many exact ties), shape (5, 5, 5)"
    got = _greedy(student, values, shown)
    fb.equal(
        got,
        values.argmax(axis=1),
        checked=shown,
        name="actions",
        labels=("s", "g"),
        hint="np.argmax returns the first maximum; ties must go to the lowest action index (CONVENTIONS.md)",
    )


@pytest.mark.points(1)
def test_q4_greedy_policy_tie_tolerance(student):
    """With tie_tolerance, actions within the tolerance of the best count as tied (lowest index wins)."""
    values = np.zeros((2, 3, 2))
    values[0, :, 0] = [1.0, 1.0 + 1e-12, 0.5]
    values[0, :, 1] = [0.2, 0.9, 0.9 + 1e-3]
    values[1, :, 0] = [0.0, 0.0, 0.0]
    values[1, :, 1] = [-1.0, -1.0 - 1e-12, -1.0 + 1e-12]
    want = np.array([[0, 2], [0, 0]])
    shown = "greedy_policy(values, tie_tolerance=1e-9) with near-ties of 1e-12"
    got = _greedy(student, values, shown, tie_tolerance=1e-9)
    fb.equal(
        got,
        want,
        checked=shown,
        name="actions",
        labels=("s", "g"),
        inputs="values[0, :, 0] = [1, 1 + 1e-12, 0.5], values[0, :, 1] = [0.2, 0.9, 0.901], "
        "values[1, :, 1] = [-1, -1 - 1e-12, -1 + 1e-12]",
        hint="an action is tied when its value is >= max - tie_tolerance; take the first tied action",
    )


@pytest.mark.points(1)
def test_q4_greedy_policy_infinite_values(student):
    """+-inf entries are values like any other: +inf is the best, a column of -inf is a tie of all actions."""
    values = np.zeros((2, 4, 3))
    values[0, :, 0] = [0.5, -np.inf, np.inf, 2.0]  # +inf is the best
    values[0, :, 1] = [-np.inf, -np.inf, -np.inf, -np.inf]  # all tied: the lowest index
    values[0, :, 2] = [-np.inf, 1.0, np.inf, np.inf]  # two +inf: the first
    values[1, :, 0] = [-np.inf, -3.0, -np.inf, -2.0]
    values[1, :, 1] = [np.inf, 0.0, 0.0, 0.0]
    values[1, :, 2] = [-np.inf, -np.inf, 7.0, -np.inf]
    want = np.array([[2, 0, 2], [3, 0, 2]])
    shown = "greedy_policy(values, tie_tolerance=1e-9) for a (2, 4, 3) table with +-inf entries (log ratios of M = 0)"
    got = _greedy(student, values, shown, tie_tolerance=1e-9)
    fb.equal(
        got,
        want,
        checked=shown,
        name="actions",
        labels=("s", "g"),
        inputs="values[0, :, 0] = [0.5, -inf, inf, 2], values[0, :, 1] = [-inf] * 4, values[0, :, 2] = "
        "[-inf, 1, inf, inf], values[1, :, 0] = [-inf, -3, -inf, -2], values[1, :, 1] = [inf, 0, 0, 0], "
        "values[1, :, 2] = [-inf, -inf, 7, -inf]",
        hint="+-inf entries must work: a difference such as inf - inf is nan and compares False; compare each value "
        "with (best - tie_tolerance) instead of subtracting the best",
    )


def reach_probability(P: np.ndarray, actions: np.ndarray, horizon: int) -> np.ndarray:
    """Pr(s_t = g for some 1 <= t <= horizon | s_0 = s), by backward induction per goal (grader-side truth)."""
    S = P.shape[0]
    out = np.zeros((S, S))
    for g in range(S):
        T = P[np.arange(S), actions[:, g]]  # (S, S)
        h = np.zeros(S)
        for _ in range(horizon):
            h = T[:, g] + T @ np.where(np.arange(S) == g, 0.0, h)
        out[:, g] = h
    return out


def _check_rollouts(student, slip: float, horizon: int, reps: int, seed: int, optimal: bool = False) -> None:
    env, P = problems.grid("open", 3, slip)
    S = P.shape[0]
    if optimal:
        actions = exact.optimal_goal_policy(P, 0.9)
    else:
        actions = np.random.default_rng(seed).integers(0, 5, size=(S, S))
    starts, goals = np.meshgrid(np.arange(S), np.arange(S), indexing="ij")
    starts, goals = np.repeat(starts.ravel(), reps), np.repeat(goals.ravel(), reps)
    shown = (
        f"rollout_goal_reaching(P, actions, starts, goals, horizon={horizon}, rng=np.random.default_rng({seed + 1}))"
    )
    table = "the optimal goal-reaching policy" if optimal else f"a random action table (seed {seed})"
    inputs = f"3x3 open grid with slip {slip}, {table}, {reps} rollouts per (start, goal)"
    out = student.call("rollout_goal_reaching", P, actions, starts, goals, horizon, rng(seed + 1), shown=shown)
    out = fb.array(out, checked=shown, name="reached", shape=starts.shape, kind="b", inputs=inputs)
    rate = out.reshape(S, S, reps).mean(-1)
    want = reach_probability(P, actions, horizon)
    tol = Z * np.sqrt(want * (1 - want) / reps) + 1.0 / reps
    if np.any(np.abs(rate - want) > tol):
        fb.close(
            rate,
            want,
            checked=shown,
            name="success rate",
            labels=("start", "goal"),
            atol=0,
            rtol=0,
            inputs=inputs,
            expected_from=f"exact reaching probability, {Z:g} standard errors allowed",
            hint="success means s_t = g for some 1 <= t <= horizon (exactly horizon steps): starting on the goal "
            "does not count, and each step uses actions[s, g] of the current state",
        )


@pytest.mark.points(2)
def test_q4_rollouts_reach_goals_at_the_exact_rate(student):
    """rollout_goal_reaching succeeds as often as the exact reaching probability (including start = goal pairs),
    with slippery moves, and exactly as often as reachability says without them."""
    _check_rollouts(student, slip=0.3, horizon=4, reps=400, seed=53)
    _check_rollouts(student, slip=0.0, horizon=2, reps=5, seed=55, optimal=True)


@pytest.mark.points(1)
def test_q4_rollouts_are_deterministic_in_rng(student):
    """The same generator seed gives the same outcomes; another seed gives other outcomes (no hidden randomness)."""
    _, P = problems.grid("open", 3, 0.3)
    S = P.shape[0]
    actions = np.random.default_rng(57).integers(0, 5, size=(S, S))
    starts, goals = np.meshgrid(np.arange(S), np.arange(S), indexing="ij")
    starts, goals = np.repeat(starts.ravel(), 20), np.repeat(goals.ravel(), 20)
    runs = {}
    for seed in (7, 7, 8):
        shown = f"rollout_goal_reaching(P, actions, starts, goals, horizon=3, rng=np.random.default_rng({seed}))"
        out = student.call("rollout_goal_reaching", P, actions, starts, goals, 3, rng(seed), shown=shown)
        runs.setdefault(seed, []).append(fb.array(out, checked=shown, name="reached", shape=starts.shape, kind="b"))
    inputs = "3x3 open grid with slip 0.3, a random action table (seed 57), 20 rollouts per (start, goal)"
    if not np.array_equal(runs[7][0], runs[7][1]):
        raise fb.fail(
            "rollout_goal_reaching called twice with np.random.default_rng(7)",
            inputs=inputs,
            expected="the same outcomes both times",
            got=f"{int(np.sum(runs[7][0] != runs[7][1]))} of {starts.size} outcomes differ",
            hint="draw every random number from the rng argument (no np.random.* global state, no new generator)",
        )
    if np.array_equal(runs[7][0], runs[8][0]):
        raise fb.fail(
            "rollout_goal_reaching with np.random.default_rng(7) and with np.random.default_rng(8)",
            inputs=inputs,
            expected="different outcomes for different generators (some of the 1620 slippery rollouts differ)",
            got="identical outcomes",
            hint="draw every random number from the rng argument, not from a generator seeded inside the function",
        )


def _ratio_step_problem(seed: int):
    S, A, gamma = 6, 3, 0.8
    P = problems.random_mdp(S, A, seed=seed)
    actions = np.random.default_rng(seed + 1).integers(A, size=(S, S))
    return P, actions, gamma


def _ratio_by_full_occupancy(P: np.ndarray, actions: np.ndarray, gamma: float) -> np.ndarray:
    """``R[s, a, g]`` the long way: the full occupancy of each goal's policy, its g-th column, uniform ``p_sa``; a
    column that is 0 everywhere (no pair reaches g) is 0 by the 0 / 0 rule."""
    S, A, _ = P.shape
    R = np.zeros((S, A, S))
    for g in range(S):
        M = exact.discounted_occupancy(P, np.eye(A)[actions[:, g]], gamma)
        if M[:, :, g].max() > 0:
            R[:, :, g] = M[:, :, g] / M[:, :, g].mean()
    return R


@pytest.mark.points(2)
def test_q4_ratio_step_is_each_goals_occupancy_ratio(student):
    """ratio_step(P, actions, gamma)[s, a, g] = M^{pi_g}[s, a, g] / m^{pi_g}[g] (uniform p_sa), per goal's policy;
    a goal that no state-action pair reaches has m = 0 and a ratio column of 0 (the 0 / 0 rule), not nan."""
    P, actions, gamma = _ratio_step_problem(81)
    unreached = P.copy()
    unreached[:, :, 1] += unreached[:, :, 0]  # nothing leads into state 0 any more
    unreached[:, :, 0] = 0.0
    cases = (
        (P, "a random MDP (S=6, A=3, seed 81)"),
        (unreached, "the same MDP with every transition into state 0 moved to state 1 (goal 0: m = 0)"),
    )
    for P, where in cases:
        want = _ratio_by_full_occupancy(P, actions, gamma)
        shown = f"ratio_step(P, actions, gamma=0.8) on {where} with a random (S, G) action table"
        hint = (
            "column g belongs to the policy actions[:, g] of goal g: its action values for r_g(s, a) = "
            "(1 - gamma) P[s, a, g] (one Bellman step from goal_values), divided by their mean over (s, a); "
            "where that mean is 0 the whole column is 0 and stays 0 (0 / 0 rule of CONVENTIONS.md)"
        )
        got = student.call("ratio_step", P, actions, gamma, shown=shown)
        got = fb.array(got, checked=shown, name="R", shape=want.shape, hint=hint)
        fb.close(
            got,
            want,
            checked=shown,
            name="R",
            labels=("s", "a", "g"),
            atol=1e-9,
            rtol=1e-8,
            expected_from="gridworlds.exact.discounted_occupancy of each goal's policy",
            hint=hint,
        )


def _collect(student, actions: np.ndarray, epsilon: float, seed: int, n: int = 300, length: int = 30):
    env = {"layout": "open", "size": 3, "slip": 0.0}
    sizes = {"n_trajectories": n, "length": length, "epsilon": epsilon, "seed": seed}
    shown = f"collect_with_extracted_policy(env=3x3 open grid, actions, n_trajectories={n}, length={length}, "
    shown += f"epsilon={epsilon}, seed={seed})"
    out = student.probe("collect", shown=shown, env=env, actions=actions, sizes=sizes, timeout=30)
    states = fb.array(out.get("states"), checked=shown, name="dataset.states", shape=(n, length + 1), kind="i")
    acts = fb.array(out.get("actions"), checked=shown, name="dataset.actions", shape=(n, length), kind="i")
    if out.get("goals") is None:
        raise fb.fail(
            shown,
            expected="a dataset whose goals (n,) are the commanded goals",
            got="dataset.goals is None",
            hint="pass the goal-conditioned (S, G, A) table to gridworlds.collect_trajectories: it commands the goals",
        )
    goals = fb.array(out["goals"], checked=shown, name="dataset.goals", shape=(n,), kind="i")
    return shown, states, acts, goals


@pytest.mark.points(1)
def test_q4_collect_follows_the_exploring_policy(student):
    """The collected actions follow (1 - eps) greedy + eps uniform for each trajectory's commanded goal."""
    S, A, eps = 9, 5, 0.3
    actions = np.random.default_rng(91).integers(A, size=(S, S))
    shown, states, acts, goals = _collect(student, actions, eps, seed=3)
    greedy = actions[states[:, :-1], goals[:, None]]  # the greedy action of every step, for its trajectory's goal
    match = acts == greedy
    p, N = 1.0 - eps + eps / A, match.size
    z = (match.mean() - p) / np.sqrt(p * (1 - p) / N)
    goal_counts = np.bincount(goals, minlength=S)
    expected_goals = len(goals) / S
    goal_z = np.abs(goal_counts - expected_goals) / np.sqrt(expected_goals * (1 - 1 / S))
    if abs(z) > Z or goal_z.max() > Z:
        hint = (
            "epsilon-uniform exploration picks any of the A actions (the greedy one included) with probability "
            "epsilon: the greedy action has probability 1 - epsilon + epsilon / A"
            if abs(z) > Z
            else "each trajectory is commanded a goal uniformly at random (gridworlds.collect_trajectories with an "
            "(S, G, A) table does it)"
        )
        raise fb.fail(
            shown,
            expected=f"a fraction {p:.4f} of greedy actions (+- {Z} standard errors) and uniform commanded goals",
            got=f"fraction {match.mean():.4f} (z = {z:+.1f}); goal counts {goal_counts.tolist()}",
            hint=hint,
        )
    _, again_states, again_acts, _ = _collect(student, actions, eps, seed=3)
    if not (np.array_equal(again_states, states) and np.array_equal(again_acts, acts)):
        raise fb.fail(
            shown + " called twice",
            expected="the same dataset for the same seed",
            got="different data",
            hint="pass seed on to gridworlds.collect_trajectories",
        )
    other_shown, other_states, other_acts, _ = _collect(student, actions, eps, seed=4)
    if np.array_equal(other_states, states) and np.array_equal(other_acts, acts):
        raise fb.fail(
            f"{shown} and {other_shown}",
            expected="different datasets for different seeds",
            got="the same data for seed 3 and seed 4",
            hint="pass the seed argument on to gridworlds.collect_trajectories (another seed, another dataset)",
        )


def _shortest_paths(P: np.ndarray) -> np.ndarray:
    """Breadth-first distances (number of moves) of a deterministic gridworld; inf where unreachable."""
    S = P.shape[0]
    step = P.max(axis=1) > 0  # (S, S): x reachable from s in one move
    dist = np.full((S, S), np.inf)
    dist[np.arange(S), np.arange(S)] = 0
    frontier = np.eye(S, dtype=bool)
    for k in range(1, S):
        frontier = (frontier.astype(float) @ step.astype(float) > 0) & np.isinf(dist)
        dist[frontier] = k
    return dist


#: Two rooms with no door between them (slip 0): goals in the other room cannot be reached, distance inf.
TWO_ROOMS = ["#######", "#..#..#", "#..#.##", "#######"]


@pytest.mark.points(1)
def test_q4_deterministic_goal_values_match_exact(student):
    """deterministic_goal_values(distances, gamma) equals gridworlds.exact.optimal_goal_values on the slip-free maze
    and on two rooms without a door (unreachable goals: distance inf, value 0)."""
    import gridworlds

    cases = (
        ("the maze (slip 0)", problems.grid("maze", None, 0.0)[1], 0.9),
        ("two rooms without a door (slip 0): the goals in the other room are unreachable, distance inf", None, 0.8),
    )
    for where, P, gamma in cases:
        if P is None:
            P = np.asarray(gridworlds.make(TWO_ROOMS, slip=0.0).unwrapped.P, dtype=np.float64)
        dist = _shortest_paths(P)
        shown = f"deterministic_goal_values(shortest-path distances of {where}, gamma={gamma})"
        got = fb.array(
            student.call("deterministic_goal_values", dist, gamma, shown=shown),
            checked=shown,
            name="V",
            shape=dist.shape,
        )
        fb.close(
            got,
            exact.optimal_goal_values(P, gamma),
            checked=shown,
            name="V",
            labels=("s", "g"),
            atol=1e-8,
            rtol=1e-8,
            expected_from="gridworlds.exact.optimal_goal_values",
            hint="the occupancy counts next states from t = 1: the goal is first reached after d moves and then kept "
            "by staying; check s = g (d = 0), neighbours (d = 1) and unreachable goals (d = inf) separately",
        )


#: The construction's thresholds (its contract): the first step must miss the optimum by more than GAP somewhere,
#: the second must reach it everywhere within OPTIMAL.
GAP, OPTIMAL = 0.2, 1e-9


def improvement_steps(P: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """``(pi_1, pi_2)``: greedy on the uniform policy's occupancy, then greedy on each goal's own occupancy column
    (``gridworlds.exact``'s tie rule), both ``(S, G)``."""
    S, A, _ = P.shape
    first = exact.greedy_actions(exact.discounted_occupancy(P, np.full((S, A), 1.0 / A), gamma))
    # Q[s, a, g] = M^(pi_1, g)[s, a, g]: one Bellman step of goal g's reward from the values of goal g's policy
    Q = (1.0 - gamma) * P + gamma * np.einsum("sax,xg->sag", P, exact.goal_values(P, first, gamma))
    return first, exact.greedy_actions(Q)


def _check_construction(value, shown: str) -> tuple[np.ndarray, float]:
    """The returned ``(P, gamma)`` as arrays, or the failure naming what is malformed."""
    if isinstance(value, dict) or not isinstance(value, (tuple, list)) or len(value) != 2:
        raise fb.fail(shown, expected="a pair (P, gamma)", got=fb.type_name(value))
    P = fb.array(value[0], checked=shown, name="P")
    if P.ndim != 3 or P.shape[0] != P.shape[2] or not 2 <= P.shape[0] <= 10 or P.shape[1] < 2:
        raise fb.fail(shown, expected="P of shape (S, A, S) with 2 <= S <= 10 and A >= 2", got=f"shape {P.shape}")
    gamma = value[1]
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0.0 < gamma < 1.0:
        raise fb.fail(shown, expected="gamma, a float in (0, 1)", got=fb.type_name(gamma))
    sums = P.sum(axis=2)
    if P.min() < 0 or np.abs(sums - 1.0).max() > 1e-9:
        s, a = np.unravel_index(np.argmax(np.abs(sums - 1.0) + (P.min(axis=2) < 0)), sums.shape)
        raise fb.fail(
            shown,
            expected="every row P[s, a] non-negative and summing to 1 (to 1e-9)",
            got=f"P[{s}, {a}] = {fb.preview(P[s, a], 10)}, sum {sums[s, a]:.6g}",
            hint="each P[s, a] is the distribution of the next state: its entries must sum to 1",
        )
    return P, float(gamma)


@pytest.mark.points(3)
def test_q4_two_step_mdp_needs_exactly_two_improvement_steps(student):
    """two_step_mdp() returns an MDP on which the first greedy step from the uniform policy is not optimal and the
    second is, checked exactly with gridworlds.exact (values of both policies against optimal_goal_values)."""
    shown = "two_step_mdp()"
    P, gamma = _check_construction(student.call("two_step_mdp", shown=shown), shown)
    inputs = f"your MDP: S={P.shape[0]}, A={P.shape[1]}, gamma={gamma:g}"
    first, second = improvement_steps(P, gamma)
    optimum = exact.optimal_goal_values(P, gamma)
    gap_first = optimum - exact.goal_values(P, first, gamma)
    gap_second = optimum - exact.goal_values(P, second, gamma)
    if gap_first.max() <= GAP:
        raise fb.fail(
            f"{shown}: the first improvement step (greedy on the uniform policy's occupancy, goal by goal)",
            inputs=inputs,
            expected=f"a policy pi_1 that misses the optimal value by more than {GAP:g} at some (s, g)",
            got=f"pi_1 misses the optimum by at most {gap_first.max():.3g}"
            + (": it is already optimal, one step suffices on this MDP" if gap_first.max() <= OPTIMAL else ""),
            hint="the first step judges every action by what the uniform policy does afterwards; build a state where "
            "the action that is best under good play looks worse than another under uniform play",
        )
    if gap_second.max() > OPTIMAL:
        s, g = np.unravel_index(np.argmax(gap_second), gap_second.shape)
        raise fb.fail(
            f"{shown}: the second improvement step (greedy on M^(pi_1, g)[s, a, g], goal by goal)",
            inputs=inputs,
            expected=f"an optimal pi_2: V^(pi_2) >= V* - {OPTIMAL:g} everywhere",
            got=f"pi_2 is not optimal after two steps: at s={s}, g={g} V^(pi_2) = "
            f"{optimum[s, g] - gap_second[s, g]:.6g} but V* = {optimum[s, g]:.6g} (pi_1 missed it by "
            f"{gap_first[s, g]:.3g} there)",
            hint="after the first step, the states next to the goal already act well; the second step can only fix "
            "the states whose improvement depends on those. A mistake that needs one more level of look-ahead "
            "takes a third step",
        )


# -- false-negative designs (read by benchmarks/false_negative_design.py, not by grading) -----------------------------
def _design_rollouts() -> tuple[str, str, float]:
    reps, horizon = 400, 4
    _, P = problems.grid("open", 3, 0.3)
    S = P.shape[0]
    actions = np.random.default_rng(53).integers(0, 5, size=(S, S))
    want = reach_probability(P, actions, horizon)
    rate = problems.binomial_outside(reps, want, Z * np.sqrt(want * (1 - want) / reps) + 1.0 / reps).sum()
    return (
        f"the success count of each (start, goal): Binomial({reps}, exact reach probability), {want.size} cells "
        "(the slip-free part is exact)",
        f"{Z:g} standard errors + 1/reps per cell",
        float(rate),
    )


def _design_collect() -> tuple[str, str, float]:
    n, length, eps, S, A = 300, 30, 0.3, 9, 5
    p = 1 - eps + eps / A
    goals = S * problems.z_outside(n, 1 / S, Z)
    return (
        f"greedy actions among {n * length} steps: Binomial({n * length}, {p:.2f}); commanded goals: "
        f"Binomial({n}, 1/{S}) per goal",
        f"|z| <= {Z:g} for the fraction and each of the 9 goal counts",
        float(problems.z_outside(n * length, p, Z) + goals),
    )


FALSE_NEGATIVE_DESIGNS = [
    problems.FalseNegativeDesign("test_q4_rollouts_reach_goals_at_the_exact_rate", _design_rollouts),
    problems.collision_design(
        "test_q4_rollouts_are_deterministic_in_rng", "same seed same outcomes, another seed others"
    ),
    problems.FalseNegativeDesign("test_q4_collect_follows_the_exploring_policy", _design_collect),
]


# ==================== BEGIN HIDDEN TESTS ====================
# Q4 hidden tests: policy iteration with the student's greedy extraction reaches the optimal goal values.
#: The graded inputs of Q4's understanding part (positional arguments): a construction takes none; the visible test
#: ``test_q4_two_step_mdp_needs_exactly_two_improvement_steps`` checks what it returns exactly.

UNDERSTANDING_CASES: dict[str, list[tuple]] = {"two_step_mdp": []}


@pytest.mark.points(1)
def test_q4_ratio_iteration_reaches_optimal_values(student):
    """exact_ratio_iteration (given) with your ratio_step and greedy_policy ends at the optimal goal values."""
    env, P = problems.grid("maze", None, 0.1)
    gamma = 0.9
    shown = "exact_ratio_iteration(P, gamma=0.9) (the given loop with your ratio_step and greedy_policy) on the maze"
    shown += " layout with slip 0.1"
    out = student.probe(
        "given",
        shown=shown,
        timeout=30,
        target="loops.exact_ratio_iteration",
        module_arg="module",
        args=[P, gamma],
    )
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise fb.fail(shown, expected="(actions, history)", got=fb.type_name(out))
    S = P.shape[0]
    actions = fb.array(out[0], checked=shown, name="actions", shape=(S, S), kind="i")
    if actions.min() < 0 or actions.max() >= P.shape[1]:
        raise fb.fail(shown, expected="actions in [0, 5)", got=f"values in [{actions.min()}, {actions.max()}]")
    V = exact.goal_values(P, actions, gamma)
    V_star = exact.optimal_goal_values(P, gamma)
    fb.close(
        V,
        V_star,
        checked=f"goal values of the policy from {shown}",
        name="V",
        labels=("s", "g"),
        atol=1e-6,
        rtol=1e-6,
        expected_from="gridworlds.exact.optimal_goal_values",
        hint="ratio_step must give each goal's own occupancy ratio and greedy_policy its argmax over actions (axis 1)",
    )


@pytest.mark.points(1)
def test_q4_collect_without_exploration_is_greedy(student):
    """With epsilon = 0 every collected action is the greedy action of the trajectory's commanded goal."""
    import importlib.util
    import os
    import sys

    import numpy as np

    if "test_q4_policy" not in sys.modules:  # the visible module's helper, also when only hidden tests run
        path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "test_q4_policy.py")
        spec = importlib.util.spec_from_file_location("test_q4_policy", path)
        sys.modules["test_q4_policy"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules["test_q4_policy"])
    _collect = sys.modules["test_q4_policy"]._collect
    actions = np.random.default_rng(92).integers(5, size=(9, 9))
    shown, states, acts, goals = _collect(student, actions, 0.0, seed=4, n=50, length=20)
    wrong = acts != actions[states[:, :-1], goals[:, None]]
    if wrong.any():
        i, t = np.argwhere(wrong)[0]
        raise fb.fail(
            shown,
            expected="only greedy actions when epsilon = 0",
            got=f"{int(wrong.sum())} other actions, e.g. trajectory {i}, step {t}: action {acts[i, t]} in state "
            f"{states[i, t]} with goal {goals[i]} (greedy: {actions[states[i, t], goals[i]]})",
            hint="the policy table is (S, G, A) indexed [s, g, a]: the commanded goal selects the column",
        )


@pytest.mark.points(1)
def test_q4_rollouts_advance_together(student):
    """All rollouts advance together: the sampling calls grow with the horizon, not with the number of rollouts."""
    import numpy as np

    _, P = problems.grid("open", 3, 0.3)
    S, N, horizon = P.shape[0], 3000, 4
    actions = np.random.default_rng(58).integers(0, 5, size=(S, S))
    rows = np.random.default_rng(59)
    starts, goals = rows.integers(S, size=N), rows.integers(S, size=N)
    shown = f"rollout_goal_reaching(P, actions, starts, goals, horizon={horizon}, rng) with N={N} rollouts"
    out = student.probe(
        "rollout_draws", shown=shown, P=P, actions=actions, starts=starts, goals=goals, horizon=horizon, seed=60
    )
    fb.array(out["reached"], checked=shown, name="reached", shape=(N,), kind="b")
    allowed = 4 * horizon + 4
    if out["draw_calls"] > allowed:
        raise fb.fail(
            shown,
            inputs="3x3 open grid with slip 0.3, a random action table (seed 58); rng counts its sampling calls",
            expected=f"at most {allowed} calls to rng's sampling methods (a few per time step: all rollouts advance "
            "together, a loop over time only)",
            got=f"{out['draw_calls']} calls (about {out['draw_calls'] / N:.1f} per rollout)",
            hint="draw the next states of all N rollouts in one call per step (one uniform each, inverse transform "
            "on the cumulative rows of P), not one rollout at a time",
        )


#: How a correct submission's chance failures are bounded (``problems.FalseNegativeDesign``; read by
#: ``benchmarks/false_negative_design.py``, not by grading).
FALSE_NEGATIVE_DESIGNS += [
    problems.exact_design(
        "test_q4_rollouts_advance_together", "rollouts advance together (a deterministic construction)"
    ),
    problems.exact_design("test_q4_collect_without_exploration_is_greedy", "with epsilon = 0 every action is greedy"),
]
# ==================== END HIDDEN TESTS ======================
