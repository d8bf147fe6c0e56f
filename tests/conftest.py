"""Enables the course autograder (the installed ``crl_autograder`` package) for every test under ``tests/``.

``--impl`` and ``--gradescope-json`` come from it; graded tests live under ``tests/questions/``.
"""

from __future__ import annotations

import os

import pytest

pytest_plugins = ["crl_autograder.plugin"]

#: The thread pools of numpy's OpenBLAS, MKL and torch (OpenMP), sized by these variables when a process loads them.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_setupnodes(config: pytest.Config, specs: list) -> None:
    """Under ``-n N`` each worker gets ``cores // N`` BLAS and torch threads (unless the caller set them), through
    the environment the workers inherit: ``N`` workers that each start a pool as large as the machine oversubscribe
    it, and the many small solves of the exact truth then wait on each other's spinning threads."""
    threads = str(max(1, (os.cpu_count() or 1) // max(1, len(specs))))
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, threads)


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under ``-n 2`` (xdist's ``loadgroup``, which the plugin asks for), the package tests of a module that share a
    module-scoped fixture run on one worker, so that the fixture (a trained run, a browser, a sandboxed submission,
    a written release) is built once instead of once per worker. The graded tests already form one group (the
    plugin's); every other test is still handed out one by one."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        info = getattr(item, "_fixtureinfo", None)
        defs = info.name2fixturedefs.values() if info is not None else ()
        if any(d[-1].scope == "module" for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    """Says, after a run that left the slow tests out (the default ``-m``), how to run them."""
    markexpr = config.option.markexpr
    if "not slow" in markexpr:  # (under -n the controller is not told what its workers deselected)
        meta = " and the meta-tests" if "not meta" in markexpr else ""
        terminalreporter.write_line(
            f"-m {markexpr!r} left out the slow package tests (a browser, whole commands, trainings){meta}: "
            "-m 'not meta' runs every package test, -m meta the meta-tests"
        )
