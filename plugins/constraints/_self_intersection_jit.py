"""The ordered rotate pass of ``self-intersection`` compiled with numba.

The same pass as ``turn_apart``'s Python loop (thesis 5.5, equation 5.8):
planes in order along the curve, each turned against its deepest conflict
with an earlier plane and retested, its row and column of the depth matrix
refreshed after every turn. The turns are a recurrence along the curve (each
plane against the planes before it as already turned), so they do not batch;
in numpy each turned plane costs about 40 us of per-call overhead, here a
plain loop over the K planes costs about 1 us. Numbers follow
``PlanePairs.refresh`` and ``PlanePairs.turn`` operation for operation (the
numpy pass is the reference in the tests).

Compiled on first use and cached on disk (``cache=True``), so only the first
use on a machine pays the compilation (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _refresh(k, P, U, PU, CPU, rho2, LX, LY, depth, dirty, parallel2):
    """Row k (against earlier planes) and column k (later planes against k) of ``depth``."""
    K = P.shape[0]
    uk0, uk1, uk2 = U[k, 0], U[k, 1], U[k, 2]
    pk0, pk1, pk2 = P[k, 0], P[k, 1], P[k, 2]
    ck0, ck1, ck2 = CPU[k, 0], CPU[k, 1], CPU[k, 2]
    for i in range(K):
        if i == k:
            continue
        c = U[i, 0] * uk0 + U[i, 1] * uk1 + U[i, 2] * uk2
        s2 = 1.0 - c * c
        x = PU[k] - (P[i, 0] * uk0 + P[i, 1] * uk1 + P[i, 2] * uk2)  # H[k, i]
        y = PU[i] - (U[i, 0] * pk0 + U[i, 1] * pk1 + U[i, 2] * pk2)  # H[i, k]
        x *= x
        y *= y
        lim_x = LX[k, i] * s2
        lim_y = LY[k, i] * s2
        near = x < lim_x and y < lim_y and s2 > parallel2
        if near:
            triple = (U[i, 0] * ck0 + U[i, 1] * ck1 + U[i, 2] * ck2) + (CPU[i, 0] * uk0 + CPU[i, 1] * uk1
                                                                        + CPU[i, 2] * uk2)
            half = math.sqrt(max(rho2[i] * s2 - x, 0.0)) + math.sqrt(max(rho2[k] * s2 - y, 0.0))
            near = triple * triple < half * half
        if i < k:
            depth[k, i] = x / lim_x if near else np.inf
        else:
            depth[i, k] = y / lim_y if near else np.inf
            if near:
                dirty[i] = True


@njit(cache=True)
def _turn(k, j, P, U, V, W, PU, CPU, limit, parallel):
    """Turn plane k (u, v, w) so that it meets pi_j on the rim of j's circle (``PlanePairs.turn``)."""
    a0, a1, a2 = U[j, 0], U[j, 1], U[j, 2]
    b0, b1, b2 = U[k, 0], U[k, 1], U[k, 2]
    c = a0 * b0 + a1 * b1 + a2 * b2
    s = math.sqrt(max(1.0 - c * c, 0.0))
    if s <= parallel:
        return False
    x0, x1, x2 = (a1 * b2 - a2 * b1) / s, (a2 * b0 - a0 * b2) / s, (a0 * b1 - a1 * b0) / s
    q0, q1, q2 = P[j, 0], P[j, 1], P[j, 2]
    r0, r1, r2 = P[k, 0], P[k, 1], P[k, 2]
    s_j = (PU[k] - (b0 * q0 + b1 * q1 + b2 * q2)) / s
    s_k = (PU[j] - (a0 * r0 + a1 * r1 + a2 * r2)) / s
    if s_j == 0.0:
        return False
    f = (limit / abs(s_j) - 1.0) * s_j
    m0, m1, m2 = (a0 - c * b0) / s, (a1 - c * b1) / s, (a2 - c * b2) / s
    n0, n1, n2 = (b0 - c * a0) / s, (b1 - c * a1) / s, (b2 - c * a2) / s
    o0, o1, o2 = s_k * m0 + f * n0, s_k * m1 + f * n1, s_k * m2 + f * n2
    sin_part = x0 * (m1 * o2 - m2 * o1) + x1 * (m2 * o0 - m0 * o2) + x2 * (m0 * o1 - m1 * o0)
    angle = math.atan2(sin_part, m0 * o0 + m1 * o1 + m2 * o2)
    angle -= math.pi * np.round(angle / math.pi)
    if angle == 0.0 or not math.isfinite(angle):
        return False
    ca, sa = math.cos(angle), math.sin(angle)
    for X in (U, V, W):
        y0, y1, y2 = X[k, 0], X[k, 1], X[k, 2]
        dot = (x0 * y0 + x1 * y1 + x2 * y2) * (1.0 - ca)
        X[k, 0] = y0 * ca + (x1 * y2 - x2 * y1) * sa + x0 * dot
        X[k, 1] = y1 * ca + (x2 * y0 - x0 * y2) * sa + x1 * dot
        X[k, 2] = y2 * ca + (x0 * y1 - x1 * y0) * sa + x2 * dot
    u0, u1, u2 = U[k, 0], U[k, 1], U[k, 2]
    PU[k] = r0 * u0 + r1 * u1 + r2 * u2
    CPU[k, 0] = r1 * u2 - r2 * u1
    CPU[k, 1] = r2 * u0 - r0 * u2
    CPU[k, 2] = r0 * u1 - r1 * u0
    return True


@njit(cache=True)
def ordered_pass(P, U, V, W, PU, CPU, rho2, LX, LY, limit_j, depth, dirty, max_turns, parallel):
    """Turn every dirty plane in order; U, V, W, PU, CPU, depth and dirty are updated in place.

    ``LX``, ``LY`` (K, K) are the squared limits with margin of every pair as
    ``PlanePairs._limits_of`` gives them row by row; ``limit_j[k, j]`` how close
    the line of pair (k, j) may come to p_j. Returns the number of planes turned.
    """
    K = P.shape[0]
    parallel2 = parallel * parallel
    turned = 0
    for k in range(1, K):
        if not dirty[k]:
            continue
        moved = False
        for _ in range(max_turns):
            j = -1
            best = np.inf
            for b in range(k):
                if depth[k, b] < best:
                    best = depth[k, b]
                    j = b
            if j < 0:
                break
            if not _turn(k, j, P, U, V, W, PU, CPU, limit_j[k, j], parallel):
                break
            _refresh(k, P, U, PU, CPU, rho2, LX, LY, depth, dirty, parallel2)
            moved = True
        if moved:
            turned += 1
    return turned


def warm_up() -> int:
    """Compile (or load from the disk cache) the pass now, on two perpendicular planes
    close together whose unit circles meet, so that the first edit with the constraint on does not
    wait for it. Returns the planes turned (1)."""
    P = np.array([[0.0, 0.0, 0.0], [0.1, 0.05, 0.0]])
    U = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    V, W = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    PU = np.einsum("ij,ij->i", P, U)
    CPU = np.cross(P, U)
    ones = np.ones((2, 2))
    depth = np.array([[np.inf, np.inf], [0.5, np.inf]])
    return ordered_pass(P, U, V, W, PU, CPU, np.ones(2), ones, ones, ones, depth, np.array([False, True]), 8, 1e-9)
