"""The double-reflection loop of :func:`sdeform.frames.propagate_frames`, compiled with numba.

The same recurrence as the Python loop there (Wang et al. 2008), operation for
operation in the same order on float64 (no fast-math: no reassociation and no
fused multiply-add), so both give the same bits (tests/core/test_curves_frames.py).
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
