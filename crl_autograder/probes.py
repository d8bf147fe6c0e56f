"""Trusted functions that run inside a worker, next to the student's module.

A probe receives plain data (numbers, strings, numpy arrays) from the grader, builds the objects the student's
function expects (a ``numpy.random.Generator``, a ``gridworlds.Dataset``, a torch tensor, a reference sampler), calls
the student's code and turns what comes back into plain data again. Torch modules never leave the worker: a probe
that trains a critic returns its ``logit_table()`` and its log, not the network.

Argument tags (made by ``sandbox.rng`` etc. in the grader)::

    {"__rng__": seed}                      -> numpy.random.default_rng(seed)
    {"__dataset__": {states, actions, n_states, n_actions, goals}} -> gridworlds.Dataset
    {"__tensor__": array, "grad": bool}    -> torch.tensor(array)
    {"__exact_sampler__": {P, pi, gamma, seed}} -> a positive-pair sampler drawing futures from the exact M
    {"__env__": {layout, slip, ...}}       -> gridworlds.make(**options)
"""

from __future__ import annotations

import importlib
import os
import sys
import traceback
import types
from typing import Any

import numpy as np

#: Name under which a submission directory is imported, as a package (so ``from .sampling import ...`` works).
PACKAGE = "crl_submission"
_TEXT_LIMIT = 3000


class StudentError(Exception):
    """The student's code failed (import error, exception, wrong kind of object); ``info`` describes it."""

    def __init__(self, info: dict) -> None:
        super().__init__(info.get("message", ""))
        self.info = info


def _cut(text: str, limit: int = _TEXT_LIMIT) -> str:
    text = str(text)
    return text if len(text) <= limit else text[: limit - 20] + " ... [cut]"


def describe_exception(err: BaseException, directory: str, where: str) -> dict:
    """Type, message and the traceback frames that lie in the student's files (never the grader's)."""
    frames = []
    for fr in traceback.extract_tb(err.__traceback__):
        if os.path.abspath(fr.filename).startswith(os.path.abspath(directory) + os.sep):
            frames.append(f'  File "{os.path.basename(fr.filename)}", line {fr.lineno}, in {fr.name}\n    {fr.line}')
    try:
        message = str(err)
    except Exception:  # noqa: BLE001 - a hostile __str__
        message = "<unprintable message>"
    return {
        "kind": where,
        "type": type(err).__name__,
        "message": _cut(message, 1500),
        "traceback": _cut("\n".join(frames[-6:]), 2500),
    }


class StudentModule:
    """Imports ``<directory>/<name>.py`` on first use, as ``crl_submission.<name>``; remembers an import failure."""

    def __init__(self, directory: str, name: str) -> None:
        self.directory = directory
        self.name = name
        self._module: types.ModuleType | None = None
        self._error: dict | None = None

    def get(self) -> types.ModuleType:
        if self._module is not None:
            return self._module
        if self._error is not None:
            raise StudentError(self._error)
        path = os.path.join(self.directory, self.name + ".py")
        if not os.path.isfile(path):
            self._error = {
                "kind": "missing",
                "type": "FileNotFoundError",
                "message": f"{self.name}.py is not in the submission",
                "traceback": "",
            }
            raise StudentError(self._error)
        if PACKAGE not in sys.modules:
            # A synthetic package: the student's __init__.py (if any) is not run, so it cannot break every question.
            pkg = types.ModuleType(PACKAGE)
            pkg.__path__ = [self.directory]
            pkg.__package__ = PACKAGE
            sys.modules[PACKAGE] = pkg
        from crl_autograder import registry

        for question in registry.QUESTIONS:  # the earlier questions' modules the grader supplies for this one
            if question.module == self.name:
                for sibling, given in question.given_siblings.items():
                    try:
                        sys.modules[f"{PACKAGE}.{sibling}"] = importlib.import_module(given)
                    except ImportError:  # the student release leaves it out: the student's own module serves
                        pass
        try:
            self._module = importlib.import_module(f"{PACKAGE}.{self.name}")
        except BaseException as err:  # noqa: BLE001 - SyntaxError, SystemExit, anything at import time
            self._error = describe_exception(err, self.directory, where="import")
            if isinstance(err, SyntaxError):
                self._error["traceback"] = (
                    f'  File "{self.name}.py", line {err.lineno}\n    {(err.text or "").rstrip()}'
                )
            raise StudentError(self._error) from None
        return self._module

    def function(self, name: str) -> Any:
        module = self.get()
        fn = getattr(module, name, None)
        if fn is None or not callable(fn):
            raise StudentError(
                {
                    "kind": "missing",
                    "type": "AttributeError",
                    "message": f"{self.name}.py has no function or class named {name}",
                    "traceback": "",
                }
            )
        return fn


