"""Load an implementation of the assignment: a package name (``solutions``, ``assignment``) or a student directory."""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType


def load_module(impl: str, module: str) -> ModuleType:
    """Import ``module`` (e.g. ``"critic"``) of the implementation ``impl``.

    ``impl`` is an importable package name or a directory holding the student's files (``critic.py``, ...). A
    directory is loaded *as a package* (named after a hash-free alias) so that the files' relative imports work.
    """
    path = Path(impl)
    if path.is_dir():
        alias = "crl_submission_" + "".join(ch if ch.isalnum() else "_" for ch in str(path.resolve()))[-60:]
        if alias not in sys.modules:
            init = path / "__init__.py"
            spec = importlib.util.spec_from_file_location(
                alias, init if init.exists() else None, submodule_search_locations=[str(path)]
            )
            if spec is None:
                raise ImportError(f"cannot load {impl!r} as a package")
            package = importlib.util.module_from_spec(spec)
            sys.modules[alias] = package
            if spec.loader is not None:
                spec.loader.exec_module(package)
        if not (path / f"{module}.py").exists():
            raise ImportError(f"{impl!r} has no {module}.py")
        return importlib.import_module(f"{alias}.{module}")
    if path.suffix == ".py" or "/" in impl:
        raise ImportError(f"{impl!r} is neither a directory nor an importable package name")
    return importlib.import_module(f"{impl}.{module}")
