"""``self-intersection`` in ``mode="fold"``: keep the two sides of every bent joint apart.

docs/constraints.md (``mode="fold"``). Turning frame planes (thesis 5.5, the
``rotate`` mode) cannot unfold a limb whose circles of influence are as large
as its bones: on the armadillo's lifted leg the calf folds into the back of
the thigh, far from any pair of crossing planes, and turning the shin's
planes to keep them apart tears the shin. This mode leaves the frames alone
and acts on the deformed positions instead, the standard fix for knee and
elbow collapse in skinning: at each interior control point (a joint) the
frame plane there, as posed, separates the curve into the bones before it
and the bones after it. A vertex of a slab after the joint is kept in front
of that plane, one before it behind (the curve's start and end sides, moved
rigidly, are left alone), by a soft
clamp of its signed distance ``s`` along the plane's normal:

    s -> c - e + e^2 / (e + c - s)   where s < c,  c = min(rest distance, e),

with ``e`` a small gap (``GAP`` times the circles of influence near the joint). The
clamp is the identity down to ``c``, C1 there, and tends to ``c - e`` (0 for a
vertex that was on its side at rest): monotone in ``s``, so the vertices it
moves keep their order along the normal and the layers of a folded skin
stay apart instead of landing on one plane. A vertex already on the wrong
side at rest may stay as far as it was, so a curve at rest moves nothing.
"""

from __future__ import annotations

import weakref

import numpy as np

#: The clamp's gap e, as a fraction of the largest circle of influence of the slabs within 2% of the
#: frames around the joint (0.0025 R at the armadillo's knee; 0.005 R there left 44 intersecting faces
#: against 28 at 0.002 R).
GAP = 0.02

_CACHE: dict[int, tuple] = {}
_XYZ = np.arange(3)


def joint_sides(posed):
    """``(lo, frames (J,), side (J, m), floor (J, m), gap (J,), scratch)`` of the J interior joints.

    Columns are the vertices ``lo .. lo + m - 1``, the index range of the curve's slab
    vertices, in vertex order (a slice of the positions, not a gather: gathering a large ROI
    in slab order costs more in cache misses than the arithmetic). ``side[i]`` is +1 for
    the slab vertices after joint i's plane (slabs j and later, j its frame), -1 before it,
    0 for the other vertices in the range (the curve's start and end sides, moved rigidly,
    stay so, and vertices it does not bind); ``floor`` is ``c = min(rest distance, gap)`` of
    the clamp (-inf where ``side`` is 0), the rest distance ``side * (x - p_j) . u_j`` on the
    positions the curve is bound to; ``scratch`` a (J, m) bool buffer of
    :func:`separate_joints`. Cached per binding.
    """
    b = posed.binding
    hit = _CACHE.get(id(b))
    key = posed.joint_frames.tobytes()
    if hit is not None and hit[0]() is b and hit[1] == key:
        return hit[2]
    K = b.n_frames
    s, e = int(b.bounds[1]), int(b.bounds[K])
    vertices = b.order[s:e]
    frames = np.asarray(posed.joint_frames, dtype=np.int64)[1:-1]
    if not len(vertices) or not len(frames):
        found = None
    else:
        lo, hi = int(vertices.min()), int(vertices.max()) + 1
        slab = np.full(hi - lo, -1, dtype=np.int64)
        slab[vertices - lo] = b.groups[s:e] - 1
        bound = slab >= 0
        x = posed.bound_positions[lo:hi]
        rest = posed.rest_frames
        # (J, m): one contiguous row per joint, so that the per-frame reductions run along rows
        side = np.where(slab[None, :] >= frames[:, None], 1.0, -1.0) * bound
        dist = side * (rest.u[frames] @ x.T
                       - np.einsum("ij,ij->i", rest.positions[frames], rest.u[frames])[:, None])
        # a slab may hold no vertex: the largest circle within ``reach`` frames of the joint
        reach = max(2, K // 50)
        gap = GAP * np.array([posed.radii[max(j - reach, 0):j + reach + 1].max(initial=0.0)
                              for j in frames.tolist()])
        floor = np.where(bound & (gap[:, None] > 0.0), np.minimum(dist, gap[:, None]), -np.inf)
        # per-frame scratch, reused (the update's other buffers are kept for the same reason)
        scratch = np.empty((len(frames), hi - lo), dtype=bool)
        found = (lo, frames, side, floor, gap, scratch)
    if len(_CACHE) > 32:
        _CACHE.clear()
    _CACHE[id(b)] = (weakref.ref(b), key, found)
    return found


def separate_joints(positions: np.ndarray, posed) -> np.ndarray:
    """(n, 3) ``positions`` with each joint's bones kept on their sides of its plane
    (a new array if any vertex moved, else ``positions`` itself).

    Every joint is tested on ``positions`` in one (J, 3) x (3, m) product; the few
    vertices that cross are clamped joint by joint, in order along the curve.
    """
    found = joint_sides(posed)
    if found is None:
        return positions
    lo, frames, side, floor, gap, low = found
    L, t = posed.world
    normals = posed.frames.u[frames] @ L.T  # (J, 3) the joints' posed planes in the world
    origins = posed.frames.positions[frames] @ L.T + t
    offset = np.einsum("ij,ij->i", origins, normals)
    dist = normals @ positions[lo:lo + low.shape[1]].T  # matmul's out= takes a slow path for this layout
    dist -= offset[:, None]
    dist *= side
    np.less(dist, floor, out=low)
    crossing = low.any(axis=1)
    if not crossing.any():
        return positions
    out = np.array(positions)
    for i in np.flatnonzero(crossing).tolist():
        rows = np.flatnonzero(low[i])
        idx = lo + rows
        n, g, sd, c = normals[i], gap[i], side[i, rows], floor[i, rows]
        now = np.take(out, idx, axis=0)
        d = sd * (now @ n - offset[i])  # after the clamps of earlier joints
        d = np.minimum(d, c)
        clamped = c - g + g * g / (g + c - d)
        now += ((clamped - d) * sd)[:, None] * n
        np.put(out.reshape(-1), (idx[:, None] * 3 + _XYZ).reshape(-1), now)  # a put: half the cost of out[idx] =
    return out
