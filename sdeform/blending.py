"""How linked curves share the mesh: carried children and blended ends (docs/math.md, Composition and skeletons; docs/skeletons.md).

For every curve this works out, from the links and the ROI ownership:

* which vertices its frame at a control point *carries* rigidly: those of
  the child curves attached there and of their descendants;
* the weight of its rigid end motion on each vertex of its start and end
  sides: 1 for an unlinked end, and for an end where the curve is the
  parent (its own frames carry the joint); for the end by which a child
  hangs from its parent, the blend scheme's weight on the part of that side
  the joint reaches without crossing an unrelated curve's ROI, within the
  joint zone (:class:`JointZone`: one cross-section radius of the child
  deep on either side of the plane where its ROI meets that side), faded
  smoothly to zero at the zone's rim and near unrelated ROIs, and
  normalised where several curves' blend weights sum above 1 (so other
  limbs stay put). The child's own ROI within the zone takes the rest of
  the same transition, with the side's fades continued over the border
  (:class:`OwnBlend`), so the skin passes from the parent's motion to the
  child's over two radii without a step at the seam. A child's displacement is turned
  into its parent's frame (see the deformer), so this weight blends the
  child's end frame against what its parent does there, never against rest.

All of it depends only on rest data and links, so it is computed when links
change, never per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PluginError
from .mesh import Mesh
from .protocols import END, ROI, START, BlendContext
from .regions import grow_region
from .skeleton import attachments, linked_ends


@dataclass(eq=False)
class CurveBlend:
    """Per-curve result: carried vertex sets by frame index, and vertex weights.

    ``seam`` holds the carried vertices near a child's joint, with the
    share ``1 - s`` of the parent's own slab deformation they take (the rest,
    ``s``, is the carrying frame's rigid motion, folded into ``weights``), so
    the child leaves the parent's surface without a crease.
    """

    carried: tuple  # ((frame_index, (c,) int64 vertices), ...)
    weights: np.ndarray | None  # (n,) float32 or None for all ones
    seam: np.ndarray | None = None  # (m,) int64 vertices
    seam_share: np.ndarray | None = None  # (m,) float32 in (0, 1]


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def joint_share(child, child_end: str, vertices: np.ndarray, zone: "JointZone | None" = None) -> np.ndarray:
    """(m,) s in [0, 1]: 0 at the child's plane at the joint, 1 one bone segment along it
    (1 everywhere for a child hanging by a middle point: no end leaves the parent there).

    The plane is the zone's (the border of the child's ROI) when ``zone`` is given, else the
    one through the end control point normal to the first bone.
    """
    if child_end not in ("start", "end"):
        return np.ones(len(vertices))
    cps = child.rest_control_points
    p, q = (cps[0], cps[1]) if child_end == "start" else (cps[-1], cps[-2])
    axis = q - p
    length = np.linalg.norm(axis)
    if length == 0:
        return np.ones(len(vertices))
    if zone is not None:
        return smoothstep(zone.depth(vertices) / length)
    return smoothstep(((vertices - p) @ axis) / (length * length))


#: How deep, in the child's tube radii, the joint zone reaches on each side of the plane.
JOINT_WIDTH = 1.0


@dataclass(frozen=True)
class JointZone:
    """Where a child blends with its parent: around the border of its ROI at the joint, one tube radius deep each way.

    ``point`` is the child's end control point at rest, ``axis`` the unit
    direction of its first bone (into the child), ``radius`` the child's
    typical cross-section radius there (the median distance of its ROI
    vertices from that bone's axis, over the half of the bone next to the
    end) and ``outer`` its largest (95th percentile). ``origin`` and
    ``normal`` (unit, into the child) are the plane of the ROI's border on
    that side, fitted to the border's vertices: the stroke's cutting plane,
    which a zigzagging stroke start can turn far from the first bone. The
    transition is measured across that plane, so it is 1/2 exactly where
    the child's ROI meets its side.
    """

    point: np.ndarray
    axis: np.ndarray
    radius: float
    outer: float
    origin: np.ndarray
    normal: np.ndarray

    def depth(self, vertices: np.ndarray) -> np.ndarray:
        """(m,) signed distance past the ROI's border plane, positive into the child."""
        return (vertices - self.origin) @ self.normal

    def transition(self, vertices: np.ndarray) -> np.ndarray:
        """(m,) the child's share: 0 one radius into the parent, 1/2 on the plane, 1 one radius into the child."""
        half = JOINT_WIDTH * self.radius
        return smoothstep((self.depth(vertices) + half) / (2.0 * half))

    def inside(self, vertices: np.ndarray) -> np.ndarray:
        """(m,) 0 on the border plane, rising to 1 one radius into the child (0 behind the plane)."""
        return smoothstep(self.depth(vertices) / (JOINT_WIDTH * self.radius))

    def reach(self, vertices: np.ndarray) -> np.ndarray:
        """(m,) 1 within the child's outer radius of its axis, fading to 0 one radius further out."""
        rel = vertices - self.point
        radial = np.linalg.norm(rel - np.outer(rel @ self.axis, self.axis), axis=1)
        return smoothstep(1.0 - (radial - self.outer) / (JOINT_WIDTH * self.radius))


