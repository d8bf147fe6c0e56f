"""Loads the autograder plugin (``tests/crl_autograder/plugin.py``) for every test under ``tests/``.

``--impl`` and ``--gradescope-json`` come from it; graded tests live under ``tests/questions/``.
The package is imported by its path, so ``tests/`` need not be on ``sys.path`` (where ``tests/gridworlds`` would
shadow the real ``gridworlds`` package).
"""

import importlib.util
import os
import sys

_pkg = os.path.join(os.path.dirname(os.path.abspath(__file__)), "crl_autograder")
if "crl_autograder" not in sys.modules:
    _spec = importlib.util.spec_from_file_location(
        "crl_autograder", os.path.join(_pkg, "__init__.py"), submodule_search_locations=[_pkg]
    )
    _module = importlib.util.module_from_spec(_spec)
    sys.modules["crl_autograder"] = _module
    _spec.loader.exec_module(_module)

from crl_autograder.plugin import *  # noqa: E402,F401,F403 - pytest finds the hooks and fixtures by name
