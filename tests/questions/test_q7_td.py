"""Q7 (extra credit): temporal-difference contrastive learning, checked against the exact occupancy.

Truths: closed forms of the TD loss and its gradient on hand-made tables; the definition of the SR's TD step; the
sampling law of the next action (Monte Carlo with a 5-standard-error tolerance at a fixed seed); and, for the three
training checks, ``gridworlds.exact`` (the target policy's occupancy, the optimal goal-conditioned ``Q*``, exact reach
probabilities). Training runs the given loops of ``scaffolding.td`` (the grader's copy) on the student's functions,
with free logit tables on maps of 9 states, so each check takes about a second.
"""

from __future__ import annotations

import numpy as np
import problems
import pytest
from scipy.special import expit

import gridworlds
from crl_autograder import feedback as fb
from gridworlds import DOWN, LEFT, RIGHT, STAY, UP, exact
from gridworlds import exact as truth
from gridworlds.metrics import weighted_pearson
from scaffolding import td as engine

pytestmark = pytest.mark.question("q7")

#: Submissions whose td.py worker has been started (see ``warm_worker``).
_WARM: set[int] = set()


@pytest.fixture(autouse=True)
def warm_worker(student):
    """The worker imports td.py, and torch with it, on its first call; on a loaded machine that alone can take more
    than a call's 20 s. Import it once with a long timeout, whichever Q7 test runs first; a failure here is left to
    the test's own call, which reports it."""
    if id(student.submission) not in _WARM:
        _WARM.add(id(student.submission))
        try:
            student.probe("ping", shown="importing td.py", timeout=120)
        except fb.Feedback:
            pass


GAMMA = 0.9
#: Training settings of the checks (a free 9 x 5 x 9 table; a larger rate than the four_rooms default).
FAST = {"n_steps": 1000, "batch_size": 512, "lr": 0.05, "tau": 0.1, "seed": 0}
#: A guard against endless loops, not a speed test: a run takes 1-2 s alone but near a minute on a machine loaded
#: by parallel gradings.
TRAIN_TIMEOUT = 180

# A cross: a horizontal and a vertical corridor that meet at the centre cell (state 4).
CROSS = ("#######", "###.###", "###.###", "#.....#", "###.###", "###.###", "#######")
HORIZONTAL, VERTICAL, CENTRE = (2, 3, 5, 6), (0, 1, 7, 8), 4


def dataset_arg(d: gridworlds.Dataset) -> dict:
    return {"__dataset__": {"states": d.states, "actions": d.actions, "n_states": d.n_states, "n_actions": d.n_actions}}


def train(student, d: gridworlds.Dataset, target, shown: str, **options) -> np.ndarray:
    opts = dict(FAST, target=target, **options)
    try:
        out = student.probe(
            "td_train", shown=shown, timeout=TRAIN_TIMEOUT, dataset=dataset_arg(d), gamma=GAMMA, kind="td", options=opts
        )
    except fb.Feedback as e:
        raise fb.fail(
            shown,
            got=str(e),
            hint="the loop calls your next_actions and td_loss once per step: a Python loop over the batch inside "
            "them, or an error they raise, shows here",
        ) from None
    S, A = d.n_states, d.n_actions
    return fb.array(out["table"], checked=shown, name="the learned logit table", shape=(S, A, S))


def open_problem(seed: int = 0):
    """Uniform data on the open 3 x 3 grid: 400 trajectories of 20 steps."""
    env, P = problems.grid("open", 3)
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    return env, P, pi, gridworlds.collect_trajectories(env, pi, 400, 20, seed)


def directed_policy(S: int, A: int) -> np.ndarray:
    """A fixed target policy far from uniform: mostly right, then down."""
    pi = np.full((S, A), 0.05)
    pi[:, RIGHT] = 0.6
    pi[:, DOWN] = 0.2
    return pi / pi.sum(axis=1, keepdims=True)


def cross_problem(n: int = 200, length: int = 20):
    """Two families of corridor segments: random walks that stay in the horizontal corridor (at the centre only left,
    right or stay) and random walks that stay in the vertical one. No trajectory holds a horizontal cell and a
    vertical one, so every cross-corridor (start, goal) pair is joined only through the centre."""
    env, P = _cross_grid()
    S, A = env.n_states, env.n_actions
    parts = []
    for k, (arm, centre_moves) in enumerate(((HORIZONTAL, (LEFT, RIGHT, STAY)), (VERTICAL, (UP, DOWN, STAY)))):
        pi = np.full((S, A), 1.0 / A)
        pi[CENTRE] = 0.0
        pi[CENTRE, list(centre_moves)] = 1.0 / len(centre_moves)
        starts = np.random.default_rng(10 + k).choice((*arm, CENTRE), size=n)
        parts.append(gridworlds.collect_trajectories(env, pi, n, length, 20 + k, start_states=starts))
    d = gridworlds.Dataset(np.concatenate([p.states for p in parts]), np.concatenate([p.actions for p in parts]), S, A)
    cross = np.zeros((S, S), dtype=bool)
    cross[np.ix_(HORIZONTAL, VERTICAL)] = cross[np.ix_(VERTICAL, HORIZONTAL)] = True
    return env, P, d, cross


