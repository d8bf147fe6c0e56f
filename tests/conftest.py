"""Loads the autograder plugin (``tests/crl_autograder/plugin.py``) for every test under ``tests/``.

``--impl`` and ``--gradescope-json`` come from it; graded tests live under ``tests/questions/``.
"""

import os
import sys

_here = os.path.dirname(os.path.abspath(__file__))
if _here not in sys.path:
    # Appended, not prepended: nothing under tests/ may shadow an installed package such as gridworlds.
    sys.path.append(_here)

from crl_autograder.plugin import *  # noqa: E402,F401,F403 - pytest finds the hooks and fixtures by name
