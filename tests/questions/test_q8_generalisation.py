"""Q8 (10 points, extra credit): positive pairs that avoid held-out goals, the Bayes-optimal logit of a critic
trained on them (at every goal, held out or not), and a map on which the coordinates of a cell mislead.

Truths: the exact law of Q1's positive pairs of a dataset (every ``(i, t, Delta)`` enumerated) conditioned on the
future not being held out; the joint law of the positives and the product of its marginals, written out entry by
entry; ``gridworlds.exact`` for the construction. Monte Carlo tolerances are ``Z`` standard errors at fixed seeds
(tests/GRADER_NOTES.md, "false negatives"; the seeds are fixed, so grading is deterministic). The designed
false-negative rates of a correct sampler, from exact binomial tails summed over the law's cells: 1.7e-6 for the
visible law check (233 cells, 200 000 pairs), 6.4e-7 and 3.9e-6 for the hidden ones; every other Q8 check is exact.

Calibration of ``misleading_map``'s criterion (``coordinate_pearson`` below: the weighted Pearson correlation of the
exact ``log R`` under the uniform policy, ``gamma = 0.9``, slip 0, uniform ``p_sa``, with the coordinate L2 logit
``-||xbar(s, a) - x(g)||^2``), measured with ``gridworlds.exact`` on 17 Dec 2026: open 3x3 0.877, 5x5 0.898, 9x9 0.932,
four_rooms 0.860, maze 0.617 (slip 0.1 moves each by less than 0.01). The threshold ``MISLEADING = 0.2`` lies far
below every named layout, and the first folds one tries do not reach it inside the size bounds: a U of two corridors
of 13 cells gives 0.279, a zigzag of three 0.227, of four 0.318. The construction has to make most pairs of cells that
are near in the plane far apart by moves.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import problems
import pytest

import gridworlds
from crl_autograder import feedback as fb
from crl_autograder.sandbox import dataset, rng
from gridworlds import exact, layouts
from gridworlds.metrics import weighted_pearson

pytestmark = pytest.mark.question("q8")
Z = 6.0  # standard errors allowed in Monte Carlo checks (tests/GRADER_NOTES.md: the false-negative design)
#: misleading_map's contract: the correlation bound, the size bounds and the problem it is measured on.
MISLEADING, MAX_SIDE, MIN_CELLS, MAX_CELLS, MAP_GAMMA = 0.2, 13, 16, 120, 0.9


# -- sample_pairs_avoiding ------------------------------------------------------------------------------------------
def _uniform_data(n_traj: int, length: int, seed: int, size: int = 3):
    env, P = problems.grid("open", size, 0.0)
    S, A = P.shape[:2]
    return gridworlds.collect_trajectories(env, gridworlds.uniform_policy(S, A), n_traj, length, seed=seed)


def call_avoiding(student, ds, batch: int, gamma: float, seed: int, held_out, where: str):
    """The student's ``(states, actions, futures)`` as int64 arrays of shape ``(batch,)``, and the call as shown."""
    held = [int(h) for h in held_out]
    shown = (
        f"sample_pairs_avoiding(dataset, batch_size={batch}, gamma={gamma}, rng=np.random.default_rng({seed}), "
        f"held_out=np.array({held}))"
    )
    out = student.call(
        "sample_pairs_avoiding", dataset(ds), batch, gamma, rng(seed), np.array(held, dtype=np.int64), shown=shown
    )
    if not isinstance(out, (tuple, list)) or len(out) != 3:
        raise fb.fail(shown, inputs=where, expected="a tuple (states, actions, futures)", got=fb.type_name(out))
    arrays = [
        fb.array(
            x,
            checked=shown,
            name=name,
            shape=(batch,),
            kind="i",
            inputs=where,
            hint="return exactly batch_size triples: keep drawing until every slot holds an accepted pair",
        )
        for x, name in zip(out, ("states", "actions", "futures"), strict=True)
    ]
    return shown, arrays


