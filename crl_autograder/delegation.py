"""No credit for delegation: inside a worker, a student's code may not call the course's truth.

The release ships the exact answers on purpose (students test against ``gridworlds.exact``; the given code and the
grader need them too), so a graded part could be "solved" by calling them. The worker therefore runs a *call guard*
(``Guard``): a global trace function (``sys.settrace``) that sees every Python call. A call is refused when

- the function called is defined in the truth: ``gridworlds/exact.py`` (or a ``gridworlds/exact/`` package), any
  file of ``crl_autograder/`` or ``crl_compare/``, or one of the given wrappers of the truth (``TRUTH_WRAPPERS``);
- its caller is not itself truth code (the truth calling itself is fine once it was entered legitimately); and
- walking up from the caller past library frames (numpy, torch, the standard library: ``functools.partial``,
  ``map``, ``np.vectorize``, ...), the first frame that is not library code lies in the student's files. A call made
  by given code (``scaffolding``, the rest of ``gridworlds``) or by the grader's probes is allowed, even while a
  student function is further up the stack: given code calling the truth is given code.

Exempt are the worker's runtime (``RUNTIME_FILES``: the capture of the student's prints and warnings), input
validators (``check_*``: they return their checked input and compute no answer), module and class
bodies (a fresh import of a truth module defines functions; calling them is what counts) and the helpers the
registry allows for the part (``Question.allowed_helpers``, e.g. ``ratio_step`` may call
``gridworlds.exact.goal_values``).

Because the rule looks at the *code object's file*, not at a name, it does not matter how the student reached the
function: an alias, ``from gridworlds.exact import ratio as r``, ``importlib.import_module``, ``importlib.reload``,
a fresh module built from the shipped file, ``functools.partial``, ``map``, a lambda, a class method, a thread
started with ``threading``. A refused call raises ``DelegationError`` in the student's code and is recorded; the
worker answers the whole request with that error even if the student's code caught it, so the part scores nothing
while it delegates. The student's code may not change the trace function (``sys.settrace`` is refused by an audit
hook, which cannot be removed) and the worker checks after every request that the guard is still installed.

Not covered (``tests/GRADER_NOTES.md``, "Delegation"): a copy of the shipped source pasted into the student's file
(it is the student's code then), threads started with ``_thread`` directly, and deliberate attacks on the guard's
own objects (``gc``, ``ctypes``). The law-based tests of the estimators cover the copy for the sampling parts.
"""

from __future__ import annotations

import os
import sys
import threading
import traceback
from collections.abc import Iterable, Mapping
from types import CodeType, FrameType
from typing import Any

#: The fixed phrase of every refusal (the catalogue's delegation mutants use it as their ``cause=``).
PHRASE = "a graded part must compute this itself"

#: Functions of the given code that only hand back the truth; for a student they count as truth code.
TRUTH_WRAPPERS = {
    "scaffolding/loops.py": ("evaluate_policy_exact", "exact_reaching_probability"),
}

#: Files of ``crl_autograder`` that are the worker's runtime, not the truth (output capture, the guard itself).
RUNTIME_FILES = ("worker.py", "delegation.py")

_CO_NEWLOCALS = 0x0002  # set on functions, lambdas and comprehensions; not on module or class bodies
_LIBRARY, _STUDENT, _GIVEN, _TRUTH, _MIXED = range(5)


def package_dirs() -> dict[str, str]:
    """The folders of the course packages this interpreter imports (found without importing them)."""
    import importlib.util

    dirs = {}
    for name in ("gridworlds", "scaffolding", "crl_autograder", "crl_compare"):
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.submodule_search_locations:
            dirs[name] = list(spec.submodule_search_locations)[0]
    return dirs


class DelegationError(Exception):
    """A student's code called the course's truth; the message names the part and the function called."""


def _module_name(path: str, roots: Mapping[str, str]) -> str:
    """``gridworlds.exact`` for ``<root>/gridworlds/exact.py``: the dotted name of a file under a course root."""
    for prefix in roots:
        if path == prefix or path.startswith(prefix + os.sep):
            rel = os.path.relpath(path, os.path.dirname(prefix))
            name = rel[:-3] if rel.endswith(".py") else rel
            name = name.replace(os.sep, ".")
            return name[: -len(".__init__")] if name.endswith(".__init__") else name
    return os.path.basename(path)