# -- arguments ------------------------------------------------------------------------------------------------------
def _exact_sampler(P: np.ndarray, pi: np.ndarray, gamma: float, seed: int) -> Any:
    """A positive-pair sampler that needs no student code: ``(s, a)`` uniform over the dataset's transitions and the
    future drawn from the exact occupancy ``M[s, a]`` (``gridworlds.exact``). It keeps its own generator, so the
    pairs do not depend on how the caller seeds or shares its ``rng``."""
    from gridworlds import exact

    cdf = np.cumsum(exact.discounted_occupancy(P, pi, gamma), axis=-1)
    S = P.shape[0]
    own = np.random.default_rng(seed)

    def sampler(dataset: Any, batch_size: int, gamma_: float = gamma, rng: Any = None, **_: Any) -> tuple:
        sampler.calls += 1
        states, actions = np.asarray(dataset.states), np.asarray(dataset.actions)
        n, T = actions.shape
        i = own.integers(n, size=int(batch_size))
        t = own.integers(T, size=int(batch_size))
        s, a = states[i, t], actions[i, t]
        u = own.random(int(batch_size))
        x = np.minimum((u[:, None] > cdf[s, a]).sum(axis=1), S - 1)
        return s.astype(np.int64), a.astype(np.int64), x.astype(np.int64)

    sampler.calls = 0
    return sampler


def build(value: Any) -> Any:
    """Turn tagged plain data from the grader into the objects the student's function takes."""
    if isinstance(value, dict):
        if "__rng__" in value:
            return np.random.default_rng(int(value["__rng__"]))
        if "__dataset__" in value:
            from gridworlds.data import Dataset

            d = value["__dataset__"]
            goals = d.get("goals")
            return Dataset(
                states=np.asarray(d["states"], dtype=np.int64),
                actions=np.asarray(d["actions"], dtype=np.int64),
                n_states=int(d["n_states"]),
                n_actions=int(d["n_actions"]),
                goals=None if goals is None else np.asarray(goals, dtype=np.int64),
            )
        if "__tensor__" in value:
            import torch

            t = torch.tensor(np.asarray(value["__tensor__"]))
            if value.get("grad"):
                t.requires_grad_(True)
            return t
        if "__env__" in value:
            import gridworlds

            return gridworlds.make(**value["__env__"])
        if "__exact_sampler__" in value:
            d = value["__exact_sampler__"]
            return _exact_sampler(np.asarray(d["P"]), np.asarray(d["pi"]), float(d["gamma"]), int(d["seed"]))
        return {k: build(v) for k, v in value.items()}
    if isinstance(value, list):
        return [build(v) for v in value]
    return value


# -- results --------------------------------------------------------------------------------------------------------
def plain(value: Any, depth: int = 0) -> Any:
    """What the student returned, as plain data; anything else becomes ``{"__object__": type name}``."""
    if depth > 20:
        return {"__object__": "deeply nested value"}
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            return {"__object__": "numpy array of dtype object"}
        return value
    mod = type(value).__module__.split(".")[0]
    if mod == "torch":
        import torch

        if isinstance(value, torch.Tensor):
            return {"__torch__": value.detach().cpu().numpy(), "requires_grad": bool(value.requires_grad)}
    if isinstance(value, (bool, int, float, str, np.generic)) or value is None:
        return value.item() if isinstance(value, np.generic) else value
    if isinstance(value, (tuple, list)):
        return {"__seq__": type(value).__name__, "items": [plain(v, depth + 1) for v in value]}
    if isinstance(value, dict):
        return {"__dict__": {str(k): plain(v, depth + 1) for k, v in value.items()}}
    return {"__object__": type(value).__name__}


def _call(fn: Any, directory: str, *args: Any, **kwargs: Any) -> Any:
    try:
        return fn(*args, **kwargs)
    except BaseException as err:  # noqa: BLE001 - SystemExit included
        raise StudentError(describe_exception(err, directory, where="call")) from None