def _cross_grid():
    env = gridworlds.make(list(CROSS))
    return env, np.asarray(env.unwrapped.P, dtype=np.float64)


# -- Q7.1 next_actions -----------------------------------------------------------------------------------------------
def _random_table(S: int, A: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(S, A, S))


@pytest.mark.points(1)
def test_q7_next_actions_greedy_with_ties_and_data(student):
    """target="greedy": the largest target logit at (s', g), ties to the lowest index; target="data": the data's."""
    S, A = 4, 3
    table = _random_table(S, A, 1)
    table[2, :, 3] = [0.5, 0.5, 0.1]  # a tie between actions 0 and 1
    table[1, :, 0] = [-1.0, 2.0, 2.0]  # a tie between actions 1 and 2
    s_next, g = np.array([0, 1, 2, 3, 2, 1]), np.array([1, 0, 3, 2, 0, 3])
    data = np.array([2, 0, 2, 1, 1, 0])
    shown = "next_actions(table (4, 3, 4), next_states, goals, data_actions, target='greedy')"
    got = fb.array(
        student.call("next_actions", table, s_next, g, data, "greedy", shown=shown),
        checked=shown,
        name="a'",
        shape=(6,),
        kind="i",
    )
    fb.equal(
        got,
        np.argmax(table[s_next, :, g], axis=1),
        checked=shown,
        name="a'",
        labels=("i",),
        hint="a'_i = argmax over a of target_logits[s'_i, a, g_i]; ties go to the lowest action index",
    )
    shown = "next_actions(table (4, 3, 4), next_states, goals, data_actions, target='data')"
    got = fb.array(
        student.call("next_actions", table, s_next, g, data, "data", shown=shown),
        checked=shown,
        name="a'",
        shape=(6,),
        kind="i",
    )
    fb.equal(got, data, checked=shown, name="a'", labels=("i",), hint="'data' returns data_actions unchanged")