def border_plane(mesh: Mesh, curve, end: str, axis: np.ndarray, radius: float):
    """(origin, unit normal into the ROI) of the plane through the border of the curve's ROI with
    its ``end`` side, or None when that border is missing or not close to a plane."""
    roi = curve.region == ROI
    side = curve.region == (START if end == "start" else END)
    touches = np.asarray(mesh.vertex_adjacency @ side.astype(np.int8)).ravel() > 0
    border = mesh.vertices[roi & touches]
    if len(border) < 3:
        return None
    origin = border.mean(axis=0)
    _, spread, basis = np.linalg.svd(border - origin, full_matrices=False)
    normal = basis[-1]
    # a cutting plane cuts the ROI in a flat ring: thin across, at least a radius wide along it
    if not (spread[-1] < 0.25 * spread[1]) or abs(normal @ axis) < 0.2:
        return None
    return origin, (normal if normal @ axis > 0 else -normal)


def joint_zone(mesh: Mesh, curve, end: str) -> JointZone | None:
    """The zone where ``curve``, hanging by ``end`` from its parent, blends with it; None if degenerate."""
    cps = curve.rest_control_points
    p, q = (cps[0], cps[1]) if end == "start" else (cps[-1], cps[-2])
    axis = q - p
    length = float(np.linalg.norm(axis))
    roi = mesh.vertices[curve.region == ROI] - p
    if length == 0 or len(roi) == 0:
        return None
    axis = axis / length
    along = roi @ axis
    near = (along >= 0) & (along <= 0.5 * length)
    if not near.any():
        near = np.ones(len(roi), dtype=bool)
    radial = np.linalg.norm(roi[near] - along[near, None] * axis, axis=1)
    radius = float(np.median(radial))
    if not radius > 0:
        return None
    plane = border_plane(mesh, curve, end, axis, radius)
    origin, normal = plane if plane is not None else (p, axis)
    return JointZone(p, axis, radius, float(np.percentile(radial, 95)), origin, normal)


def frame_index(curve, control_index: int) -> int:
    """The frame nearest a control point's parameter."""
    t = control_index / (curve.n_points - 1)
    return int(round(t * (curve.n_frames - 1)))


#: Width, in bounding radii, over which blend weights fade out before an
#: unrelated curve's ROI, so its border shows no step.
CLEARANCE = 0.1


def clearance(mesh: Mesh, blocked: np.ndarray, where: np.ndarray) -> np.ndarray:
    """(n,) factor in [0, 1]: 0 on ``blocked`` vertices, rising smoothly to 1 at
    ``CLEARANCE * R`` from the nearest one (only computed ``where`` needed)."""
    out = np.ones(mesh.n_vertices)
    if not blocked.any() or not where.any():
        return out
    from scipy.spatial import cKDTree

    reach = CLEARANCE * mesh.radius
    queries = mesh.vertices[where]
    # Only blocked vertices within ``reach`` of the queries' bounding box can be within reach of a
    # query, and farther ones give ``reach`` anyway: the same distances from a much smaller tree.
    margin = 1.001 * reach  # wider than reach: rounding of the box cannot drop a vertex within reach
    lo, hi = queries.min(axis=0) - margin, queries.max(axis=0) + margin
    near = mesh.vertices[blocked]
    near = near[((near >= lo) & (near <= hi)).all(axis=1)]
    if not len(near):
        return out
    # The upper bound lets the tree stop early: most vertices are far from any blocked one.
    d, _ = cKDTree(near).query(queries, distance_upper_bound=reach)
    out[where] = smoothstep(np.minimum(d, reach) / reach)
    return out


