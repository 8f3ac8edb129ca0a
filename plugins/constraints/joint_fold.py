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

with ``e`` a small gap (``GAP`` times the plane's circle of influence). The
clamp is the identity down to ``c``, C1 there, and tends to ``c - e`` (0 for a
vertex that was on its side at rest): monotone in ``s``, so the vertices it
moves keep their order along the normal and the layers of a folded skin
stay apart instead of landing on one plane. A vertex already on the wrong
side at rest may stay as far as it was, so a curve at rest moves nothing.
"""

from __future__ import annotations

import weakref

import numpy as np

#: The clamp's gap e, as a fraction of the joint plane's circle of influence (0.002 R at the
#: armadillo's knee; 0.005 R left 44 intersecting faces against 28).
GAP = 0.02

_CACHE: dict[int, tuple] = {}


def joint_sides(posed) -> list:
    """Per interior joint ``(frame j, vertices (m,), side (m,) +-1, rest distances (m,), gap)``.

    The vertices are the curve's slab vertices (the start and end sides move rigidly and
    stay so); ``side`` is +1 for those after plane j (slabs j and later), -1 before it; the rest distance is
    ``side * (x - p_j) . u_j`` on the positions the curve is bound to. Cached per binding.
    """
    b = posed.binding
    hit = _CACHE.get(id(b))
    if hit is not None and hit[0]() is b and hit[1] == posed.joint_frames.tobytes():
        return hit[2]
    K = b.n_frames
    s, e = int(b.bounds[1]), int(b.bounds[K])
    vertices = b.order[s:e]
    slab = b.groups[s:e] - 1
    x = posed.bound_positions[vertices]
    rest = posed.rest_frames
    out = []
    for j in np.asarray(posed.joint_frames)[1:-1].tolist():
        side = np.where(slab >= j, 1.0, -1.0)
        dist = side * ((x - rest.positions[j]) @ rest.u[j])
        out.append((j, vertices, side, dist, GAP * float(posed.radii[j])))
    if len(_CACHE) > 32:
        _CACHE.clear()
    _CACHE[id(b)] = (weakref.ref(b), posed.joint_frames.tobytes(), out)
    return out


def separate_joints(positions: np.ndarray, posed) -> np.ndarray:
    """(n, 3) ``positions`` with each joint's bones kept on their sides of its plane
    (a new array if any vertex moved, else ``positions`` itself)."""
    L, t = posed.world
    frames = posed.frames
    out = None
    for j, vertices, side, rest_dist, gap in joint_sides(posed):
        if gap <= 0.0:
            continue
        normal = L @ frames.u[j]
        origin = L @ frames.positions[j] + t
        src = positions if out is None else out
        dist = side * ((src[vertices] - origin) @ normal)
        floor = np.minimum(rest_dist, gap)
        low = dist < floor
        if not low.any():
            continue
        d, c = dist[low], floor[low]
        clamped = c - gap + gap * gap / (gap + c - d)
        if out is None:
            out = np.array(positions)
        idx = vertices[low]
        out[idx] += ((clamped - d) * side[low])[:, None] * normal
    return positions if out is None else out
