"""The compiled set-up kernels of :mod:`sdeform._setup_jit`, or None where numba is missing.

Every caller keeps the numpy code a kernel stands for as its fallback: the two give the same
results (bits, for the floating-point ones; tests/core/test_setup_jit.py).
"""

from __future__ import annotations

_KERNELS: dict = {}


def setup_kernel(name: str):
    """The kernel ``name`` of :mod:`sdeform._setup_jit` (compiled on first use, cached on disk), or None
    without numba."""
    if name not in _KERNELS:
        try:
            from . import _setup_jit
        except ImportError:  # numba missing: the numpy code gives the same results, slower
            _KERNELS[name] = None
        else:
            _KERNELS[name] = getattr(_setup_jit, name)
    return _KERNELS[name]