def compute_blends(mesh: Mesh, curves: dict, links, owner: np.ndarray, scheme_lookup,
                   cache: dict | None = None, geometry=None) -> dict[int, CurveBlend]:
    """CurveBlend for every curve id (curves without links get no carried set, weights None).

    ``cache`` (kept by the caller) holds each linked end's weights by what
    they depend on, so linking one more limb does not recompute the others.
    ``geometry(curve)`` is the mesh as the curve was bound (the rest mesh, or
    the pose a curve made on a posed figure was bound on): zones, distances and
    schemes of a curve's ends are measured there, where its rest control points are.
    """
    cache = {} if cache is None else cache
    geometry = geometry or (lambda curve: mesh)
    n = mesh.n_vertices
    atts = attachments(curves, links)
    ends = linked_ends(curves, links)
    children: dict[int, list] = {}
    for a in atts:
        children.setdefault(a.parent, []).append(a)

    def subtree(cid: int, seen: set) -> np.ndarray:
        """(n,) bool: vertices owned by cid and its descendants, and their free far sides."""
        mask = owner == cid
        c = curves[cid]
        parent_ends = [a.child_end for a in atts if a.child == cid]
        for end in ("start", "end"):
            if end not in parent_ends:  # the side away from the parent
                mask |= (c.region == (START if end == "start" else END)) & (owner == -1)
        for a in children.get(cid, []):
            if a.child not in seen:
                seen.add(a.child)
                mask |= subtree(a.child, seen)
        return mask

    result: dict[int, CurveBlend] = {}
    carried_mask: dict[int, np.ndarray] = {}
    shares: dict[int, np.ndarray] = {}
    hanging = {(a.child, a.child_end) for a in atts}
    zones = {}
    for cid, end in hanging:
        if end in ("start", "end"):
            c = curves[cid]
            hit = cache.get(("zone", cid, end))  # rest data only: kept while the curve's region and points are
            if hit is None or hit[0] is not c.region or hit[1] is not c.rest_control_points:
                hit = (c.region, c.rest_control_points, joint_zone(geometry(c), c, end))
                cache[("zone", cid, end)] = hit
            zones[(cid, end)] = hit[2]
    for cid, c in curves.items():
        carried = []
        union = np.zeros(n, dtype=bool)
        share = np.ones(n)
        for a in children.get(cid, []):
            m = subtree(a.child, {cid, a.child}) & ~union & (owner != cid)
            if m.any():
                carried.append((frame_index(c, a.parent_index), np.flatnonzero(m)))
                union |= m
                near = m & (owner == a.child)
                share[near] = joint_share(curves[a.child], a.child_end, geometry(curves[a.child]).vertices[near],
                                          zones.get((a.child, a.child_end)))
        carried_mask[cid] = union
        shares[cid] = share
        seam = np.flatnonzero(union & (share < 1.0))
        result[cid] = CurveBlend(tuple(carried), None, seam if seam.size else None,
                                 (1.0 - share[seam]).astype(np.float32) if seam.size else None)

    # Blend factors of linked ends (scheme x reach x clearance, before the zone's transition),
    # then normalisation across curves.
    raw: dict[tuple[int, str], np.ndarray] = {}
    own_parts: dict[tuple[int, str], tuple] = {}  # (the scheme's weights, OwnBlend or None)
    owner_bytes = None
    for (cid, end), others in ends.items():
        if (cid, end) not in hanging:
            continue  # the parent's end at a joint, or a link that closes a cycle: its frames carry its side
        c = curves[cid]
        related = {cid} | {o[0] for o in others}
        if owner_bytes is None:
            owner_bytes = hash(owner.tobytes())
        key = (cid, end, tuple(others), c.blend, id(c.region), id(c.rest_control_points), owner_bytes,
               tuple(sorted(related)), hash(carried_mask[cid].tobytes()))
        hit = cache.get(key)
        if hit is not None and hit[0] is c.region and hit[1] is c.rest_control_points:
            raw[(cid, end)], own_parts[(cid, end)] = hit[2], hit[3]
            continue
        side = c.region == (START if end == "start" else END)
        blocked = (owner >= 0) & ~np.isin(owner, list(related))
        roi = c.region == ROI
        adj = mesh.vertex_adjacency
        seeds = side & (np.asarray(adj @ roi.astype(np.int8)).ravel() > 0)
        # Only what the joint reaches over the surface without crossing an
        # unrelated curve's ROI: a foot beyond a leg's ROI is the leg's business.
        allowed = grow_region(mesh, side & ~blocked & ~carried_mask[cid], np.flatnonzero(seeds))
        index = 0 if end == "start" else c.n_points - 1
        shape = geometry(c)
        linked_points = np.array([curves[o[0]].rest_control_points[o[1]] for o in others if o[0] in curves])
        name, params = c.blend
        scheme = scheme_lookup(name)
        context = BlendContext(shape, c, end, c.rest_control_points[index], linked_points, allowed, seeds, blocked)
        w = np.asarray(scheme.precompute(context, **dict(params)), dtype=np.float64)
        if w.shape != (n,) or not np.isfinite(w).all():
            raise PluginError(f"blend scheme {name!r} returned weights of shape {w.shape} or non-finite values")
        w = np.where(allowed, np.clip(w, 0.0, 1.0), 0.0)
        zone = zones.get((cid, end))
        scheme_w = w.copy() if zone is not None else np.zeros(n)
        own = np.zeros(n, dtype=bool)
        if zone is None:
            w[:] = 0.0
        else:
            near = np.flatnonzero(w > 0)
            w[near] *= zone.reach(shape.vertices[near])
            mine = np.flatnonzero(roi & (owner == cid))
            own[mine[zone.inside(shape.vertices[mine]) < 1.0]] = True  # its ROI continues the fades
        clear = clearance(shape, blocked, (w > 1e-6) | own)  # one query for the side and the ROI
        raw[(cid, end)] = w * clear
        own_parts[(cid, end)] = (scheme_w, None if zone is None else
                              OwnBlend.near_border(shape, zone, np.flatnonzero(own), np.flatnonzero(seeds), clear))
        cache[key] = (c.region, c.rest_control_points, raw[(cid, end)], own_parts[(cid, end)])
    total = np.zeros(n)
    transitions: dict[tuple[int, str], np.ndarray] = {}
    for (cid, end), f in raw.items():
        t = np.zeros(n)
        zone = zones.get((cid, end))
        if zone is not None:
            near = np.flatnonzero(f > 0)
            t[near] = zone.transition(geometry(curves[cid]).vertices[near])
        transitions[(cid, end)] = t
        total += f * t
    scale = 1.0 / np.maximum(total, 1.0)
    for cid, c in curves.items():
        s_end = raw.get((cid, "start"))
        e_end = raw.get((cid, "end"))
        if s_end is None and e_end is None and not carried_mask[cid].any():
            continue
        weights = np.ones(n)
        for end, f_end in (("start", s_end), ("end", e_end)):
            own = own_parts[(cid, end)][1] if f_end is not None else None
            if own is not None:
                # its own part near the joint shares the parent's motion too, continuing the side's fades
                scheme_w = own_parts[(cid, end)][0]
                weights[own.vertices] = np.minimum(weights[own.vertices], own.weights(scheme_w * scale))
        for end, f_end in (("start", s_end), ("end", e_end)):
            if f_end is not None:
                side = c.region == (START if end == "start" else END)
                weights[side] = (f_end * transitions[(cid, end)] * scale)[side]
        weights[carried_mask[cid]] = shares[cid][carried_mask[cid]]
        result[cid].weights = weights.astype(np.float32)
    return result