def conditioned_pair_law(states: np.ndarray, actions: np.ndarray, gamma: float, S: int, A: int, held_out) -> np.ndarray:
    """The exact law ``(S, A, S)`` of one triple: Q1's law (``i`` uniform, ``Delta`` geometric given ``Delta <= T``,
    ``t`` uniform on ``0..T - Delta``, every ``(i, t, Delta)`` enumerated) conditioned on the future not in
    ``held_out``."""
    n, T = actions.shape
    k = np.arange(1, T + 1)
    offset_law = (1 - gamma) * gamma ** (k - 1)
    offset_law /= offset_law.sum()
    law = np.zeros(S * A * S)
    for delta, p_delta in zip(k, offset_law, strict=True):
        t = np.arange(T - delta + 1)
        flat = (states[:, t] * A + actions[:, t]) * S + states[:, t + delta]
        law += np.bincount(flat.ravel(), minlength=law.size) * p_delta / (n * t.size)
    law = law.reshape(S, A, S)
    law[:, :, list(held_out)] = 0.0
    return law / law.sum()


def check_law(s, a, x, law: np.ndarray, shown: str, where: str) -> None:
    """The triples' frequencies against ``law`` within ``Z`` standard errors, entry by entry."""
    S, A = law.shape[:2]
    got = np.bincount((s * A + a) * S + x, minlength=S * A * S).reshape(S, A, S) / s.size
    tol = Z * np.sqrt(law * (1 - law) / s.size) + 1e-12
    bad = np.abs(got - law) > tol
    if bad.any():
        idx = np.argwhere(bad)
        order = np.argsort(-np.abs(got - law)[bad])[:5]
        rows = "\n".join(
            f"  (s={i[0]}, a={i[1]}, future={i[2]}): exact {law[tuple(i)]:.5f}, your pairs {got[tuple(i)]:.5f}"
            for i in idx[order]
        )
        raise fb.fail(
            shown,
            inputs=where,
            details=f"the frequencies of the triples differ from Q1's law conditioned on the future not being held "
            f"out (every (i, t, Delta) enumerated) at {int(bad.sum())} of {bad.size} entries (tolerance {Z:g} "
            f"standard errors):\n{rows}",
            hint="reject a whole triple whose future is held out and draw a whole new triple in its place; "
            "redrawing only a part of it (its offset, its anchor, its future) keeps the rest of the rejected triple "
            "and changes the law, and so does replacing its future by some other state",
        )


@pytest.mark.points(1)
def test_q8_avoiding_pairs_come_from_the_data(student):
    """Every triple lies on a trajectory of the dataset and its future is not held out; the same rng seed gives the
    same triples, another seed others."""
    ds = _uniform_data(4, 6, seed=3, size=4)
    held_out = [0, 5, 10]
    where = "4 trajectories of 6 steps on a 4x4 open grid, held-out goals [0, 5, 10]"
    shown, (s, a, x) = call_avoiding(student, ds, 500, 0.7, 4, held_out, where)
    if np.isin(x, held_out).any():
        hits = np.flatnonzero(np.isin(x, held_out))
        raise fb.fail(
            shown,
            inputs=where,
            expected="no future in held_out",
            got=f"{hits.size} of {x.size} futures held out, e.g. futures[{hits[0]}] = {x[hits[0]]}",
            hint="test the futures (not the anchors) against held_out, and replace every rejected triple",
        )
    valid = {
        (int(ds.states[i, t]), int(ds.actions[i, t]), int(ds.states[i, t2]))
        for i in range(ds.states.shape[0])
        for t in range(ds.actions.shape[1])
        for t2 in range(t + 1, ds.states.shape[1])
    }
    bad = [b for b in range(s.size) if (int(s[b]), int(a[b]), int(x[b])) not in valid]
    if bad:
        rows = ", ".join(f"#{b}: (s={s[b]}, a={a[b]}, future={x[b]})" for b in bad[:4])
        raise fb.fail(
            shown,
            inputs=where,
            expected="triples (states[i, t], actions[i, t], states[i, t + Delta]) of the dataset",
            got=f"{len(bad)} of {s.size} triples that no trajectory contains, e.g. {rows}",
            hint="a replacement must be a whole new positive pair of the dataset (Q1's sampler), not a held-out "
            "future swapped for another state",
        )
    _, again = call_avoiding(student, ds, 500, 0.7, 4, held_out, where)
    _, other = call_avoiding(student, ds, 500, 0.7, 5, held_out, where)
    same = all(np.array_equal(u, v) for u, v in zip((s, a, x), again, strict=True))
    differs = any(not np.array_equal(u, v) for u, v in zip((s, a, x), other, strict=True))
    if not (same and differs):
        raise fb.fail(
            f"{shown} called twice, and once with default_rng(5)",
            inputs=where,
            expected="the same triples for the same rng seed, other triples for another seed",
            got="triples that differ between two calls with the same seed" if not same else "the same triples",
            hint="draw every random choice from the rng argument (pass it on to your Q1 sampler)",
        )


