"""numba, where it is installed: the one place that imports it and says how kernels are compiled.

Kernels are compiled on first use and cached on disk (beside the source, else in numba's user
cache or ``NUMBA_CACHE_DIR``), so a later process loads them in a fraction of a second. Where no
cache location is writable (a read-only install run by a user without a writable home) a kernel is
compiled without a cache, in every process that uses it (~10 s), and a warning says so.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; callers fall back to numpy / fcl
    numba = None

log = logging.getLogger(__name__)


def available() -> bool:
    """Whether kernels can be compiled (numba importable)."""
    return numba is not None


def jit(function: Callable) -> Callable:
    """`function` as a numba kernel (no GIL, cached on disk when possible); itself without numba."""
    if numba is None:
        return function
    try:
        return numba.njit(cache=True, nogil=True)(function)
    except RuntimeError:  # numba found no writable cache location
        log.warning("numba cannot cache %s here: it is compiled in every process; set NUMBA_CACHE_DIR "
                    "to a writable directory", function.__qualname__)
        return numba.njit(nogil=True)(function)
