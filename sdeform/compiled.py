"""The compiled kernels of :mod:`sdeform._setup_jit` (set-up), :mod:`sdeform._frames_jit` (a drag
event's curve work) and :mod:`sdeform._posesum_jit` (its sum), or None where numba is missing.

Every caller keeps the numpy code a kernel stands for as its fallback: the two give the same
results (bits, for the floating-point ones; tests/core/test_setup_jit.py, test_curves_frames.py).
"""

from __future__ import annotations

import importlib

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
    return _load("_setup_jit", name)


def frame_kernel(name: str, compiled: bool | None = None):
    """The kernel ``name`` of :mod:`sdeform._frames_jit` (compiled on first use, cached on disk), or
    None without numba or with ``compiled=False``; ``compiled=True`` without numba is an ImportError
    (a test of the two against each other must not compare numpy with itself)."""
    return _asked("_frames_jit", name, compiled)


def sum_kernel(name: str, compiled: bool | None = None):
    """The kernel ``name`` of :mod:`sdeform._posesum_jit` (the per-frame sum's passes), as
    :func:`frame_kernel` gives its own."""
    return _asked("_posesum_jit", name, compiled)


def _asked(module: str, name: str, compiled: bool | None):
    if compiled is False:
        return None
    kernel = _load(module, name)
    if kernel is None and compiled:
        raise ImportError(f"the compiled {name} needs numba")
    return kernel


def _load(module: str, name: str):
    """``sdeform.<module>.<name>``, or None where numba is missing (imported on first use)."""
    key = (module, name)
    if key not in _KERNELS:
        try:
            jit = importlib.import_module(f"{__package__}.{module}")
        except ImportError:  # numba missing: the numpy code gives the same results, slower
            _KERNELS[key] = None
        else:
            _KERNELS[key] = getattr(jit, name)
    return _KERNELS[key]
