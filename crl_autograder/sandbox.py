"""The grader's side of the isolation: student code runs only in worker processes, never in the grader.

One ``Worker`` per (submission, module): a persistent ``python -I -S worker.py`` started on first use. Its limits
(``Limits``: memory, CPU time, file size, open files, processes; the wall time of each call) are set before
``exec``; the worker itself (``worker.py``, ``confine``) then moves into its own user, PID and network namespaces and
under Landlock before any student code is imported, where the kernel allows, and says which protections hold in its
first message. So:

- every process a worker starts ends with it (the PID namespace; without one, a child subreaper that kills orphans);
- it writes only to its private folder (Landlock; without it, ``integrity`` detects changes to the grader's tree);
- it has no network (the network namespace; Landlock refuses TCP where only that is available);
- when the grader runs as root (Gradescope does): the uid/gid of ``nobody`` as well;
- ``-S``: Python's ``site`` is not run, so no ``.pth`` file or ``sitecustomize`` runs in a worker; the interpreter's
  package folders are put on ``sys.path`` from the grader's own list;
- a private copy of the submission (``submission.copy_submission``);
- results come back as JSON plus ``.npy`` bytes (``wire``), decoded without pickle and size-capped.

A crash, ``os._exit``, a hang, a limit or a flood of output therefore costs the calls that hit it, and the module's
next call gets a fresh worker. The grader never imports the student's code, so nothing the student patches (numpy,
torch, pytest, ``json``) reaches the assertions or the results file.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import select
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import confine, wire
from .submission import copy_submission
from .wire import Opaque, Torch, dataset, exact_sampler, rng, tensor, unplain

__all__ = ["Limits", "Opaque", "StudentFailure", "Submission", "Torch", "Worker", "dataset", "exact_sampler", "rng",
           "tensor", "unplain"]  # fmt: skip

WORKER_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "worker.py")
NOBODY = 65534
DEFAULT_TIMEOUT = 20.0
DEFAULT_MEMORY_MB = 2048
#: Address space the worker may map before any student code runs, above ``memory_mb``: the grader's own preload of
#: numpy and torch. A CUDA build of torch maps about 3 GB of address space at import (a CPU build 0.6 GB), so a flat
#: 2 GB ``RLIMIT_AS`` made every correct torch question fail with "failed to map segment" on such an install. The
#: worker lowers the limit to what it has mapped plus ``memory_mb`` once the preload is done (``worker.py``).
PRELOAD_ADDRESS_SPACE_MB = 8192
#: Environment variable (or ``--grader-confine``) that turns kernel protections off, to try the fallbacks:
#: ``auto`` (all the kernel offers), ``no-namespaces``, ``no-landlock``, ``none``.
CONFINE_ENV = "CRL_GRADER_CONFINE"
CONFINE_MODES = ("auto", "no-namespaces", "no-landlock", "none")


@dataclass(frozen=True)
class Limits:
    """What one worker may use. Each limit is per worker, i.e. per (submission, question module), so hitting one
    costs only that question. ``timeout`` is the wall time of one call; the others hold for the worker's life."""

    memory_mb: int = DEFAULT_MEMORY_MB
    cpu_seconds: int = 900
    file_mb: int = 16
    open_files: int = 256
    processes: int = 128
    timeout: float = DEFAULT_TIMEOUT

    def describe(self) -> dict:
        return {
            "memory_mb": self.memory_mb,
            "cpu_seconds": self.cpu_seconds,
            "file_mb": self.file_mb,
            "open_files": self.open_files,
            "processes": self.processes,
            "call_timeout_s": self.timeout,
        }


class StudentFailure(Exception):
    """The student's side failed; ``info`` has ``kind`` (missing, import, call, timeout, crash, protocol), ``type``,
    ``message``, ``traceback`` (student frames only) and ``stdout`` (what the student printed)."""

    def __init__(self, info: dict) -> None:
        super().__init__(info.get("message", ""))
        self.info = info


