"""Q3 (22 points): the binary NCE and InfoNCE losses, the three critic parametrisations, training.

Truths: the losses' formulas and their analytic gradients on fixed random logit matrices; the consistency of
``forward``, ``pairwise``, ``logit_table``, ``phi`` and ``psi`` with each other; for training, the exact log-ratio
``log R`` of ``gridworlds.exact`` on a 3x3 open grid. Training uses futures drawn from the exact occupancy (no
question 1 code), small seeded configurations, and pass margins measured on the reference solution (see
``TRAIN_TARGETS``; the grader's notes list the measured values).
"""

from __future__ import annotations

import numpy as np
import problems
import pytest

import gridworlds
from crl_autograder import feedback as fb
from crl_autograder.sandbox import dataset, exact_sampler
from gridworlds import exact

pytestmark = pytest.mark.question("q3")


def _softplus(x):
    return np.logaddexp(0.0, x)


def _logits(B: int, seed: int) -> np.ndarray:
    L = np.random.default_rng(seed).normal(0.0, 1.5, size=(B, B))
    L[np.diag_indices(B)] += 1.0
    return L


def _loss(student, func: str, L: np.ndarray, shown: str, **kwargs) -> tuple[float, np.ndarray | None]:
    out = student.probe("loss", shown=shown, func=func, logits=L, kwargs=kwargs)
    if not out.get("is_tensor"):
        raise fb.fail(
            shown,
            expected="a torch scalar tensor (so that .backward() trains the critic)",
            got=fb.type_name(out.get("value")),
            hint="compute with torch operations on the logits tensor; do not convert to numpy or float",
        )
    if out.get("shape") not in ([], [1]):
        raise fb.fail(
            shown,
            expected="a scalar tensor (shape ())",
            got=f"shape {tuple(out.get('shape'))}",
            hint="average over the entries",
        )
    if not out.get("requires_grad"):
        raise fb.fail(
            shown,
            expected="a tensor that depends on the logits (requires_grad)",
            got="a tensor without gradient",
            hint="do not .detach() or rebuild the tensor from numbers",
        )
    if "grad_error" in out:
        raise fb.fail(shown, got=f"backward() failed: {out['grad_error'].get('message')}")
    return float(np.asarray(out["value"]).reshape(())), out.get("grad")


@pytest.mark.points(2)
def test_q3_binary_nce_value(student):
    """binary_nce_loss = mean softplus(-L[i, i]) + mean over i != j of softplus(L[i, j])."""
    B = 6
    L = _logits(B, 41)
    off = ~np.eye(B, dtype=bool)
    want = _softplus(-np.diag(L)).mean() + _softplus(L[off]).mean()
    shown = "binary_nce_loss(L) for a 6x6 float64 tensor L ~ N(0, 1.5^2) + 1 on the diagonal (seed 41)"
    got, _ = _loss(student, "binary_nce_loss", L, shown)
    if abs(got - want) > 1e-6:
        plain = np.mean(np.where(np.eye(B, dtype=bool), _softplus(-L), _softplus(L)))
        why = ""
        if abs(got - plain) < 1e-6:
            why = " (that is the plain mean over all B^2 entries: it weights negatives B - 1 times more than positives)"
        raise fb.fail(
            shown,
            expected=f"{want:.6f}",
            got=f"{got:.6f}{why}",
            hint="positives: the B diagonal entries; negatives: the B (B - 1) off-diagonal ones; average each "
            "class separately and add the two means (CONVENTIONS.md, lecture Eq. 9)",
        )


@pytest.mark.points(1)
def test_q3_binary_nce_gradient(student):
    """The gradient of binary_nce_loss is -sigmoid(-L_ii)/B on the diagonal and sigmoid(L_ij)/(B(B-1)) off it."""
    B = 5
    L = _logits(B, 42)
    sig = 1 / (1 + np.exp(-L))
    want = sig / (B * (B - 1))
    want[np.diag_indices(B)] = -(1 - np.diag(sig)) / B
    shown = "binary_nce_loss(L).backward() for a 5x5 tensor L (seed 42)"
    _, grad = _loss(student, "binary_nce_loss", L, shown)
    if grad is None:
        raise fb.fail(shown, expected="a gradient with respect to L", got="no gradient reached L")
    fb.close(
        grad,
        want,
        checked=shown,
        name="dloss/dL",
        labels=("i", "j"),
        atol=1e-7,
        rtol=1e-5,
        hint="d/dL_ii of mean_i softplus(-L_ii) is -sigmoid(-L_ii) / B",
    )


def _extreme_logits(B: int, seed: int) -> np.ndarray:
    """A ``(B, B)`` matrix of +-1e4 (random signs), so that sigmoid and exp saturate in float64 everywhere."""
    return 1e4 * np.random.default_rng(seed).choice([-1.0, 1.0], size=(B, B))


