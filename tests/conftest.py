"""Enables the course autograder (the installed ``crl_autograder`` package) for every test under ``tests/``.

``--impl`` and ``--gradescope-json`` come from it; graded tests live under ``tests/questions/``.
"""

from __future__ import annotations

import pytest

pytest_plugins = ["crl_autograder.plugin"]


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
