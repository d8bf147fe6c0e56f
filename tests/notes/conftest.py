"""One BLAS thread while the notes' snippets run.

On a shared 2-core machine OpenBLAS's thread pool makes the snippets' many small matrix products 100x slower
(measured: 12.8 s instead of 0.05 s for 400 products of 104 x 104 matrices). numpy is already loaded when this file is
imported, so setting ``OPENBLAS_NUM_THREADS`` is too late; instead the pools of the OpenBLAS libraries loaded in this
process (numpy's and scipy's copies) are resized through their C API, as ``threadpoolctl`` does, and restored
afterwards.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator

import numpy  # noqa: F401 - make sure numpy's BLAS is loaded before the pools are looked up
import pytest
import scipy.linalg  # noqa: F401 - likewise scipy's

_SETTERS = (
    "scipy_openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
)
_GETTERS = tuple(name.replace("set_num", "get_num") for name in _SETTERS)


def _openblas_pools() -> list[tuple[object, object]]:
    """``(set, get)`` function pairs of every OpenBLAS library mapped into this process (Linux; else none)."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            paths = {line.split()[-1] for line in maps if "/" in line}
    except OSError:
        return []
    paths = {path for path in paths if "openblas" in path.rsplit("/", 1)[-1].lower() and ".so" in path}
    pools = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in zip(_SETTERS, _GETTERS, strict=True):
            setter, getter = getattr(lib, set_name, None), getattr(lib, get_name, None)
            if setter is not None and getter is not None:
                getter.restype = ctypes.c_int
                pools.append((setter, getter))
                break
    return pools


@pytest.fixture(scope="module", autouse=True)
def one_blas_thread() -> Iterator[None]:
    pools = _openblas_pools()
    previous = [int(getter()) for _, getter in pools]
    for setter, _ in pools:
        setter(1)
    try:
        yield
    finally:
        for (setter, _), n in zip(pools, previous, strict=True):
            setter(n)