def _others_can_reach(path: str) -> bool:
    """True if a user with no special rights (``nobody``) can read ``path`` (every directory above it searchable)."""
    path = os.path.realpath(path)
    try:
        st = os.stat(path)
    except OSError:
        return False
    if not st.st_mode & 0o004:
        return False
    parent = os.path.dirname(path)
    while True:
        try:
            if not os.stat(parent).st_mode & 0o001:
                return False
        except OSError:
            return False
        if parent == os.path.dirname(parent):
            return True
        parent = os.path.dirname(parent)


def can_drop_privileges() -> bool:
    """Running as root, with the interpreter, the standard library, site-packages, gridworlds and this package all
    readable by ``nobody`` (on Gradescope they are; under a root-owned pyenv they are not, and the worker keeps the
    grader's uid: the threat model in the grader's notes says what that costs)."""
    if os.geteuid() != 0:
        return False
    import gridworlds

    paths = [sys.executable, os.__file__, np.__file__, gridworlds.__file__, WORKER_SCRIPT]
    return all(_others_can_reach(p) for p in paths)


def _limits(limits: Limits, drop: bool, cpu: bool = True) -> Any:
    """The ``preexec_fn`` of a worker: its resource limits, the end of the worker when the grader dies, the uid.
    Without ``cpu`` (the fork server) no CPU limit: each forked keeper sets its own, so the server's preload does not
    count against any worker's CPU time."""

    def apply() -> None:
        # The trusted preload's ceiling; the worker lowers it to (mapped after the preload) + memory_mb.
        ceiling = (limits.memory_mb + PRELOAD_ADDRESS_SPACE_MB) * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (ceiling, ceiling))
        resource.setrlimit(resource.RLIMIT_FSIZE, (limits.file_mb << 20, limits.file_mb << 20))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        # SIGXCPU at the soft limit (the kernel's SIGKILL at the hard one would hide which limit it was).
        if cpu:
            resource.setrlimit(resource.RLIMIT_CPU, (limits.cpu_seconds, limits.cpu_seconds + 5))
        resource.setrlimit(resource.RLIMIT_NOFILE, (limits.open_files, limits.open_files))
        # The keeper hears of the grader's death (even by SIGKILL) and takes its whole tree down with it.
        try:
            confine.prctl(confine.PR_SET_PDEATHSIG, signal.SIGTERM)
        except OSError:  # not Linux: the grader's own stop() is all there is
            pass
        if drop:
            # As nobody the kernel counts processes per uid: all of nobody's, on Gradescope only the workers'.
            resource.setrlimit(resource.RLIMIT_NPROC, (4 * limits.processes, 4 * limits.processes))
            os.setgroups([])
            os.setgid(NOBODY)
            os.setuid(NOBODY)

    return apply


def python_path_for_workers() -> list[str]:
    """The interpreter's package folders, as the grader sees them now (before any student code has run); a worker
    starts with ``-S`` and gets these instead of running ``site``."""
    return [p for p in sys.path if p and os.path.isdir(p) and os.path.isabs(p)]


#: What a hit limit looks like in a worker's error, and the sentence the student gets for it.
_LIMIT_NOTES = (
    ("MemoryError", None, "the worker's memory limit is {memory_mb} MB"),
    ("OSError", "Errno 27", "files written by your code may be at most {file_mb} MB"),
    ("OSError", "Errno 24", "your code may have at most {open_files} files open at once"),
    ("BlockingIOError", "Errno 11", "your code may run at most {processes} processes and threads"),
    (
        "PermissionError",
        None,
        "your code may write only to its own working folder (the current directory) and has no network access",
    ),
    ("OSError", "Errno 101", "your code has no network access while it is graded"),
)