def _check_stable(student, func: str, L: np.ndarray, want: float, want_grad: np.ndarray, shown: str, hint: str):
    got, grad = _loss(student, func, L, shown)
    if not np.isfinite(got) or abs(got - want) > 1e-9 * abs(want):
        raise fb.fail(shown, expected=f"{want:.10g} (finite)", got=f"{got!r}", hint=hint)
    if grad is None or not np.all(np.isfinite(grad)):
        raise fb.fail(shown, expected="a finite gradient with respect to L", got="nan or inf entries", hint=hint)
    fb.close(grad, want_grad, checked=shown, name="dloss/dL", labels=("i", "j"), atol=1e-12, rtol=1e-9, hint=hint)


@pytest.mark.points(1)
def test_q3_binary_nce_is_finite_for_huge_logits(student):
    """binary_nce_loss stays finite and exact for logits of +-1e4 (its contract), value and gradient."""
    B = 5
    L = _extreme_logits(B, 46)
    off = ~np.eye(B, dtype=bool)
    want = _softplus(-np.diag(L)).mean() + _softplus(L[off]).mean()
    grad = np.where(off, (L > 0) / (B * (B - 1)), -1.0 * (L < 0) / B)  # sigmoid saturates at 0 or 1 there
    shown = "binary_nce_loss(L) for a 5x5 tensor L of +-1e4 (random signs, seed 46)"
    hint = (
        "-log(sigmoid(x)) underflows to log(0) = -inf once sigmoid(x) rounds to 0 (x below about -745); write the "
        "positives' and the negatives' losses in a form that cannot underflow"
    )
    _check_stable(student, "binary_nce_loss", L, want, grad, shown, hint)


@pytest.mark.points(1)
def test_q3_infonce_is_finite_for_huge_logits(student):
    """infonce_loss stays finite and exact for logits of +-1e4 (its contract), value and gradient."""
    B = 5
    L = _extreme_logits(B, 47)
    lse = np.logaddexp.reduce(L, axis=1)
    want = float(np.mean(lse - np.diag(L)))
    soft = np.exp(L - lse[:, None])
    grad = (soft - np.eye(B)) / B
    shown = "infonce_loss(L) for a 5x5 tensor L of +-1e4 (random signs, seed 47)"
    hint = (
        "exp(1e4) overflows to inf and the log of a softmax entry of 0 is -inf: compute each row's log-normaliser "
        "with a stable logsumexp (or a cross-entropy on the logits)"
    )
    _check_stable(student, "infonce_loss", L, want, grad, shown, hint)


@pytest.mark.points(2)
def test_q3_infonce_value(student):
    """infonce_loss(L) = mean_i [logsumexp_j L[i, j] - L[i, i]] (the B-way cross-entropy of each row), plus
    c * mean_i (logsumexp_j L[i, j] - log B)^2 with logsumexp_penalty=c."""
    B = 6
    L = _logits(B, 43)
    lse = np.log(np.exp(L).sum(axis=1))
    want = float(np.mean(lse - np.diag(L)))
    shown = "infonce_loss(L) for a 6x6 tensor L (seed 43)"
    got, _ = _loss(student, "infonce_loss", L, shown)
    if abs(got - want) > 1e-6:
        col = float(np.mean(np.log(np.exp(L).sum(axis=0)) - np.diag(L)))
        why = (
            " (that is the softmax over columns: the goals j of row i compete, so normalise over j)"
            if abs(got - col) < 1e-6
            else ""
        )
        raise fb.fail(
            shown,
            expected=f"{want:.6f}",
            got=f"{got:.6f}{why}",
            hint="row i is (s_i, a_i); its positive is column i; cross-entropy with targets arange(B)",
        )
    c = 0.5
    want_pen = want + c * float(np.mean((lse - np.log(B)) ** 2))
    shown = f"infonce_loss(L, logsumexp_penalty={c}) for the same L"
    got, _ = _loss(student, "infonce_loss", L, shown, logsumexp_penalty=c)
    if abs(got - want_pen) > 1e-6:
        raise fb.fail(
            shown,
            expected=f"{want_pen:.6f} = the cross-entropy {want:.6f} + c * mean_i (logsumexp_j L[i, j] - log B)^2",
            got=f"{got:.6f}",
            hint="the penalty is centred at log B (see the docstring) and averaged over the rows",
        )


L2_BIAS = 0.75  # written into critic.bias before the l2 checks, so that a missing bias shows


