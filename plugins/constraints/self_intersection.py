"""Constraint ``self-intersection``: keep sharp bends from folding the mesh through itself.

Thesis 5.5, docs/constraints.md. Each frame plane pi_k (through p_k, normal u_k)
carries a circle of influence of radius r_k, the extent of the vertices it
moves. When the curve bends so sharply that two planes meet inside both
circles, the slabs between them overlap and the mesh folds through itself.
Every plane k is tested against every earlier plane j < k (already
adjusted); a plane that meets one is turned about the line through p_k
parallel to the planes' intersection until the intersection lies on the rim
of j's circle (equation 5.8). With ``mode="block"`` the edit is refused
instead, with the reason; ``mode="fold"`` leaves the frames alone and keeps
each joint's bones apart on the deformed positions (:mod:`.joint_fold`).

Turning frame k turns its whole (u, v, w): the cross-section bound to plane
k stays rigid on the tilted plane, slab k's vertices are pushed along the
tilted u_k towards pi_{k+1}, and slab k-1 stretches up to the tilted pi_k
(the group matrices of docs/math.md, Binding and reconstruction, use u_k both as the plane normal and as the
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

import functools
import math
import weakref

import numpy as np

import sdeform
from sdeform.frames import FrameField
from sdeform.protocols import Parameter, check_parameters

from .joint_fold import separate_joints

VERSION = "1.0"

MODES = ("rotate", "block", "fold")

#: Planes closer to parallel than this (sine of their angle) never meet.
_PARALLEL = 1e-9
#: Relative margin below a limit that counts as a conflict (round-off guard).
_MARGIN = 1e-9
#: At most this many successive turns of one plane against its deepest conflict.
_MAX_TURNS = 8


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
    """(rows, cols) of the True entries of a 2-D bool array, in row-major order like
    np.nonzero, which is about ten times slower on 2-D input."""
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


class PlanePairs:
    """The pairwise geometry of K planes, and the turns that move them apart.

    For row a, column b (the pair of pi_a and pi_b, a > b is "k against j"):
    ``C[a, b] = u_a . u_b``, ``H[a, b] = u_a . (p_a - p_b)`` and
    ``T[a, b] = u_a . (p_b x u_b)``. With s = sqrt(1 - C^2) the sine of
    the planes' angle, their intersection line lies at distance
    |H[a, b]| / s from p_b and |H[b, a]| / s from p_a (the closed form of
    the thesis' p_kc), and the offset between the two feet along the line
    is |T[a, b] + T[b, a]| / s. ``C`` and ``H`` hold the planes as given;
    the ordered pass (:meth:`turn`, :meth:`refresh`) rebuilds the rows and
    columns it needs from the current ``U``, ``PU = u . p`` and
    ``CPU = p x u``, which a turn keeps current.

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
        self.U = np.array(normals, dtype=np.float64)
        self.rho = np.asarray(rho, dtype=np.float64)
        self.rho2 = self.rho ** 2
        self.rest_pairs = rest_pairs
        UP = self.U @ self.P.T
        self.PU = np.diagonal(UP).copy()
        self.H = self.PU[:, None] - UP
        self.C = self.U @ self.U.T
        self.CPU = None
        self.M3 = None
        self.LX = None
        self._buffers = None
        self.rho2_tol = self.rho2 * (1.0 - _MARGIN) ** 2

    def _need_limits(self):
        """Per-pair limits for the ordered pass, merged so that one row of ``LX``, ``LY``
        serves both roles of plane k (see :meth:`refresh`); without rest pairs they are
        just the radii."""
        if self.LX is not None:
            return
        tol = (1.0 - _MARGIN) ** 2
        if self.rest_pairs is None:
            self.LX = self.LY = True  # radii only: see _limits_of
            return
        K = len(self.rho)
        self.limit_j = np.repeat(self.rho[None, :], K, axis=0)
        limit_k = np.repeat(self.rho[:, None], K, axis=1)
        r, c, dj, dk = self.rest_pairs
        self.limit_j[r, c] = np.minimum(self.rho[c], dj)
        limit_k[r, c] = np.minimum(self.rho[r], dk)
        lj2 = self.limit_j * self.limit_j * tol
        lk2 = limit_k * limit_k * tol
        lower = _lower(K)
        self.LX = np.where(lower, lj2, lk2.T)
        self.LY = np.where(lower, lk2, lj2.T)

    def _limits_of(self, k: int):
        """Squared limits (with margin) for every pair of plane k: (LX row, LY row)."""
        if self.rest_pairs is None:
            return self.rho2_tol, self.rho2_tol[k]
        return self.LX[k], self.LY[k]

    def limit(self, k: int, j: int) -> float:
        """How close the line of pair (k, j), j < k, may come to p_j."""
        if self.rest_pairs is None:
            return float(self.rho[j])
        return float(self.limit_j[k, j])

    def pair_limits(self):
        """(K, K) arrays for the compiled pass: row k of ``LX``, ``LY`` as :meth:`_limits_of`
        gives them, and ``limit_j[k, j]`` as :meth:`limit`."""
        self._need_limits()
        if self.rest_pairs is not None:
            return self.LX, self.LY, self.limit_j
        K = len(self.rho)
        return (np.tile(self.rho2_tol, (K, 1)), np.repeat(self.rho2_tol[:, None], K, axis=1),
                np.tile(self.rho, (K, 1)))

    def _need_cross(self):
        if self.CPU is None:
            self.CPU = _cross(self.P, self.U)  # p_b x u_b, kept current by a turn

    def _need_mirrors(self):
        """What the numpy pass (:meth:`refresh`, :meth:`turn`) reads, kept current by _update."""
        self._need_cross()
        if self.M3 is None:
            # (u, p, p x u) of every plane as rows
            self.M3 = np.stack([self.U, self.P, self.CPU], axis=1)
            self.M9 = self.M3.reshape(-1, 3)  # a view: (3K, 3)
            # plain-float copies for the per-turn scalar arithmetic
            self.Ul, self.Pl, self.PUl = self.U.tolist(), self.P.tolist(), self.PU.tolist()

    def _chords(self, c2, hj, hk, triple, rj2, rk2):
        """Bool mask of pairs whose discs' chords on the line overlap."""
        s2 = 1.0 - c2
        half = np.sqrt(np.maximum(rj2 * s2 - hj * hj, 0.0)) + np.sqrt(np.maximum(rk2 * s2 - hk * hk, 0.0))
        return triple * triple < half * half

    def all_conflicts(self) -> np.ndarray:
        """(K, K) bool, True at (k, j), j < k, where the discs of planes j and k meet."""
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
        rows, cols = _nonzero(near)
        if rows.size:
            U, P = self.U, self.P
            triple = np.einsum("ij,ij->i", _cross(U[cols], U[rows]), P[cols] - P[rows])  # T + T.T
            c = self.C[rows, cols]
            near[rows, cols] = self._chords(c * c, self.H[rows, cols], self.H[cols, rows], triple,
                                            self.rho2[cols], self.rho2[rows])
        return near

    def depths(self, meet: np.ndarray) -> np.ndarray:
        """(K, K) how deep each meeting pair (k, j) is: (distance of the line from p_j /
        its limit)^2, smaller is deeper; inf where the discs do not meet."""
        self._need_limits()
        depth = np.full(meet.shape, np.inf)
        rows, cols = _nonzero(meet)
        lx = self.rho2_tol[cols] if self.rest_pairs is None else self.LX[rows, cols]
        c = self.C[rows, cols]
        depth[rows, cols] = self.H[rows, cols] ** 2 / (lx * np.maximum(1.0 - c * c, _PARALLEL ** 2))
        return depth

    def refresh(self, k: int, depth: np.ndarray, dirty: np.ndarray) -> None:
        """Recompute row k (against j < k) and column k (k' > k against k) of ``depth``,
        and mark the later planes that now meet plane k in ``dirty``.

        One evaluation over all K planes: for b < k the pair is (k, b) with
        H[k, b], H[b, k] in the roles of p_j's and p_k's offsets; for a > k it
        is (a, k) with the roles swapped. Squared, with the radii as limits,
        both read X = H[k]^2 < rho^2 s^2 and Y = H[:, k]^2 < rho_k^2 s^2.
        The products it needs of every plane (u.u_k, p.u_k, u.p_k and the
        triple product) come from one (3K, 3) x (3, 3) product of the planes'
        (u, p, p x u) rows with plane k's; the rest is a fixed sequence of array
        operations over K, with no index gathers (the per-call cost of numpy,
        not the arithmetic, is what this pass spends).
        """
        self._need_limits()
        self._need_mirrors()
        lx, ly = self._limits_of(k)
        K = len(self.rho2)
        if self._buffers is None:  # (2, K) rows: [row k against j < k; column k against later planes]
            self._buffers = tuple(np.empty((2, K)) for _ in range(4))
            self._buffers[3][0] = self.rho2
        XY, L, H, R2 = self._buffers
        # G[i, a, b]: row a of plane i's (u, p, p x u) dotted with row b of plane k's
        G = (self.M9 @ self.M3[k].T).reshape(-1, 3, 3)
        c = G[:, 0, 0]  # row k of C
        s2 = 1.0 - c * c
        np.subtract(self.PU[k], G[:, 1, 0], out=XY[0])  # row k of H
        np.subtract(self.PU, G[:, 0, 1], out=XY[1])  # column k of H
        XY *= XY
        np.multiply(lx, s2, out=L[0])
        np.multiply(ly, s2, out=L[1])
        below = XY < L
        near = below[0] & below[1]
        near &= s2 > _PARALLEL ** 2
        near[k] = False
        # chords on the line overlap: |triple| < half-chord_j + half-chord_k (squared)
        R2[1] = self.rho2[k]
        np.multiply(R2, s2, out=H)
        H -= XY
        np.maximum(H, 0.0, out=H)
        np.sqrt(H, out=H)
        half = H[0] + H[1]
        half *= half
        triple = G[:, 0, 2] + G[:, 2, 0]  # T[k, i] + T[i, k]
        triple *= triple
        near &= triple < half
        # depth: against earlier planes the line's distance from p_j, against later ones from p_k
        np.divide(XY, L, out=XY, where=near)
        depth[k, :k] = np.where(near[:k], XY[0, :k], np.inf)
        depth[k + 1:, k] = np.where(near[k + 1:], XY[1, k + 1:], np.inf)
        dirty[k + 1:] |= near[k + 1:]

    def turn(self, k: int, j: int, V: np.ndarray, W: np.ndarray) -> bool:
        """Turn plane k (and its v, w in ``V``, ``W``) so that it meets pi_j on j's rim.

        Equation 5.8 in the cross-section perpendicular to the planes'
        intersection line l: p_kc is where l crosses it, p_ko the point of
        pi_j on the ray from p_j through p_kc at the limit distance (the rim
        of j's circle); pi_k turns about the line through p_k parallel to l
        until it passes through p_ko. The angle is measured about that axis,
        and of the two turns giving the same plane the smaller is taken.
        Plain floats: numpy's per-call cost on 3-vectors exceeds the
        arithmetic. Returns False if no turn helps (parallel planes).
        """
        self._need_mirrors()
        a0, a1, a2 = self.Ul[j]
        b0, b1, b2 = self.Ul[k]
        c = a0 * b0 + a1 * b1 + a2 * b2
        s = math.sqrt(max(1.0 - c * c, 0.0))
        if s <= _PARALLEL:
            return False
        # axis along l; m_j = (u_k - c u_j)/s in pi_j and m_k = (u_j - c u_k)/s in pi_k, across l
        x0, x1, x2 = (a1 * b2 - a2 * b1) / s, (a2 * b0 - a0 * b2) / s, (a0 * b1 - a1 * b0) / s
        (q0, q1, q2), (r0, r1, r2) = self.Pl[j], self.Pl[k]
        pu = self.PUl
        s_j = (pu[k] - (b0 * q0 + b1 * q1 + b2 * q2)) / s  # l crosses the section at p_j + s_j m_j ...
        s_k = (pu[j] - (a0 * r0 + a1 * r1 + a2 * r2)) / s  # ... = p_k + s_k m_k
        if s_j == 0.0:
            return False
        limit = self.limit(k, j)
        f = (limit / abs(s_j) - 1.0) * s_j
        m0, m1, m2 = (a0 - c * b0) / s, (a1 - c * b1) / s, (a2 - c * b2) / s
        n0, n1, n2 = (b0 - c * a0) / s, (b1 - c * a1) / s, (b2 - c * a2) / s
        # d_o = p_ko - p_k = s_k m_k + f m_j: turn m_k's direction onto d_o's, about the axis.
        o0, o1, o2 = s_k * m0 + f * n0, s_k * m1 + f * n1, s_k * m2 + f * n2
        sin_part = x0 * (m1 * o2 - m2 * o1) + x1 * (m2 * o0 - m0 * o2) + x2 * (m0 * o1 - m1 * o0)
        angle = math.atan2(sin_part, m0 * o0 + m1 * o1 + m2 * o2)
        angle -= math.pi * round(angle / math.pi)
        if angle == 0.0 or not math.isfinite(angle):
            return False
        ca, sa = math.cos(angle), math.sin(angle)
        for i, X in enumerate((self.U, V, W)):
            y0, y1, y2 = self.Ul[k] if i == 0 else X[k].tolist()
            dot = (x0 * y0 + x1 * y1 + x2 * y2) * (1.0 - ca)
            turned = (y0 * ca + (x1 * y2 - x2 * y1) * sa + x0 * dot,
                      y1 * ca + (x2 * y0 - x0 * y2) * sa + x1 * dot,
                      y2 * ca + (x0 * y1 - x1 * y0) * sa + x2 * dot)
            X[k] = turned
            if i == 0:
                self.Ul[k] = turned
        self._update(k)
        return True

    def _update(self, k: int) -> None:
        """Refresh plane k's cached products after it turned (the ordered pass reads
        rows and columns from U, PU and CPU directly; C, H and T keep the values
        from before the pass)."""
        (p0, p1, p2), (u0, u1, u2) = self.Pl[k], self.Ul[k]
        self.PU[k] = self.PUl[k] = p0 * u0 + p1 * u1 + p2 * u2
        cpu = (p1 * u2 - p2 * u1, p2 * u0 - p0 * u2, p0 * u1 - p1 * u0)
        self.CPU[k] = cpu
        self.M3[k] = ((u0, u1, u2), (p0, p1, p2), cpu)


@functools.cache
def _compiled_pass():
    """The numba ordered pass, or None without numba (imported on first use)."""
    try:
        from ._self_intersection_jit import ordered_pass
    except ImportError:
        return None
    return ordered_pass


def turn_apart(frames: FrameField, rho, rest_pairs=None, compiled: bool | None = None):
    """Frames with later planes turned until they meet no earlier disc, and the pairs.

    Planes are visited in order along the curve; each is tested against
    every earlier plane, already turned ones included (thesis 5.5). A plane
    that meets an earlier disc is turned by equation 5.8 against the deepest
    one, and retested, at most ``_MAX_TURNS`` times. The conflict matrix is
    computed for all pairs once and then kept current: a turn refreshes
    only the turned plane's row and column, so planes that meet nothing
    cost nothing.

    The ordered pass runs compiled (:mod:`._self_intersection_jit`, numba)
    when numba is installed, else in numpy; ``compiled`` forces one (the
    numpy pass is the reference the tests compare the compiled one with).

    Returns
    -------
    frames : the turned FrameField (``frames`` itself if no pair met).
    pairs : the PlanePairs, with ``hit`` the conflicts before any turn,
        ``depth`` (when any met) how deep the pairs still meet after (inf: not),
        and ``turned`` the number of planes turned.
    """
    pairs = PlanePairs(frames.positions, frames.u, rho, rest_pairs)
    meet = pairs.all_conflicts()
    pairs.hit = meet
    pairs.turned = 0
    dirty = meet.any(axis=1)
    if not dirty.any():
        return frames, pairs
    depth = pairs.depths(meet)
    pairs.depth = depth
    V, W = frames.v.copy(), frames.w.copy()
    if compiled is None:
        compiled = _compiled_pass() is not None
    if compiled:
        pairs._need_cross()
        LX, LY, limit_j = pairs.pair_limits()
        pairs.turned = int(_compiled_pass()(pairs.P, pairs.U, V, W, pairs.PU, pairs.CPU, pairs.rho2, LX, LY,
                                            limit_j, depth, dirty, _MAX_TURNS, _PARALLEL))
        return FrameField(frames.t, frames.positions, pairs.U, V, W, frames.along), pairs
    for k in range(max(1, int(np.argmax(dirty))), len(dirty)):
        if not dirty[k]:
            continue
        moved = False
        for _ in range(_MAX_TURNS):
            j = int(np.argmin(depth[k, :k]))
            if not depth[k, j] < np.inf or not pairs.turn(k, j, V, W):
                break
            pairs.refresh(k, depth, dirty)
            moved = True
        pairs.turned += moved
    return FrameField(frames.t, frames.positions, pairs.U, V, W, frames.along), pairs


class SelfIntersection:
    """Turns (or refuses) frame planes whose circles of influence would meet."""

    name = "self-intersection"
    version = VERSION
    parameters = (Parameter("mode", str, "rotate", choices=MODES,
                            help="'rotate' turns frame planes apart, 'block' refuses the edit, "
                                 "'fold' keeps each joint's bones on their sides of its plane"),)

    def __init__(self):
        self._rest_cache: dict[int, tuple] = {}
        self.last_pairs: PlanePairs | None = None

    def warm_up(self) -> int:
        """Compile the numba pass now (or load it from the disk cache), so the first edit with the
        constraint on does not wait for it; the planes the test case turned (0 without numba)."""
        try:
            from ._self_intersection_jit import warm_up
        except ImportError:  # numba missing: the constraint runs its numpy pass
            return 0
        return warm_up()

    def validate(self, **params) -> dict:
        """The checked parameters: ``mode`` "rotate" (default) or "block"; raises CommandError."""
        return check_parameters(f"constraint {self.name!r}", self.parameters, params)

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
        """
        if mode == "fold":
            return frames
        rho = plane_radii(radii, frames)
        rest_pairs = self.rest_pairs(rest_frames, radii)
        if mode == "block":
            pairs = PlanePairs(frames.positions, frames.u, rho, rest_pairs)
            hit = pairs.all_conflicts()
            if hit.any():
                raise sdeform.ConstraintViolation(_reason(frames, rho, pairs, hit))
            return frames
        turned, self.last_pairs = turn_apart(frames, rho, rest_pairs)
        return turned

    def adjust_positions(self, positions, posed, mode: str = "rotate", **_):
        """In ``mode="fold"`` the positions with every joint's bones kept on their sides of the
        joint's plane (:func:`.joint_fold.separate_joints`); else ``positions`` itself."""
        if mode != "fold":
            return positions
        return separate_joints(positions, posed)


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
