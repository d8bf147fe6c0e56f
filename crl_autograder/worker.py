"""The worker process: imports one student module and runs trusted probes on it, one request at a time.

Started by ``sandbox.Worker`` as ``python -I -S worker.py SUBMISSION_DIR MODULE REQUEST_FD RESPONSE_FD SETTINGS``
with resource limits, a new session and (when the grader runs as root) the uid of ``nobody``; or, by default, forked
from the submission's *fork server* (``python -I -S worker.py --fork-server``, started the same way, which has
imported numpy, torch and the grader's probes once: ``_fork_server``). A forked keeper gets the same limits, session,
environment, working folder and file descriptors as an exec'd one, before any student code exists. Requests and
responses are ``wire`` frames on two private pipes; the student's prints are captured per request and cut to a few
kB, so nothing the student writes to stdout can be mistaken for a response.

The process that the grader starts is the *keeper*; it never runs student code. It moves into new user, PID and
network namespaces where the kernel allows (``confine``) and forks::

    keeper (grader's namespace) -> init (PID 1 of the new namespace, reaps) -> worker (Landlock, then student code)

When the worker ends, init ends, and the kernel kills everything left in the namespace: no process the student
started survives its worker. Without namespaces the keeper is a child subreaper and kills the orphans itself. On
SIGTERM from the grader the keeper kills the tree at once. The worker's first frame (``{"hello": protections}``) says
which protections hold; it is sent before the student's module is imported.

Nothing here is trusted by the grader: the grader validates every value it receives and computes every expected
value itself. This file only has to keep the student's output apart from the protocol.
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import resource
import signal
import struct
import sys
import time
from typing import Any

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
NOBODY = 65534


def _load_autograder_package() -> None:
    """Import this package by its path, so the worker runs the grader's own copy even where another
    ``crl_autograder`` is installed."""
    import importlib.util

    if "crl_autograder" in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(
        "crl_autograder", os.path.join(_PACKAGE_DIR, "__init__.py"), submodule_search_locations=[_PACKAGE_DIR]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["crl_autograder"] = module
    spec.loader.exec_module(module)


#: Characters of the student's printed output kept per request.
CAPTURE_CHARS = 4000


class _BoundedText:
    """A write-only text stream that keeps the first ``limit`` characters and counts (then drops) the rest."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.parts: list[str] = []
        self.kept = 0
        self.dropped = 0

    def write(self, text: str) -> int:
        text = str(text)
        room = self.limit - self.kept
        if room > 0:
            self.parts.append(text[:room])
            self.kept += min(room, len(text))
        self.dropped += max(0, len(text) - max(room, 0))
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False

    def getvalue(self) -> str:
        out = "".join(self.parts)
        if self.dropped:
            out += f"\n... [{self.dropped} more characters of output dropped]"
        return out


def _read_exact(fd: int, n: int) -> bytes:
    chunks = []
    while n > 0:
        chunk = os.read(fd, min(n, 1 << 20))
        if not chunk:
            raise EOFError
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _serve(submission_dir: str, module_name: str, req_fd: int, resp_fd: int, protections: dict, settings: dict) -> None:
    """The worker proper: say which protections hold, then import the student's module and answer requests."""
    from crl_autograder import wire

    _preload_libraries(submission_dir, module_name)
    _limit_memory(settings, protections)
    # Sent before any student code runs, so the grader can trust it.
    _write_all(resp_fd, wire.encode({"hello": protections}))
    from crl_autograder import probes

    guard = _call_guard(submission_dir)
    guard.install()  # before the student's module is imported: its top level is guarded too
    # The student's code must not read the request pipe by accident: stdin is /dev/null (the parent set it).
    loader = probes.StudentModule(submission_dir, module_name)
    while True:
        try:
            prefix = _read_exact(req_fd, 8)
            request = wire.decode_body(_read_exact(req_fd, wire.read_length(prefix)))
        except EOFError:
            return
        _write_all(resp_fd, _answer(probes, wire, loader, request, guard))


def _preload_libraries(submission_dir: str, module_name: str) -> None:
    """Import numpy, and torch where the student's file mentions it, before the hello frame: the start-up has its
    own 60 s allowance, while an import inside the first request would count against that test's call timeout (at
    a load of 20 on two cores ``import torch`` alone took 19 s, and correct Q3 and Q7 modules timed out)."""
    import numpy  # noqa: F401  (trusted code, before any student code)

    try:
        with open(os.path.join(submission_dir, module_name + ".py"), errors="replace") as f:
            wants_torch = "torch" in f.read(1_000_000)
    except OSError:
        return
    if wants_torch:
        try:
            import torch  # noqa: F401
        except ImportError:
            pass  # the student's import will then fail and say so in the first request