def _critic(student, parametrisation: str):
    S, A = 7, 3
    rng = np.random.default_rng(44)
    B = 6
    s, a, g = rng.integers(S, size=B), rng.integers(A, size=B), rng.integers(S, size=B)
    shown = f"Critic({S}, {A}, parametrisation={parametrisation!r}, repr_dim=8, hidden=16)"
    out = student.probe(
        "critic",
        shown=shown,
        n_states=S,
        n_actions=A,
        parametrisation=parametrisation,
        seed=0,
        states=s,
        actions=a,
        goals=g,
        options={"repr_dim": 8, "hidden": 16},
        bias=L2_BIAS if parametrisation == "l2" else None,
    )
    if not out.get("is_module"):
        raise fb.fail(shown, expected="a torch.nn.Module", got="something else")
    inputs = f"states={s.tolist()}, actions={a.tolist()}, goals={g.tolist()}"

    def part(key: str, what: str, shape: tuple) -> np.ndarray:
        piece = out.get(key, {})
        if not piece.get("ok"):
            err = piece.get("error", {})
            raise fb.fail(
                f"{shown}.{what}",
                inputs=inputs,
                got=f"{err.get('type')}: {err.get('message')}\n{err.get('traceback', '')}",
            )
        hint = "forward scores aligned triples: one logit per row b, shape (B,)" if key == "forward" else None
        return fb.array(
            piece["value"],
            checked=f"{shown}.{what}",
            name=what,
            shape=shape,
            allow_torch=True,
            inputs=inputs,
            hint=hint,
        )

    pair = part("pairwise", "pairwise(states, actions, goals)", (B, B))
    fwd = part("forward", "forward on every (s_i, a_i, g_j)", (B * B,)).reshape(B, B)
    fb.close(
        pair,
        fwd,
        checked=f"{shown}: pairwise[i, j] equals critic(s_i, a_i, g_j)",
        name="pairwise",
        labels=("i", "j"),
        atol=1e-5,
        rtol=1e-4,
        inputs=inputs,
        hint="pairwise pairs every (s_i, a_i) with every goal g_j; forward scores aligned triples",
    )
    table = part("table", "logit_table()", (S, A, S))
    fb.close(
        table[s, a][:, g],
        pair,
        checked=f"{shown}: logit_table()[s_i, a_i, g_j] equals pairwise[i, j]",
        name="logit_table",
        labels=("i", "j"),
        atol=1e-5,
        rtol=1e-4,
        inputs=inputs,
    )
    if parametrisation in ("inner_product", "l2"):
        phi = part("phi", "phi(states, actions)", (B, 8))
        psi = part("psi", "psi(goals)", (B, 8))
        if parametrisation == "inner_product":
            fb.close(
                pair,
                phi @ psi.T,
                checked=f"{shown}: pairwise = phi @ psi.T",
                name="pairwise",
                labels=("i", "j"),
                atol=1e-5,
                rtol=1e-4,
                inputs=inputs,
                hint="f(s, a, g) = phi(s, a) . psi(g)",
            )
        else:
            sq = ((phi[:, None, :] - psi[None, :, :]) ** 2).sum(-1)
            b = pair + sq
            fb.close(
                b,
                np.full_like(b, b.mean()),
                checked=f"{shown}: pairwise + ||phi_i - psi_j||^2 is one constant b",
                name="pairwise + dist^2",
                labels=("i", "j"),
                atol=1e-4,
                rtol=1e-4,
                inputs=inputs,
                hint="f = b - ||phi(s, a) - psi(g)||^2 with one learned scalar b (squared distance, not distance)",
            )
            fb.close(
                b,
                np.full_like(b, L2_BIAS),
                checked=f"{shown} with critic.bias set to {L2_BIAS}: pairwise + ||phi_i - psi_j||^2 equals the bias",
                name="pairwise + dist^2",
                labels=("i", "j"),
                atol=1e-4,
                rtol=1e-4,
                inputs=inputs,
                hint="the l2 logits ignore the bias: add self.bias (Eq. 11 needs a learned bias b; without it no "
                "logit exceeds 0 and no ratio above 1 can be expressed)",
            )


@pytest.mark.points(1)
def test_q3_critic_mlp_consistent(student):
    """mlp critic: forward, pairwise and logit_table agree."""
    _critic(student, "mlp")


@pytest.mark.points(1)
def test_q3_critic_inner_product_consistent(student):
    """inner_product critic: pairwise = phi @ psi.T, consistent with forward and logit_table."""
    _critic(student, "inner_product")


@pytest.mark.points(2)
def test_q3_critic_l2_consistent(student):
    """l2 critic: pairwise = b - ||phi - psi||^2, consistent with forward and logit_table."""
    _critic(student, "l2")


