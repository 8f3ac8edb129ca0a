"""The headlight of :func:`~.shading.headlight` in one compiled pass over the vertices (numba).

The numpy version makes a dozen (n,) and (n, 3) temporaries (the cosine, the
length, the specular power, the colours, the clip); at 172,966 vertices that
was 2.5-7 ms of every drag event. Here each vertex is read once and its three
colour channels written once. The arithmetic is the numpy version's formula in
float32 (fast-math: the compiler may reorder it, so the two agree to float32
rounding, not to the bit: tests/apps/test_editor_controller.py); colours need
no more. 1.0-1.1 ms at 172,966 vertices against 5-8 ms for the numpy version
(this machine, load 1.9). Compiled on first use and cached on disk.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True, inline="always")
def _shade(i, normals, lx, ly, lz, albedo, uniform, out):  # pragma: no cover (compiled)
    """``out[i]`` = the headlit colour of vertex i (the formula of :func:`~.shading.headlight`)."""
    zero, one, tiny = np.float32(0.0), np.float32(1.0), np.float32(1e-30)
    ambient, diffuse, shine = np.float32(0.22), np.float32(0.78), np.float32(0.18)
    x, y, z = normals[i, 0], normals[i, 1], normals[i, 2]
    length2 = max(x * x + y * y + z * z, tiny)
    lambert = min(abs(x * lx + y * ly + z * lz) / math.sqrt(length2), one)
    p8 = lambert * lambert
    p8 *= p8
    p8 *= p8
    specular = shine * p8 * p8 * p8
    shade = ambient + diffuse * lambert
    row = 0 if uniform else i
    for c in range(3):
        out[i, c] = min(max(albedo[row, c] * shade + specular, zero), one)


@njit(cache=True, fastmath=True, nogil=True)
def headlight_into(normals, light, albedo, out):  # pragma: no cover (compiled)
    """Write the headlit colours of ``normals`` (n, 3) float32 into ``out`` (n, 3) float32.

    ``light`` (3,) unit vector towards the eye; ``albedo`` (1, 3) for one colour or (n, 3).
    """
    lx, ly, lz = light[0], light[1], light[2]
    uniform = albedo.shape[0] == 1
    for i in range(normals.shape[0]):
        _shade(i, normals, lx, ly, lz, albedo, uniform, out)


@njit(cache=True, fastmath=True, nogil=True)
def shade_and_copy(positions, normals, light, albedo, positions_out, out):  # pragma: no cover (compiled)
    """:func:`headlight_into`, and ``positions`` (n, 3) float64 written as float32 into
    ``positions_out``, in the same pass over the vertices (what the editor uploads each event)."""
    lx, ly, lz = light[0], light[1], light[2]
    uniform = albedo.shape[0] == 1
    for i in range(normals.shape[0]):
        for c in range(3):
            positions_out[i, c] = np.float32(positions[i, c])
        _shade(i, normals, lx, ly, lz, albedo, uniform, out)