def explain_limit(info: dict, limits: Limits) -> dict:
    """Add the limit a failure hit (if any) to its message, in words the student can act on."""
    text = f"{info.get('type', '')}: {info.get('message', '')}"
    for type_name, marker, note in _LIMIT_NOTES:
        if info.get("type") == type_name or text.startswith(type_name):
            if marker is None or marker in text:
                info = dict(info, message=f"{info.get('message', '')} ({note.format(**limits.describe())})")
                break
    return info


def _protocol_failure(type_name: str, message: str) -> StudentFailure:
    return StudentFailure({"kind": "protocol", "type": type_name, "message": message, "traceback": "", "stdout": ""})


#: Environment variable that turns the fork server off (``0``): every worker is then a fresh ``exec`` of the
#: interpreter, as before the server existed (slower by the imports, the same protections).
FORK_SERVER_ENV = "CRL_GRADER_FORK_SERVER"
#: Environment variable through which a class run hands each pytest process its socket to one shared fork server:
#: JSON ``{"fd": n, "drop": bool, "limits": Limits.describe()}`` (``ForkServer.share``). A submission uses it only
#: when its uid and limits are the server's; otherwise, or when the shared server fails, it starts its own.
SHARED_FORK_SERVER_ENV = "CRL_GRADER_SHARED_FORK_SERVER"


def _environment(home: str) -> dict:
    """A worker's whole environment (nothing of the grader's is inherited)."""
    return {
        "PATH": "/usr/bin:/bin",
        "HOME": home,
        "TMPDIR": home,
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "PYTHONHASHSEED": "0",
        "PYTHONDONTWRITEBYTECODE": "1",
        "MPLBACKEND": "Agg",
        "MPLCONFIGDIR": os.path.join(home, ".matplotlib"),
        "TQDM_DISABLE": "1",
    }


def _server_limits(limits: Limits) -> dict:
    """The limits a fork server's keepers inherit (all but the per-call timeout, which the grader keeps)."""
    return {k: v for k, v in limits.describe().items() if k != "call_timeout_s"}


