"""The per-frame curve work of a drag event, compiled with numba: the double-reflection loop of
:func:`sdeform.frames.propagate_frames`, the Hermite sampling of ``sample_curve``, the frames' w
(a cross product per frame) and the assembly of ``binding.group_matrices``.

Each is its reference (the Python loop, numpy) operation for operation in the same order on
float64 (no fast-math: no reassociation and no fused multiply-add), so both give the same bits
(tests/core/test_curves_frames.py). For 200 frames numpy's passes cost more in calls than in
arithmetic: about 0.2 ms an event at 172,966 vertices went to them.
A frame whose propagated normal vanishes (the tangent turned onto the previous
normal) is handed back to the caller, which restarts it from ``first_frame_v``
as the Python loop does. Compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def propagate_from(P, T, V, start):
    """Fill ``V[start + 1:]`` (K, 3) from ``V[start]``; return -1, or the index k whose normal vanished
    (V[k] is then left for the caller to set and continue from)."""
    K = P.shape[0]
    for k in range(start, K - 1):
        a0, a1, a2 = P[k + 1, 0] - P[k, 0], P[k + 1, 1] - P[k, 1], P[k + 1, 2] - P[k, 2]
        ti0, ti1, ti2 = T[k, 0], T[k, 1], T[k, 2]
        tj0, tj1, tj2 = T[k + 1, 0], T[k + 1, 1], T[k + 1, 2]
        ri0, ri1, ri2 = V[k, 0], V[k, 1], V[k, 2]
        # Reflection 1 across the bisector plane of x0, x1.
        c1 = a0 * a0 + a1 * a1 + a2 * a2
        if c1 > 1e-200:
            f = 2.0 / c1 * (a0 * ri0 + a1 * ri1 + a2 * ri2)
            rl0, rl1, rl2 = ri0 - f * a0, ri1 - f * a1, ri2 - f * a2
            f = 2.0 / c1 * (a0 * ti0 + a1 * ti1 + a2 * ti2)
            tl0, tl1, tl2 = ti0 - f * a0, ti1 - f * a1, ti2 - f * a2
        else:
            rl0, rl1, rl2 = ri0, ri1, ri2
            tl0, tl1, tl2 = ti0, ti1, ti2
        # Reflection 2 takes the reflected tangent onto the next tangent.
        b0, b1, b2 = tj0 - tl0, tj1 - tl1, tj2 - tl2
        c2 = b0 * b0 + b1 * b1 + b2 * b2
        if c2 > 1e-200:
            f = 2.0 / c2 * (b0 * rl0 + b1 * rl1 + b2 * rl2)
            r0, r1, r2 = rl0 - f * b0, rl1 - f * b1, rl2 - f * b2
        else:
            r0, r1, r2 = rl0, rl1, rl2
        # Re-orthonormalise against the tangent to stop round-off drift.
        d = r0 * tj0 + r1 * tj1 + r2 * tj2
        r0, r1, r2 = r0 - d * tj0, r1 - d * tj1, r2 - d * tj2
        n = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if n < 1e-12:
            return k + 1
        V[k + 1, 0], V[k + 1, 1], V[k + 1, 2] = r0 / n, r1 / n, r2 / n
    return -1


@njit(cache=True)
def sample_hermite(seg, weights, derivatives, points, tangents, pos, unit):
    """:func:`sdeform.frames.sample_curve`'s positions and unit tangents of a Hermite spline at the
    parameters of its basis (``seg`` (m,), ``weights`` and ``derivatives`` (4, m, 1)), written into
    ``pos`` and ``unit`` (m, 3): its products and sums in its order (left to right), the length as
    ``np.linalg.norm`` sums the squares. Returns False, leaving the rest to numpy, where a derivative
    is too short to divide by (coincident control points) or a value is NaN."""
    m = seg.shape[0]
    steps = float(points.shape[0] - 1)
    biggest = 0.0
    for i in range(m):
        s = seg[i]
        h00, h10, h01, h11 = weights[0, i, 0], weights[1, i, 0], weights[2, i, 0], weights[3, i, 0]
        d00, d10, d01, d11 = derivatives[0, i, 0], derivatives[1, i, 0], derivatives[2, i, 0], derivatives[3, i, 0]
        for c in range(3):
            p0, p1, m0, m1 = points[s, c], points[s + 1, c], tangents[s, c], tangents[s + 1, c]
            x = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
            if x != x:
                return False
            pos[i, c] = x
            biggest = max(biggest, abs(x))
            unit[i, c] = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) * steps
    least = 1e-12 * (biggest + 1.0)
    for i in range(m):
        length = math.sqrt(unit[i, 0] * unit[i, 0] + unit[i, 1] * unit[i, 1] + unit[i, 2] * unit[i, 2])
        if not length > least:
            return False
        unit[i, 0] = unit[i, 0] / length
        unit[i, 1] = unit[i, 1] / length
        unit[i, 2] = unit[i, 2] / length
    return True


@njit(cache=True)
def cross_rows(a, b, out):
    """``out[i] = np.cross(a[i], b[i])`` ((K, 3) float64): its products and differences."""
    for i in range(a.shape[0]):
        a0, a1, a2 = a[i, 0], a[i, 1], a[i, 2]
        b0, b1, b2 = b[i, 0], b[i, 1], b[i, 2]
        out[i, 0] = a1 * b2 - a2 * b1
        out[i, 1] = a2 * b0 - a0 * b2
        out[i, 2] = a0 * b1 - a1 * b0


@njit(cache=True)
def _dot(a, i, b, j):
    """``(a[i] . b[j])`` summed ``(a0 b0 + a1 b1) + a2 b2`` (``binding.dot_rows``)."""
    return (a[i, 0] * b[j, 0] + a[i, 1] * b[j, 1]) + a[i, 2] * b[j, 2]


@njit(cache=True)
def fill_group_matrices(p, u, v, w, u_axis, carried, d_floor, M):
    """:func:`sdeform.binding.group_matrices`' rows, written into ``M`` (zeros): the rigid groups (0 and
    K from frames 0 and K - 1, K + 2 + i from frame ``carried[i]``), then slab group k + 1 from frames
    k and k + 1 with ``slab_terms``' A-D, the same products and sums as numpy's."""
    K = p.shape[0]
    for i in range(2 + carried.shape[0]):
        g = 0 if i == 0 else (K if i == 1 else K + 2 + (i - 2))
        f = 0 if i == 0 else (K - 1 if i == 1 else carried[i - 2])
        for c in range(3):
            M[g, 0, c] = p[f, c]
            M[g, 1, c] = v[f, c]
            M[g, 2, c] = w[f, c]
            M[g, 6, c] = u_axis[f, c]
    for k in range(K - 1):
        d0, d1, d2 = p[k + 1, 0] - p[k, 0], p[k + 1, 1] - p[k, 1], p[k + 1, 2] - p[k, 2]
        A = (d0 * u[k + 1, 0] + d1 * u[k + 1, 1]) + d2 * u[k + 1, 2]
        B, C, D = _dot(v, k, u, k + 1), _dot(w, k, u, k + 1), _dot(u, k, u, k + 1)
        if abs(D) < d_floor:
            D = math.copysign(d_floor, D)
        a, b, e = A / D, -(B / D), -(C / D)
        for c in range(3):
            M[k + 1, 0, c] = p[k, c]
            M[k + 1, 1, c] = v[k, c]
            M[k + 1, 2, c] = w[k, c]
            M[k + 1, 3, c] = a * u[k, c]
            M[k + 1, 4, c] = b * u[k, c]
            M[k + 1, 5, c] = e * u[k, c]
            M[k + 1, 6, c] = u_axis[k, c]