@pytest.mark.points(2)
def test_q8_avoiding_pairs_follow_the_conditioned_law(student):
    """The triples follow Q1's exact law conditioned on the future not being held out (every (i, t, Delta)
    enumerated), on short trajectories where about a quarter of the futures are held out."""
    gamma, batch, n_traj, length, held_out = 0.8, 200_000, 300, 5, [4, 8]
    ds = _uniform_data(n_traj, length, seed=5)
    where = (
        f"{n_traj} trajectories of {length} steps, uniform policy on a 3x3 open grid, gamma={gamma}, held-out goals "
        f"{held_out}"
    )
    shown, (s, a, x) = call_avoiding(student, ds, batch, gamma, 6, held_out, where)
    law = conditioned_pair_law(ds.states, ds.actions, gamma, 9, 5, held_out)
    check_law(s, a, x, law, shown, where)


class _Clock:
    """Trajectories whose state is the time step, ``states[i, t] = t``."""

    def __init__(self, n: int, T: int, seed: int) -> None:
        self.states = np.tile(np.arange(T + 1, dtype=np.int64), (n, 1))
        self.actions = np.random.default_rng(seed).integers(0, 5, size=(n, T))
        self.n_states, self.n_actions, self.goals = T + 1, 5, None


def expect_value_error(student, args: tuple, shown: str, where: str, expected: str, hint: str) -> str:
    """The student's error message for a call that must raise ``ValueError``; the failure saying what came else."""
    try:
        got = student.call("sample_pairs_avoiding", *args, shown=shown, timeout=60)
    except fb.Feedback as e:
        text = str(e)
        if " raised ValueError" in text.split("\n", 1)[0]:
            return text
        raise fb.fail(shown, inputs=where, expected=expected, got=text.split("\n", 1)[0], hint=hint) from None
    raise fb.fail(shown, inputs=where, expected=expected, got=f"a return value: {fb.type_name(got)}", hint=hint)


@pytest.mark.points(1)
def test_q8_avoiding_pairs_refuse_a_set_no_future_avoids(student):
    """A held-out set that contains every future of the dataset (but not every state) is a ValueError, and so is a
    held-out state outside the map."""
    clock = _Clock(20, 6, seed=7)
    held_out = np.arange(1, 7)  # every state at times 1..6; state 0 is only ever an anchor
    where = "20 trajectories of 6 steps whose state is the time step (states[i, t] = t): the futures are 1..6"
    shown = (
        "sample_pairs_avoiding(dataset, batch_size=100, gamma=0.9, rng=np.random.default_rng(8), "
        "held_out=np.array([1, 2, 3, 4, 5, 6]))"
    )
    expect_value_error(
        student,
        (dataset(clock), 100, 0.9, rng(8), held_out),
        shown,
        where,
        expected="a ValueError saying that no future avoids held_out (state 0 is not held out, but it is never a "
        "future)",
        hint="before rejecting, check whether any future of the dataset (a state at times 1..T) is outside held_out; "
        "if none is, raise ValueError instead of drawing forever or returning held-out futures",
    )
    ds = _uniform_data(4, 6, seed=3)
    shown = (
        "sample_pairs_avoiding(dataset, batch_size=10, gamma=0.9, rng=np.random.default_rng(9), "
        "held_out=np.array([2, 9]))"
    )
    expect_value_error(
        student,
        (dataset(ds), 10, 0.9, rng(9), np.array([2, 9])),
        shown,
        "4 trajectories on a 3x3 open grid (states 0..8)",
        expected="a ValueError: state 9 is not a state of the map",
        hint="keep the given check_held_out(held_out, n_states) call at the top of the function",
    )