class _ForkedKeeper:
    """A keeper forked by the fork server, with the part of ``subprocess.Popen``'s interface that ``Worker`` uses.
    It is the server's child, not ours: its wait status arrives on a pipe the server writes when it reaps it, and
    signals go through a pidfd (never to a recycled pid)."""

    def __init__(self, pid: int, status_r: int) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._status_r = status_r
        try:
            self._pidfd: int | None = os.pidfd_open(pid)
        except (AttributeError, OSError):
            self._pidfd = None

    def _read_status(self) -> None:
        try:
            data = os.read(self._status_r, 4)
        except BlockingIOError:
            return
        if len(data) == 4:
            self.returncode = os.waitstatus_to_exitcode(int.from_bytes(data, "big", signed=True))
        else:  # the server ended without reporting (it was killed): the keeper's end is unknown
            self.returncode = -signal.SIGKILL
        self._close()

    def _close(self) -> None:
        for name in ("_status_r", "_pidfd"):
            fd = getattr(self, name)
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
                setattr(self, name, None)

    def poll(self) -> int | None:
        if self.returncode is None and self._status_r is not None:
            os.set_blocking(self._status_r, False)
            self._read_status()
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None and self._status_r is not None:
            os.set_blocking(self._status_r, True)
            ready, _, _ = select.select([self._status_r], [], [], timeout)
            if not ready:
                raise subprocess.TimeoutExpired("keeper", timeout or 0)
            self._read_status()
        assert self.returncode is not None
        return self.returncode

    def wait_ended(self, timeout: float | None = None) -> None:
        """Wait until the keeper has ended, at most ``timeout`` seconds, without its wait status (``Worker.stop``):
        its pidfd turns readable when it exits, while the status waits for the server, which may be busy
        importing a library for the next module."""
        if self.returncode is None and self._pidfd is not None:
            select.select([self._pidfd], [], [], timeout)
        elif self.returncode is None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.wait(timeout)

    def send_signal(self, sig: int) -> None:
        if self.poll() is not None:
            return
        if self._pidfd is not None:
            signal.pidfd_send_signal(self._pidfd, sig)
        else:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class ForkServer:
    """One preloaded ``python -I -S worker.py --fork-server`` per submission (and uid), started with the workers'
    limits except CPU time; ``spawn`` gets a keeper forked from it, with the module's pipes, log, folder and
    environment. Saves each worker the interpreter start and the numpy/torch/grader imports."""

    def __init__(self, home: str, limits: Limits, drop: bool, python_path: list[str], *, script: str = WORKER_SCRIPT,
                 eager: bool = False) -> None:  # fmt: skip
        """``script``: the ``worker.py`` to run (a class run passes its pristine copy's); ``eager``: import torch and
        scipy at once rather than for the first module that mentions them, so that a shared server holds every
        grader module in memory before any submission runs."""
        self.drop = drop
        self.broken = False
        #: The modules the grader will ask for in this session (``Submission.upcoming``): when idle, the server loads
        #: the libraries they need before they are asked for.
        self.upcoming: list[str] = []
        self.lock = threading.Lock()  # one request and its answer at a time (a class run's threads share a server)
        self.control, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        settings = {"path": python_path, "eager": eager}
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-I", "-S", "-B", script, "--fork-server", str(theirs.fileno())]
                + [json.dumps(settings)],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                pass_fds=(theirs.fileno(),),
                cwd=home,
                env=_environment(home),
                start_new_session=True,
                preexec_fn=_limits(limits, drop, cpu=False),
            )
        finally:
            theirs.close()
        self.limits = limits
        self._expect({"ready"}, 60.0)

    @classmethod
    def connect(cls, control: socket.socket, limits: Limits, drop: bool) -> ForkServer:
        """A client of a server another process started (``share``): it can spawn, not stop the server."""
        self = cls.__new__(cls)
        self.control, self.limits, self.drop, self.broken, self.proc = control, limits, drop, False, None
        self.lock = threading.Lock()
        self.upcoming = []  # a shared server has loaded everything already
        return self

    def new_client(self) -> socket.socket:
        """A new socket to this server, for another process (inheritable; the server serves it until it closes)."""
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            with self.lock:
                socket.send_fds(self.control, [json.dumps({"add_client": True}).encode()], [theirs.fileno()])
                self._expect({"added"}, 30.0)
        finally:
            theirs.close()
        mine.set_inheritable(True)
        return mine

    def share(self, client: socket.socket) -> str:
        """The value of ``SHARED_FORK_SERVER_ENV`` for a process that inherits ``client``."""
        return json.dumps({"fd": client.fileno(), "drop": self.drop, "limits": _server_limits(self.limits)})

    def _expect(self, keys: set, timeout: float) -> dict:
        ready, _, _ = select.select([self.control], [], [], timeout)
        data = self.control.recv(1 << 16) if ready else b""
        try:
            answer = json.loads(data) if data else {}
        except json.JSONDecodeError:
            answer = {}
        if not keys & set(answer):
            self.broken = True
            if self.proc is not None:
                self.stop()
            raise OSError(f"the fork server did not answer ({answer.get('error', 'no reply')})")
        return answer

    def alive(self) -> bool:
        return not self.broken and (self.proc is None or self.proc.poll() is None)

    def spawn(self, submission_dir: str, module: str, home: str, settings: dict, req_r: int, resp_w: int,
              log_fd: int) -> _ForkedKeeper:  # fmt: skip
        status_r, status_w = os.pipe()
        request = {
            "submission_dir": submission_dir,
            "module": module,
            "home": home,
            "env": _environment(home),
            "settings": settings,
            "cpu_seconds": self.limits.cpu_seconds,
            "upcoming": self.upcoming,
        }
        try:
            with self.lock:
                socket.send_fds(self.control, [json.dumps(request).encode()], [req_r, resp_w, status_w, log_fd])
                pid = int(self._expect({"pid"}, 60.0)["pid"])
        except (OSError, ValueError):
            self.broken = True
            os.close(status_r)
            raise
        finally:
            os.close(status_w)
        return _ForkedKeeper(pid, status_r)

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            self.control.close()
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5)