def _mapped_bytes() -> int | None:
    """The address space this process has mapped (``VmSize``), or None where ``/proc`` does not say."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _limit_memory(settings: dict, protections: dict) -> None:
    """Lower ``RLIMIT_AS`` from the preload's ceiling (``sandbox.PRELOAD_ADDRESS_SPACE_MB``) to what the preloaded
    libraries mapped plus ``memory_mb``, before any student code: the student's budget is the same whichever torch
    build is installed. Soft and hard limits both drop, so the student's code cannot raise them again."""
    budget_mb = settings.get("memory_mb")
    if not budget_mb:
        return
    mapped = _mapped_bytes()
    if mapped is None:
        protections["memory"] = "address space: the preload ceiling only (no /proc/self/status to measure from)"
        return
    limit = mapped + int(budget_mb) * 1024 * 1024
    _soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    protections["memory"] = (
        f"{int(budget_mb)} MB of address space above the {mapped >> 20} MB the preloaded libraries mapped (RLIMIT_AS)"
    )


def _call_guard(submission_dir: str) -> Any:
    """The delegation guard of this worker (``delegation.Guard``), from the registry's parts and allowed helpers."""
    from crl_autograder import delegation, registry

    return delegation.Guard(
        submission_dir,
        parts_by_file={q.filename: q.parts for q in registry.QUESTIONS},
        allowed={(q.filename, part): names for q in registry.QUESTIONS for part, names in q.allowed_helpers.items()},
        question_by_file={q.filename: q.number for q in registry.QUESTIONS},
        package_dirs=delegation.package_dirs(),
    )


def _answer(probes: Any, wire: Any, loader: Any, request: dict, guard: Any) -> bytes:
    """Run one probe with the student's prints captured; the encoded response frame. A call the delegation guard
    refused fails the whole request, even if the student's code caught the error."""
    capture = _BoundedText(CAPTURE_CHARS)
    saved = sys.stdout, sys.stderr
    sys.stdout = sys.stderr = capture
    start = time.perf_counter()
    try:
        value = probes.run(loader, request["probe"], request.get("kwargs", {}))
        response = {"ok": True, "value": value}
    except probes.StudentError as err:
        response = {"ok": False, "error": err.info}
    except BaseException as err:  # noqa: BLE001 - SystemExit/KeyboardInterrupt from student code included
        response = {"ok": False, "error": probes.describe_exception(err, loader.directory, where="probe")}
    finally:
        sys.stdout, sys.stderr = saved
    intact = guard.intact()
    refusals = guard.take_refusals()
    if refusals:
        response = {"ok": False, "error": refusals[0]}
    elif not intact:
        message = "the grader's delegation guard was switched off while your code ran; the result is not graded"
        response = {"ok": False, "error": {"kind": "call", "type": "GuardRemoved", "message": message}}
    response["stdout"] = capture.getvalue()
    response["seconds"] = time.perf_counter() - start
    try:
        return wire.encode(response)
    except Exception as err:  # noqa: BLE001
        return wire.encode(
            {
                "ok": False,
                "error": {"kind": "unsendable", "type": type(err).__name__, "message": str(err)[:500]},
                "stdout": response["stdout"],
            }
        )


