"""Constraint ``self-intersection``: keep sharp bends from folding the mesh through itself.

Thesis 5.5, DESIGN 2.6. Each frame plane pi_k (through p_k, normal u_k)
carries a circle of influence of radius r_k, the extent of the vertices it
moves. When the curve bends so sharply that two planes meet inside both
circles, the slabs between them overlap and the mesh folds through itself.
Every plane k is tested against every earlier plane j < k (already
adjusted); a plane that meets one is turned about the line through p_k
parallel to the planes' intersection until the intersection lies on the rim
of j's circle (equation 5.8). With ``mode="block"`` the edit is refused
instead, with the reason.

Turning frame k turns its whole (u, v, w): the cross-section bound to plane
k stays rigid on the tilted plane, slab k's vertices are pushed along the
tilted u_k towards pi_{k+1}, and slab k-1 stretches up to the tilted pi_k
(DESIGN 2.3's group matrices use u_k both as the plane normal and as the
stretch direction), so the slabs still tile the bend without gaps. Frames
with no conflict are returned untouched, so a curve that straightens again
gets exactly its own frames back.

Decisions where the thesis is silent or loose:

* A plane bounds two slabs (its own and the previous one, whose vertices are
  stretched onto it), so its radius is the larger of the two slabs' radii;
  a scaled cross-section scales it by the larger of |v_k|, |w_k|.
* Two discs meet only if both reach the planes' intersection line *and*
  their chords on that line overlap; planes that merely cross near two far
  apart centres are left alone.
* The rest pose never counts as folded: a pair of planes that already meet
  inside the circles on the rest curve (a curved sketch over a wide region)
  may come no closer than it was at rest, so enabling the constraint on an
  unedited curve moves nothing.
* A plane meeting several earlier discs is turned against the deepest one,
  then retested, up to ``_MAX_TURNS`` times.
* The rotation angle is measured about the axis (in the cross-section
  perpendicular to the intersection line), which puts the new intersection
  exactly on the rim; the thesis' angle between the 3D vectors d_c and d_o
  falls short of it when they lean along the line. Of the two turns giving
  the same plane, the smaller is taken.

Cost: all K x K pairs are tested at once with a few (K, K) matrix products;
only when some pair meets does the ordered pass over k run, and it visits
only planes that meet an earlier disc, refreshing just the turned plane's
row and column of the conflict matrix (a few operations over K each).
"""

from __future__ import annotations

import math
import weakref

import numpy as np

import sdeform
from sdeform.frames import FrameField

VERSION = "1.0"

MODES = ("rotate", "block")

#: Planes closer to parallel than this (sine of their angle) never meet.
_PARALLEL = 1e-9
#: Relative margin below a limit that counts as a conflict (round-off guard).
_MARGIN = 1e-9
#: At most this many linearised solves of the whole chain per pass.
_MAX_SOLVES = 12
#: Rounds of the all-pairs check after the solve that may add further earlier planes.
_MAX_ROUNDS = 4
#: Turns (radians) at or below this are no turn: the plane keeps its own frame exactly.
_NO_TURN = 1e-12
#: Step (radians) of the central difference for d(turn of k)/d(turn of its earlier plane).
_STEP = 1e-6
_COS, _SIN = math.cos(_STEP), math.sin(_STEP)
#: A solve whose turns change less than this (radians) has converged: Newton on the recurrence
#: converges quadratically, so the turns are then accurate far below it.
_CONVERGED = 1e-9



_LOWER: dict[int, np.ndarray] = {}


def _lower(K: int) -> np.ndarray:
    """(K, K) bool, True below the diagonal (pairs k > j); cached per K, read-only."""
    mask = _LOWER.get(K)
    if mask is None:
        mask = np.tri(K, K, -1, dtype=bool)
        mask.flags.writeable = False
        _LOWER[K] = mask
    return mask