def _attempt(fn: Any, directory: str, *args: Any, **kwargs: Any) -> dict:
    """Run one piece of a multi-part probe; its failure is reported without hiding the other parts."""
    try:
        return {"ok": True, "value": plain(fn(*args, **kwargs))}
    except BaseException as err:  # noqa: BLE001
        return {"ok": False, "error": describe_exception(err, directory, where="call")}


# -- probes ---------------------------------------------------------------------------------------------------------
def probe_call(mod: StudentModule, func: str, args: list | None = None, kwargs: dict | None = None) -> Any:
    """``module.func(*args, **kwargs)`` and its result as plain data."""
    fn = mod.function(func)
    return plain(_call(fn, mod.directory, *build(args or []), **build(kwargs or {})))


def probe_loss(mod: StudentModule, func: str, logits: np.ndarray, kwargs: dict | None = None) -> dict:
    """A loss of a ``(B, B)`` logit matrix: its value, whether it is a torch scalar, and its gradient by autograd."""
    import torch

    torch.set_num_threads(1)
    fn = mod.function(func)
    x = torch.tensor(np.asarray(logits, dtype=np.float64), requires_grad=True)
    out = _call(fn, mod.directory, x, **(kwargs or {}))
    return _loss_result(out, mod, {"grad": x})


def _loss_result(out: Any, mod: StudentModule, leaves: dict) -> dict:
    """A student's loss as plain data: whether it is a torch tensor, its shape and value, whether it requires grad,
    and, for a scalar, the gradient that reaches each input in ``leaves`` (``{result key: leaf tensor}``; ``None``
    where no gradient arrives) or the error its ``backward`` raised."""
    import torch

    result: dict = {"is_tensor": isinstance(out, torch.Tensor)}
    if not isinstance(out, torch.Tensor):
        result["value"] = plain(out)
        return result
    result["shape"] = list(out.shape)
    result["value"] = out.detach().cpu().numpy().astype(np.float64)
    result["requires_grad"] = bool(out.requires_grad)
    if out.requires_grad and out.numel() == 1:
        try:
            out.backward()
        except BaseException as err:  # noqa: BLE001
            result["grad_error"] = describe_exception(err, mod.directory, where="call")
            return result
        for key, leaf in leaves.items():
            result[key] = None if leaf.grad is None else leaf.grad.detach().numpy().copy()
    return result


def probe_critic(
    mod: StudentModule,
    n_states: int,
    n_actions: int,
    parametrisation: str,
    seed: int,
    states: np.ndarray,
    actions: np.ndarray,
    goals: np.ndarray,
    options: dict | None = None,
    bias: float | None = None,
) -> dict:
    """Build ``Critic(...)`` (seeded) and evaluate every entry point on the same inputs, each part on its own.
    ``bias``: a value written into ``critic.bias`` first (the l2 bias starts at 0, which would hide a missing bias)."""
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    cls = mod.function("Critic")
    critic = _call(cls, mod.directory, n_states, n_actions, parametrisation=parametrisation, **(options or {}))
    out: dict = {"is_module": isinstance(critic, torch.nn.Module)}
    if bias is not None and isinstance(getattr(critic, "bias", None), torch.Tensor):
        with torch.no_grad():
            critic.bias.fill_(float(bias))
    s, a, g = (torch.as_tensor(np.asarray(v, dtype=np.int64)) for v in (states, actions, goals))
    B = len(s)
    # forward on every (i, j) combination, row-major, so the grader can compare it with pairwise[i, j]
    s2, a2, g2 = s.repeat_interleave(B), a.repeat_interleave(B), g.repeat(B)
    with torch.no_grad():
        out["forward"] = _attempt(lambda: critic(s2, a2, g2), mod.directory)
        out["pairwise"] = _attempt(lambda: critic.pairwise(s, a, g), mod.directory)
        out["table"] = _attempt(lambda: critic.logit_table(), mod.directory)
        if parametrisation in ("inner_product", "l2"):
            out["phi"] = _attempt(lambda: critic.phi(s, a), mod.directory)
            out["psi"] = _attempt(lambda: critic.psi(g), mod.directory)
    if isinstance(critic, torch.nn.Module):
        out["n_parameters"] = int(sum(p.numel() for p in critic.parameters()))
    return out