# -- the keeper: containment of the whole process tree ----------------------------------------------------------------
def _confine_worker(settings: dict, protections: dict) -> None:
    """In the worker proper, before any student code: the process limit and Landlock (where the kernel has it)."""
    from crl_autograder import confine

    nproc = int(settings.get("nproc", 0))
    uid = os.getuid()
    if uid == 0:
        protections["process_limit"] = "not enforced (the kernel exempts uid 0 from RLIMIT_NPROC)"
    elif uid == NOBODY:
        protections["process_limit"] = f"{4 * nproc} for all of nobody's processes (RLIMIT_NPROC)"
    elif nproc and protections.get("processes") == "pid namespace":
        # In a user namespace the kernel counts RLIMIT_NPROC per namespace: this caps the worker's own tree.
        resource.setrlimit(resource.RLIMIT_NPROC, (nproc, nproc))
        protections["process_limit"] = f"{nproc} per worker (RLIMIT_NPROC in its user namespace)"
    else:
        protections["process_limit"] = "not enforced (RLIMIT_NPROC would count every process of this user)"
    abi = confine.landlock_abi() if settings.get("landlock", True) else 0
    if abi <= 0:
        why = "no Landlock" if settings.get("landlock", True) else "Landlock turned off by the grader"
        protections["filesystem"] = f"not enforced ({why}): the grader's digest detects changes to its tree"
        return
    try:
        got = confine.landlock_writes_only_to([settings["home"]], abi)
    except OSError as err:
        protections["filesystem"] = f"not enforced (Landlock failed: {err})"
        return
    protections["filesystem"] = f"{got['filesystem']}: writes only to the worker's private folder"
    protections["signals_out"] = "blocked (landlock scope)" if got["signals"] else "not blocked"
    if protections.get("network", "").startswith("not") and got["tcp"]:
        protections["network"] = "landlock: TCP bind/connect refused (UDP not covered)"


def _reap_all(confine: Any) -> None:
    """Kill and reap every remaining child (orphans were re-parented here, the subreaper), until none is left."""
    for _ in range(200):
        children = confine.descendants()
        if not children:
            return
        for pid in children:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        try:
            while os.waitpid(-1, os.WNOHANG)[0] > 0:
                pass
        except ChildProcessError:
            return
        time.sleep(0.005)


def _exit_like(status: int) -> None:
    """Leave with the same wait status as the worker, so the grader can say how it ended."""
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        try:
            signal.signal(sig, signal.SIG_DFL)
        except (OSError, ValueError):  # SIGKILL and SIGSTOP keep their default anyway
            pass
        os.kill(os.getpid(), sig)
        os._exit(128 + sig)  # a signal whose default is to be ignored
    os._exit(os.waitstatus_to_exitcode(status))


def _namespace_init(run: Any, status_w: int, alive_r: int, pipes: tuple[int, int]) -> None:
    """PID 1 of the worker's namespace: start the worker, reap every orphan, report the worker's status and end,
    which makes the kernel kill whatever is left in the namespace."""
    from crl_autograder import confine

    confine.prctl(confine.PR_SET_PDEATHSIG, signal.SIGKILL)
    os.set_blocking(alive_r, False)
    try:
        if os.read(alive_r, 1) == b"":  # the keeper died before the death signal was armed
            os._exit(1)
    except BlockingIOError:
        pass
    worker = os.fork()
    if worker == 0:
        os.close(status_w)
        run()
        os._exit(0)
    for fd in pipes:  # only the worker holds the pipes: its death is an end of file for the grader
        os.close(fd)
    while True:
        pid, status = os.waitpid(-1, 0)
        if pid == worker:
            os.write(status_w, struct.pack(">i", status))
            os._exit(0)


def _grader_path(settings: dict) -> None:
    """Started with -S: no .pth file or sitecustomize ran. The grader's own root comes first (the worker uses the
    same gridworlds and scaffolding as the grader, even in the Gradescope bundle where they are not installed), then
    the interpreter's package folders as the grader listed them."""
    sys.path[:0] = [os.path.dirname(_PACKAGE_DIR)]
    sys.path += [p for p in settings.get("path", []) if p not in sys.path]
    _load_autograder_package()


def keep(submission_dir: str, module_name: str, req_fd: int, resp_fd: int, settings: dict) -> None:
    """The keeper: confine (namespaces where the kernel allows, else a subreaper), fork the worker, wait for it,
    kill whatever it left, and leave with its wait status. Never returns."""
    from crl_autograder import confine

    protections: dict = {}
    try:
        if not settings.get("namespaces", True):
            raise OSError(0, "turned off by the grader")
        protections.update(confine.enter_namespaces())
    except OSError as err:
        try:
            confine.prctl(confine.PR_SET_CHILD_SUBREAPER, 1)
            protections["processes"] = f"subreaper (no pid namespace: {err.strerror})"
        except OSError:
            protections["processes"] = "process group only (no pid namespace, no subreaper)"
        protections["network"] = "not enforced (no network namespace)"

    def run() -> None:
        _confine_worker(settings, protections)
        _serve(submission_dir, module_name, req_fd, resp_fd, protections, settings)

    in_namespace = protections["processes"] == "pid namespace"
    status_r, status_w = os.pipe()
    alive_r, alive_w = os.pipe()
    child = os.fork()
    if child == 0:
        os.close(status_r)
        os.close(alive_w)
        if in_namespace:
            _namespace_init(run, status_w, alive_r, (req_fd, resp_fd))
        run()
        os._exit(0)
    os.close(req_fd)
    os.close(resp_fd)
    os.close(status_w)
    os.close(alive_r)

    def stop(_signum: int, _frame: Any) -> None:  # the grader asks for the end: kill the whole tree now
        try:
            os.kill(child, signal.SIGKILL)
        except OSError:
            pass
        _reap_all(confine)
        os._exit(1)

    signal.signal(signal.SIGTERM, stop)
    _, status = os.waitpid(child, 0)
    if in_namespace:
        data = os.read(status_r, 4)
        status = struct.unpack(">i", data)[0] if len(data) == 4 else status
    _reap_all(confine)
    _exit_like(status)