def _nonzero(mask: np.ndarray):
    """(rows, cols) of a 2-D bool array (np.nonzero on 2-D is ten times slower)."""
    return np.divmod(np.flatnonzero(mask), mask.shape[1])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross costs more than the arithmetic here)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def plane_radii(radii, frames: FrameField) -> np.ndarray:
    """(K,) circle radius of each plane: the larger of its two slabs', times its scale."""
    r = np.asarray(radii, dtype=np.float64)
    rho = r.copy()
    rho[1:] = np.maximum(r[1:], r[:-1])
    sv = np.einsum("ij,ij->i", frames.v, frames.v)
    sw = np.einsum("ij,ij->i", frames.w, frames.w)
    return rho * np.sqrt(np.maximum(sv, sw))


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def _cross3(a, b):
    """Cross product over the last axis of (..., 3) arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotate(x, axis, angle):
    """Rodrigues: (..., 3) vectors ``x`` turned by ``angle`` about unit ``axis``."""
    ca, sa = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return x * ca + _cross3(axis, x) * sa + axis * (_dot(axis, x)[..., None] * (1.0 - ca))


def pair_turns(pk, uk, pj, uj, limit):
    """Equation 5.8 for many pairs at once: how far plane k must turn against plane j.

    Arrays broadcast over the leading axes: origins ``pk``, ``pj`` and unit
    normals ``uk``, ``uj`` (..., 3), ``limit`` (...) how close to p_j the
    planes' intersection line l may come. Plane k turns about the line through
    p_k parallel to l until l lies ``limit`` from p_j (p_ko in the thesis); the
    angle is measured about that axis, and of the two turns giving the same
    plane the smaller is taken.

    Returns ``(angle, axis, ok)``: the signed angle in [-pi/2, pi/2] about the
    unit ``axis``, which is oriented so that a positive turn moves l away from
    p_j: positive when l lies inside ``limit`` (the turn that moves it out to
    the rim), negative when outside (the turn that would bring it in); ``ok``
    False for (near) parallel planes or l through p_j or p_k, where no turn
    moves it (angle 0 there).
    """
    c = _dot(uj, uk)
    s = np.sqrt(np.maximum(1.0 - c * c, 0.0))
    ok = s > _PARALLEL
    s = np.where(ok, s, 1.0)
    x = _cross3(uj, uk) / s[..., None]
    s_j = (_dot(uk, pk) - _dot(uk, pj)) / s  # l crosses the section at p_j + s_j m_j ...
    s_k = (_dot(uj, pj) - _dot(uj, pk)) / s  # ... = p_k + s_k m_k
    ok &= (s_j != 0.0) & (s_k != 0.0)
    f = (limit / np.where(ok, np.abs(s_j), 1.0) - 1.0) * s_j
    # m_k = (u_j - c u_k)/s and m_j = (u_k - c u_j)/s span the section, with x . (m_k x m_j) = s
    # and m_k . m_j = -c: the angle from m_k to d_o = p_ko - p_k = s_k m_k + f m_j about x.
    angle = _wrap(np.arctan2(f * s, s_k - c * f))
    # Turning plane k by d about x moves l along m_j by d s_k / s: outwards when s_j s_k > 0.
    sign = np.where((s_j < 0.0) == (s_k < 0.0), 1.0, -1.0)
    return np.where(ok, angle * sign, 0.0), x * sign[..., None], ok


def _wrap(angle):
    """The smaller of the two turns giving the same plane: angle modulo pi, in [-pi/2, pi/2]."""
    return angle - np.pi * np.round(angle / np.pi)


#: Stands for an unbounded clip limit (finite, so that 0 * limit stays 0).
_BIG = 1e30


def _pointer_jump(parent, a, b, lo, hi):
    """Solve x_k = clip(a_k x_parent(k) + b_k, lo_k, hi_k) over a forest, all nodes at once.

    Roots have ``parent[k] == k`` and ``a_k == 0`` (x_k = clip(b_k, lo_k, hi_k)). Clipped
    affine maps are closed under composition, whatever the sign of a: a1 clip(y, L2, H2) + b1
    = clip(a1 y + b1, m, M) with m, M the smaller and larger of a1 L2 + b1, a1 H2 + b1, and
    clip(clip(z, m, M), L1, H1) = clip(z, clip(m, L1, H1), clip(M, L1, H1)). Each step
    composes every node's map with its parent's and jumps the pointer to the grandparent, so
    ceil(log2(depth)) steps reach the roots.
    """
    a = np.where(parent == np.arange(parent.size), 0.0, a)
    while True:
        p = parent
        pp = p[p]
        if (pp == p).all():
            break
        e1, e2 = a * lo[p] + b, a * hi[p] + b
        lo, hi = np.minimum(np.maximum(np.minimum(e1, e2), lo), hi), np.minimum(np.maximum(np.maximum(e1, e2), lo), hi)
        a, b = a * a[p], a * b[p] + b
        parent = pp
    x = np.minimum(np.maximum(b, lo), hi)  # the roots' values; every node now points at its root
    return np.minimum(np.maximum(a * x[parent] + b, lo), hi)


class PlanePairs:
    """The pairwise geometry of K planes and the test of which discs meet.

    For row a, column b (the pair of pi_a and pi_b, a > b is "k against j"):
    ``C[a, b] = u_a . u_b`` and ``H[a, b] = u_a . (p_a - p_b)``. With
    s = sqrt(1 - C^2) the sine of the planes' angle, their intersection line
    lies at distance |H[a, b]| / s from p_b and |H[b, a]| / s from p_a (the
    closed form of the thesis' p_kc).

    Parameters
    ----------
    positions, normals : (K, 3) plane origins p and unit normals u.
    rho : (K,) circle radii: by default the line may come no closer than rho_j
        to p_j and rho_k to p_k.
    rest_pairs : optional ``(rows, cols, dist_j, dist_k)``, pairs (k, j) that
        already meet at rest with their rest distances: for those the limits
        are the smaller of rho and the rest distance.
    """

    def __init__(self, positions, normals, rho, rest_pairs=None):
        self.P = np.asarray(positions, dtype=np.float64)
        self.U = np.asarray(normals, dtype=np.float64)
        self.rho = np.asarray(rho, dtype=np.float64)
        self.rho2 = self.rho ** 2
        self.rest_pairs = rest_pairs
        UP = self.U @ self.P.T
        self.PU = np.diagonal(UP).copy()
        self.H = self.PU[:, None] - UP
        self.C = self.U @ self.U.T

    def all_conflicts(self) -> np.ndarray:
        """(K, K) bool, True at (k, j), j < k, where the discs of planes j and k meet:
        both reach the planes' intersection line and their chords on it overlap."""
        return _meets(self.P, self.U, self.rho, self.rest_pairs, 0)

    def depth(self, meet: np.ndarray) -> np.ndarray:
        """(K, K) (distance of the line of pair (k, j) from p_j / rho_j)^2 where ``meet``,
        inf elsewhere: smaller is deeper."""
        out = np.full(meet.shape, np.inf)
        rows, cols = _nonzero(meet)
        c = self.C[rows, cols]
        out[rows, cols] = self.H[rows, cols] ** 2 / (self.rho2[cols] * np.maximum(1.0 - c * c, _PARALLEL ** 2))
        return out


def _meets(P, U, rho, rest_pairs, first: int) -> np.ndarray:
    """(K - first, K) bool: rows k >= ``first`` of :meth:`PlanePairs.all_conflicts`.

    A float32 pass over the whole block keeps the pairs whose line may come within both
    radii (with a margin covering float32 round-off, so no meeting pair is lost); the exact
    test, in float64, runs on those pairs only. Half the memory traffic of a float64 pass,
    which matters as much as the arithmetic: this runs between the per-vertex passes."""
    K = len(rho)
    U32, P32 = U.astype(np.float32), P.astype(np.float32)
    Ur, Pr = U32[first:], P32[first:]
    PU = np.einsum("ij,ij->i", U32, P32)
    C = Ur @ U32.T
    H = PU[first:, None] - Ur @ P32.T  # u_k . (p_k - p_j)
    HT = PU[None, :] - Pr @ U32.T  # u_j . (p_j - p_k)
    scale = float(np.abs(P).max()) + 1.0
    eps = 1e-5 * scale  # bounds the float32 error of H, and 1e-5 that of 1 - C^2
    rmax = float(rho.max())
    pad = np.float32(2.0 * rmax * eps + eps * eps + 1e-5 * rmax * rmax)
    s2 = np.float32(1.0) - C * C
    r2 = (rho * rho).astype(np.float32)
    H *= H
    HT *= HT
    keep = (H < r2[None, :] * s2 + pad) & (HT < r2[first:, None] * s2 + pad)
    flat = np.flatnonzero(keep)
    r, j = np.divmod(flat, K)
    k = r + first
    low = j < k
    flat, j, k = flat[low], j[low], k[low]
    out = np.zeros((K - first, K), dtype=bool)
    if not flat.size:
        return out
    uj, uk, pj, pk = U[j], U[k], P[j], P[k]
    c = np.einsum("ij,ij->i", uj, uk)
    s2 = 1.0 - c * c
    d = pk - pj
    hj = np.einsum("ij,ij->i", uk, d)  # H[k, j]
    hk = -np.einsum("ij,ij->i", uj, d)  # H[j, k]
    rho2 = rho * rho
    lj2, lk2 = rho2[j], rho2[k]
    if rest_pairs is not None:
        dj, dk = _rest_dense(K, rest_pairs)
        lj2 = np.minimum(lj2, dj[k, j] ** 2)
        lk2 = np.minimum(lk2, dk[k, j] ** 2)
    tol = (1.0 - _MARGIN) ** 2
    ok = (s2 > _PARALLEL ** 2) & (hj * hj < lj2 * tol * s2) & (hk * hk < lk2 * tol * s2)
    # Offset between the feet of p_j and p_k on the line: |u_j x u_k . (p_j - p_k)| / s;
    # the chords (of the full circles) overlap if it is below the sum of half-chords.
    triple = np.einsum("ij,ij->i", _cross(uj, uk), d)
    half = (np.sqrt(np.maximum(rho2[j] * s2 - hj * hj, 0.0))
            + np.sqrt(np.maximum(rho2[k] * s2 - hk * hk, 0.0)))
    ok &= triple * triple < half * half
    out.ravel()[flat[ok]] = True
    return out


_DENSE: dict[int, tuple] = {}


def _rest_dense(K: int, rest_pairs):
    """(K, K) rest distances (from p_j, from p_k) of the pairs that meet at rest, inf
    elsewhere; cached for the latest few ``rest_pairs``."""
    key = id(rest_pairs)
    hit = _DENSE.get(key)
    if hit is not None and hit[0] is rest_pairs:
        return hit[1]
    r, c, dj, dk = rest_pairs
    out = np.full((2, K, K), np.inf)
    out[0, r, c] = dj
    out[1, r, c] = dk
    if len(_DENSE) > 8:
        _DENSE.clear()
    _DENSE[key] = (rest_pairs, out)
    return out


class Turned:
    """What a rotate pass did: ``hit`` the conflicts before it (K, K) bool; ``angle`` (K,)
    the turn of each plane (0: its own frame); ``parent`` (K,) the earlier plane each
    turned plane was turned against (-1: none); ``turned`` how many planes turned;
    ``solves`` and ``rounds`` the linearised solves and all-pairs checks it took;
    ``left`` (K, K) bool the pairs that still meet after it."""

    def __init__(self, hit, K):
        self.hit = hit
        self.angle = np.zeros(K)
        self.parent = np.full(K, -1)
        self.turned = 0
        self.solves = 0
        self.rounds = 0
        self.left = hit


def turn_apart(frames: FrameField, rho, rest_pairs=None):
    """Frames with later planes turned until they meet no earlier disc, and what was done.

    The rule (thesis 5.5, in order along the curve): plane k is compared, in its
    own orientation, with the already adjusted planes j before it (the ``WINDOW``
    nearest, its deepest conflict before any turn, and any further plane the final
    all-pairs test finds it meeting). Against each, equation 5.8 gives the turn
    g_kj that puts their intersection line on j's rim: positive if the line lies
    inside j's circle, negative if outside. Plane k turns by max(0, max_j g_kj),
    about the axis of the maximising pair; with no positive g it keeps its own
    frame exactly.

    That is a recurrence along the curve, solved for all planes at once: about the
    current turns, each turn is linearised as ``max(0, a_k * turn(parent) + b_k)``
    (parent: the maximising j, a_k from a central difference), maps that are closed
    under composition, so the whole chain is solved by pointer jumping in log2(K)
    vectorised steps; repeating that (Newton on the recurrence, the parents and axes
    re-chosen each time) converges to the rule's turns in a few solves. The all-pairs
    test checks the result; rows that still meet a plane they were not compared with
    add it and the solve runs again (at most ``_MAX_ROUNDS`` checks).

    Returns
    -------
    frames : the turned FrameField (``frames`` itself if no pair met).
    info : a :class:`Turned`.
    """
    rho = np.asarray(rho, dtype=np.float64)
    K = len(rho)
    pairs = PlanePairs(frames.positions, frames.u, rho, rest_pairs)
    hit = pairs.all_conflicts()
    info = Turned(hit, K)
    rows_hit = hit.any(axis=1)
    if not rows_hit.any():
        return frames, info
    rest_limits = None if rest_pairs is None else _rest_dense(K, rest_pairs)[0]
    P, U0 = frames.positions, frames.u
    first = int(np.argmax(rows_hit))  # planes before the first conflict never change
    rows = np.arange(first, K)
    n = rows.size
    at = np.arange(n)
    pk, uk = P[rows], U0[rows]
    # Compared with the plane just before; a plane that still meets others after a solve
    # adds the deepest and the earliest of those.
    cand = rows[:, None] - 1
    angle = np.zeros(n)  # signed turn of each row about its axis (0: its own frame)
    _, axis, ok0 = pair_turns(pk, uk, P[rows - 1], U0[rows - 1], rho[rows - 1])
    axis[~ok0] = 0.0  # unit axis of each row's turn, of a fixed orientation
    U = U0.copy()
    for info.rounds in range(1, _MAX_ROUNDS + 1):
        valid = cand >= 0
        cj = np.where(valid, cand, 0)
        lim = rho[cj] if rest_limits is None else np.minimum(rho[cj], rest_limits[rows[:, None], cj])
        inside = cj >= first
        cl = np.where(inside, cj - first, 0)  # the candidate's row, where it has one
        D = pk[:, None] - P[cj]
        N1 = _dot(uk[:, None], D)  # u_k . (p_k - p_j): the line's offset from p_j is N1 / s
        for _ in range(_MAX_SOLVES):
            info.solves += 1
            # Every candidate's normal now, and turned by +-_STEP about its own axis (for the
            # slope of the turn it asks for), evaluated together.
            uj = U[cj]
            w = _cross3(np.where(inside[..., None], axis[cl], 0.0), uj)
            g, dg, ok, x = _asked(uj, w, uk[:, None], D, N1, lim)
            ok &= valid
            if g.shape[1] == 1:
                best = np.zeros(n, dtype=np.intp)
            else:
                best = np.argmax(np.where(ok, g, -np.inf), axis=1)
            has, gb, pj, link = ok[at, best], g[at, best], cl[at, best], inside[at, best]
            link &= has
            xb = x[at, best]
            # The pair's axis (oriented so that a positive g moves the line out) may flip as the
            # parent turns: keep each row's orientation, the turn's sign carries the side.
            side = np.where(_dot(xb, axis) < 0.0, -1.0, 1.0)
            axis = np.where(has[:, None], xb * side[:, None], axis)
            slope = np.where(link, dg[at, best], 0.0)
            link &= slope != 0.0
            new = _pointer_jump(np.where(link, pj, at), side * slope,
                                np.where(has, side * (gb - slope * angle[pj]), 0.0),
                                np.where(has & (side < 0), -_BIG, 0.0), np.where(has & (side > 0), _BIG, 0.0))
            new[np.abs(new) <= _NO_TURN] = 0.0
            change = float(np.abs(new - angle).max())
            angle = new
            U[rows] = rotate(uk, axis, angle)
            if change < _CONVERGED:
                break
        left = _meets(P, U, rho, rest_pairs, first)
        if not left.any():
            break
        missed = left.copy()
        missed[at[:, None], np.where(valid, cand, rows[:, None])] = False
        if missed.any():  # a plane it was not compared with: add the deepest and the earliest
            full = np.zeros((K, K), dtype=bool)
            full[first:] = missed
            depth = PlanePairs(P, U, rho).depth(full)[first:]
            cand = np.concatenate([cand, np.stack(_missed(missed, depth), axis=1)], axis=1)
    info.left = np.zeros((K, K), dtype=bool)
    info.left[first:] = left
    on = np.flatnonzero(angle)
    if not on.size:
        return frames, info
    V, W = frames.v.copy(), frames.w.copy()
    V[rows[on]] = rotate(V[rows[on]], axis[on], angle[on])
    W[rows[on]] = rotate(W[rows[on]], axis[on], angle[on])
    U = U0.copy()
    U[rows[on]] = rotate(uk[on], axis[on], angle[on])
    info.angle[rows] = angle
    info.parent[rows[on]] = np.where(has, cj[at, best], -1)[on]
    info.turned = on.size
    return FrameField(frames.t, frames.positions, U, V, W), info


def _asked(uj, w, uk, D, N1, limit):
    """:func:`pair_turns` for plane k in its own orientation (``uk``, with ``D = p_k - p_j``
    and ``N1 = u_k . D`` precomputed) against planes of normals ``uj``, and its derivative
    when ``uj`` turns at the rate ``w`` (``axis x uj``): (angle, d angle, ok, axis)."""
    both = np.stack([uj, w])
    c, dc = _dot(both, uk)
    M, dM = -_dot(both, D)  # s * s_k and its rate
    s = np.sqrt(np.maximum(1.0 - c * c, 0.0))
    ok = (s > _PARALLEL) & (N1 != 0.0) & (M != 0.0)
    s = np.where(ok, s, 1.0)
    ds = -c * dc / s
    # With f s = limit s sign(N1) - N1 (f as in pair_turns) the angle is
    # atan2(f s, s_k - c f) = atan2(F s, M - c F), F = f s.
    ls = limit * np.sign(N1)
    F = ls * s - N1
    dF = ls * ds
    Y, X = F * s, M - c * F
    dY, dX = dF * s + F * ds, dM - dc * F - c * dF
    sign = np.where((N1 < 0.0) == (M < 0.0), 1.0, -1.0)
    r2 = np.where(ok, X * X + Y * Y, 1.0)
    angle = np.where(ok, _wrap(np.arctan2(Y, X)) * sign, 0.0)
    slope = np.where(ok, (X * dY - Y * dX) / r2 * sign, 0.0)
    x = _cross3(uj, uk) * (sign / s)[..., None]
    return angle, slope, ok, x


def _missed(meet: np.ndarray, depth: np.ndarray):
    """Per row of ``meet`` (rows, K): the deepest and the earliest plane it meets (-1: none)."""
    some = meet.any(axis=1)
    deepest = np.where(some, np.argmin(np.where(meet, depth, np.inf), axis=1), -1)
    earliest = np.where(some, np.argmax(meet, axis=1), -1)
    return deepest, earliest


class SelfIntersection:
    """Turns (or refuses) frame planes whose circles of influence would meet."""

    name = "self-intersection"
    version = VERSION

    def __init__(self):
        self._rest_cache: dict[int, tuple] = {}
        self.last_pass: Turned | None = None

    def validate(self, mode="rotate", **extra) -> dict:
        """The checked parameters: ``mode`` "rotate" (default) or "block"; raises CommandError."""
        if extra:
            raise sdeform.CommandError(
                f"self-intersection: unknown parameters {sorted(extra)}; it takes only mode")
        if mode not in MODES:
            raise sdeform.CommandError(
                f"self-intersection: mode must be 'rotate' (turn frames apart) or 'block' "
                f"(refuse the edit), got {mode!r}")
        return {"mode": mode}

    def rest_pairs(self, rest: FrameField, radii):
        """Pairs (k, j) that already meet on the rest curve, with their rest distances.

        ``(rows, cols, dist_j, dist_k)`` or None; cached per binding (the rest
        frames and radii objects), so the per-frame path never recomputes it.
        """
        key = id(rest)
        hit = self._rest_cache.get(key)
        if hit is not None and hit[0]() is rest and hit[1]() is radii:
            return hit[2]
        pairs = PlanePairs(rest.positions, rest.u, plane_radii(radii, rest))
        rows, cols = _nonzero(pairs.all_conflicts())
        found = None
        if rows.size:
            s = np.sqrt(np.maximum(1.0 - pairs.C[rows, cols] ** 2, _PARALLEL ** 2))
            found = (rows, cols, np.abs(pairs.H[rows, cols]) / s, np.abs(pairs.H[cols, rows]) / s)
        if len(self._rest_cache) > 16:
            self._rest_cache.clear()
        try:
            refs = (weakref.ref(rest), weakref.ref(radii))
        except TypeError:  # radii as a plain list: cache by the frames alone
            refs = (weakref.ref(rest), lambda: radii)
        self._rest_cache[key] = (*refs, found)
        return found

    def adjust_frames(self, frames: FrameField, rest_frames: FrameField, radii, mode: str = "rotate", **_):
        """The frames with conflicting planes turned apart, or ``frames`` itself if none meet.

        Raises ConstraintViolation in ``mode="block"`` when any two planes meet.
        ``last_pass`` keeps what the latest rotate pass did (a :class:`Turned`).
        """
        rho = plane_radii(radii, frames)
        rest_pairs = self.rest_pairs(rest_frames, radii)
        if mode == "block":
            pairs = PlanePairs(frames.positions, frames.u, rho, rest_pairs)
            hit = pairs.all_conflicts()
            if hit.any():
                raise sdeform.ConstraintViolation(_reason(frames, rho, pairs, hit))
            return frames
        turned, self.last_pass = turn_apart(frames, rho, rest_pairs)
        return turned


def _reason(frames: FrameField, rho: np.ndarray, pairs: PlanePairs, hit: np.ndarray) -> str:
    """The message of a refused edit: which planes meet, where, and what to do."""
    rows, cols = _nonzero(hit)
    s = np.sqrt(np.maximum(1.0 - pairs.C[rows, cols] ** 2, _PARALLEL ** 2))
    dist = np.abs(pairs.H[rows, cols]) / s
    i = int(np.argmin(dist / np.maximum(rho[cols], 1e-300)))
    k, j = int(rows[i]), int(cols[i])
    n_planes = np.unique(np.concatenate([rows, cols])).size
    return (
        f"self-intersection (mode 'block') refused the edit: it would fold the mesh through itself. "
        f"The frame planes at t={frames.t[j]:.3f} and t={frames.t[k]:.3f} would meet {dist[i]:.4g} "
        f"from the curve, inside their circles of influence (radii {rho[j]:.4g} and {rho[k]:.4g}); "
        f"{n_planes} planes are involved. Bend less sharply, or use mode='rotate' to turn the planes "
        f"apart instead."
    )


@sdeform.hookimpl
def sdeform_constraints():
    return [SelfIntersection()]