#: Training setups and pass margins. Measured on the reference solution over seeds 0-5 (see tests/GRADER_NOTES.md):
#: mlp corr >= 0.959, |offset| <= 0.04, excess <= 0.019; inner_product >= 0.962, <= 0.05, <= 0.014;
#: l2 >= 0.960, <= 0.14, <= 0.021. Each threshold leaves a margin of 2.4x or more (in 1 - corr, |offset|,
#: excess) on the worst seed.
TRAIN_TARGETS = {
    "mlp": dict(kwargs=dict(n_steps=300, batch_size=64, lr=3e-3, hidden=64), corr=0.90, offset=0.5, excess=0.05),
    "inner_product": dict(
        kwargs=dict(n_steps=300, batch_size=64, lr=1e-2, hidden=64), corr=0.90, offset=0.5, excess=0.04
    ),
    "l2": dict(kwargs=dict(n_steps=500, batch_size=128, lr=1e-2, hidden=64), corr=0.90, offset=0.5, excess=0.06),
}
GAMMA = 0.7
#: Seconds a training run may take: a guard against endless loops, not a speed test (a run takes a few seconds alone,
#: near a minute under parallel gradings on the 2-core CI machine).
TRAIN_TIMEOUT = 180


def train_problem():
    env, P = problems.grid("open", 3, 0.0)
    S, A = P.shape[:2]
    pi = gridworlds.uniform_policy(S, A)
    ds = gridworlds.collect_trajectories(env, pi, 200, 50, seed=0)
    p_sa = gridworlds.empirical_sa_distribution(ds)
    M = problems.occupancy(P, pi, GAMMA)
    m, R = problems.ratio_by_definition(M, p_sa)
    return ds, P, pi, p_sa, M, m, np.log(R)


def train(student, parametrisation: str, seed: int = 0, loss: str = "binary_nce", **extra):
    ds, P, pi, p_sa, M, m, logR = train_problem()
    kw = dict(TRAIN_TARGETS[parametrisation]["kwargs"], **extra)
    kwargs = dict(gamma=GAMMA, parametrisation=parametrisation, loss=loss, seed=seed, progress=False, **kw)
    args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
    shown = f"the given training loop (train_critic) with your critic module: {args}, sampler=<exact futures>"
    try:
        out = student.probe(
            "train",
            shown=shown,
            timeout=TRAIN_TIMEOUT,
            dataset=dataset(ds),
            kwargs=kwargs,
            sampler=exact_sampler(P, pi, GAMMA, seed=1),
        )
    except fb.Feedback as failure:  # a timeout or an error inside the loop: say what was checked
        raise fb.fail(
            f"that {shown} runs",
            got=str(failure),
            hint="the loop calls your Critic and contrastive_step_loss; look at the error above (a timeout means "
            "far more work per step than one (B, B) logit matrix)",
        ) from None
    piece = out["table"]
    if not piece.get("ok"):
        err = piece.get("error", {})
        raise fb.fail(f"critic.logit_table() after {shown}", got=f"{err.get('type')}: {err.get('message')}")
    table = fb.array(piece["value"], checked=f"logit_table() after {shown}", name="logits", shape=logR.shape)
    return shown, table, out["log"], (p_sa, M, m, logR), out.get("bias_used")


def check_training(student, parametrisation: str) -> None:
    shown, table, log, (p_sa, M, m, logR), bias_used = train(student, parametrisation)
    target = TRAIN_TARGETS[parametrisation]
    inputs = "200 uniform-policy trajectories of 50 steps on a 3x3 open grid, gamma=0.7, seed 0"
    if not isinstance(log, dict) or not {"step", "loss", "logit_pos", "logit_neg", "accuracy"} <= set(log):
        raise fb.fail(
            f"the log returned by {shown}",
            expected="a dict with keys step, loss, logit_pos, logit_neg, accuracy",
            got=fb.type_name(log) if not isinstance(log, dict) else f"keys {sorted(log)}",
        )
    lengths = {k: len(log[k]) if isinstance(log[k], (list, tuple, np.ndarray)) else -1 for k in log}
    n = target["kwargs"]["n_steps"]
    if set(lengths[k] for k in ("step", "loss", "logit_pos", "logit_neg", "accuracy")) != {n}:
        raise fb.fail(f"the log returned by {shown}", expected=f"lists of length n_steps = {n}", got=str(lengths))
    w = p_sa[:, :, None] * (M + m[None, None, :])
    diff = table - logR
    offset = float(np.sum(w * diff) / w.sum())
    corr = float(np.corrcoef(table.ravel(), logR.ravel())[0, 1])

    def bce(f):
        return float(
            np.sum(p_sa[:, :, None] * M * _softplus(-f)) + np.sum(p_sa[:, :, None] * m[None, None, :] * _softplus(f))
        )

    excess = bce(table) - bce(logR)
    worst = np.argsort(-np.abs(diff).ravel())[:3]
    rows = "\n".join(
        f"  f[s={i[0]}, a={i[1]}, g={i[2]}]: log R {logR[i]:.3f}, learned {table[i]:.3f}"
        for i in (np.unravel_index(k, table.shape) for k in worst)
    )
    details = (
        f"correlation with log R {corr:.3f} (need >= {target['corr']}), mean offset (learned - log R, weighted "
        f"by the data) {offset:+.3f} (need |.| <= {target['offset']}), excess expected loss over the Bayes-optimal "
        f"{excess:.4f} (need <= {target['excess']}).\nLargest differences:\n{rows}"
    )
    if corr < target["corr"] or abs(offset) > target["offset"] or excess > target["excess"]:
        shift = -np.log(target["kwargs"]["batch_size"] - 1)
        if parametrisation == "l2" and bias_used is False:
            hint = (
                "the l2 critic's bias never received a gradient, so no logit exceeds 0 and no ratio above 1 can be "
                "expressed: use self.bias in pairwise and forward (f = b - ||phi - psi||^2)"
            )
        elif abs(offset - shift) < 1.0:
            hint = (
                f"an offset near -log(B - 1) = {shift:.2f} is the signature of averaging the loss over all B^2 "
                "logits: average positives and negatives separately"
            )
        elif abs(offset) > target["offset"]:
            hint = (
                "the logits are shifted as a whole: check the weights of the two classes in binary_nce_loss, and "
                "that contrastive_step_loss pairs every (s_i, a_i) with the batch's futures"
            )
        else:
            hint = (
                "the learned logits do not follow log R: check that contrastive_step_loss pairs every (s_i, a_i) "
                "with the batch's futures, that pairwise puts the positives on the diagonal, and that the loss "
                "decreases (the returned log has the losses)"
            )
        raise fb.fail(f"that {shown} learns log R", inputs=inputs, details=details, hint=hint)


