"""The meta-tests' scheduling (``meta_harness``): every selected test says which gradings it will need
(``planned_gradings(item)`` in its module) and which other long runs (``planned_runs(item)``), and they all start in
the background when collection ends; the tests that only read gradings run last, so that the others' own
subprocesses overlap with the gradings."""

from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
#: The ``-m`` expressions that leave every meta-test out: the default run's (pyproject's addopts) and the full run's.
WITHOUT_META = ("not meta and not slow", "not meta")


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """A run whose ``-m`` leaves the meta-tests out (``WITHOUT_META``) does not import these modules (the catalogue
    of mutants, the harness) at all; any other ``-m`` collects them."""
    if config.option.markexpr in WITHOUT_META and collection_path.parent == HERE:
        return True
    return None


def pytest_report_collectionfinish(config: pytest.Config) -> str | None:
    """Says why ``pytest tests/meta`` (without ``-m meta``) runs nothing."""
    named = [Path(arg.split("::", 1)[0]).resolve() for arg in config.args]
    if config.option.markexpr in WITHOUT_META and any(p == HERE or HERE in p.parents for p in named):
        return f"tests/meta/ holds the meta-tests, which -m {config.option.markexpr!r} leaves out: run pytest -m meta"
    return None


def _planner(item: pytest.Item):
    return getattr(getattr(item, "module", None), "planned_gradings", None)


def _runs(item: pytest.Item):
    return getattr(getattr(item, "module", None), "planned_runs", lambda _item: [])


@pytest.hookimpl(trylast=True)  # after -m/-k deselection
def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config, items: list[pytest.Item]) -> None:
    # First the tests that run their own subprocesses here, then those that wait for runs started in the background
    # (``planned_runs``), and last those that only read planned gradings (stable: file order within each group), so
    # that the main process is busy while the background work proceeds.
    def group(item: pytest.Item) -> int:
        if _planner(item) and _planner(item)(item):
            return 2
        return 1 if _runs(item)(item) else 0

    items.sort(key=group)


def pytest_collection_finish(session: pytest.Session) -> None:
    if session.config.option.collectonly:
        return
    planned = [g for item in session.items if _planner(item) for g in _planner(item)(item)]
    if planned:
        import meta_harness

        meta_harness.prefetch(planned)
    # other long runs (``planned_runs(item)`` in a test module: a list of starters), started once each
    for item in session.items:
        for start in _runs(item)(item):
            start()


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    """The gradings' own times (the slowest ten, and the sum per question set), so that a slow meta suite shows
    where its time goes; with ``CRL_META_TIMINGS=<path>`` also all of them as JSON."""
    import json
    import os
    import sys

    harness = sys.modules.get("meta_harness")
    if harness is None:
        return
    rows = harness.timings()
    if not rows:
        return
    total = sum(r["seconds"] for r in rows)
    terminalreporter.section(f"meta gradings: {len(rows)}, {total:.0f} s in all")
    for r in sorted(rows, key=lambda r: -r["seconds"])[:10]:
        terminalreporter.write_line(f"{r['seconds']:7.1f} s  {r['impl']}  {','.join(r['questions']) or 'all'}")
    if os.environ.get("CRL_META_TIMINGS"):
        with open(os.environ["CRL_META_TIMINGS"], "w") as f:
            json.dump(rows, f, indent=1)