def probe_train(
    mod: StudentModule,
    dataset: dict,
    kwargs: dict,
    sampler: dict | None = None,
    phi_psi: bool = False,
) -> dict:
    """The grader's own ``scaffolding.training.train_critic`` on the student's critic module (``kwargs``: the fields
    of ``TrainingConfig`` and ``preset``; the exact sampler injected if given, else the student's Q1 sampler).
    Returns the learned ``logit_table()``, the log, and for representation critics ``phi`` of every ``(s, a)`` and
    ``psi`` of every goal. The student's ``train_critic`` wrapper is never called: the loop is given code."""
    import torch

    from scaffolding import training
    from scaffolding.config import resolve_config

    torch.set_num_threads(1)
    module = mod.get()
    settings = dict(build(kwargs))
    settings.pop("progress", None)
    config = resolve_config(settings.pop("parametrisation", None), settings.pop("preset", "default"), **settings)
    if sampler is not None:
        sampler_fn = build(sampler)
    else:
        sampler_fn = StudentModule(mod.directory, "sampling").function("sample_positive_pairs")
    fn = training.train_critic
    result = _call(fn, mod.directory, build(dataset), config, module=module, sampler=sampler_fn, progress=False)
    calls = int(getattr(sampler_fn, "calls", -1))
    if not (isinstance(result, tuple) and len(result) == 2):
        raise StudentError(
            {
                "kind": "call",
                "type": "TypeError",
                "traceback": "",
                "message": f"train_critic must return (critic, log), got {type(result).__name__}",
            }
        )
    critic, log = result
    out: dict = {"log": plain(log), "sampler_calls": calls}
    bias = getattr(critic, "bias", None)
    if isinstance(bias, torch.Tensor):  # after the last step the gradient stays: None if the bias never took part
        out["bias_used"] = bias.grad is not None and bool(torch.any(bias.grad != 0))
    out["table"] = _attempt(lambda: critic.logit_table(), mod.directory)
    if phi_psi:
        d = build(dataset)
        S, A = d.n_states, d.n_actions
        s = torch.arange(S).repeat_interleave(A)
        a = torch.arange(A).repeat(S)
        with torch.no_grad():
            out["phi"] = _attempt(lambda: critic.phi(s, a), mod.directory)
            out["psi"] = _attempt(lambda: critic.psi(torch.arange(S)), mod.directory)
    return out


def probe_step_loss(
    mod: StudentModule, parametrisation: str, seed: int, batch: dict, loss: str, penalty: float
) -> dict:
    """``contrastive_step_loss`` of a seeded student ``Critic`` on one batch, with the grader's ``TrainingConfig``:
    the loss value, the logits it returned, and ``critic.pairwise`` of the batch's futures for comparison."""
    import torch

    from scaffolding.config import resolve_config

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    S, A = int(batch["n_states"]), int(batch["n_actions"])
    critic = _call(mod.function("Critic"), mod.directory, S, A, parametrisation=parametrisation, repr_dim=8, hidden=16)
    s, a, g = (torch.as_tensor(np.asarray(batch[k], dtype=np.int64)) for k in ("states", "actions", "futures"))
    config = resolve_config(parametrisation, "fast", loss=loss, logsumexp_penalty=penalty)
    result = _call(mod.function("contrastive_step_loss"), mod.directory, critic, s, a, g, loss, config)
    out: dict = {"pairwise": _attempt(lambda: critic.pairwise(s, a, g), mod.directory)}
    if not (isinstance(result, tuple) and len(result) == 2):
        out["value"] = plain(result)
        return out
    out["value"], out["logits"] = plain(result[0]), plain(result[1])
    return out


def probe_given(
    mod: StudentModule, target: str, module_arg: str, args: list | None = None, kwargs: dict | None = None
) -> Any:
    """Given code run on the student's module: ``scaffolding.<target>(*args, <module_arg>=module, **kwargs)`` (e.g.
    ``loops.exact_ratio_iteration`` with ``module``), so an edited copy of the given code is never graded."""
    import importlib

    where, _, name = target.rpartition(".")
    fn = getattr(importlib.import_module(f"scaffolding.{where}"), name)
    module = mod.get()
    return plain(_call(fn, mod.directory, *build(args or []), **{module_arg: module}, **build(kwargs or {})))