# -- the fork server: one preloaded parent per submission, which forks a keeper per module ---------------------------
def _preload_for_forks() -> None:
    """What every keeper imports, imported once in the fork server (trusted code; no student code exists in any
    process yet): numpy, the grader's probes and gridworlds. Heavier libraries follow per module
    (``_preload_for_module``)."""
    import numpy  # noqa: F401

    from crl_autograder import delegation, probes, registry, wire  # noqa: F401

    with contextlib.suppress(ImportError):  # a plugin used outside the course layout
        import gridworlds  # noqa: F401


def _preload_everything() -> None:
    """A shared server's preload: torch (with its warm-up) and scipy now, before any submission runs."""
    _preload_tiers("torch scipy")


def _preload_for_module(submission_dir: str, module_name: str) -> None:
    """Before the server forks a keeper for ``module_name``: torch (with one warm-up step) and the given code built
    on it where the student's file mentions torch, scipy's solvers where it mentions scipy. Each is imported once
    per server, so a module that needs none of them starts as fast as before the server existed."""
    try:
        with open(os.path.join(submission_dir, module_name + ".py"), errors="replace") as f:
            text = f.read(1_000_000)
    except OSError:
        return
    _preload_tiers(text)


def _preload_tiers(text: str) -> None:
    if "scipy" in text:
        for name in ("scipy.special", "scipy.optimize", "scipy.integrate"):
            with contextlib.suppress(ImportError):
                __import__(name)
    if "torch" in text and "torch" not in sys.modules:
        try:
            import torch
        except ImportError:
            return
        # The first optimiser step imports torch._dynamo and sympy (about 800 modules): 0.5 s here, but 4-5 s inside
        # a student's call, where the delegation guard traces every call. One tiny step, with torch's global
        # generator put back, so that a keeper starts from the state a fresh interpreter has.
        state = torch.random.get_rng_state()
        layer = torch.nn.Linear(2, 1)
        optimiser = torch.optim.Adam(layer.parameters(), lr=1e-3)
        layer(torch.zeros(1, 2)).sum().backward()
        optimiser.step()
        torch.random.set_rng_state(state)
        for name in ("scaffolding.training", "scaffolding.loops", "scaffolding.td", "scaffolding.observation_critic"):
            with contextlib.suppress(ImportError):
                __import__(name)


#: A server with nothing to do for this long loads what the session's next modules need (``_fork_server``).
IDLE_PRELOAD_SECONDS = 0.2