class Guard:
    """The call guard of one worker. ``install()`` arms it; ``take_refusals()`` after each request."""

    def __init__(
        self,
        student_dir: str,
        parts_by_file: Mapping[str, Iterable[str]],
        allowed: Mapping[tuple[str, str], Iterable[str]],
        question_by_file: Mapping[str, str],
        package_dirs: Mapping[str, str],
    ) -> None:
        """``parts_by_file``: ``{"bayes.py": ("density_ratio", ...)}``; ``allowed``: ``{("policy.py",
        "ratio_step"): ("gridworlds.exact.goal_values",)}``; ``question_by_file``: ``{"bayes.py": "Q2"}``;
        ``package_dirs``: where the grader's ``gridworlds``, ``scaffolding``, ``crl_autograder`` and ``crl_compare``
        are (``package_dirs()``)."""
        self.student_dir = os.path.realpath(student_dir) + os.sep
        self.parts_by_file = {name: frozenset(parts) for name, parts in parts_by_file.items()}
        self.allowed = {key: frozenset(names) for key, names in allowed.items()}
        self.question_by_file = dict(question_by_file)
        dirs = {name: os.path.realpath(path) for name, path in package_dirs.items()}
        truth = [os.path.join(dirs["gridworlds"], "exact.py"), os.path.join(dirs["gridworlds"], "exact")]
        self.truth_paths = tuple(truth + [dirs[name] for name in ("crl_autograder", "crl_compare") if name in dirs])
        self.given_paths = tuple(dirs[name] for name in ("gridworlds", "scaffolding") if name in dirs)
        # The worker's own runtime (its stdout/stderr capture, which every print and warning of the student's calls,
        # and this guard) computes no answer: it counts as library code, so printing or warning is never refused.
        self.runtime_paths = tuple(
            os.path.join(dirs["crl_autograder"], name) for name in RUNTIME_FILES if "crl_autograder" in dirs
        )
        self.mixed = {
            os.path.join(dirs[rel.split("/")[0]], *rel.split("/")[1:]): frozenset(names)
            for rel, names in TRUTH_WRAPPERS.items()
            if rel.split("/")[0] in dirs
        }
        self.roots = {path: name for name, path in dirs.items()}
        self._kinds: dict[str, int] = {}
        self._mixed_names: dict[str, frozenset] = {}
        self.refusals: list[dict] = []
        self._arming = False
        self._settrace = sys.settrace  # the real ones, kept before any student code runs
        self._gettrace = sys.gettrace
        self.hook = self._make_trace()  # the one trace function installed, compared by identity

    # -- where a piece of code lives ----------------------------------------------------------------------------------
    def _file_kind(self, filename: str) -> int:
        kind = self._kinds.get(filename)
        if kind is None:
            path = os.path.realpath(filename) if os.path.isabs(filename) else filename
            if path in self.mixed:
                kind = _MIXED
                self._mixed_names[filename] = self.mixed[path]
            elif path.startswith(self.student_dir):
                kind = _STUDENT
            elif path in self.runtime_paths:
                kind = _LIBRARY
            elif any(path == p or path.startswith(p + os.sep) for p in self.truth_paths):
                kind = _TRUTH
            elif any(path.startswith(p + os.sep) for p in self.given_paths):
                kind = _GIVEN
            else:
                kind = _LIBRARY
            self._kinds[filename] = kind
        return kind

    def _kind(self, code: CodeType) -> int:
        kind = self._file_kind(code.co_filename)
        if kind == _MIXED:
            kind = _TRUTH if code.co_name in self._mixed_names[code.co_filename] else _GIVEN
        return kind

    def helper_name(self, code: CodeType) -> str:
        """The public dotted name of a truth function: ``gridworlds.exact.goal_values``."""
        module = _module_name(os.path.realpath(code.co_filename), self.roots)
        if module.startswith("gridworlds.exact."):
            module = "gridworlds.exact"  # a package's functions are used through gridworlds.exact
        return f"{module}.{code.co_qualname}"

    # -- the trace function -------------------------------------------------------------------------------------------
    def _make_trace(self) -> Any:
        """The global trace function: called once per new Python frame (only ``"call"`` events reach it), it never
        traces lines (returns None). A closure over locals: it runs for every Python call while the worker lives."""
        kinds, file_kind, kind_of, check = self._kinds, self._file_kind, self._kind, self._check
        truth, mixed = _TRUTH, _MIXED

        def trace(frame: FrameType, event: str, arg: Any) -> None:
            code = frame.f_code
            kind = kinds.get(code.co_filename)
            if kind is None:
                kind = file_kind(code.co_filename)
            if kind != truth and (kind != mixed or kind_of(code) != truth):
                return None
            if code.co_flags & _CO_NEWLOCALS and not code.co_name.startswith("check_"):
                caller = frame.f_back
                if caller is not None and kind_of(caller.f_code) != truth:
                    check(frame, caller)
            return None

        return trace

    def _check(self, frame: FrameType, caller: FrameType) -> None:
        """Refuse the call if the first non-library frame from ``caller`` up is the student's."""
        here: FrameType | None = caller
        while here is not None:
            kind = self._kind(here.f_code)
            if kind == _STUDENT:
                break
            if kind != _LIBRARY:
                return  # given code or the grader called it
            here = here.f_back
        else:
            return
        filename, part = self._part(here)
        helper = self.helper_name(frame.f_code)
        if helper in self.allowed.get((filename, part), ()):
            return
        question = self.question_by_file.get(filename, filename)
        where = f"{question} {part}" if part != "<module>" else f"{filename} (at import time)"
        allowed = sorted(self.allowed.get((filename, part), ()))
        may = f" ({part} may use only {', '.join(allowed)} of the course's truth)" if allowed else ""
        message = (
            f"{where} called {helper}; {PHRASE}{may}. {helper.rsplit('.', 1)[0]} is what the grader checks your "
            "answer against, so a part that returns its result earns nothing: write the computation in your own "
            "code (the TODO's contract says what it must satisfy), and use the truth only in your own tests, "
            "outside the graded functions. The call was refused while your code was graded."
        )
        stack = [
            f'  File "{os.path.basename(fr.filename)}", line {fr.lineno}, in {fr.name}\n    {fr.line}'
            for fr in traceback.extract_stack(here)
            if self._file_kind(fr.filename) == _STUDENT
        ]
        self.refusals.append(
            {
                "kind": "import" if part == "<module>" else "call",
                "type": "DelegationError",
                "message": message,
                "traceback": "\n".join(stack[-6:]),
            }
        )
        raise DelegationError(message)

    def _part(self, frame: FrameType) -> tuple[str, str]:
        """``(file name, part)`` of the student frame ``frame``: the nearest enclosing frame (it or a caller in the
        student's files) that runs a registered part; else the outermost student function seen."""
        first: tuple[str, str] | None = None
        here: FrameType | None = frame
        while here is not None:
            if self._kind(here.f_code) == _STUDENT:
                filename = os.path.basename(here.f_code.co_filename)
                name = here.f_code.co_qualname.split(".<locals>", 1)[0]
                if name in self.parts_by_file.get(filename, ()):
                    return filename, name
                first = (filename, name)
            here = here.f_back
        assert first is not None
        return first

    # -- arming -------------------------------------------------------------------------------------------------------
    def _audit(self, event: str, args: tuple) -> None:
        """Refuse ``sys.settrace`` (and ``PyEval_SetTrace`` by ``ctypes``) unless the guard itself sets it, a new
        ``threading.Thread`` installs the guard, or CPython switches tracing off after a refusal."""
        if event != "sys.settrace" or self._arming or self.refusals:
            return
        caller = sys._getframe(1)
        if caller.f_code.co_filename == threading.__file__ and threading._trace_hook is self.hook:  # type: ignore[attr-defined]
            return
        raise RuntimeError("your code may not call sys.settrace while it is graded: the grader's call guard uses it")

    def install(self) -> None:
        """Arm the guard in this thread and in every thread started with ``threading``; refuse later changes."""
        sys.addaudithook(self._audit)
        self.rearm()
        threading.settrace(self.hook)

    def rearm(self) -> None:
        """Put the trace function back (a refusal switches tracing off: CPython unsets a trace function that
        raised); a no-op when it is still in place."""
        if self._gettrace() is not self.hook:
            self._arming = True
            try:
                self._settrace(self.hook)
            finally:
                self._arming = False

    def intact(self) -> bool:
        """The guard is still this thread's trace function and the one ``threading`` gives new threads (checked after
        each request with no refusal)."""
        return self._gettrace() is self.hook and threading._trace_hook is self.hook  # type: ignore[attr-defined]

    def take_refusals(self) -> list[dict]:
        """The refusals since the last call, and re-arm."""
        refusals, self.refusals = self.refusals, []
        self.rearm()
        return refusals
