"""The compiled set-up kernels of :mod:`sdeform._setup_jit`, or None where numba is missing.

Every caller keeps the numpy code a kernel stands for as its fallback: the two give the same
results (bits, for the floating-point ones; tests/core/test_setup_jit.py).
"""

from __future__ import annotations

_KERNELS: dict = {}

#: Below this many vertices (or rows) the numpy code is used: it is quick there, and a process that
#: only handles small meshes loads no compiled code for them (loading costs tens of ms a kernel).
COMPILED_FROM = 20_000


def setup_kernel(name: str, size: int | None = None, compiled: bool | None = None):
    """The kernel ``name`` of :mod:`sdeform._setup_jit` (compiled on first use, cached on disk), or None:
    without numba, with ``compiled=False``, or by default (``compiled=None``) for work of fewer than
    ``COMPILED_FROM`` vertices (``size``). ``compiled=True`` asks for it whatever the size."""
    if compiled is False or (compiled is None and size is not None and size < COMPILED_FROM):
        return None
    if name not in _KERNELS:
        try:
            from . import _setup_jit
        except ImportError:  # numba missing: the numpy code gives the same results, slower
            _KERNELS[name] = None
        else:
            _KERNELS[name] = getattr(_setup_jit, name)
    return _KERNELS[name]