@pytest.mark.points(1)
@pytest.mark.trains
def test_q3_train_mlp_learns_log_ratio(student):
    """Training the mlp critic with binary NCE recovers log R (correlation, offset, excess loss)."""
    check_training(student, "mlp")


@pytest.mark.points(1)
@pytest.mark.trains
def test_q3_train_inner_product_learns_log_ratio(student):
    """Training the inner_product critic recovers log R."""
    check_training(student, "inner_product")


@pytest.mark.points(1)
@pytest.mark.trains
def test_q3_train_l2_learns_log_ratio(student):
    """Training the l2 critic (with its bias b) recovers log R."""
    check_training(student, "l2")


def _offset_problem(scale: float, seed: int, sparse: bool = False):
    """``(M, p_sa, m, c)``: the exact occupancy of a uniform policy, a random (non-uniform) ``p_sa``, its marginal ``m``
    and a random per-``(s, a)`` constant ``c ~ N(0, scale^2)``.

    Dense: the 3x3 open grid (gamma 0.7), every entry of ``M`` positive. ``sparse``: a random 8-state MDP in which no
    action leads into state 0 (so ``m[0] = 0``: goal 0 is never a future) and state 1 is absorbing (so ``M[1, a, x] =
    0`` for ``x != 1``: logits of ``-inf``)."""
    rng = np.random.default_rng(seed)
    if sparse:
        P = problems.random_mdp(8, 3, seed=seed, zeros=0.3)
        P[:, :, 0] = 0.0
        P[:, :, 2] += 1e-3  # keep every row a distribution after removing state 0
        P[1] = 0.0
        P[1, :, 1] = 1.0
        P /= P.sum(axis=2, keepdims=True)
    else:
        P = problems.grid("open", 3, 0.0)[1]
    S, A = P.shape[:2]
    M = problems.occupancy(P, gridworlds.uniform_policy(S, A), GAMMA)
    p_sa = rng.dirichlet(np.ones(S * A)).reshape(S, A)  # not uniform, so that m is not uniform either
    return M, p_sa, exact.marginal(M, p_sa), rng.normal(0.0, scale, size=(S, A))


def _unseen_goal_logits(table: np.ndarray, m: np.ndarray, seed: int) -> np.ndarray:
    """``table`` with arbitrary logits (+inf, 1e3, -5) at the goals with ``m = 0``: no loss ever sees them."""
    table = table.copy()
    unseen = m == 0
    table[:, :, unseen] = np.random.default_rng(seed).choice([np.inf, 1e3, -5.0], size=table[:, :, unseen].shape)
    return table