# -- held_out_log_ratio ---------------------------------------------------------------------------------------------
def log_ratio_by_enumeration(M: np.ndarray, p_sa: np.ndarray, held_out) -> tuple[np.ndarray, np.ndarray]:
    """``(logit, seen)``: ``log(pos / neg)`` at the seen goals, with the positives' joint law and the product of its
    marginals written out entry by entry (``logit`` is NaN at the held-out goals), and the mask of seen goals."""
    S, A, G = M.shape
    seen = np.ones(G, dtype=bool)
    seen[list(held_out)] = False
    pos = p_sa[:, :, None] * M * seen[None, None, :]
    pos /= pos.sum()
    neg = pos.sum(axis=2)[:, :, None] * pos.sum(axis=(0, 1))[None, None, :]
    logit = np.full((S, A, G), np.nan)
    with np.errstate(divide="ignore"):
        logit[:, :, seen] = np.log(pos[:, :, seen]) - np.log(neg[:, :, seen])
    return logit, seen


def ratio_problem(seed: int):
    """A random MDP ``(M, p_sa)``: 7 states, 3 actions, a random policy, gamma 0.8, a random ``p_sa``."""
    P = problems.random_mdp(7, 3, seed=seed)
    M = problems.occupancy(P, problems.random_policy(7, 3, seed=seed + 1), 0.8)
    p_sa = np.random.default_rng(seed + 2).dirichlet(np.ones(21)).reshape(7, 3)
    return M, p_sa


def call_ratio(student, M, p_sa, held_out, where: str) -> tuple[str, np.ndarray]:
    held = [int(h) for h in held_out]
    shown = f"held_out_log_ratio(M, p_sa, held_out=np.array({held}))"
    out = student.call("held_out_log_ratio", M, p_sa, np.array(held, dtype=np.int64), shown=shown)
    return shown, fb.array(out, checked=shown, name="logits", shape=M.shape, inputs=where, finite=False)


@pytest.mark.points(2)
def test_q8_held_out_log_ratio_is_the_optimum_and_its_extension(student):
    """At the seen goals the table is log(pos / neg) of the positives' joint law and the product of its marginals;
    at the held-out goals it continues the same form (log R plus the same per-(s, a) term as at the seen goals);
    with nothing held out it is log R."""
    M, p_sa = ratio_problem(seed=11)
    where = "a random MDP with S=7, A=3, a random policy, gamma=0.8 and a random p_sa (every M > 0)"
    log_R = exact.log_ratio(M, p_sa)
    _, empty = call_ratio(student, M, p_sa, [], where)
    fb.close(
        empty,
        log_R,
        checked="held_out_log_ratio(M, p_sa, held_out=np.array([]))",
        name="logits",
        labels=("s", "a", "g"),
        atol=1e-9,
        rtol=0.0,
        inputs=where,
        expected_from="gridworlds.exact.log_ratio: with nothing held out the positives are Q1's",
        hint="with an empty held-out set both correction terms are log 1 = 0",
    )
    for held_out in ([2], [1, 4, 5]):
        shown, got = call_ratio(student, M, p_sa, held_out, where)
        want, seen = log_ratio_by_enumeration(M, p_sa, held_out)
        if np.isnan(got).any():
            raise fb.fail(shown, inputs=where, expected="no NaN", got=f"{int(np.isnan(got).sum())} NaN entries")
        fb.close(
            got[:, :, seen],
            want[:, :, seen],
            checked=f"{shown} at the goals that are not held out",
            name="logits[:, :, seen]",
            labels=("s", "a", "seen goal"),
            atol=1e-9,
            rtol=0.0,
            inputs=where,
            expected_from="log(pos / neg): the positives' joint law and the product of its two marginals, entry by "
            "entry",
            hint="the positives' (s, a) marginal is no longer p_sa (their futures avoid H), and their future marginal "
            "is m restricted to the seen goals and renormalised: both normalisations leave a term. Check which term "
            "depends on (s, a) only, which on nothing, and their signs",
        )
        offset = got[:, :, seen] - log_R[:, :, seen]  # (S, A, seen): constant along the goals
        extension = log_R[:, :, ~seen] + offset[:, :, :1]
        fb.close(
            got[:, :, ~seen],
            extension,
            checked=f"{shown} at the held-out goals {held_out}",
            name="logits[:, :, held out]",
            labels=("s", "a", "held-out goal"),
            atol=1e-9,
            rtol=0.0,
            inputs=where,
            expected_from="log R at the held-out goal plus the per-(s, a) term your table has at the seen goals",
            hint="at a held-out goal the reference is the seen-goal formula evaluated there (log R plus the same "
            "terms), not -inf and not log R alone: the pairs never contain that goal, so the form is what extends",
        )


