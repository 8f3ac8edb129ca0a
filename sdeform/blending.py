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

All of it depends only on rest data, links and ownership, so it is computed when
those change, never per frame.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .compiled import setup_kernel
from .errors import PluginError
from .mesh import Mesh, unique_ints
from .protocols import END, ROI, START, BlendContext
from .regions import grow_region, touching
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
    touches = touching(mesh, side)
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


def clearance(mesh: Mesh, blocked: np.ndarray, where: np.ndarray, in_box: np.ndarray | None = None) -> np.ndarray:
    """(n,) factor in [0, 1]: 0 on ``blocked`` vertices, rising smoothly to 1 at
    ``CLEARANCE * R`` from the nearest one (only computed ``where`` needed). ``in_box``: the (n,)
    mask of the vertices inside ``_box_of(mesh.vertices[where], CLEARANCE * mesh.radius)``, if the
    caller has it."""
    out = np.ones(mesh.n_vertices)
    if not blocked.any() or not where.any():
        return out
    reach = CLEARANCE * mesh.radius
    queries = mesh.vertices[where]
    # Only blocked vertices within ``reach`` of the queries' bounding box can be within reach of a
    # query, and farther ones give ``reach`` anyway: the same distances from a much smaller tree.
    lo, hi = _box_of(queries, reach)
    if in_box is None:
        in_box = _in_box(mesh.vertices, lo, hi)
    near = mesh.vertices[in_box & blocked]
    if not len(near):
        return out
    # Most queries are farther than reach from every blocked vertex: a grid of cells one reach wide
    # finds those that may not be (a blocked vertex in one of the 27 cells around theirs), and only
    # they go through the tree, which holds only the blocked vertices within reach of their box
    # (the same distances again). The upper bound lets the tree stop early.
    close = np.flatnonzero(where)[_near_cells(queries, near, lo, 1.001 * reach)]
    if close.size:
        points = mesh.vertices[close]
        near = near[_in_box(near, *_box_of(points, reach))]
        if not len(near):
            return out
        out[close] = smoothstep(np.minimum(nearest_distances(points, near, reach, mesh.n_vertices), reach) / reach)
    return out


def nearest_distances(points: np.ndarray, near: np.ndarray, reach: float, size: int | None = None,
                      compiled: bool | None = None) -> np.ndarray:
    """(p,) the distance from each of ``points`` (p, 3) to the nearest of ``near`` (b, 3) where it is
    below ``reach`` (at least ``reach`` elsewhere, inf if none is within it): a compiled search of the
    cubes one ``reach`` wide around each point, or scipy's KD-tree, the same bits (a distance is
    sqrt((d0 * d0 + d1 * d1) + d2 * d2) in both, and the smallest is the smallest). ``size``: the
    mesh's vertices (compiled from ``COMPILED_FROM``); ``compiled`` forces one or the other."""
    # cubes half a reach wide, two a side around a point's own: all within 1.001 reach are among them
    cell = 0.5005 * reach
    lo = np.minimum(np.minimum.reduce(points, axis=0), np.minimum.reduce(near, axis=0))
    hi = np.maximum(np.maximum.reduce(points, axis=0), np.maximum.reduce(near, axis=0))
    dims = (np.floor((hi - lo) / cell).astype(np.int64) + 1) if reach > 0 else None
    kernel = setup_kernel("nearest_distances", size, compiled)
    if kernel is not None and dims is not None and np.prod(dims.astype(np.float64)) <= _MAX_CELLS:
        return kernel(np.ascontiguousarray(points), np.ascontiguousarray(near), lo, cell, dims, 2)
    from scipy.spatial import cKDTree

    return cKDTree(near).query(points, distance_upper_bound=reach)[0]


#: The most cubes :func:`nearest_distances`' compiled search lays out (else the KD-tree).
_MAX_CELLS = 1 << 22


def _near_cells(queries: np.ndarray, points: np.ndarray, lo: np.ndarray, cell: float) -> np.ndarray:
    """(q,) bool: the queries with one of ``points`` in their own or a neighbouring cube of side
    ``cell`` (a grid from ``lo``; every point within ``cell`` of a query is among them)."""
    qi = np.floor((queries - lo) / cell).astype(np.int64) + 1  # + 1: the neighbours stay >= 0
    pi = np.floor((points - lo) / cell).astype(np.int64) + 1
    dims = np.maximum(qi.max(axis=0), pi.max(axis=0)) + 2

    def key(i):
        return (i[:, 0] * dims[1] + i[:, 1]) * dims[2] + i[:, 2]

    # the key is linear in the cell, so a neighbour's key is the cell's plus the offset's
    occupied = unique_ints(key(pi))
    offsets = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), axis=-1).reshape(-1, 3)
    reached = unique_ints((occupied[:, None] + key(offsets)[None, :]).ravel())
    wanted = key(qi)
    found = np.minimum(np.searchsorted(reached, wanted), reached.size - 1)
    return reached[found] == wanted


