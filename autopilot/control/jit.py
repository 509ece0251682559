"""Optional ahead-of-loop compilation of the pure law kernels.

The laws are written in a restricted, array-of-floats style so that numba can compile them; the
same source runs as plain Python when numba is missing or ``SITL_NO_JIT=1`` (slower, identical
results up to floating-point reassociation). Compiled kernels are cached on disk beside the source
so a second process pays no compile time.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

_DISABLED = os.environ.get("SITL_NO_JIT", "") not in ("", "0")

try:  # numba is a declared dependency; the fallback keeps the laws importable without it
    if _DISABLED:
        raise ImportError
    import numba as _numba

    JIT_ENABLED = True
except ImportError:  # pragma: no cover - exercised only without numba
    _numba = None
    JIT_ENABLED = False


def njit(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``fn`` in nopython mode with an on-disk cache, or return it unchanged."""
    if not JIT_ENABLED:
        return fn
    # nogil: zenoh callbacks (other threads) run while a kernel computes
    return _numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)(fn)