# -- misleading_map --------------------------------------------------------------------------------------------------
def coordinate_pearson(P: np.ndarray, cells: np.ndarray, gamma: float = MAP_GAMMA) -> float:
    """The weighted Pearson correlation (weights ``p_sa m``) of the exact ``log R`` (uniform policy, uniform
    ``p_sa``) with ``-||xbar(s, a) - x(g)||^2``, ``xbar(s, a) = sum_x P[s, a, x] x(x)``."""
    S, A = P.shape[:2]
    p_sa = np.full((S, A), 1.0 / (S * A))
    M = exact.discounted_occupancy(P, np.full((S, A), 1.0 / A), gamma)
    x = cells.astype(np.float64)
    xbar = np.einsum("sax,xd->sad", P, x)
    coordinate_logit = -((xbar[:, :, None, :] - x[None, None, :, :]) ** 2).sum(axis=-1)
    weights = p_sa[:, :, None] * exact.marginal(M, p_sa)[None, None, :]
    return weighted_pearson(exact.log_ratio(M, p_sa), coordinate_logit, weights)


def _free_mask(rows) -> np.ndarray:
    """The free cells of a map with the all-wall border rows and columns cut off."""
    free = ~layouts.parse_map(list(rows))
    used_rows, used_cols = np.flatnonzero(free.any(axis=1)), np.flatnonzero(free.any(axis=0))
    return free[used_rows[0] : used_rows[-1] + 1, used_cols[0] : used_cols[-1] + 1]


def _named_masks() -> dict[str, np.ndarray]:
    masks = {f"open (size {n})": _free_mask(layouts.open_layout(n)) for n in range(1, MAX_SIDE + 1)}
    for name, make in layouts.NAMED_LAYOUTS.items():
        if name != "open":
            masks[name] = _free_mask(make())
    return masks


def _symmetries(mask: np.ndarray):
    for k in range(4):
        turned = np.rot90(mask, k)
        yield turned
        yield turned[:, ::-1]


def _components(P: np.ndarray) -> int:
    """The number of connected components of the move graph (cells joined by a move either way)."""
    linked = (P.sum(axis=1) > 0) | (P.sum(axis=1) > 0).T
    seen = np.zeros(P.shape[0], dtype=bool)
    count = 0
    for start in range(P.shape[0]):
        if seen[start]:
            continue
        count += 1
        queue = deque([start])
        seen[start] = True
        while queue:
            for nxt in np.flatnonzero(linked[queue.popleft()] & ~seen):
                seen[nxt] = True
                queue.append(nxt)
    return count