def probe_collect(mod: StudentModule, env: dict, actions: np.ndarray, sizes: dict) -> dict:
    """``collect_with_extracted_policy(env, actions, n_trajectories, length, epsilon, seed)`` on a gridworld built
    here; returns the dataset's arrays (``states``, ``actions``, ``goals``) and its type name."""
    fn = mod.function("collect_with_extracted_policy")
    keys = ("n_trajectories", "length", "epsilon", "seed")
    data = _call(fn, mod.directory, build({"__env__": env}), np.asarray(actions), *(sizes[k] for k in keys))
    out: dict = {"type": type(data).__name__}
    for key in ("states", "actions", "goals"):
        value = getattr(data, key, None)
        out[key] = None if value is None else plain(np.asarray(value))
    return out


def probe_ping(mod: StudentModule) -> dict:
    """Import the module (and nothing else); used to report an import error once per question."""
    mod.get()
    return {"ok": True}


def probe_hello(mod: StudentModule) -> dict:
    """Answer without touching the student's module: the worker started and can read the grader's code."""
    return {"hello": True}


PROBES = {
    "hello": probe_hello,
    "call": probe_call,
    "loss": probe_loss,
    "critic": probe_critic,
    "train": probe_train,
    "given": probe_given,
    "step_loss": probe_step_loss,
    "collect": probe_collect,
    "ping": probe_ping,
}


def run(mod: StudentModule, probe: str, kwargs: dict) -> Any:
    if probe not in PROBES:
        raise ValueError(f"unknown probe {probe}")
    return PROBES[probe](mod, **kwargs)


# ---- Q7 ---- (temporal-difference contrastive learning; owned by the Q7 engineer)
def probe_td_loss(mod: StudentModule, logits: np.ndarray, target_logits: np.ndarray, batch: dict, gamma: float) -> dict:
    """``td_loss`` on float64 ``(S, A, G)`` tables that both require grad: its value, and the gradients that reach
    ``logits`` and ``target_logits`` (the latter must be none: the bootstrap weight is a constant)."""
    import torch

    torch.set_num_threads(1)
    fn = mod.function("td_loss")
    f = torch.tensor(np.asarray(logits, dtype=np.float64), requires_grad=True)
    f_target = torch.tensor(np.asarray(target_logits, dtype=np.float64), requires_grad=True)
    keys = ("states", "actions", "next_states", "next_acts", "goals")
    out = _call(fn, mod.directory, f, f_target, *(np.asarray(batch[k], dtype=np.int64) for k in keys), float(gamma))
    return _loss_result(out, mod, {"grad": f, "target_grad": f_target})


def probe_td_train(mod: StudentModule, dataset: dict, gamma: float, kind: str, options: dict) -> dict:
    """The given Q7 loops (``scaffolding.td``, the grader's copy) run on the student's module: ``kind="td"`` trains a
    free logit table (``target`` and ``TDConfig`` fields in ``options``), ``kind="sr"`` the successor representation
    (``sr_by_td`` keyword arguments). Returns ``{"table": (S, A, S)}``."""
    import torch

    from scaffolding import td
    from scaffolding.config import TDConfig

    torch.set_num_threads(1)
    module = mod.get()
    data = build(dataset)
    options = dict(options)
    if kind == "td":
        target = options.pop("target", "greedy")
        config = TDConfig(**options)
        table, _ = _call(td.train_td, mod.directory, data, float(gamma), module=module, target=target, config=config)
    elif kind == "sr":
        table = _call(td.sr_by_td, mod.directory, data, float(gamma), module=module, **options)
    else:
        raise ValueError(f"unknown kind {kind!r}")
    return {"table": plain(table)}


def probe_call_inputs(mod: StudentModule, func: str, args: list) -> dict:
    """``module.func(*args)`` like ``probe_call``, and which array arguments the call changed in place (their
    positions): a contract that says "the input is not modified" cannot be seen through a plain call, whose
    arguments are copies in the worker."""
    fn = mod.function(func)
    built = build(args)
    before = {i: np.array(a, copy=True) for i, a in enumerate(built) if isinstance(a, np.ndarray)}
    value = plain(_call(fn, mod.directory, *built))
    changed = [i for i, a in before.items() if not np.array_equal(a, built[i], equal_nan=True)]
    return {"value": value, "changed": changed}


PROBES.update({"td_loss": probe_td_loss, "td_train": probe_td_train, "call_inputs": probe_call_inputs})
# ---- end Q7 ----