def offset_case(scale: float, seed: int, sparse: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(log R + c, m, c)``: an input of ``infonce_offset`` and its answer (``-inf`` logits where ``M = 0``)."""
    M, p_sa, m, c = _offset_problem(scale, seed, sparse)
    table = exact.log_ratio(M, p_sa) + c[:, :, None]
    return (_unseen_goal_logits(table, m, seed) if sparse else table), m, c


def _close_with_infinities(got, want, *, checked: str, name: str, labels, atol: float, rtol: float, hint: str):
    """``fb.close`` on the finite entries of ``want``, after checking that ``got`` is ``-inf`` exactly where ``want``
    is (and finite elsewhere)."""
    got = fb.array(got, checked=checked, name=name, shape=want.shape, finite=False)
    if np.isnan(got).any():
        bad = tuple(int(i) for i in np.argwhere(np.isnan(got))[0])
        raise fb.fail(checked, expected=f"no nan in {name}", got=f"nan at {bad}", hint=hint)
    fb.equal(
        np.isneginf(got).astype(np.int64),
        np.isneginf(want).astype(np.int64),
        checked=f"{checked}: where {name} is -inf (1) and where it is finite (0)",
        name=f"isneginf({name})",
        labels=labels,
        hint=hint,
    )
    finite = np.isfinite(want)
    fb.close(
        np.where(finite, got, 0.0),
        np.where(finite, want, 0.0),
        checked=checked,
        name=name,
        labels=labels,
        atol=atol,
        rtol=rtol,
        hint=hint,
    )


@pytest.mark.points(1)
def test_q3_infonce_offset_recovers_the_constant(student):
    """infonce_offset(log R + c, m) returns c: InfoNCE's per-(s, a) constant, from the table and m alone; also with
    -inf logits (M = 0) and with arbitrary logits at goals that are never a future (m = 0)."""
    cases = (
        (offset_case(2.0, seed=71), "log R exact on a 3x3 open grid (gamma=0.7, random p_sa), c ~ N(0, 4)"),
        (
            offset_case(2.0, seed=73, sparse=True),
            "log R exact on a random 8-state MDP (gamma=0.7, random p_sa) where state 1 is absorbing (-inf logits "
            "where M = 0) and no action leads into state 0 (m[0] = 0; its logits are +inf, 1e3 or -5), c ~ N(0, 4)",
        ),
    )
    for (table, m, c), where in cases:
        shown = f"infonce_offset(log R + c, m) with {where}"
        hint = (
            "E_{g ~ m}[R(s, a, g)] = 1 for every (s, a): average exp(f) with the weights m (not uniformly), let -inf "
            "logits contribute 0, and leave out the goals with m = 0 whatever their logits (no loss sees them)"
        )
        got = student.call("infonce_offset", table, m, shown=shown)
        got = fb.array(got, checked=shown, name="c", shape=c.shape, hint=hint)
        fb.close(got, c, checked=shown, name="c", labels=("s", "a"), atol=1e-9, rtol=1e-9, hint=hint)


def log_ratio_case(scale: float, seed: int, sparse: bool = False, uniform_q: bool = False):
    """``((log(M / q) + c, m, q), log R)``: an input of ``infonce_log_ratio`` (negatives from ``q``) and its answer."""
    M, p_sa, m, c = _offset_problem(scale, seed, sparse)
    G = M.shape[2]
    q = np.full(G, 1.0 / G) if uniform_q else np.random.default_rng(seed + 1).dirichlet(np.ones(G))
    with np.errstate(divide="ignore"):
        table = np.log(M) - np.log(q)[None, None, :] + c[:, :, None]
    log_R = exact.log_ratio(M, p_sa)  # -inf where M = 0, also at the goals with m = 0 (0 / 0 rule)
    return (_unseen_goal_logits(table, m, seed) if sparse else table, m, q), log_R


def _row_normalised(table: np.ndarray, weights: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``table - log sum_g weights[g] exp(table[..., g])`` over the goals in ``keep`` (``-inf`` elsewhere): what a
    submission returns if it normalises the rows under ``weights`` and stops there (the grader's diagnosis)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        shifted = table[:, :, keep] + np.log(weights[keep])[None, None, :]
        offset = np.logaddexp.reduce(shifted, axis=2, keepdims=True)
    out = np.full(table.shape, -np.inf)
    out[:, :, keep] = table[:, :, keep] - offset
    return out


def check_log_ratio(student, case, where: str) -> None:
    (table, m, q), want = case
    shown = f"infonce_log_ratio(logits, m, q) for a minimiser of InfoNCE with negatives from q: {where}"
    got = student.call("infonce_log_ratio", table, m, q, shown=shown)
    hint = (
        "the softmax of a row compares the positive with negatives drawn from q: work out which ratio that loss "
        "identifies, up to what, which average removes the row constant, and how to pass from that ratio to M / m. "
        "-inf where M = 0 and at the goals with m = 0, whatever their logits; exp overflows above about 709"
    )
    try:
        _close_with_infinities(
            got, want, checked=shown, name="log R", labels=("s", "a", "g"), atol=1e-9, rtol=1e-9, hint=hint
        )
    except fb.Feedback as failure:
        seen = m > 0
        near = {
            "the row normaliser of negatives drawn from m (notes 2.5), but here the negatives come from q": (
                _row_normalised(table, m, seen)
            ),
            "a table still relative to q, the negatives' distribution: the answer is the ratio to m": (
                _row_normalised(table, q, seen)
            ),
        }
        got_array = np.asarray(getattr(got, "array", got), dtype=np.float64) if not isinstance(got, dict) else None
        for what, candidate in near.items():
            if got_array is not None and got_array.shape == want.shape:
                finite = np.isfinite(candidate)
                with np.errstate(invalid="ignore"):
                    if np.array_equal(np.isfinite(got_array), finite) and np.allclose(
                        got_array[finite], candidate[finite], atol=1e-7
                    ):
                        raise fb.Feedback(f"{failure}\nDiagnosis: your table is {what}.") from None
        raise


@pytest.mark.points(2)
def test_q3_infonce_log_ratio_with_negatives_from_q(student):
    """infonce_log_ratio(f, m, q) returns log R = log(M / m) from a minimiser f of InfoNCE whose negatives were drawn
    from q (uniform, and random): the exact log R of gridworlds.exact is the truth."""
    check_log_ratio(
        student,
        log_ratio_case(2.0, seed=74, uniform_q=True),
        "3x3 open grid (gamma=0.7, random p_sa), q uniform over the 9 states, row constants c ~ N(0, 4)",
    )
    check_log_ratio(
        student,
        log_ratio_case(2.0, seed=75),
        "3x3 open grid (gamma=0.7, random p_sa), q random (Dirichlet(1), seed 76), row constants c ~ N(0, 4)",
    )


def _torch_value(value, shown: str) -> np.ndarray:
    if isinstance(value, dict) or not hasattr(value, "array"):
        raise fb.fail(shown, expected="a pair (loss tensor, logits tensor)", got=fb.type_name(value))
    return np.asarray(value.array, dtype=np.float64)


@pytest.mark.points(1)
def test_q3_step_loss_uses_the_chosen_loss(student):
    """contrastive_step_loss returns the chosen loss (infonce with the config's penalty) of pairwise(s, a, futures)."""
    rng = np.random.default_rng(45)
    S, A, B = 7, 3, 6
    batch = {"n_states": S, "n_actions": A, "states": rng.integers(S, size=B), "actions": rng.integers(A, size=B)}
    batch["futures"] = rng.integers(S, size=B)
    for loss, penalty in (("infonce", 0.5), ("binary_nce", 0.0)):
        shown = f"contrastive_step_loss(Critic(7, 3, 'inner_product'), states, actions, futures, {loss!r}, config)"
        shown += f" with config.logsumexp_penalty={penalty}" if loss == "infonce" else ""
        out = student.probe(
            "step_loss", shown=shown, parametrisation="inner_product", seed=0, batch=batch, loss=loss, penalty=penalty
        )
        logits = _torch_value(out.get("logits"), shown)
        value = float(_torch_value(out.get("value"), shown).reshape(()))
        pair = out["pairwise"]
        if pair.get("ok"):
            fb.close(
                logits,
                np.asarray(pair["value"].array),
                checked=shown + ": the logits",
                name="logits",
                labels=("i", "j"),
                atol=1e-6,
                rtol=1e-5,
                hint="the logits are critic.pairwise(states, actions, futures): each pair against the batch's futures",
            )
        diag = np.diagonal(logits)
        if loss == "infonce":
            lse = np.logaddexp.reduce(logits, axis=1)
            want = float(np.mean(lse - diag) + penalty * np.mean((lse - np.log(B)) ** 2))
        else:
            off = ~np.eye(B, dtype=bool)
            want = float(np.mean(_softplus(-diag)) + np.mean(_softplus(logits[off])))
        if abs(value - want) > 1e-5 * max(1.0, abs(want)):
            raise fb.fail(
                shown,
                expected=f"{want:.6f}, the {loss} loss of the returned logits"
                + (f" with the penalty {penalty} from config.logsumexp_penalty" if loss == "infonce" else ""),
                got=f"{value:.6f}",
                hint="dispatch on the loss argument: infonce_loss(logits, config.logsumexp_penalty) for 'infonce', "
                "binary_nce_loss(logits) for 'binary_nce'",
            )
    out = student.probe("step_loss_name", shown="contrastive_step_loss(..., loss='hinge', config)", name="hinge")
    if out.get("raised") != "ValueError":
        got = (
            f"{out['raised']}: {out.get('message')}"
            if "raised" in out
            else f"no error: it returned {fb.type_name(out.get('returned'))}"
        )
        raise fb.fail(
            "contrastive_step_loss(critic, states, actions, futures, 'hinge', config) (an unknown loss name)",
            expected="a ValueError naming the known losses ('binary_nce', 'infonce')",
            got=got,
            hint="an unknown loss name is a ValueError (the contract): dispatch on the two names and raise otherwise, "
            "instead of treating every other name as one of them",
        )


# -- false-negative designs (read by benchmarks/false_negative_design.py, not by grading) -----------------------------
def _training_criteria(parametrisation: str):
    """corr >= thr, |offset| <= thr and excess <= thr of ``check_training``, as ``(value, threshold, sign)``."""

    def criteria(tables: list[np.ndarray]) -> dict[str, tuple[float, float, int]]:
        _, _, _, p_sa, M, m, logR = train_problem()
        target = TRAIN_TARGETS[parametrisation]
        table = tables[0]
        w = p_sa[:, :, None] * (M + m[None, None, :])
        offset = float(np.sum(w * (table - logR)) / w.sum())
        corr = float(np.corrcoef(table.ravel(), logR.ravel())[0, 1])

        def bce(f: np.ndarray) -> float:
            return float(
                np.sum(p_sa[:, :, None] * M * _softplus(-f))
                + np.sum(p_sa[:, :, None] * m[None, None, :] * _softplus(f))
            )

        return {
            "corr": (corr, target["corr"], +1),
            "|offset|": (abs(offset), target["offset"], -1),
            "excess": (bce(table) - bce(logR), target["excess"], -1),
        }

    return criteria


_SEEDED_CRITIC = "pairwise, forward and logit_table agree on a seeded critic"
#: Q3's seeded critics are checked against themselves: the seed only sets the weights, so nothing is left to chance.
FALSE_NEGATIVE_DESIGNS = [
    problems.exact_design("test_q3_critic_mlp_consistent", _SEEDED_CRITIC),
    problems.exact_design("test_q3_critic_inner_product_consistent", _SEEDED_CRITIC),
    problems.exact_design("test_q3_critic_l2_consistent", _SEEDED_CRITIC),
    problems.exact_design(
        "test_q3_step_loss_uses_the_chosen_loss", "the step loss of a seeded critic against the chosen loss"
    ),
    problems.FalseNegativeDesign("test_q3_train_mlp_learns_log_ratio", criteria=_training_criteria("mlp")),
    problems.FalseNegativeDesign(
        "test_q3_train_inner_product_learns_log_ratio", criteria=_training_criteria("inner_product")
    ),
    problems.FalseNegativeDesign("test_q3_train_l2_learns_log_ratio", criteria=_training_criteria("l2")),
]


# ==================== BEGIN HIDDEN TESTS ====================
# Q3 hidden tests: training is deterministic in its seed; InfoNCE's constant and the log ratio behind negatives from
# q are recovered without overflow and with -inf entries; pairwise takes B' != B goals and forward costs O(B).


def _log_ratio_cases() -> list[tuple[str, tuple]]:
    """The hidden inputs of ``infonce_log_ratio``, with what the feedback calls them."""
    return [
        (
            "3x3 open grid (gamma=0.7, random p_sa), q random, row constants c ~ N(0, 400^2) (exp overflows)",
            log_ratio_case(400.0, seed=77),
        ),
        (
            "a random 8-state MDP (gamma=0.7, random p_sa) where state 1 is absorbing (-inf logits where M = 0) and "
            "no action leads into state 0 (m[0] = 0 < q[0]; its logits are +inf, 1e3 or -5), q random, c ~ N(0, 4)",
            log_ratio_case(2.0, seed=78, sparse=True),
        ),
    ]


#: The graded inputs of Q3's understanding part (positional arguments), visible tests' and hidden tests' alike: the
#: leak test computes the reference answers from them and looks for those in every shipped text.
UNDERSTANDING_CASES: dict[str, list[tuple]] = {
    "infonce_log_ratio": [
        args
        for args, _ in [
            log_ratio_case(2.0, seed=74, uniform_q=True),
            log_ratio_case(2.0, seed=75),
            *(case for _, case in _log_ratio_cases()),
        ]
    ]
}


@pytest.mark.points(1)
@pytest.mark.trains
def test_q3_training_is_deterministic(student):
    """train_critic with the same dataset and seed twice gives the same logit table."""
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
    table, m, c = offset_case(400.0, seed=72)
    shown = "infonce_offset(log R + c, m) with c ~ N(0, 400^2) (offsets of several hundred)"
    hint = "exp overflows above about 709 (and underflows below -745): subtract the row maximum first (logsumexp)"
    got = student.call("infonce_offset", table, m, shown=shown)
    got = fb.array(got, checked=shown, name="c", shape=c.shape, hint=hint)
    fb.close(got, c, checked=shown, name="c", labels=("s", "a"), atol=1e-7, rtol=1e-9, hint=hint)


@pytest.mark.points(1)
def test_q3_infonce_log_ratio_overflow_and_infinite_logits(student):
    """infonce_log_ratio stays exact for row constants of several hundred, -inf logits and goals with m = 0."""
    for where, case in _log_ratio_cases():
        check_log_ratio(student, case, where)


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
FALSE_NEGATIVE_DESIGNS += [
    problems.exact_design(
        "test_q3_critic_takes_other_goals_and_forward_is_linear", "identities of a seeded critic's logits"
    ),
]
# ==================== END HIDDEN TESTS ======================