def check_map(value, shown: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The returned map as rows, with ``P`` and the cells of ``gridworlds.make(map)``; the failure naming the bound
    it breaks otherwise."""
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not all(isinstance(r, str) for r in value):
        raise fb.fail(
            shown,
            expected="a map: a list of equal-length strings of '#' and '.'",
            got=fb.type_name(value),
            hint="return the rows, e.g. ['#####', '#...#', '#####'] (a multi-line string: use .splitlines())",
        )
    rows = list(value)
    try:
        layouts.parse_map(rows)
    except ValueError as e:
        raise fb.fail(shown, expected="a valid map", got=str(e)) from None
    height, width = len(rows), len(rows[0])
    if height > MAX_SIDE or width > MAX_SIDE:
        raise fb.fail(
            shown,
            expected=f"at most {MAX_SIDE} rows and {MAX_SIDE} columns",
            got=f"{height} rows and {width} columns",
        )
    env = gridworlds.make(rows, slip=0.0).unwrapped
    P, cells = np.asarray(env.P, dtype=np.float64), np.asarray(env.cells)
    if not MIN_CELLS <= P.shape[0] <= MAX_CELLS:
        raise fb.fail(shown, expected=f"between {MIN_CELLS} and {MAX_CELLS} free cells", got=f"{P.shape[0]} free cells")
    parts = _components(P)
    if parts > 1:
        raise fb.fail(
            shown,
            expected="every free cell reachable from every other by moves (one connected region)",
            got=f"{parts} separate regions of free cells",
            hint="a disconnected map is not what the question asks: its log R is -inf between the regions, and "
            "the correlation would mean nothing there; join the regions or drop the extra ones",
        )
    mask = _free_mask(rows)
    for name, named in _named_masks().items():
        if any(turned.shape == named.shape and np.array_equal(turned, named) for turned in _symmetries(mask)):
            raise fb.fail(
                shown,
                expected="your own construction, not one of gridworlds' named layouts",
                got=f"the layout {name!r}" + (" (turned or mirrored)" if not np.array_equal(mask, named) else ""),
            )
    return rows, P, cells


@pytest.mark.points(2)
def test_q8_misleading_map_misleads_the_coordinates(student):
    """misleading_map() returns a connected map of at most 13 x 13 cells with 16 to 120 free cells, not a named
    layout, on which the exact log R and the coordinate L2 logit correlate below 0.2 (checked with gridworlds.exact
    on the uniform policy at gamma 0.9)."""
    shown = "misleading_map()"
    rows, P, cells = check_map(student.call("misleading_map", shown=shown), shown)
    corr = coordinate_pearson(P, cells)
    if not corr < MISLEADING:
        raise fb.fail(
            f"{shown}: the weighted Pearson correlation of the exact log R with -||xbar(s, a) - x(g)||^2",
            inputs=f"your map ({len(rows)} x {len(rows[0])}, {P.shape[0]} free cells), slip 0, the uniform policy, "
            f"gamma={MAP_GAMMA}, uniform p_sa",
            expected=f"a correlation below {MISLEADING:g}",
            got=f"{corr:.4f}",
            hint="measure the named layouts first. The correlation falls only when a large share of the triples "
            "(s, a, g) have g near (s, a) in the plane and far from it by moves: one wall between two cells "
            "is not enough, most cells must be like that",
        )


# -- false-negative designs (read by benchmarks/false_negative_design.py, not by grading) -----------------------------
def design_conditioned_law(cases) -> tuple[str, str, float]:
    """The design of a law check of ``sample_pairs_avoiding`` over ``cases`` of ``(n_traj, length, seed, gamma,
    held_out, batch)`` (also used by the hidden module's test)."""
    rate, cells = 0.0, 0
    for n_traj, length, seed, gamma, held_out, batch in cases:
        ds = _uniform_data(n_traj, length, seed=seed)
        law = conditioned_pair_law(ds.states, ds.actions, gamma, 9, 5, held_out)
        rate += problems.binomial_outside(batch, law, Z * np.sqrt(law * (1 - law) / batch) + 1e-12).sum()
        cells += int((law > 0).sum())
    return (
        f"the count of each (s, a, future) among the pairs: Binomial(batch, Q1's exact law conditioned on the future "
        f"not held out), {cells} cells with mass",
        f"{Z:g} standard errors per cell",
        float(rate),
    )


FALSE_NEGATIVE_DESIGNS = [
    problems.collision_design(
        "test_q8_avoiding_pairs_come_from_the_data", "support, no held-out future, same seed same triples"
    ),
    problems.FalseNegativeDesign(
        "test_q8_avoiding_pairs_follow_the_conditioned_law",
        lambda: design_conditioned_law([(300, 5, 5, 0.8, [4, 8], 200_000)]),
    ),
    problems.exact_design(
        "test_q8_avoiding_pairs_refuse_a_set_no_future_avoids", "a ValueError for a set no future avoids"
    ),
]


# ==================== BEGIN HIDDEN TESTS ====================
# Q8 hidden tests: pairs when most futures are held out (and when none is), and the held-out optimum at the edges:
# the 0/0 rule (goals a region never reaches, an (s, a) whose every future is held out) and masses within 1e-13 of 1,
# where ``1 - M[s, a, H]`` by subtraction loses its digits.
#: The graded inputs of Q8's understanding part: a construction takes none; the visible test
#: ``test_q8_misleading_map_misleads_the_coordinates`` checks what it returns exactly.

UNDERSTANDING_CASES: dict[str, list[tuple]] = {"misleading_map": []}


@pytest.mark.points(1)
def test_q8_avoiding_pairs_when_most_futures_are_held_out_or_none(student):
    """With 7 of 9 states held out (about 2 futures in 9 accepted) the triples still follow the conditioned law,
    and with nothing held out they follow Q1's law itself."""
    gamma, n_traj, length = 0.7, 200, 6
    ds = _uniform_data(n_traj, length, seed=31)
    for held_out, batch, seed in (([0, 1, 2, 3, 5, 6, 8], 60_000, 32), ([], 200_000, 33)):
        where = (
            f"{n_traj} trajectories of {length} steps, uniform policy on a 3x3 open grid, gamma={gamma}, "
            f"held-out goals {held_out or 'none'}"
        )
        shown, (s, a, x) = call_avoiding(student, ds, batch, gamma, seed, held_out, where)
        law = conditioned_pair_law(ds.states, ds.actions, gamma, 9, 5, held_out)
        check_law(s, a, x, law, shown, where)


def _edge_problem():
    """``(M, p_sa)`` on 3 states and 2 actions: state 2 absorbs (held out), state 1 absorbs (seen), and from state 0
    action ``a`` leads to state 1 with probability ``eps_a`` (1e-13 and 3e-13) and to state 2 otherwise. The data
    visits state 0 only, so ``m(H)`` and ``M[0, a, H]`` lie within 4e-13 of 1, and every future of state 2 is held
    out."""
    eps = np.array([1e-13, 3e-13])
    M = np.zeros((3, 2, 3))
    M[0, :, 1], M[0, :, 2] = eps, 1.0 - eps
    M[1, :, 1] = 1.0
    M[2, :, 2] = 1.0
    p_sa = np.zeros((3, 2))
    p_sa[0] = 0.5
    return M, p_sa, eps


def _edge_reference(eps: np.ndarray) -> np.ndarray:
    """The table of ``_edge_problem`` with H = {2}, written out: ``m = (0, mean eps, 1 - mean eps)``, the seen mass
    ``1 - m(H) = mean eps``, ``1 - M[0, a, H] = eps_a``, ``1 - M[1, a, H] = 1``, ``1 - M[2, a, H] = 0``."""
    mean = eps.mean()
    want = np.full((3, 2, 3), -np.inf)
    want[0, :, 1] = 0.0  # log(eps_a / mean) + log(mean) - log(eps_a)
    want[0, :, 2] = np.log((1.0 - eps) / (1.0 - mean)) + np.log(mean) - np.log(eps)
    want[1, :, 1] = 0.0  # log(1 / mean) + log(mean) - log(1)
    want[2, :, 2] = np.inf  # M = 1 > 0 over a kept mass of 0
    return want


@pytest.mark.points(1)
def test_q8_held_out_log_ratio_at_the_edges(student):
    """The 0/0 rule (-inf where M = 0, +inf at a held-out goal of an (s, a) whose every future is held out, never
    NaN), digits kept when M[s, a, H] and m(H) lie within 1e-13 of 1, and a ValueError when m(H) = 1."""
    M, p_sa, eps = _edge_problem()
    where = (
        "3 states, 2 actions: from state 0 the future is state 1 with probability 1e-13 or 3e-13 (by action) and "
        "state 2 otherwise; states 1 and 2 absorb; p_sa on state 0 only; held-out goal 2"
    )
    shown, got = call_ratio(student, M, p_sa, [2], where)
    want = _edge_reference(eps)
    if np.isnan(got).any():
        idx = tuple(int(i) for i in np.argwhere(np.isnan(got))[0])
        raise fb.fail(
            shown,
            inputs=where,
            expected="no NaN (the 0/0 rule of gridworlds.exact)",
            got=f"NaN at (s, a, g) = {idx} ({int(np.isnan(got).sum())} NaN entries)",
            hint="a numerator of 0 (M = 0) gives -inf whatever the denominator; a positive numerator over a "
            "denominator of 0 gives +inf",
        )
    infinite = np.isinf(want)
    if not np.array_equal(got[infinite], want[infinite]):
        idx = next(tuple(int(i) for i in j) for j in np.argwhere(infinite) if got[tuple(j)] != want[tuple(j)])
        raise fb.fail(
            shown,
            inputs=where,
            expected=f"{want[idx]} at (s, a, g) = {idx}",
            got=f"{got[idx]}",
            hint="M = 0 gives -inf; at state 2 every future is held out, so the kept mass 1 - M[2, a, H] is 0 and "
            "its held-out goal gets +inf (gridworlds.exact's 0/0 rule)",
        )
    fb.close(
        got[~infinite],
        want[~infinite],
        checked=f"{shown}, the finite entries",
        name="logits",
        atol=1e-9,
        rtol=0.0,
        inputs=where,
        expected_from="the masses summed over the seen goals, written out in the test",
        hint="1 - M[s, a, H] and 1 - m(H) computed as 1 minus a number within 1e-13 of 1 keep only about 3 digits; "
        "sum the mass over the goals that are not held out instead",
    )
    M_all = np.zeros((2, 1, 2))
    M_all[:, 0, 1] = 1.0  # every future is state 1
    shown = "held_out_log_ratio(M, p_sa, held_out=np.array([1]))"
    try:
        got = student.call("held_out_log_ratio", M_all, np.full((2, 1), 0.5), np.array([1]), shown=shown)
    except fb.Feedback as e:
        if " raised ValueError" in str(e).split("\n", 1)[0]:
            return
        raise fb.fail(
            shown,
            inputs="2 states, 1 action, every future is state 1 (m(H) = 1)",
            expected="a ValueError: no positive pair avoids the held-out goal",
            got=str(e).split("\n", 1)[0],
        ) from None
    raise fb.fail(
        shown,
        inputs="2 states, 1 action, every future is state 1 (m(H) = 1)",
        expected="a ValueError: no positive pair avoids the held-out goal",
        got=f"a return value: {fb.type_name(got)}",
        hint="when the data leaves no mass outside H (1 - m(H) = 0) there is no critic to speak of: raise ValueError",
    )


#: How a correct submission's chance failures are bounded (``problems.FalseNegativeDesign``; read by
#: ``benchmarks/false_negative_design.py``, not by grading).
FALSE_NEGATIVE_DESIGNS += [
    problems.FalseNegativeDesign(
        "test_q8_avoiding_pairs_when_most_futures_are_held_out_or_none",
        lambda: design_conditioned_law(
            [(200, 6, 31, 0.7, [0, 1, 2, 3, 5, 6, 8], 60_000), (200, 6, 31, 0.7, [], 200_000)]
        ),
    ),
]
# ==================== END HIDDEN TESTS ======================