# ---- Q3, Q4 ---- (contract clauses the generic probes cannot reach; owned by the Q3/Q4 engineer)
def probe_critic_batches(
    mod: StudentModule, parametrisation: str, seed: int, pairs: dict, goals: np.ndarray, long_size: int
) -> dict:
    """A seeded ``Critic(7, 3)``: ``pairwise`` of ``B`` pairs against ``B' != B`` goals, ``forward`` on each of those
    ``B B'`` combinations (row-major, to compare), and ``forward`` alone on ``long_size`` aligned triples drawn here
    (a ``(B, B)`` temporary at that size exceeds the worker's memory limit)."""
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    critic = _call(mod.function("Critic"), mod.directory, 7, 3, parametrisation=parametrisation, repr_dim=8, hidden=16)
    s, a = (torch.as_tensor(np.asarray(pairs[k], dtype=np.int64)) for k in ("states", "actions"))
    g = torch.as_tensor(np.asarray(goals, dtype=np.int64))
    B, B2 = len(s), len(g)
    own = np.random.default_rng(seed)
    long = [torch.as_tensor(own.integers(n, size=int(long_size))) for n in (7, 3, 7)]
    with torch.no_grad():
        return {
            "pairwise": _attempt(lambda: critic.pairwise(s, a, g), mod.directory),
            "forward": _attempt(
                lambda: critic(s.repeat_interleave(B2), a.repeat_interleave(B2), g.repeat(B)), mod.directory
            ),
            "long": _attempt(lambda: critic(*long), mod.directory),
        }


def probe_step_loss_name(mod: StudentModule, name: str) -> dict:
    """``contrastive_step_loss`` called with loss name ``name`` (the config itself is valid, ``binary_nce``): the
    type and message of what it raised, or what it returned."""
    import torch

    from scaffolding.config import resolve_config

    torch.set_num_threads(1)
    torch.manual_seed(0)
    critic = _call(mod.function("Critic"), mod.directory, 7, 3, parametrisation="inner_product", repr_dim=8, hidden=16)
    s, a, g = (torch.as_tensor(v) for v in ([0, 1, 2, 3], [0, 1, 2, 0], [4, 5, 6, 0]))
    config = resolve_config("inner_product", "fast", loss="binary_nce")
    try:
        result = mod.function("contrastive_step_loss")(critic, s, a, g, name, config)
    except BaseException as err:  # noqa: BLE001 - what the student raised is the answer
        return {"raised": type(err).__name__, "message": str(err)[:500]}
    return {"returned": plain(result)}


#: A ``numpy.random.Generator`` (same stream as ``default_rng(seed)``) that counts the calls to its sampling methods,
#: so a test can tell a loop over time steps from a loop over rollouts. The student's code calls its methods, and the
#: delegation guard refuses calls from student code into functions defined in ``crl_autograder/`` files; the class
#: computes no answer, so it is compiled under a file name of its own, outside the guard's truth folders.
_COUNTING_GENERATOR = """
import numpy as np


class CountingGenerator(np.random.Generator):
    SAMPLERS = frozenset(
        {"random", "integers", "choice", "uniform", "normal", "standard_normal", "multinomial", "binomial", "geometric"}
    )

    def __init__(self, seed):
        super().__init__(np.random.PCG64(seed))
        self.draw_calls = 0

    def __getattribute__(self, name):
        if name in CountingGenerator.SAMPLERS:
            object.__setattr__(self, "draw_calls", object.__getattribute__(self, "draw_calls") + 1)
        return super().__getattribute__(name)
"""


def _counting_generator(seed: int) -> Any:
    namespace: dict = {}
    exec(compile(_COUNTING_GENERATOR, "<grader: counting generator>", "exec"), namespace)  # noqa: S102 - our own text
    return namespace["CountingGenerator"](seed)


def probe_rollout_draws(
    mod: StudentModule,
    P: np.ndarray,
    actions: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    horizon: int,
    seed: int,
) -> dict:
    """``rollout_goal_reaching`` with a counting generator: its outcome and how many sampling calls it made."""
    rng = _counting_generator(int(seed))
    fn = mod.function("rollout_goal_reaching")
    out = _call(
        fn, mod.directory, np.asarray(P), np.asarray(actions), np.asarray(starts), np.asarray(goals), horizon, rng
    )
    return {"reached": plain(out), "draw_calls": int(rng.draw_calls)}


PROBES.update(
    {
        "critic_batches": probe_critic_batches,
        "step_loss_name": probe_step_loss_name,
        "rollout_draws": probe_rollout_draws,
    }
)
# ---- end Q3, Q4 ----
