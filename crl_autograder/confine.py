"""Kernel confinement of a worker, applied inside the worker before any student code is imported (stdlib only).

Three unprivileged Linux tools are used where the kernel offers them, each with a fallback that is recorded:

- **A user + PID + network namespace** (``unshare(2)``): the worker's process tree lives in its own PID namespace,
  so when the namespace's first process ends the kernel kills every process left in it (detached, double-forked and
  new-session ones included); the new network namespace has no interface but a down loopback, so no network at all.
  Fallback: ``PR_SET_CHILD_SUBREAPER``: orphans are re-parented to the worker's keeper, which kills them.
- **Landlock** (``landlock_create_ruleset(2)``): writes anywhere but the worker's private folder (and ``/dev/null``)
  are refused with ``EACCES``; TCP bind/connect are refused (ABI >= 4); signals and abstract unix sockets cannot
  leave the sandbox (ABI >= 6); ptrace (hence ``/proc/<pid>/cwd``, ``/proc/<pid>/mem``) of processes outside it is
  refused (every ABI). Fallback: nothing is enforced; the grader's digest detects writes to its own tree.
- **Resource limits** (set by the grader before ``exec``; ``RLIMIT_NPROC`` here, once inside a user namespace, where
  the kernel counts it per namespace rather than for every process of the uid).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import platform
from collections.abc import Iterator

CLONE_NEWNS = 0x00020000
CLONE_NEWUSER = 0x10000000
CLONE_NEWPID = 0x20000000
CLONE_NEWNET = 0x40000000
PR_SET_PDEATHSIG = 1
PR_SET_NO_NEW_PRIVS = 38
PR_SET_CHILD_SUBREAPER = 36

# landlock syscalls have the same numbers on every architecture that has them (the generic table).
_SYS_CREATE, _SYS_ADD_RULE, _SYS_RESTRICT = 444, 445, 446
_RULE_PATH_BENEATH = 1
_CREATE_RULESET_VERSION = 1
# Filesystem rights that change something (reading and executing are left alone: the student may read).
_FS_WRITE_FILE = 1 << 1
_FS_WRITE_RIGHTS_BY_ABI = {
    1: (1 << 1) | (1 << 4) | (1 << 5) | (1 << 6) | (1 << 7) | (1 << 8) | (1 << 9) | (1 << 10) | (1 << 11) | (1 << 12),
    2: 1 << 13,  # REFER (rename/link between folders)
    3: 1 << 14,  # TRUNCATE
}
_FS_TRUNCATE = 1 << 14
_NET_BIND_TCP, _NET_CONNECT_TCP = 1 << 0, 1 << 1
_SCOPE_ABSTRACT_UNIX, _SCOPE_SIGNAL = 1 << 0, 1 << 1

_libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
_libc.syscall.restype = ctypes.c_long


def _err(what: str) -> OSError:
    errno = ctypes.get_errno()
    return OSError(errno, f"{what}: {os.strerror(errno)}")


def prctl(option: int, arg: int) -> None:
    """``prctl(2)``; ``OSError`` where there is none (not Linux)."""
    if not hasattr(_libc, "prctl"):
        raise OSError(38, "prctl is Linux only")
    if _libc.prctl(option, ctypes.c_ulong(arg), 0, 0, 0) != 0:
        raise _err(f"prctl({option})")


def landlock_abi() -> int:
    """The Landlock ABI version the kernel offers (0: none)."""
    if platform.system() != "Linux":
        return 0
    version = _libc.syscall(ctypes.c_long(_SYS_CREATE), None, ctypes.c_size_t(0), ctypes.c_uint32(1))
    return max(0, int(version))


class _RulesetAttr(ctypes.Structure):
    _fields_ = [("handled_access_fs", ctypes.c_uint64), ("handled_access_net", ctypes.c_uint64),
                ("scoped", ctypes.c_uint64)]  # fmt: skip


class _PathBeneath(ctypes.Structure):
    _pack_ = 1
    _fields_ = [("allowed_access", ctypes.c_uint64), ("parent_fd", ctypes.c_int32)]


def _write_rights(abi: int) -> int:
    return sum(bits for version, bits in _FS_WRITE_RIGHTS_BY_ABI.items() if abi >= version)


def landlock_writes_only_to(folders: list[str], abi: int) -> dict:
    """Restrict this process (and its future children) to writing under ``folders`` (plus ``/dev/null``); refuse
    TCP (ABI >= 4) and signals / abstract sockets towards processes outside the sandbox (ABI >= 6).

    Returns what was enforced, e.g. ``{"filesystem": "landlock ABI 7", "tcp": True, "signals": True}``.
    """
    handled = _write_rights(abi)
    attr = _RulesetAttr(handled, _NET_BIND_TCP | _NET_CONNECT_TCP if abi >= 4 else 0,
                        _SCOPE_ABSTRACT_UNIX | _SCOPE_SIGNAL if abi >= 6 else 0)  # fmt: skip
    size = 24 if abi >= 6 else 16 if abi >= 4 else 8
    fd = _libc.syscall(ctypes.c_long(_SYS_CREATE), ctypes.byref(attr), ctypes.c_size_t(size), ctypes.c_uint32(0))
    if fd < 0:
        raise _err("landlock_create_ruleset")
    try:
        dev_null = ("/dev/null", _FS_WRITE_FILE | (handled & _FS_TRUNCATE))
        for folder, rights in [(f, handled) for f in folders] + [dev_null]:
            path_fd = os.open(folder, os.O_PATH | os.O_CLOEXEC)
            try:
                rule = _PathBeneath(rights, path_fd)
                if _libc.syscall(ctypes.c_long(_SYS_ADD_RULE), fd, _RULE_PATH_BENEATH, ctypes.byref(rule), 0) != 0:
                    raise _err(f"landlock_add_rule({folder})")
            finally:
                os.close(path_fd)
        prctl(PR_SET_NO_NEW_PRIVS, 1)
        if _libc.syscall(ctypes.c_long(_SYS_RESTRICT), fd, 0) != 0:
            raise _err("landlock_restrict_self")
    finally:
        os.close(fd)
    return {"filesystem": f"landlock ABI {abi}", "tcp": abi >= 4, "signals": abi >= 6}


def enter_namespaces() -> dict:
    """Move this process into new user, PID and network namespaces (its next child is PID 1 of the new PID
    namespace). Keeps the uid and gid (mapped to themselves), so files it writes belong to the same user.

    Raises ``OSError`` where the kernel or a seccomp filter (a Docker container) refuses.
    """
    if not hasattr(_libc, "unshare"):
        raise OSError(38, "namespaces are Linux only")
    uid, gid = os.geteuid(), os.getegid()
    flags = CLONE_NEWUSER | CLONE_NEWPID | CLONE_NEWNET
    if _libc.unshare(ctypes.c_int(flags)) != 0:
        raise _err("unshare(user, pid, net)")
    for name, text in (("setgroups", "deny"), ("uid_map", f"{uid} {uid} 1"), ("gid_map", f"{gid} {gid} 1")):
        with open(f"/proc/self/{name}", "w") as f:
            f.write(text)
    return {"processes": "pid namespace", "network": "network namespace"}


def reap_ended() -> Iterator[tuple[int, int]]:
    """``(pid, wait status)`` of every child of this process that has ended, reaped without blocking."""
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        yield pid, status


def descendants() -> list[int]:
    """Pids of this process's children, from ``/proc/self/task/*/children`` (Linux >= 3.5)."""
    pids: list[int] = []
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return pids
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/children") as f:
                pids.extend(int(p) for p in f.read().split())
        except OSError:
            pass
    return pids