def _fork_server(control_fd: int) -> None:
    """Serve fork requests on ``control_fd`` and on every client socket added through it (``SOCK_SEQPACKET``).

    - ``{"add_client": true}`` with one file descriptor: serve that socket too (``sandbox.ForkServer.new_client``:
      one server shared by the submissions of a class run, each pytest process on its own socket).
    - A spawn request (JSON) with four file descriptors (request pipe, response pipe, status pipe, log file): fork a
      keeper, answer ``{"pid": ...}``, and when the keeper ends write its wait status (4 bytes) to the status pipe.

    A spawn request names the modules still to come in its session (``"upcoming"``). When no request has arrived for
    ``IDLE_PRELOAD_SECONDS``, the server imports what those modules need (``_preload_for_module``): the grader is then
    waiting on a numpy-only keeper, so torch loads beside that work instead of delaying the first torch question. A
    session that asks for no such module (``-k q2``) loads nothing more.

    It ends when every client has closed its socket (or the grader dies: the death signal it armed)."""
    import select
    import socket
    import tempfile

    from crl_autograder import confine

    clients = [socket.socket(fileno=control_fd)]
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda _signum, _frame: None)
    status_fds: dict[int, int] = {}  # keeper pid -> the write end of its status pipe
    owners: dict[int, Any] = {}  # keeper pid -> the client that asked for it
    server_pid = os.getpid()
    upcoming: tuple[str, list[str]] | None = None  # (submission folder, modules) to preload when idle
    clients[0].sendall(json.dumps({"ready": True}).encode())
    while clients:
        readable, _, _ = select.select([*clients, wake_r], [], [], IDLE_PRELOAD_SECONDS if upcoming else None)
        if not readable and upcoming:
            for module in upcoming[1]:
                _preload_for_module(upcoming[0], module)
            upcoming = None
            continue
        if wake_r in readable:
            with contextlib.suppress(BlockingIOError):
                while os.read(wake_r, 4096):
                    pass
        for pid, status in confine.reap_ended():  # report every keeper that ended
            owners.pop(pid, None)
            fd = status_fds.pop(pid, None)
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.write(fd, struct.pack(">i", status))
                os.close(fd)
        for client in [c for c in clients if c in readable]:
            try:
                message, fds, _flags, _addr = socket.recv_fds(client, 1 << 16, 4)
            except OSError:
                message, fds = b"", []
            if not message:  # this client closed its end (or died): its keepers end with it, as with their grader
                for pid in [pid for pid, owner in owners.items() if owner is client]:
                    with contextlib.suppress(OSError):
                        os.kill(pid, signal.SIGTERM)
                clients.remove(client)
                client.close()
                continue
            try:
                request = json.loads(message)
            except ValueError:
                request = {}
            if request.get("add_client") and len(fds) == 1:
                clients.append(socket.socket(fileno=fds[0]))
                client.sendall(json.dumps({"added": True}).encode())
                continue
            if len(fds) != 4 or "module" not in request:
                for fd in fds:
                    os.close(fd)
                client.sendall(json.dumps({"error": f"a malformed request ({len(fds)} descriptors)"}).encode())
                continue
            req_r, resp_w, status_w, log_fd = fds
            _preload_for_module(request["submission_dir"], request["module"])
            if isinstance(request.get("upcoming"), list) and request["upcoming"]:
                upcoming = (request["submission_dir"], [str(m) for m in request["upcoming"]])
            sys.stdout.flush(), sys.stderr.flush()
            # The preloaded libraries' objects are left out of the keeper's and worker's garbage collections: a
            # collection would otherwise walk the whole torch heap and copy its pages on write.
            gc.freeze()
            pid = os.fork()
            if pid == 0:  # the keeper: nothing of the server's may stay reachable from here
                try:
                    signal.set_wakeup_fd(-1)
                    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                    for fd in (wake_r, wake_w, *status_fds.values()):
                        os.close(fd)
                    for c in clients:
                        c.close()
                    os.setsid()
                    confine.prctl(confine.PR_SET_PDEATHSIG, signal.SIGTERM)
                    if os.getppid() != server_pid:  # the server died before the death signal was armed
                        os._exit(1)
                    cpu = int(request["cpu_seconds"])  # the server has no CPU limit: its preload is not counted
                    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))
                    null = os.open(os.devnull, os.O_RDONLY)
                    os.dup2(null, 0)
                    os.dup2(log_fd, 1)
                    os.dup2(log_fd, 2)
                    os.close(null)
                    os.close(log_fd)
                    os.close(status_w)
                    os.chdir(request["home"])
                    os.environ.clear()
                    os.environ.update(request["env"])
                    tempfile.tempdir = None
                    keep(request["submission_dir"], request["module"], req_r, resp_w, request["settings"])
                finally:
                    os._exit(1)
            for fd in (req_r, resp_w, log_fd):
                os.close(fd)
            status_fds[pid] = status_w
            owners[pid] = client
            client.sendall(json.dumps({"pid": pid}).encode())
    os._exit(0)


def main() -> None:
    if sys.argv[1] == "--fork-server":
        settings = json.loads(sys.argv[3])
        _grader_path(settings)
        _preload_for_forks()
        if settings.get("eager"):
            _preload_everything()
        _fork_server(int(sys.argv[2]))
        return
    submission_dir, module_name, req_fd, resp_fd = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    settings = json.loads(sys.argv[5]) if len(sys.argv) > 5 else {"home": os.getcwd()}
    _grader_path(settings)
    keep(submission_dir, module_name, req_fd, resp_fd, settings)


if __name__ == "__main__":
    main()
