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
#: A solve whose turns change less than this (radians) has converged.
_CONVERGED = 1e-13



_LOWER: dict[int, np.ndarray] = {}


def _lower(K: int) -> np.ndarray:
    """(K, K) bool, True below the diagonal (pairs k > j); cached per K, read-only."""
    mask = _LOWER.get(K)
    if mask is None:
        mask = np.tri(K, K, -1, dtype=bool)
        mask.flags.writeable = False
        _LOWER[K] = mask
    return mask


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


def _pointer_jump(parent, a, b, c):
    """Solve x_k = max(c_k, a_k x_parent(k) + b_k) over a forest, all nodes at once.

    Roots have ``parent[k] == k`` and ``a_k == b_k == 0`` (so x_k = max(c_k, 0)... = c_k
    with c_k >= 0 here). With every a_k >= 0 the maps x -> max(c, a x + b) are closed under
    composition: max(c1, a1 max(c2, a2 x + b2) + b1) = max(max(c1, a1 c2 + b1),
    a1 a2 x + a1 b2 + b1). Each step composes every node's map with its parent's and
    jumps the pointer to the grandparent, so log2(depth) steps reach the roots.
    """
    parent, a, b, c = parent.copy(), a.copy(), b.copy(), c.copy()
    root = parent == np.arange(parent.size)
    while True:
        done = root[parent]
        if done.all():
            break
        p = parent
        c = np.maximum(c, a * c[p] + b)  # uses the parent's (a, b, c) from before this step
        b = a * b[p] + b
        a = a * a[p]
        parent = p[p]
    return np.maximum(c, a * c[parent] + b)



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
        K = len(self.rho2)
        tol = (1.0 - _MARGIN) ** 2
        s2 = 1.0 - self.C * self.C
        H2 = self.H * self.H
        r2 = self.rho2 * tol
        near = (H2 < r2[None, :] * s2) & (H2.T < r2[:, None] * s2)
        near &= s2 > _PARALLEL ** 2
        near &= _lower(K)
        if self.rest_pairs is not None:
            r, c, dj, dk = self.rest_pairs
            lj2 = np.minimum(self.rho[c], dj) ** 2 * tol
            lk2 = np.minimum(self.rho[r], dk) ** 2 * tol
            s2rc = s2[r, c]
            near[r, c] = (s2rc > _PARALLEL ** 2) & (H2[r, c] < lj2 * s2rc) & (H2[c, r] < lk2 * s2rc)
        rows, cols = np.nonzero(near)
        if rows.size:
            U, P = self.U, self.P
            # Offset between the feet of p_j and p_k on the line: |u_j x u_k . (p_j - p_k)| / s.
            triple = np.einsum("ij,ij->i", _cross(U[cols], U[rows]), P[cols] - P[rows])
            c = self.C[rows, cols]
            s2 = 1.0 - c * c
            hj, hk = self.H[rows, cols], self.H[cols, rows]
            half = (np.sqrt(np.maximum(self.rho2[cols] * s2 - hj * hj, 0.0))
                    + np.sqrt(np.maximum(self.rho2[rows] * s2 - hk * hk, 0.0)))
            near[rows, cols] = triple * triple < half * half
        return near

    def depth(self, meet: np.ndarray) -> np.ndarray:
        """(K, K) (distance of the line of pair (k, j) from p_j / rho_j)^2 where ``meet``,
        inf elsewhere: smaller is deeper."""
        out = np.full(meet.shape, np.inf)
        rows, cols = np.nonzero(meet)
        c = self.C[rows, cols]
        out[rows, cols] = self.H[rows, cols] ** 2 / (self.rho2[cols] * np.maximum(1.0 - c * c, _PARALLEL ** 2))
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