@pytest.mark.points(1)
def test_q7_next_actions_follow_a_fixed_policy(student):
    """A (S, A) policy table: a'_i ~ pi(. | s'_i), whatever the logits and the data say (5 standard errors)."""
    S, A, B = 3, 4, 30000
    pi = np.array([[0.7, 0.1, 0.1, 0.1], [0.0, 0.0, 0.5, 0.5], [0.25, 0.25, 0.25, 0.25]])
    table = _random_table(S, A, 3)
    s_next = np.repeat(np.arange(S), B // S)
    g = np.zeros(B, dtype=np.int64)
    data = np.zeros(B, dtype=np.int64)
    shown = f"next_actions(table, next_states (B={B}, each state 1/3), goals, data_actions=0, target=pi (3, 4))"
    got = fb.array(
        student.call("next_actions", table, s_next, g, data, pi, {"__rng__": 5}, shown=shown),
        checked=shown,
        name="a'",
        shape=(B,),
        kind="i",
    )
    freq = np.stack([np.bincount(got[s_next == s], minlength=A)[:A] / (B // S) for s in range(S)])
    se = np.sqrt(pi * (1 - pi) / (B // S)) + 1e-12
    if np.any(np.abs(freq - pi) > 5 * se + 1e-9):
        fb.close(
            freq,
            pi,
            checked=shown + ": frequency of each action at each next state",
            name="freq",
            labels=("s'", "a'"),
            atol=0,
            rtol=0,
            hint="draw a'_i from the row pi[s'_i] (not pi[s_i], not the data)"
            + (
                ", with one uniform draw per transition (independently for each i, not one draw for the batch)"
                if np.any(freq.max(axis=1) == 1.0)
                else ""
            ),
        )


@pytest.mark.points(0.5)
def test_q7_next_actions_greedy_needs_an_exact_tie(student):
    """target="greedy" breaks only exact ties: a logit larger by 1e-12 (or 1e-9) wins over a lower index."""
    S, A = 3, 4
    table = _random_table(S, A, 2)
    table[0, :, 1] = [0.3, 0.3 + 1e-12, 0.3, -1.0]  # action 1 is larger by 1e-12: no tie
    table[1, :, 2] = [2.0, 2.0 + 1e-9, 1.0, 2.0 + 1e-9]  # actions 1 and 3 tie exactly; action 0 is 1e-9 below
    table[2, :, 0] = [-5.0, -5.0, -5.0, -5.0]  # an exact four-way tie
    s_next, g = np.array([0, 1, 2]), np.array([1, 2, 0])
    shown = "next_actions(table (3, 4, 3), next_states=[0, 1, 2], goals=[1, 2, 0], target='greedy') with near-ties"
    got = fb.array(
        student.call("next_actions", table, s_next, g, np.zeros(3, dtype=np.int64), "greedy", shown=shown),
        checked=shown,
        name="a'",
        shape=(3,),
        kind="i",
    )
    fb.equal(
        got,
        np.array([1, 1, 0]),
        checked=shown,
        name="a'",
        labels=("i",),
        inputs="rows [0.3, 0.3 + 1e-12, 0.3, -1], [2, 2 + 1e-9, 1, 2 + 1e-9], [-5, -5, -5, -5]",
        hint="only an exact tie goes to the lowest index: no tolerance (np.isclose, a rounding) in the greedy target",
    )


@pytest.mark.points(0.5)
def test_q7_next_actions_follow_a_goal_conditioned_policy(student):
    """A (S, G, A) policy table: a'_i ~ pi(. | s'_i, g_i), the goal's row at the next state (5 standard errors)."""
    S, A, n = 2, 3, 15000
    pi = np.array([[[0.6, 0.3, 0.1], [0.1, 0.1, 0.8]], [[0.2, 0.2, 0.6], [0.5, 0.5, 0.0]]])  # [s', g, a]
    pairs = [(0, 0), (0, 1), (1, 0), (1, 1)]
    s_next = np.repeat([p[0] for p in pairs], n)
    g = np.repeat([p[1] for p in pairs], n)
    table = np.random.default_rng(7).normal(size=(S, A, S))
    shown = (
        f"next_actions(table, next_states, goals ({n} transitions per (s', g)), data_actions=0, target=pi (2, 2, 3))"
    )
    got = fb.array(
        student.call(
            "next_actions", table, s_next, g, np.zeros(len(g), dtype=np.int64), pi, {"__rng__": 8}, shown=shown
        ),
        checked=shown,
        name="a'",
        shape=(len(g),),
        kind="i",
    )
    freq = np.stack([np.bincount(got[(s_next == s) & (g == k)], minlength=A)[:A] / n for s, k in pairs])
    want = np.stack([pi[s, k] for s, k in pairs])
    se = np.sqrt(want * (1 - want) / n) + 1e-12
    if np.any(np.abs(freq - want) > 5 * se + 1e-9):
        fb.close(
            freq,
            want,
            checked=shown + ": frequency of each action for each (s', g)",
            name="freq",
            labels=("(s', g)", "a'"),
            atol=0,
            rtol=0,
            hint="a goal-conditioned table is indexed [s'_i, g_i]: draw a'_i from pi[s'_i, g_i]",
        )


# -- Q7.2 td_loss ----------------------------------------------------------------------------------------------------
def loss_case(seed: int = 11):
    rng = np.random.default_rng(seed)
    S, A, B = 5, 3, 12
    logits = rng.normal(scale=2.0, size=(S, A, S))
    target = rng.normal(scale=1.0, size=(S, A, S))
    batch = {
        "states": rng.integers(S, size=B),
        "actions": rng.integers(A, size=B),
        "next_states": rng.integers(S, size=B),
        "next_acts": rng.integers(A, size=B),
        "goals": rng.integers(S, size=B),
    }
    batch["states"][:3] = batch["states"][3]  # repeated (s, a) pairs: their gradients add up
    batch["actions"][:3] = batch["actions"][3]
    return logits, target, batch


def loss_truth(logits, target, b, gamma):
    """Value and gradient (wrt logits) of the TD loss, in closed form."""
    s, a, sn, an, g = b["states"], b["actions"], b["next_states"], b["next_acts"], b["goals"]
    B = len(s)
    f_next, f_goal = logits[s, a, sn], logits[s, a, g]
    w = np.exp(target[sn, an, g])
    sp = np.logaddexp
    value = np.mean((1 - gamma) * sp(0, -f_next) + gamma * w * sp(0, -f_goal) + sp(0, f_goal))
    sig = expit(f_goal)  # sigmoid without overflow at the +-1000 logits of the stability test
    grad = np.zeros_like(logits)
    np.add.at(grad, (s, a, sn), -(1 - gamma) * expit(-f_next) / B)
    np.add.at(grad, (s, a, g), (-gamma * w * (1 - sig) + sig) / B)
    return value, grad


def _loss_probe(student, logits, target, batch, gamma, shown):
    out = student.probe("td_loss", shown=shown, logits=logits, target_logits=target, batch=batch, gamma=gamma)
    if not out["is_tensor"]:
        raise fb.fail(
            shown,
            expected="a scalar torch tensor",
            got=fb.type_name(out["value"]),
            hint="compute the loss with torch operations on logits and return the tensor",
        )
    if out["shape"] not in ([], [1]):
        raise fb.fail(shown, expected="a scalar (the mean over the batch)", got=f"shape {tuple(out['shape'])}")
    if "grad_error" in out:
        raise fb.Feedback(fb.describe_failure(f"backward() through {shown}", _Failure(out["grad_error"])))
    return out


class _Failure:
    def __init__(self, info: dict) -> None:
        self.info = info


@pytest.mark.points(1)
def test_q7_td_loss_value(student):
    """td_loss equals (1-gamma) softplus(-f(s,a,s')) + gamma w softplus(-f(s,a,g)) + softplus(f(s,a,g)), averaged."""
    logits, target, batch = loss_case()
    shown = "td_loss(logits (5, 3, 5), target_logits, a batch of B=12 transitions, gamma=0.8)"
    out = _loss_probe(student, logits, target, batch, 0.8, shown)
    want, _ = loss_truth(logits, target, batch, 0.8)
    fb.close(
        np.ravel(out["value"])[0],
        want,
        checked=shown,
        name="loss",
        atol=1e-9,
        rtol=1e-7,
        expected_from="the three weighted terms of notes Eq. TD-3, averaged over the batch",
        hint="the next state is a positive of weight 1 - gamma; the random goal a positive of weight gamma w "
        "with w = exp(f_target(s', a', g)) and a negative of weight 1",
    )


@pytest.mark.points(1)
def test_q7_td_loss_gradient(student):
    """The gradient of td_loss with respect to the logit table, against its closed form."""
    logits, target, batch = loss_case(12)
    shown = "d td_loss / d logits for logits (5, 3, 5), B=12 transitions, gamma=0.9"
    out = _loss_probe(student, logits, target, batch, 0.9, shown)
    if out.get("grad") is None:
        raise fb.fail(
            shown,
            expected="a loss that backpropagates into logits",
            got="no gradient reached logits",
            hint="index the logits tensor itself; do not convert it to numpy",
        )
    _, want = loss_truth(logits, target, batch, 0.9)
    fb.close(
        out["grad"],
        want,
        checked=shown,
        name="grad",
        labels=("s", "a", "g"),
        atol=1e-9,
        rtol=1e-6,
        hint="the gradient of the mean over the batch; repeated (s, a) pairs add up",
    )


@pytest.mark.points(1)
def test_q7_td_loss_bootstrap_weight_is_constant(student):
    """No gradient flows into target_logits: the bootstrap weight is a label, not a parameter."""
    logits, target, batch = loss_case(13)
    shown = "td_loss(logits, target_logits (requires_grad=True), B=12 transitions, gamma=0.9).backward()"
    out = _loss_probe(student, logits, target, batch, 0.9, shown)
    tg = out.get("target_grad")
    if tg is not None and np.any(np.asarray(tg) != 0):
        raise fb.fail(
            shown,
            expected="target_logits.grad to stay None (or zero)",
            got=f"a gradient of norm {float(np.linalg.norm(tg)):.4g} in target_logits",
            hint="the bootstrap weight w = exp(f_target) must be detached: with a gradient through it the "
            "loss rewards raising the target's own logits and its optimum is no longer the ratio",
        )


@pytest.mark.points(0.5)
def test_q7_td_loss_stable_at_large_logits(student):
    """td_loss stays finite and equal to its formula when the logits reach +-1000 (the stable softplus)."""
    logits, target, batch = loss_case(14)
    logits = np.clip(logits * 500.0, -1000.0, 1000.0)  # most entries at +-1000
    shown = "td_loss(logits (5, 3, 5) with entries up to +-1000, target_logits ~ N(0, 1), B=12 transitions, gamma=0.9)"
    out = _loss_probe(student, logits, target, batch, 0.9, shown)
    value = float(np.ravel(out["value"])[0])
    want, _ = loss_truth(logits, target, batch, 0.9)
    fb.close(
        value,
        want,
        checked=shown,
        name="loss",
        atol=1e-9,
        rtol=1e-7,
        hint="-log sigmoid(x) = softplus(-x) and -log(1 - sigmoid(x)) = softplus(x): use the stable form "
        "(F.softplus), not log(sigmoid) or log(1 + exp), which give log(0) or exp overflow at +-1000",
    )


# -- Q7.3 sr_td_update -----------------------------------------------------------------------------------------------
def sr_truth(M, s, a, sn, an, gamma, lr):
    """The TD step by its definition: a loop over (s, a) pairs, each moved by lr times the mean of its errors."""
    S = M.shape[0]
    out = M.copy()
    for pair in set(zip(s.tolist(), a.tolist(), strict=True)):
        idx = [i for i in range(len(s)) if (s[i], a[i]) == pair]
        deltas = [(1 - gamma) * np.eye(S)[sn[i]] + gamma * M[sn[i], an[i]] - M[s[i], a[i]] for i in idx]
        out[pair] = M[pair] + lr * np.mean(deltas, axis=0)
    return out


@pytest.mark.points(1)
def test_q7_sr_td_update_matches_its_definition(student):
    """One TD step of the SR on a batch with repeated (s, a) pairs: the mean of their TD errors, from the input M."""
    rng = np.random.default_rng(21)
    S, A, B = 4, 2, 10
    M = rng.dirichlet(np.ones(S), size=(S, A))
    s, a = rng.integers(S, size=B), rng.integers(A, size=B)
    s[:4], a[:4] = 1, 0  # (1, 0) four times
    sn, an = rng.integers(S, size=B), rng.integers(A, size=B)
    shown = "sr_td_update(M (4, 2, 4), a batch of 10 transitions with (s, a) = (1, 0) four times, gamma=0.8, lr=0.5)"
    unvisited = np.ones((S, A), dtype=bool)
    unvisited[s, a] = False
    got = fb.array(
        student.call("sr_td_update", M, s, a, sn, an, 0.8, 0.5, shown=shown),
        checked=shown,
        name="the new M",
        shape=(S, A, S),
    )
    fb.close(
        got,
        sr_truth(M, s, a, sn, an, 0.8, 0.5),
        checked=shown,
        name="M",
        labels=("s", "a", "x"),
        atol=1e-12,
        rtol=1e-9,
        expected_from="delta_i = (1-gamma) onehot(s'_i) + gamma M[s'_i, a'_i] - M[s_i, a_i]",
        hint="a pair that occurs k times moves by lr times the mean of its k errors (indexed += keeps only one "
        "of the repeats); compute every error from the input table"
        + (
            "; rows of unvisited pairs stay as they are (a pair with no transition has no mean: 0 / 0)"
            if not np.array_equal(got[unvisited], M[unvisited])
            else ""
        ),
    )


@pytest.mark.points(0.5)
def test_q7_sr_td_update_leaves_its_input_unchanged(student):
    """sr_td_update returns a new table: the caller's M is not modified."""
    rng = np.random.default_rng(22)
    S, A, B = 4, 2, 6
    M = rng.dirichlet(np.ones(S), size=(S, A))
    s, a, sn, an = rng.integers(S, size=B), rng.integers(A, size=B), rng.integers(S, size=B), rng.integers(A, size=B)
    shown = "sr_td_update(M (4, 2, 4), a batch of 6 transitions, gamma=0.8, lr=0.5), then the caller's M"
    out = student.probe("call_inputs", shown=shown, func="sr_td_update", args=[M, s, a, sn, an, 0.8, 0.5])
    fb.array(out["value"], checked=shown, name="the new M", shape=(S, A, S))
    if 0 in out["changed"]:
        raise fb.fail(
            shown,
            expected="the input table unchanged (the loop keeps it, e.g. for its Polyak average)",
            got="the input table was modified in place",
            hint="start from a copy (M + lr * ..., or M.copy()) instead of writing into M",
        )


# -- exact checks: off-policy evaluation, optimal control, stitching ---------------------------------------------------
@pytest.mark.points(1.5)
@pytest.mark.trains
def test_q7_off_policy_evaluation_learns_the_target_policy(student):
    """Uniform data, a fixed target policy (mostly right): the TD logits match log(M^target / q), not the data's."""
    env, P, pi_data, d = open_problem()
    S, A = env.n_states, env.n_actions
    pi_target = directed_policy(S, A)
    shown = "the given TD loop (scaffolding.td.train_td) with your next_actions/td_loss, target = a fixed policy"
    f = train(student, d, pi_target, shown)
    q, p_sa = engine.goal_distribution(d), engine.sa_distribution(d)
    weights = p_sa[:, :, None] * q[None, None, :]
    want = exact.target_log_ratio(P, exact.target_policy_table(pi_target, P, GAMMA, pi_data), q, GAMMA)
    data_ratio = exact.target_log_ratio(P, exact.target_policy_table("data", P, GAMMA, pi_data), q, GAMMA)
    r_target, r_data = weighted_pearson(f, want, weights), weighted_pearson(f, data_ratio, weights)
    err_target, err_data = weighted_error(f, want, weights), weighted_error(f, data_ratio, weights)
    inputs = "open 3x3, uniform data (400 x 20), gamma 0.9, target pi: 60% right, 20% down, 5% each other move"
    if not (r_target >= 0.97 and err_target <= 0.5):
        raise fb.fail(
            shown + ": the logits against the exact log ratios (weights p_sa(s, a) q(g))",
            inputs=inputs,
            expected="with the target policy's log(M^pi / q): Pearson >= 0.97 and mean |error| <= 0.5",
            got=f"target's: Pearson {r_target:.4f}, mean |error| {err_target:.3f}; data policy's: Pearson "
            f"{r_data:.4f}, mean |error| {err_data:.3f}",
            hint="the bootstrap reads the target table at the target policy's next action a' ~ pi(. | s') "
            "(not the data's a_{t+1}); a constant offset of the logits means a wrong 1 - gamma weight",
        )


def weighted_error(f: np.ndarray, want: np.ndarray, weights: np.ndarray) -> float:
    """``sum w |f - want|`` over the entries with positive weight (the weights sum to 1)."""
    mask = weights > 0
    return float((weights[mask] * np.abs(f[mask] - want[mask])).sum())


@pytest.mark.points(1)
@pytest.mark.trains
def test_q7_optimal_control_learns_the_optimal_ratio(student):
    """Greedy next actions: the logits match log(Q* / q) and the greedy policy reaches goals like the optimal one."""
    env, P, pi_data, d = open_problem(1)
    shown = "the given TD loop with your next_actions/td_loss, target='greedy'"
    f = train(student, d, "greedy", shown)
    q, p_sa = engine.goal_distribution(d), engine.sa_distribution(d)
    weights = p_sa[:, :, None] * q[None, None, :]
    want = np.log(exact.optimal_goal_q(P, GAMMA)) - np.log(q)[None, None, :]
    r, err = weighted_pearson(f, want, weights), weighted_error(f, want, weights)
    reach = truth.reach_rate(P, truth.greedy_actions(f), 6)
    best = truth.reach_rate(P, exact.optimal_goal_policy(P, GAMMA), 6)
    inputs = "open 3x3, uniform data (400 x 20), gamma 0.9; reach within 6 steps over all start != goal pairs"
    if not (err <= 0.4 and reach >= best - 0.02):
        raise fb.fail(
            shown + ": the logits against the exact log(Q*[s, a, g] / q[g]) (weights p_sa(s, a) q(g))",
            inputs=inputs,
            expected=f"mean |error| <= 0.4 and greedy reach >= {100 * best - 2:.1f}%",
            got=f"mean |error| {err:.3f} (Pearson {r:.4f}), greedy reach {100 * reach:.1f}% "
            f"(optimal {100 * best:.1f}%)",
            hint="greedy a' is the argmax of the target table at (s', ., g), not the data's next action; "
            "a constant offset of the logits means a wrong 1 - gamma weight",
        )


@pytest.mark.points(1)
@pytest.mark.trains
def test_q7_stitching_reaches_cross_corridor_goals(student):
    """Two corridor families that meet at one cell: the TD critic's greedy policy reaches the cross-corridor goals."""
    env, P, d, cross = cross_problem()
    shown = "the given TD loop with your next_actions/td_loss, target='greedy', on the cross-shaped map"
    f = train(student, d, "greedy", shown)
    td_reach = float(exact.reach_probability(P, truth.greedy_actions(f), 8)[cross].mean())
    mc = engine.count_occupancy(d, GAMMA)
    with np.errstate(divide="ignore"):
        mc_reach = float(exact.reach_probability(P, truth.greedy_actions(np.log(mc)), 8)[cross].mean())
    inputs = (
        "a cross of two 5-cell corridors meeting at the centre; 200 random walks of 20 steps kept in each "
        "corridor; gamma 0.9; 32 (start, goal) pairs in different corridors, reach within 8 steps"
    )
    if td_reach < 0.95:
        raise fb.fail(
            shown,
            inputs=inputs,
            expected="greedy reach >= 95% of the cross-corridor pairs",
            got=f"{100 * td_reach:.1f}% (the count-based Monte Carlo estimate on the same data: {100 * mc_reach:.1f}%)",
            hint="stitching needs the bootstrap through the centre with the greedy next action for the goal",
        )


# -- Q7.4 understanding: the noise level at which the bootstrap stops contracting ------------------------------------
def _noise_std(student, gamma: float, n_ties: int) -> float:
    shown = f"critical_noise_std({gamma}, n_ties={n_ties})"
    got = student.call("critical_noise_std", gamma, n_ties, shown=shown, timeout=60)  # a first scipy import
    if isinstance(got, bool) or not isinstance(got, float) or not np.isfinite(got) or got <= 0:
        raise fb.fail(shown, expected="a Python float sigma > 0", got=fb.type_name(got), hint="return float(sigma)")
    return got


@pytest.mark.points(0.5)
def test_q7_critical_noise_std_single_action(student):
    """n_ties = 1: the sigma at which gamma E[exp(eps)] = 1 for eps ~ N(0, sigma^2) (the notes' closed form)."""
    rng = np.random.default_rng(31)
    for gamma in (0.5, 0.9, 0.99):
        got = _noise_std(student, gamma, 1)
        eps = rng.normal(scale=got, size=400_000)
        inflation = float(np.exp(eps).mean())
        fb.close(
            got,
            float(np.sqrt(2 * np.log(1 / gamma))),
            checked=f"critical_noise_std({gamma}, n_ties=1)",
            name="sigma",
            atol=1e-9,
            rtol=1e-7,
            expected_from="the sigma with gamma * E[exp(eps)] = 1",
            hint=f"with your sigma, gamma * mean(exp(eps)) is {gamma * inflation:.4f} by simulation, not 1: the mean "
            "of exp(eps) for eps ~ N(0, sigma^2) is exp(sigma^2 / 2)",
        )


@pytest.mark.points(0.5)
def test_q7_critical_noise_std_tied_actions_by_simulation(student):
    """n_ties >= 2: with the returned sigma, a simulated greedy bootstrap over the tied actions is inflated by exactly
    1 / gamma (the largest of n_ties noisy logits is read; a million draws, 5 standard errors)."""
    rng = np.random.default_rng(32)
    for gamma, n_ties in ((0.8, 3), (0.95, 2)):
        got = _noise_std(student, gamma, n_ties)
        weight = np.exp(got * rng.standard_normal((1_000_000, n_ties)).max(axis=1))  # exp(noise) at the greedy a'
        growth = gamma * weight.mean()
        se = gamma * weight.std() / np.sqrt(len(weight))
        if abs(growth - 1.0) > 5 * se:
            raise fb.fail(
                f"critical_noise_std({gamma}, n_ties={n_ties}) = {got:.6g}: gamma * E[exp(sigma * max_j Z_j)] over "
                f"{n_ties} i.i.d. standard normals Z_j, by simulation (a million draws, seed 32)",
                expected=f"1 (within 5 standard errors, +- {5 * se:.2g})",
                got=f"{growth:.5f}",
                hint="the greedy target reads the weight at the action whose noisy logit is largest: the inflation is "
                "the mean of exp(sigma Y) for Y the largest of n_ties normals, and it is "
                + ("above" if growth > 1 else "below")
                + " 1 at your sigma (a first-order expansion in sigma is not the root)",
            )


# -- false-negative designs (read by benchmarks/false_negative_design.py, not by grading) -----------------------------
def _design_policy_draws(pi: np.ndarray, n: int, label: str) -> tuple[str, str, float]:
    z = problems.DEFAULT_Z
    p = np.asarray(pi).reshape(-1, pi.shape[-1])
    rate = problems.binomial_outside(n, p, z * np.sqrt(p * (1 - p) / n) + 1e-12 + 1e-9).sum()
    return (
        f"the frequency of each action {label}: Binomial({n}, pi), {int(((p > 0) & (p < 1)).sum())} random cells "
        "(probability-0 actions must never appear)",
        "5 standard errors per cell",
        float(rate),
    )


def _design_fixed_policy() -> tuple[str, str, float]:
    pi = np.array([[0.7, 0.1, 0.1, 0.1], [0.0, 0.0, 0.5, 0.5], [0.25, 0.25, 0.25, 0.25]])
    return _design_policy_draws(pi, 10_000, "at each of 3 next states")


def _design_goal_policy() -> tuple[str, str, float]:
    pi = np.array([[[0.6, 0.3, 0.1], [0.1, 0.1, 0.8]], [[0.2, 0.2, 0.6], [0.5, 0.5, 0.0]]])
    return _design_policy_draws(pi, 15_000, "for each of 4 (s', g)")


def _criteria_off_policy(tables: list[np.ndarray]) -> dict[str, tuple[float, float, int]]:
    _, P, pi_data, d = open_problem()
    S, A = P.shape[:2]
    q, p_sa = engine.goal_distribution(d), engine.sa_distribution(d)
    weights = p_sa[:, :, None] * q[None, None, :]
    policy = exact.target_policy_table(directed_policy(S, A), P, GAMMA, pi_data)
    want = exact.target_log_ratio(P, policy, q, GAMMA)
    f = tables[0]
    return {
        "pearson": (float(weighted_pearson(f, want, weights)), 0.97, +1),
        "mean |error|": (weighted_error(f, want, weights), 0.5, -1),
    }


def _criteria_optimal(tables: list[np.ndarray]) -> dict[str, tuple[float, float, int]]:
    _, P, _, d = open_problem(1)
    q, p_sa = engine.goal_distribution(d), engine.sa_distribution(d)
    weights = p_sa[:, :, None] * q[None, None, :]
    want = np.log(exact.optimal_goal_q(P, GAMMA)) - np.log(q)[None, None, :]
    f = tables[0]
    best = truth.reach_rate(P, exact.optimal_goal_policy(P, GAMMA), 6)
    return {
        "mean |error|": (weighted_error(f, want, weights), 0.4, -1),
        "reach": (float(truth.reach_rate(P, truth.greedy_actions(f), 6)), best - 0.02, +1),
    }


def _criteria_stitching(tables: list[np.ndarray]) -> dict[str, tuple[float, float, int]]:
    _, P, _, cross = cross_problem()
    reach = float(exact.reach_probability(P, truth.greedy_actions(tables[0]), 8)[cross].mean())
    return {"cross-corridor reach": (reach, 0.95, +1)}


FALSE_NEGATIVE_DESIGNS = [
    problems.FalseNegativeDesign("test_q7_next_actions_follow_a_fixed_policy", _design_fixed_policy),
    problems.FalseNegativeDesign("test_q7_next_actions_follow_a_goal_conditioned_policy", _design_goal_policy),
    problems.FalseNegativeDesign(
        "test_q7_off_policy_evaluation_learns_the_target_policy", criteria=_criteria_off_policy
    ),
    problems.FalseNegativeDesign("test_q7_optimal_control_learns_the_optimal_ratio", criteria=_criteria_optimal),
    problems.FalseNegativeDesign("test_q7_stitching_reaches_cross_corridor_goals", criteria=_criteria_stitching),
]


# ==================== BEGIN HIDDEN TESTS ====================
# Q7 hidden tests: a goal-conditioned target policy, and the successor representation by TD against the exact M.
#: The graded inputs of the understanding part (positional arguments): several tied actions, at discounts the notes
#: print no number for (they may print the single-action closed form and numbers at gamma = 0.9).

UNDERSTANDING_CASES: dict[str, list[tuple]] = {
    "critical_noise_std": [(0.8, 2), (0.8, 5), (0.5, 3), (0.95, 4), (0.97, 10), (0.5, 8)],
}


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
            _random_table(S, A, 4),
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
    env, P, pi, d = open_problem(2)
    shown = "the given SR loop (scaffolding.td.sr_by_td) with your sr_td_update, 1000 batches of 256, lr 0.5 -> 0"
    try:
        out = student.probe(
            "td_train",
            shown=shown,
            timeout=TRAIN_TIMEOUT,
            dataset=dataset_arg(d),
            gamma=GAMMA,
            kind="sr",
            options={"n_steps": 1000, "batch_size": 256, "lr": 0.5, "seed": 0},
        )
    except fb.Feedback as e:
        raise fb.fail(shown, got=str(e), hint="the loop calls your sr_td_update once per batch") from None
    S, A = env.n_states, env.n_actions
    M_hat = fb.array(out["table"], checked=shown, name="the SR estimate", shape=(S, A, S))
    M = exact.discounted_occupancy(P, pi, GAMMA)
    p_sa = engine.sa_distribution(d)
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

    for gamma, n_ties in UNDERSTANDING_CASES["critical_noise_std"]:
        got = _noise_std(student, gamma, n_ties)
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
    _, P, pi, d = open_problem(2)
    M = exact.discounted_occupancy(P, pi, GAMMA)
    p_sa = engine.sa_distribution(d)
    return {"mean TV to M": (float((p_sa * 0.5 * np.abs(tables[0] - M).sum(axis=-1)).sum()), 0.06, -1)}


FALSE_NEGATIVE_DESIGNS += [
    problems.exact_design(
        "test_q7_next_actions_goal_conditioned_policy", "one-hot policy rows: every draw is determined"
    ),
    problems.FalseNegativeDesign("test_q7_sr_by_td_converges_to_the_exact_occupancy", criteria=_criteria_sr),
]
# ==================== END HIDDEN TESTS ======================