def compute_blends(mesh: Mesh, curves: dict, links, owner: np.ndarray, scheme_lookup,
                   cache: dict | None = None, geometry=None) -> dict[int, CurveBlend]:
    """CurveBlend for every curve id (curves without links get no carried set, weights None).

    ``cache`` (kept by the caller) holds each linked end's factors by what they depend on (its
    curve, its links and the owners of the vertices it can reach: :class:`EndFactors`), so a new
    curve or a link elsewhere recomputes only the ends whose neighbourhood it changes, and each
    curve's previous CurveBlend while its values stay the same.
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

    def subtree(top: int, seen: set) -> np.ndarray:
        """(n,) bool: vertices owned by ``top`` and its descendants, and their free far sides.

        (A walk with a list, not a recursive closure: that would be a reference cycle, keeping
        the arrays it reaches until Python's cycle collector runs.)"""
        mask = np.zeros(n, dtype=bool)
        todo = [top]
        while todo:
            cid = todo.pop()
            mask |= owner == cid
            c = curves[cid]
            parent_ends = [a.child_end for a in atts if a.child == cid]
            for end in ("start", "end"):
                if end not in parent_ends:  # the side away from the parent
                    mask |= (c.region == (START if end == "start" else END)) & (owner == -1)
            for a in children.get(cid, []):
                if a.child not in seen:
                    seen.add(a.child)
                    todo.append(a.child)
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
    def child_share(a) -> np.ndarray:
        """(n,) the joint share of each ROI vertex of the child of attachment ``a`` (1 elsewhere):
        rest data only, kept while the child's region, points, zone and bound mesh are."""
        child, zone, shape = curves[a.child], zones.get((a.child, a.child_end)), geometry(curves[a.child])
        key = ("share", a.child, a.child_end)
        hit = cache.get(key)
        if hit is None or hit[0] is not child.region or hit[1] is not child.rest_control_points \
                or hit[2] is not zone or hit[3] is not shape:
            roi = np.flatnonzero(child.region == ROI)
            full = np.ones(n)
            full[roi] = joint_share(child, a.child_end, np.take(shape.vertices, roi, axis=0), zone)
            full.flags.writeable = False
            hit = cache[key] = (child.region, child.rest_control_points, zone, shape, full)
        return hit[4]

    nothing = np.zeros(n, dtype=bool)
    nothing.flags.writeable = False
    for cid, c in curves.items():
        if not children.get(cid):
            carried_mask[cid] = nothing  # a leaf carries nothing: no seam, no shares
            result[cid] = CurveBlend((), None)
            continue
        carried = []
        union = np.zeros(n, dtype=bool)
        share = np.ones(n)
        for a in children.get(cid, []):
            m = subtree(a.child, {cid, a.child}) & ~union & (owner != cid)
            if m.any():
                carried.append((frame_index(c, a.parent_index), np.flatnonzero(m)))
                union |= m
                near = m & (owner == a.child)
                share[near] = child_share(a)[near]
        carried_mask[cid] = union
        shares[cid] = share
        seam = np.flatnonzero(union & (share < 1.0))
        result[cid] = CurveBlend(tuple(carried), None, seam if seam.size else None,
                                 (1.0 - share[seam]).astype(np.float32) if seam.size else None)

    # Each linked end's share of the side (scheme x reach x clearance x the zone's transition, kept
    # per end on what it depends on), then normalisation across curves.
    factors = {(cid, end): end_factors(mesh, geometry(curves[cid]), curves, cid, end, others, owner,
                                       carried_mask[cid], zones.get((cid, end)), scheme_lookup, cache)
               for (cid, end), others in ends.items() if (cid, end) in hanging}
    # (the parent's end at a joint, or a link that closes a cycle, has none: its frames carry its side)
    total = np.zeros(n)
    for f in factors.values():
        total[f.vertices] += f.blend
    scale = 1.0 / np.maximum(total, 1.0)
    for cid, c in curves.items():
        mine = [(end, factors[(cid, end)]) for end in ("start", "end") if (cid, end) in factors]
        carries = cid in shares and result[cid].carried
        if not mine and not carries:
            continue
        # float32 from the start: each value is a float64 one rounded once, as a cast at the end would
        # (rounding is monotonic, so the smaller of two rounded values is the rounded smaller)
        weights = np.ones(n, dtype=np.float32)
        for _, f in mine:
            if f.own is not None:
                # its own part near the joint shares the parent's motion too, continuing the side's fades
                own = f.own
                weights[own.vertices] = np.minimum(weights[own.vertices], own.weights(scale))
        for end, f in mine:
            weights[c.region == (START if end == "start" else END)] = 0.0
            weights[f.vertices] = f.blend * scale[f.vertices]
        if carries:
            held = np.flatnonzero(carried_mask[cid])
            weights[held] = shares[cid][held]
        result[cid].weights = weights
    _forget(cache, curves)
    return _reuse(result, cache)


#: Link configurations (keys) an end keeps factors for besides the current one.
_KEPT_KEYS = 3


def _forget(cache: dict, curves: dict) -> None:
    """Drop end factors of curves that are gone or changed, and all but the last few keys of each end;
    and the joint shares of curves that are gone or changed."""
    for key in [k for k in cache if k[0] == "share"]:
        c = curves.get(key[1])
        if c is None or cache[key][0] is not c.region:
            del cache[key]
    seen: dict[tuple, int] = {}
    for key in reversed([k for k in cache if k[0] == "end"]):
        entries = cache[key]
        c = curves.get(key[1])
        end = key[1:3]
        seen[end] = seen.get(end, 0) + 1
        if c is None or not entries or entries[0].region is not c.region or seen[end] > 1 + _KEPT_KEYS:
            del cache[key]


def _reuse(result: dict, cache: dict) -> dict:
    """``result`` with each curve's previous CurveBlend (or weight array) kept where its values did not
    change: the deformer keys its bindings, supports and seams on these objects' identity."""
    previous = cache.get("blends", {})
    for cid, new in result.items():
        old = previous.get(cid)
        if old is None:
            continue
        same_weights = (old.weights is None and new.weights is None) or (
            old.weights is not None and new.weights is not None and np.array_equal(old.weights, new.weights))
        if same_weights:
            new.weights = old.weights
        if same_weights and _same_arrays(old.seam, new.seam) and _same_arrays(old.seam_share, new.seam_share) \
                and len(old.carried) == len(new.carried) \
                and all(k == k2 and np.array_equal(a, b) for (k, a), (k2, b) in zip(old.carried, new.carried)):
            result[cid] = old
    cache["blends"] = dict(result)
    return result


def _same_arrays(a, b) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


@dataclass(eq=False)
class EndFactors:
    """A linked end's blend on its side before the normalisation across curves, and what it depends on.

    ``vertices`` (m,) int64 and ``blend`` (m,) float64: where the end's factor (the scheme's weight x
    the zone's reach x the clearance before unrelated ROIs) times the zone's transition is not zero,
    and that product. ``own``: the child's own ROI near the border (:class:`OwnBlend`), or None.

    Besides the curve and its links they depend on the owners of a few vertices only. ``watch``
    (w,): the side's part the joint reaches and its neighbours (the reach stops at unrelated ROIs
    and at what the curve carries), and the curve's ROI short of one radius past the border (which
    of it the curve still owns); ``codes`` (w,) uint8 records them: 1 if owned by an unrelated
    curve, 2 if carried by the curve's frames, 4 if owned by the curve itself. ``box`` (b,): the
    other vertices within the clearance's box, where only being owned by an unrelated curve counts
    (``blocked``, (b,) bool), and only within the clearance of a vertex that took it (``queries``,
    (q, 3) those vertices, or None; their KD-tree is built the first time it is needed).

    Where only that last part changed, only the clearance is computed again (:meth:`refreshed`),
    from what the rest left: ``support`` (s,) the vertices where the factor before the clearance
    and the transition are not zero, ``factor`` and ``across`` (s,) those two there, ``where`` the
    vertices the clearance is computed at and ``in_box`` (n,) bool the box around them.
    """

    region: np.ndarray  # the curve's region and rest control points they were made for (identity)
    points: np.ndarray
    vertices: np.ndarray
    blend: np.ndarray
    own: "OwnBlend | None"
    watch: np.ndarray
    codes: np.ndarray
    box: np.ndarray
    blocked: np.ndarray
    queries: np.ndarray | None
    support: np.ndarray
    factor: np.ndarray
    across: np.ndarray
    where: np.ndarray
    in_box: np.ndarray | None
    tree: object = None

    def status(self, shape: Mesh, owner: np.ndarray, carried: np.ndarray, cid: int, related) -> str:
        """``HOLDS`` if these factors are those of the same curve and links under ``owner`` and
        ``carried`` (``shape``: the mesh as the curve was bound), ``CLEARANCE_ONLY`` if only their
        clearance changed (:meth:`refreshed` gives them), ``STALE`` otherwise."""
        if not _codes_match(owner, carried, self.watch, cid, related, self.codes):
            return STALE
        o = owner[self.box]
        changed = self.box[_blocking(o, related) != self.blocked]
        if not changed.size:
            return HOLDS
        if self.queries is None:
            return STALE
        if self.tree is None:
            from scipy.spatial import cKDTree

            self.tree = cKDTree(self.queries)
        # a vertex that starts or stops blocking farther than the clearance from every vertex
        # that took it changes no distance the clearance uses (the margin errs on the safe side)
        d, _ = self.tree.query(shape.vertices[changed], distance_upper_bound=1.001 * CLEARANCE * shape.radius)
        return HOLDS if np.isinf(d).all() else CLEARANCE_ONLY

    def refreshed(self, shape: Mesh, owner: np.ndarray, related) -> "EndFactors":
        """These factors with the clearance computed again under ``owner``: what :func:`end_factors`
        computes from scratch when only vertices of the box start or stop blocking (the watched
        owners decide everything else: the reach, the scheme's weights, the zone's factors, the
        own part; and so the queries and their box), the same bits."""
        blocked = _blocking(owner, related)
        where = np.zeros(shape.n_vertices, dtype=bool)
        where[self.where] = True
        clear = clearance(shape, blocked, where, self.in_box)
        vertices, blend = _blend_of(self.support, self.factor, self.across, clear)
        own = None if self.own is None else self.own.with_clearance(clear)
        return EndFactors(self.region, self.points, vertices, blend, own, self.watch, self.codes, self.box,
                          blocked[self.box], self.queries, self.support, self.factor, self.across, self.where,
                          self.in_box, self.tree)


#: :meth:`EndFactors.status`: the factors hold, need their clearance again, or everything.
HOLDS, CLEARANCE_ONLY, STALE = "holds", "clearance only", "stale"


def _blend_of(support: np.ndarray, factor: np.ndarray, across: np.ndarray, clear: np.ndarray) -> tuple:
    """(vertices, blend): where ``factor * clear * across`` is not zero on ``support``, and its value
    (elsewhere the factor or the transition is zero, and so is the product)."""
    blend = factor * clear[support] * across
    took = blend != 0
    return support[took], blend[took]


def _codes_match(owner: np.ndarray, carried: np.ndarray, watch: np.ndarray, cid: int, related,
                 codes: np.ndarray) -> bool:
    """``_owner_codes(owner, carried, watch, cid, related) == codes`` everywhere (compiled: one pass
    that stops at the first difference, no temporaries)."""
    kernel = setup_kernel("codes_match", owner.shape[0])
    if kernel is None:
        return np.array_equal(_owner_codes(owner, carried, watch, cid, related), codes)
    return kernel(owner, carried, watch, cid, np.asarray(related, dtype=np.int64), codes)


#: Owner states an end keeps per key (the current and the one before: undo and redo find theirs).
_KEPT_STATES = 2


def _blocking(owners: np.ndarray, related) -> np.ndarray:
    """(m,) bool: ``owners`` (curve ids, -1 for none) that are curves not in ``related``."""
    top = max(int(owners.max(initial=-1)), max(related)) + 2
    table = np.ones(top, dtype=bool)  # by id + 1: one gather instead of a comparison per related id
    table[0] = False
    table[np.asarray(related) + 1] = False
    return table[owners + 1]


def _owner_codes(owner: np.ndarray, carried: np.ndarray, watch: np.ndarray, cid: int, related) -> np.ndarray:
    """(w,) uint8 of :class:`EndFactors`: 1 blocked (owned by a curve not in ``related``), 2 carried,
    4 owned by ``cid``, at the vertices ``watch``."""
    o = owner[watch]
    codes = _blocking(o, related).view(np.uint8)
    codes |= carried[watch].view(np.uint8) << 1
    codes |= (o == cid).view(np.uint8) << 2
    return codes


def _box_of(points: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) the bounding box of (m, 3) ``points`` grown by a little more than ``reach``: only
    points inside it can be within ``reach`` of one of them."""
    margin = 1.001 * reach  # wider than reach: rounding of the box cannot drop a vertex within reach
    return np.minimum.reduce(points, axis=0) - margin, np.maximum.reduce(points, axis=0) + margin


def _in_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n,) bool: the (n, 3) points inside the box [lo, hi] (by columns: an ``all`` over the three
    columns of an (n, 3) array is several times slower)."""
    inside = (points[:, 0] >= lo[0]) & (points[:, 0] <= hi[0])
    for i in (1, 2):
        inside &= points[:, i] >= lo[i]
        inside &= points[:, i] <= hi[i]
    return inside


def end_factors(mesh: Mesh, shape: Mesh, curves: dict, cid: int, end: str, others, owner: np.ndarray,
                carried: np.ndarray, zone: "JointZone | None", scheme_lookup, cache: dict) -> EndFactors:
    """The :class:`EndFactors` of curve ``cid``'s ``end``, hanging by it from the joints ``others``.

    ``mesh`` is the rest mesh (its topology), ``shape`` the mesh as the curve was bound, where its
    zone, scheme and distances are measured; ``carried`` (n,) bool: what the curve's own frames
    carry. Kept in ``cache`` for its curve, links and blend, and found again while the owners of its ``watch`` vertices are the same: a new curve
    elsewhere, or a link at another joint, does not recompute it.
    """
    c = curves[cid]
    n = mesh.n_vertices
    related = sorted({cid} | {o[0] for o in others})
    linked_points = np.array([curves[o[0]].rest_control_points[o[1]] for o in others if o[0] in curves])
    key = ("end", cid, end, tuple(others), c.blend, id(c.region), id(c.rest_control_points), tuple(related),
           linked_points.tobytes())
    kept = cache.pop(key, [])
    cache[key] = kept  # last used last: _forget drops the oldest keys
    stale_clearance = None
    for i, hit in enumerate(kept):
        if hit.region is c.region and hit.points is c.rest_control_points:
            status = hit.status(shape, owner, carried, cid, related)
            if status == HOLDS:
                kept.insert(0, kept.pop(i))
                return hit
            if status == CLEARANCE_ONLY and stale_clearance is None:
                stale_clearance = hit
    if stale_clearance is not None:  # only vertices near the clearance's queries changed
        found = stale_clearance.refreshed(shape, owner, related)
        kept.insert(0, found)
        del kept[_KEPT_STATES:]
        return found
    side = c.region == (START if end == "start" else END)
    blocked = _blocking(owner, related)
    roi = c.region == ROI
    seeds = side & touching(mesh, roi)
    # Only what the joint reaches over the surface without crossing an
    # unrelated curve's ROI: a foot beyond a leg's ROI is the leg's business.
    allowed = grow_region(mesh, side & ~blocked & ~carried, np.flatnonzero(seeds))
    # That reach is the same while the owners of these are (the components of the allowed
    # vertices holding seeds, found again if nothing next to them or at a seed changes).
    watch = allowed | touching(mesh, allowed) | seeds
    index = 0 if end == "start" else c.n_points - 1
    name, params = c.blend
    scheme = scheme_lookup(name)
    context = BlendContext(shape, c, end, c.rest_control_points[index], linked_points, allowed, seeds, blocked)
    w = np.asarray(scheme.precompute(context, **dict(params)), dtype=np.float64)
    if w.shape != (n,) or not np.isfinite(w).all():
        raise PluginError(f"blend scheme {name!r} returned weights of shape {w.shape} or non-finite values")
    w = np.where(allowed, np.clip(w, 0.0, 1.0), 0.0)
    own = np.zeros(0, dtype=np.int64)
    if zone is None:
        w[:] = 0.0
        scheme_w = w
        support, factor, across = own, np.zeros(0), np.zeros(0)
    else:
        scheme_w = w.copy()
        near = np.flatnonzero(w > 0)
        # The transition first: more than a radius behind the border plane it is zero, and so is the
        # factor whatever the reach (w there is left as it is: only the product counts); the reach
        # only where it is not.
        across = zone.transition(np.take(shape.vertices, near, axis=0))
        ahead = across > 0
        near, across = near[ahead], across[ahead]
        w[near] *= zone.reach(np.take(shape.vertices, near, axis=0))
        took = w[near] > 0
        # where the factor and the transition are not zero: elsewhere the blend is zero
        support, factor, across = near[took], w[near[took]], across[took]
        # its ROI continues the fades short of one radius past the border: which of those vertices
        # it still owns is all it depends on there
        roi_vertices = np.flatnonzero(roi)
        close = roi_vertices[zone.inside(np.take(shape.vertices, roi_vertices, axis=0)) < 1.0]
        watch[close] = True
        own = close[owner[close] == cid]
    # The clearance is only needed where the transition lets the factor count, and on the own part.
    where = np.zeros(n, dtype=bool)
    where[support[factor > 1e-6]] = True
    where[own] = True
    box, queries, in_box = np.zeros(0, dtype=np.int64), None, None
    if where.any():
        queries = shape.vertices[where]
        in_box = _in_box(shape.vertices, *_box_of(queries, CLEARANCE * shape.radius))
        box = np.flatnonzero(in_box & ~watch)
    clear = clearance(shape, blocked, where, in_box)  # one query for the side and the ROI
    vertices, blend = _blend_of(support, factor, across, clear)
    watch = np.flatnonzero(watch)
    found = EndFactors(c.region, c.rest_control_points, vertices, blend,
                       None if zone is None else OwnBlend.near_border(shape, zone, own, np.flatnonzero(seeds),
                                                                      clear, scheme_w),
                       watch, _owner_codes(owner, carried, watch, cid, related), box, blocked[box], queries,
                       support, factor, across, np.flatnonzero(where), in_box)
    kept.insert(0, found)
    del kept[_KEPT_STATES:]
    return found


@dataclass(frozen=True)
class OwnBlend:
    """How a child's own ROI near the joint takes its share (the part of it that does not depend on
    the normalisation across curves, so it is computed once per link).

    ``vertices`` (m,) are the child's own ROI vertices short of one radius past the border plane;
    ``transition`` and ``inside`` the zone's functions there; ``fades`` the zone's reach times the
    clearance before unrelated ROIs at those vertices; ``nearest`` (m, k) border vertices of the
    side, ``closeness`` (m, k) their inverse-distance weights and ``scheme`` (m, k) the blend
    scheme's weights there; ``reach`` (m,) the zone's reach alone (for :meth:`with_clearance`).
    """

    vertices: np.ndarray
    transition: np.ndarray
    inside: np.ndarray
    fades: np.ndarray
    nearest: np.ndarray
    closeness: np.ndarray
    scheme: np.ndarray
    reach: np.ndarray

    @staticmethod
    def near_border(mesh: Mesh, zone: JointZone, vertices: np.ndarray, border: np.ndarray,
                    clear: np.ndarray, scheme: np.ndarray, k: int = 8) -> "OwnBlend | None":
        """The OwnBlend of ROI ``vertices`` (indices) against the side's ``border`` vertices (indices);
        ``clear`` (n,) the clearance factor of :func:`clearance`, ``scheme`` (n,) the blend scheme's
        weights on the side. None if either is empty."""
        if not len(vertices) or not len(border):
            return None
        from scipy.spatial import cKDTree

        V = mesh.vertices[vertices]
        k = min(k, len(border))
        d, nearest = cKDTree(mesh.vertices[border]).query(V, k=k)
        d, nearest = d.reshape(len(V), k), nearest.reshape(len(V), k)
        closeness = 1.0 / np.maximum(d, 1e-12 * mesh.radius)
        closeness /= closeness.sum(axis=1, keepdims=True)
        nearest = border[nearest]
        reach = zone.reach(V)
        return OwnBlend(vertices, zone.transition(V), zone.inside(V), reach * clear[vertices],
                        nearest, closeness, scheme[nearest], reach)

    def with_clearance(self, clear: np.ndarray) -> "OwnBlend":
        """This part under another (n,) clearance factor (its other factors do not depend on it)."""
        return replace(self, fades=self.reach * clear[self.vertices])

    def weights(self, scale: np.ndarray) -> np.ndarray:
        """(m,) the vertices' weights given the (n,) factors that normalise the side's weights across curves.

        The transition times (f + (1 - f) s): f the side's blend factor continued over the border
        (the reach and clearance at the vertex itself, both smooth functions of position, times an
        inverse-distance mean of the scheme's weight on the eight nearest border vertices, so it has
        no steps between neighbours), s rising from 0 on the border plane to 1 one radius in. An edge
        across the border then has nearly the same weight at both ends: the side's fades no longer
        stop at the ROI and tear it.
        """
        f = (self.scheme * scale[self.nearest] * self.closeness).sum(axis=1) * self.fades
        return self.transition * (f + (1.0 - f) * self.inside)