def private_home(path: str | os.PathLike, drop: bool) -> str:
    """Make ``path`` a worker's (or fork server's) private folder: created if missing, owned by ``nobody`` when the
    workers drop to it, mode 0700. Returns it as a string."""
    os.makedirs(path, exist_ok=True)
    if drop:
        os.chown(path, NOBODY, NOBODY)
    os.chmod(path, 0o700)
    return os.fspath(path)


class Worker:
    """One persistent worker process for one module of one submission."""

    def __init__(self, submission_dir: str, module: str, workdir: str, limits: Limits, drop_privileges: bool,
                 confine_mode: str = "auto", python_path: list[str] | None = None,
                 fork_server: Any = None) -> None:  # fmt: skip
        self.submission_dir = submission_dir
        self.module = module
        self.workdir = workdir
        self.limits = limits
        self.drop = drop_privileges
        self.confine_mode = confine_mode
        self.python_path = python_path if python_path is not None else python_path_for_workers()
        self.proc: subprocess.Popen | None = None
        self.log_path = os.path.join(workdir, f"{module}.log")
        self.starts = 0
        self.warnings: list[str] = []
        #: What the worker said about itself before running student code (``confine``), last start.
        self.protections: dict = {}
        self.startup_seconds: list[float] = []
        #: ``fork_server(drop)``: the submission's live fork server for that uid (None: exec every worker).
        self.fork_server = fork_server

    def _spawn(self) -> None:
        req_r, self.req_w = os.pipe()
        self.resp_r, resp_w = os.pipe()
        home = private_home(os.path.join(self.workdir, f"home-{self.module}-{self.starts}"), self.drop)
        settings = {
            "home": home,
            "nproc": self.limits.processes,
            "memory_mb": self.limits.memory_mb,
            "namespaces": self.confine_mode in ("auto", "no-landlock"),
            "landlock": self.confine_mode in ("auto", "no-namespaces"),
            "path": self.python_path,
        }
        self.log = open(self.log_path, "wb")  # noqa: SIM115 - kept open for the worker's lifetime
        started = time.perf_counter()
        try:
            if self.fork_server is not None:
                server = self.fork_server(self.drop)
                self.proc = server.spawn(self.submission_dir, self.module, home, settings, req_r, resp_w,
                                         self.log.fileno())  # fmt: skip
            else:
                self.proc = self._exec(home, settings, req_r, resp_w)
        finally:
            os.close(req_r)
            os.close(resp_w)
        self.starts += 1
        hello = self._read_frame(time.monotonic() + 60.0, 60.0)
        self.protections = dict(hello.get("hello", {})) if isinstance(hello, dict) else {}
        self.startup_seconds.append(time.perf_counter() - started)

    def _exec(self, home: str, settings: dict, req_r: int, resp_w: int) -> subprocess.Popen:
        """A fresh interpreter as the keeper (without the fork server)."""
        return subprocess.Popen(
            [sys.executable, "-I", "-S", "-B", WORKER_SCRIPT, self.submission_dir, self.module]
            + [str(req_r), str(resp_w), json.dumps(settings)],
            stdin=subprocess.DEVNULL,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            pass_fds=(req_r, resp_w),
            cwd=home,
            env=_environment(home),
            start_new_session=True,
            preexec_fn=_limits(self.limits, self.drop),
        )

    def _start(self) -> None:
        """Start the worker; if it cannot run as ``nobody`` (an unreadable interpreter, say), say so and fall back to
        the grader's uid rather than failing every test. The check runs before any student code is imported, so a
        submission cannot trigger the fallback."""
        if not self.drop:
            self._spawn()
            return
        try:
            self._spawn()
            self._roundtrip({"probe": "hello", "kwargs": {}}, 60.0)
            return
        except OSError as err:  # the interpreter itself could not be executed as nobody
            why = f"{type(err).__name__}: {err}"
        except StudentFailure as failure:
            why = f"{failure.info.get('message')}; {str(failure.info.get('stdout', ''))[-300:]}"
        self.stop()
        self.drop = False
        self.warnings.append(
            f"the worker for {self.module} could not run as nobody ({why}); it runs with the grader's uid"
        )
        self._spawn()

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self) -> None:
        """End the worker and everything it started: SIGTERM to the keeper, which kills its tree at once (the
        namespace, or every orphan it reaped); then SIGKILL to the process group as a backstop. Close the pipes."""
        proc = self.proc
        if proc is not None:
            # A forked keeper's end is seen on its pidfd: its wait status comes from the fork server, which may be
            # busy importing a library for the next module, and the status no longer matters here.
            wait = proc.wait_ended if isinstance(proc, _ForkedKeeper) else proc.wait
            try:
                proc.send_signal(signal.SIGTERM)
                wait(timeout=2)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
            for kill in (lambda: os.killpg(proc.pid, signal.SIGKILL), proc.kill):
                try:
                    kill()
                except (ProcessLookupError, PermissionError):
                    pass
            with contextlib.suppress(subprocess.TimeoutExpired):
                wait(timeout=5)
            if isinstance(proc, _ForkedKeeper):
                proc._close()
        for fd in (getattr(self, "req_w", None), getattr(self, "resp_r", None)):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.req_w = self.resp_r = None
        if getattr(self, "log", None) is not None:
            self.log.close()
            self.log = None
        self.proc = None

    def _log_tail(self, limit: int = 1500) -> str:
        try:
            with open(self.log_path, "rb") as f:
                data = f.read(64 * 1024)
        except OSError:
            return ""
        text = data.decode("utf-8", "replace")
        return text[-limit:]

    def _exit_description(self) -> str:
        assert self.proc is not None
        try:
            code = self.proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            return "stopped answering"
        if code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            lim = self.limits
            why = {
                "SIGKILL": f" (killed: often the memory limit of {lim.memory_mb} MB)",
                "SIGXFSZ": f" (it wrote more than {lim.file_mb} MB of output or to one file)",
                "SIGSEGV": " (segmentation fault)",
                "SIGXCPU": f" (it used up its CPU time: {lim.cpu_seconds} s per worker)",
            }.get(name, "")
            return f"was killed by {name}{why}"
        return f"exited with status {code} (sys.exit or os._exit in your code?)"

    def request(self, message: dict, timeout: float) -> dict:
        """Send one request and wait for its response; raise ``StudentFailure`` on timeout, crash or garbage."""
        if not self.alive():
            if self.proc is not None:
                self.stop()
            self._start()
        return self._roundtrip(message, timeout)

    def _roundtrip(self, message: dict, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        frame = wire.encode(message)
        sel = selectors.DefaultSelector()
        try:
            os.set_blocking(self.req_w, False)
            view = memoryview(frame)
            sel.register(self.req_w, selectors.EVENT_WRITE)
            while view:
                if not sel.select(max(0.0, deadline - time.monotonic())):
                    raise self._fail_timeout(timeout)
                try:
                    n = os.write(self.req_w, view)
                except BrokenPipeError:
                    raise self._fail_crash() from None
                view = view[n:]
        finally:
            sel.close()
        response = self._read_frame(deadline, timeout)
        if not isinstance(response, dict) or "ok" not in response:
            self.stop()
            raise _protocol_failure("BadResult", "the worker sent a malformed result")
        return response

    def _read_frame(self, deadline: float, timeout: float) -> Any:
        """Read and decode one frame from the worker, or raise ``StudentFailure`` (timeout, crash, garbage)."""
        sel = selectors.DefaultSelector()
        buf = bytearray()
        need, have_length = 8, False
        try:
            sel.register(self.resp_r, selectors.EVENT_READ)
            while len(buf) < need:
                if not sel.select(max(0.0, deadline - time.monotonic())):
                    raise self._fail_timeout(timeout)
                chunk = os.read(self.resp_r, min(1 << 20, need - len(buf)))
                if not chunk:
                    raise self._fail_crash()
                buf.extend(chunk)
                if not have_length and len(buf) >= 8:
                    body_len = wire.read_length(bytes(buf[:8]))
                    if body_len > wire.MAX_MESSAGE_BYTES:
                        self.stop()
                        raise _protocol_failure(
                            "ResultTooLarge",
                            f"the result was {body_len} bytes, more than the {wire.MAX_MESSAGE_BYTES} allowed",
                        )
                    need, have_length = 8 + body_len, True
        finally:
            sel.close()
        try:
            return wire.decode_body(bytes(buf[8:]))
        except wire.WireError as err:
            self.stop()
            raise _protocol_failure("BadResult", f"the worker sent an unreadable result ({err})") from None

    def _fail_timeout(self, timeout: float) -> StudentFailure:
        self.stop()
        return StudentFailure(
            {
                "kind": "timeout",
                "type": "Timeout",
                "message": (
                    f"did not finish within {timeout:g} s (an infinite loop, or a Python loop over samples? If the "
                    "machine is busy, time limits can be stretched: pytest --grader-timeout-scale=3)"
                ),
                "traceback": "",
                "stdout": "",
            }
        )

    def _fail_crash(self) -> StudentFailure:
        how = self._exit_description()
        tail = self._log_tail()
        self.stop()
        return StudentFailure(
            {
                "kind": "crash",
                "type": "Crash",
                "message": f"the process running your code {how}",
                "traceback": "",
                "stdout": tail,
            }
        )


class Submission:
    """A student's files (a directory or an importable package) and its workers, one per module."""

    def __init__(
        self,
        source_dir: str,
        *,
        label: str | None = None,
        timeout: float = DEFAULT_TIMEOUT,
        memory_mb: int = DEFAULT_MEMORY_MB,
        limits: Limits | None = None,
        drop_privileges: bool | None = None,
        confine_mode: str | None = None,
    ) -> None:
        self.source_dir = os.path.abspath(source_dir)
        self.label = label or source_dir
        self.limits = limits or Limits(memory_mb=memory_mb, timeout=timeout)
        self.timeout = self.limits.timeout
        self.drop = can_drop_privileges() if drop_privileges is None else drop_privileges
        self.confine_mode = confine_mode or os.environ.get(CONFINE_ENV, "auto")
        if self.confine_mode not in CONFINE_MODES:
            raise ValueError(f"confinement mode must be one of {CONFINE_MODES}, not {self.confine_mode!r}")
        self.python_path = python_path_for_workers()
        self.root = tempfile.mkdtemp(prefix="crl-grade-")
        self.directory = copy_submission(self.source_dir, self.root) if os.path.isdir(self.source_dir) else None
        self.workers: dict[str, Worker] = {}
        self.fork_servers: dict[bool, ForkServer] = {}
        self._shared_failed = False
        self.use_fork_server = os.environ.get(FORK_SERVER_ENV, "1") != "0" and hasattr(socket, "send_fds")
        #: The modules this session's tests will call (set by the plugin after collection): the fork server loads
        #: what they need while it is idle (``worker._fork_server``).
        self.upcoming: list[str] = []

    def fork_server(self, drop: bool) -> ForkServer:
        """The live fork server for workers with (``drop``) or without the uid of nobody, started on first use and
        again if it died (a student's code cannot reach it from a namespace or under Landlock; without either, a
        killed server costs one start)."""
        server = self.fork_servers.get(drop)
        if server is None and not self._shared_failed:
            server = self._shared_fork_server(drop)
            if server is not None:
                self.fork_servers[drop] = server
                return server
        if server is None or not server.alive():
            if server is not None:
                self._shared_failed = self._shared_failed or server.proc is None
                server.stop()
            home = private_home(os.path.join(self.root, f"fork-server-{'nobody' if drop else 'grader'}"), drop)
            server = self.fork_servers[drop] = ForkServer(home, self.limits, drop, self.python_path)
        server.upcoming = [m for m in self.upcoming if m not in self.workers]  # sent with the next spawn request
        return server

    def _shared_fork_server(self, drop: bool) -> ForkServer | None:
        """The class run's shared server (``SHARED_FORK_SERVER_ENV``) if it serves this uid and these limits."""
        try:
            shared = json.loads(os.environ.get(SHARED_FORK_SERVER_ENV, "") or "null")
        except ValueError:
            return None
        if (
            not isinstance(shared, dict)
            or shared.get("drop") != drop
            or shared.get("limits") != _server_limits(self.limits)
        ):
            return None
        try:
            control = socket.socket(fileno=int(shared["fd"]))
        except (OSError, ValueError, KeyError, TypeError):
            return None
        return ForkServer.connect(control, self.limits, drop)

    def worker(self, module: str) -> Worker:
        if module not in self.workers:
            self.workers[module] = Worker(
                self.directory or "/nonexistent", module, self.root, self.limits, self.drop, self.confine_mode,
                self.python_path, self.fork_server if self.use_fork_server else None,
            )  # fmt: skip
        return self.workers[module]

    def run(self, module: str, probe: str, timeout: float | None = None, **kwargs: Any) -> Any:
        """Run ``probe`` on ``module``; return its (plain) value or raise ``StudentFailure``."""
        if self.directory is None:
            raise StudentFailure(
                {
                    "kind": "missing",
                    "type": "NotFound",
                    "message": f"the submission {self.label} was not found",
                    "traceback": "",
                    "stdout": "",
                }
            )
        response = self.worker(module).request({"probe": probe, "kwargs": kwargs}, timeout or self.timeout)
        stdout = str(response.get("stdout", ""))[:4000]
        if not response.get("ok"):
            err = response.get("error")
            info = dict(err) if isinstance(err, dict) else {"message": "unknown error"}
            info = {k: str(info.get(k, ""))[:3000] for k in ("kind", "type", "message", "traceback")}
            info = explain_limit(info, self.limits)
            info["stdout"] = stdout
            raise StudentFailure(info)
        return unplain(response.get("value"))

    def sandbox_report(self) -> dict:
        """How the workers ran, for course staff (results.json ``extra_data``, never shown to students): the uid,
        which kernel protections held (as each worker reported before running student code), the limits, the
        start-up cost of a worker, and warnings."""
        workers = list(self.workers.values())
        warnings = [w for worker in workers for w in worker.warnings]
        protections: dict[str, list[str]] = {}
        for worker in workers:
            for key, value in worker.protections.items():
                protections.setdefault(key, [])
                if str(value) not in protections[key]:
                    protections[key].append(str(value))
        starts = [t for worker in workers for t in worker.startup_seconds]
        return {
            "worker_uid": "nobody" if any(worker.drop for worker in workers) else "grader's uid",
            "confine_mode": self.confine_mode,
            "protections": {k: v[0] if len(v) == 1 else v for k, v in protections.items()},
            "limits": self.limits.describe(),
            "worker_starts": len(starts),
            "worker_start": (
                "exec"
                if not self.use_fork_server
                else "forked from the class run's shared fork server"
                if any(server.proc is None for server in self.fork_servers.values())
                else "forked from this submission's fork server"
            ),
            "worker_start_seconds_mean": round(sum(starts) / len(starts), 4) if starts else None,
            "warnings": warnings,
        }

    def close(self) -> None:
        for w in self.workers.values():
            w.stop()
        self.workers.clear()
        for server in self.fork_servers.values():
            server.stop()
        self.fork_servers.clear()
        shutil.rmtree(self.root, ignore_errors=True)