def turn_apart(frames: FrameField, rho, rest_pairs=None, rest_limits=None):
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

    ``rest_limits``: optional (K, K) rest distances from p_j of the pairs that meet at
    rest (inf elsewhere), the dense form of ``rest_pairs`` (built here if not given).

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
    if rest_pairs is not None and rest_limits is None:
        rest_limits = _rest_limits(K, rest_pairs)
    P, U0 = frames.positions, frames.u
    rows = np.arange(int(np.argmax(rows_hit)), K)  # planes before the first conflict never change
    n = rows.size
    at = np.arange(n)
    # Compared with the plane just before; for a plane that still meets others after a solve,
    # the deepest and the earliest of those are added.
    cand = rows[:, None] - 1
    pk, uk = P[rows], U0[rows]
    angle = np.zeros(K)  # turn of each plane about its axis (0: its own frame)
    axis = np.zeros((K, 3))  # unit axis of each row's pair with its parent (0 before the rows)
    U = U0
    zero = np.zeros(K)
    for info.rounds in range(1, _MAX_ROUNDS + 1):
        valid = cand >= 0
        cj = np.where(valid, cand, 0)
        lim = rho[cj] if rest_limits is None else np.minimum(rho[cj], rest_limits[rows[:, None], cj])
        for _ in range(_MAX_SOLVES):
            info.solves += 1
            # Each row's parent: the compared plane needing the largest turn, now.
            g, ax, ok = pair_turns(pk[:, None], uk[:, None], P[cj], U[cj], lim)
            best = np.argmax(np.where(valid & ok, g, -np.inf), axis=1)
            has = (valid & ok)[at, best]
            pj, la, gb = cj[at, best], lim[at, best], g[at, best]
            link = has & (pj >= rows[0])  # the parent may turn itself
            par = np.arange(K)
            par[rows] = np.where(link, pj, rows)
            axis[rows] = np.where(has[:, None], ax[at, best], 0.0)
            up = U[pj]
            # d g / d turn(parent): the parent's normal turned a little about its own axis.
            apx = axis[pj]
            shifted = np.stack([rotate(up, apx, np.full(n, _STEP)), rotate(up, apx, np.full(n, -_STEP))])
            gs, _, oks = pair_turns(pk, uk, P[pj], shifted, la)
            slope = np.where(link & oks[0] & oks[1], (gs[0] - gs[1]) / (2 * _STEP), 0.0)
            slope = np.maximum(slope, 0.0)
            a, b, c = zero.copy(), zero.copy(), zero.copy()
            a[rows] = slope
            b[rows] = np.where(link, gb - slope * angle[pj], 0.0)
            c[rows] = np.where(has & ~link, np.maximum(gb, 0.0), 0.0)
            new = _pointer_jump(par, a, b, c)
            new[new <= _NO_TURN] = 0.0
            change = float(np.abs(new - angle).max())
            angle = new
            on = np.flatnonzero(angle > 0)
            U = U0.copy()
            U[on] = rotate(U0[on], axis[on], angle[on])
            if change < _CONVERGED:
                break
        left = PlanePairs(P, U, rho, rest_pairs).all_conflicts()
        info.left = left
        missed = left[rows]
        missed[at[:, None], np.where(valid, cand, rows[:, None])] = False
        if not missed.any():
            break
        cur = PlanePairs(P, U, rho)
        cand = np.concatenate([cand, np.stack(_missed(missed, cur.depth(left)[rows]), axis=1)], axis=1)
    parent = np.where(has, pj, -1)
    on = np.flatnonzero(angle > 0)
    if not on.size:
        return frames, info
    turn = angle[on]
    V, W = frames.v.copy(), frames.w.copy()
    V[on] = rotate(V[on], axis[on], turn)
    W[on] = rotate(W[on], axis[on], turn)
    info.angle = angle
    info.parent = np.full(K, -1)
    info.parent[on] = parent[on - rows[0]]
    info.turned = on.size
    return FrameField(frames.t, frames.positions, U, V, W), info


def _missed(meet: np.ndarray, depth: np.ndarray):
    """Per row of ``meet`` (rows, K): the deepest and the earliest plane it meets (-1: none)."""
    some = meet.any(axis=1)
    deepest = np.where(some, np.argmin(np.where(meet, depth, np.inf), axis=1), -1)
    earliest = np.where(some, np.argmax(meet, axis=1), -1)
    return deepest, earliest


def _rest_limits(K: int, rest_pairs) -> np.ndarray:
    """(K, K) rest distance of the line from p_j for the pairs (k, j) that meet at rest, inf elsewhere."""
    r, c, dj, _ = rest_pairs
    out = np.full((K, K), np.inf)
    out[r, c] = dj
    return out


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
        return self._rest(rest, radii)[0]

    def _rest(self, rest: FrameField, radii):
        """(rest pairs, their dense (K, K) rest distances from p_j or None), cached per binding."""
        key = id(rest)
        hit = self._rest_cache.get(key)
        if hit is not None and hit[0]() is rest and hit[1]() is radii:
            return hit[2]
        pairs = PlanePairs(rest.positions, rest.u, plane_radii(radii, rest))
        rows, cols = np.nonzero(pairs.all_conflicts())
        found = limits = None
        if rows.size:
            s = np.sqrt(np.maximum(1.0 - pairs.C[rows, cols] ** 2, _PARALLEL ** 2))
            found = (rows, cols, np.abs(pairs.H[rows, cols]) / s, np.abs(pairs.H[cols, rows]) / s)
            limits = _rest_limits(rest.n_frames, found)
            limits.flags.writeable = False
        if len(self._rest_cache) > 16:
            self._rest_cache.clear()
        try:
            refs = (weakref.ref(rest), weakref.ref(radii))
        except TypeError:  # radii as a plain list: cache by the frames alone
            refs = (weakref.ref(rest), lambda: radii)
        self._rest_cache[key] = (*refs, (found, limits))
        return found, limits

    def adjust_frames(self, frames: FrameField, rest_frames: FrameField, radii, mode: str = "rotate", **_):
        """The frames with conflicting planes turned apart, or ``frames`` itself if none meet.

        Raises ConstraintViolation in ``mode="block"`` when any two planes meet.
        ``last_pass`` keeps what the latest rotate pass did (a :class:`Turned`).
        """
        rho = plane_radii(radii, frames)
        rest_pairs, rest_limits = self._rest(rest_frames, radii)
        if mode == "block":
            pairs = PlanePairs(frames.positions, frames.u, rho, rest_pairs)
            hit = pairs.all_conflicts()
            if hit.any():
                raise sdeform.ConstraintViolation(_reason(frames, rho, pairs, hit))
            return frames
        turned, self.last_pass = turn_apart(frames, rho, rest_pairs, rest_limits)
        return turned


def _reason(frames: FrameField, rho: np.ndarray, pairs: PlanePairs, hit: np.ndarray) -> str:
    """The message of a refused edit: which planes meet, where, and what to do."""
    rows, cols = np.nonzero(hit)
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