@dataclass(frozen=True)
class OwnBlend:
    """How a child's own ROI near the joint takes its share (the part of it that does not depend on
    the normalisation across curves, so it is computed once per link).

    ``vertices`` (m,) are the child's own ROI vertices short of one radius past the border plane;
    ``transition`` and ``inside`` the zone's functions there; ``fades`` the zone's reach times the
    clearance before unrelated ROIs at those vertices; ``nearest`` (m, k) border vertices of the
    side and ``closeness`` (m, k) their inverse-distance weights.
    """

    vertices: np.ndarray
    transition: np.ndarray
    inside: np.ndarray
    fades: np.ndarray
    nearest: np.ndarray
    closeness: np.ndarray

    @staticmethod
    def near_border(mesh: Mesh, zone: JointZone, vertices: np.ndarray, border: np.ndarray,
                    clear: np.ndarray, k: int = 8) -> "OwnBlend | None":
        """The OwnBlend of ROI ``vertices`` (indices) against the side's ``border`` vertices (indices);
        ``clear`` (n,) the clearance factor of :func:`clearance`. None if either is empty."""
        if not len(vertices) or not len(border):
            return None
        from scipy.spatial import cKDTree

        V = mesh.vertices[vertices]
        k = min(k, len(border))
        d, nearest = cKDTree(mesh.vertices[border]).query(V, k=k)
        d, nearest = d.reshape(len(V), k), nearest.reshape(len(V), k)
        closeness = 1.0 / np.maximum(d, 1e-12 * mesh.radius)
        closeness /= closeness.sum(axis=1, keepdims=True)
        return OwnBlend(vertices, zone.transition(V), zone.inside(V), zone.reach(V) * clear[vertices],
                        border[nearest], closeness)

    def weights(self, scheme: np.ndarray) -> np.ndarray:
        """(m,) the vertices' weights given the side's (n,) scheme weights, normalised across curves.

        The transition times (f + (1 - f) s): f the side's blend factor continued over the border
        (the reach and clearance at the vertex itself, both smooth functions of position, times an
        inverse-distance mean of the scheme's weight on the eight nearest border vertices, so it has
        no steps between neighbours), s rising from 0 on the border plane to 1 one radius in. An edge
        across the border then has nearly the same weight at both ends: the side's fades no longer
        stop at the ROI and tear it.
        """
        f = (scheme[self.nearest] * self.closeness).sum(axis=1) * self.fades
        return self.transition * (f + (1.0 - f) * self.inside)
