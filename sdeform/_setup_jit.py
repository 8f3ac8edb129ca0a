"""Set-up passes over every vertex or face, compiled with numba (a new curve or a link on a posed figure).

Each is the numpy code it stands for (kept beside it as the reference and the
fallback without numba) operation for operation, in the same order, on float64
(no fast-math: no reassociation and no fused multiply-add), so both give the
same bits (tests/core/test_setup_jit.py). What they save is numpy's
temporaries: a posed figure is a new mesh, and these run once per new mesh.
Compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def bounding_sphere(vertices, referenced):
    """(center (3,), radius) of :attr:`sdeform.Mesh.bounding_sphere`: the referenced vertices' bounding
    box centre and their largest distance from it."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for i in range(vertices.shape[0]):
        if referenced[i]:
            for c in range(3):
                x = vertices[i, c]
                if x < lo[c]:
                    lo[c] = x
                if x > hi[c]:
                    hi[c] = x
    center = np.empty(3)
    for c in range(3):
        center[c] = 0.5 * (lo[c] + hi[c])
    largest = 0.0
    for i in range(vertices.shape[0]):
        if referenced[i]:
            d0 = vertices[i, 0] - center[0]
            d1 = vertices[i, 1] - center[1]
            d2 = vertices[i, 2] - center[2]
            s = d0 * d0 + d1 * d1 + d2 * d2
            if s > largest:
                largest = s
    return center, math.sqrt(largest)


@njit(cache=True)
def _face_third(vertices, a, b, c):
    """A third of the area of the triangle (a, b, c)."""
    e0, e1, e2 = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
    g0, g1, g2 = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
    n0 = e1 * g2 - e2 * g1
    n1 = e2 * g0 - e0 * g2
    n2 = e0 * g1 - e1 * g0
    return 0.5 * math.sqrt(n0 * n0 + n1 * n1 + n2 * n2) / 3.0


@njit(cache=True)
def vertex_areas(vertices, faces, n_vertices):
    """(n,) a third of the area of each vertex's triangles, summed in face order (``np.bincount``'s)."""
    out = np.zeros(n_vertices)
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        third = _face_third(vertices, a, b, c)
        out[a] += third
        out[b] += third
        out[c] += third
    return out


@njit(cache=True)
def vertex_areas_near(vertices, faces, near):
    """:func:`vertex_areas` of the faces with a corner in ``near`` (n,) bool only: the same sums at
    the ``near`` vertices (all their faces, in face order)."""
    out = np.zeros(near.shape[0])
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if near[a] or near[b] or near[c]:
            third = _face_third(vertices, a, b, c)
            out[a] += third
            out[b] += third
            out[c] += third
    return out


@njit(cache=True)
def ring_distances(indptr, indices, allowed, seeds):
    """(n,) int32 rings from the allowed ``seeds`` through ``allowed`` vertices (-1 where not reached):
    a breadth-first search over the CSR vertex graph, first in first out."""
    n = allowed.shape[0]
    blocked = np.int32(-2)
    dist = np.empty(n, dtype=np.int32)  # -1: allowed, not reached yet; -2: not allowed (one look-up per edge)
    for i in range(n):
        dist[i] = -1 if allowed[i] else blocked
    queue = np.empty(n, dtype=np.int32)
    tail = 0
    for i in range(seeds.shape[0]):
        s = seeds[i]
        if dist[s] == -1:
            dist[s] = 0
            queue[tail] = s
            tail += 1
    head = 0
    while head < tail:
        v = queue[head]
        head += 1
        ring = dist[v] + 1
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            if dist[w] == -1:
                dist[w] = ring
                queue[tail] = w
                tail += 1
    for i in range(n):
        if dist[i] == blocked:
            dist[i] = -1
    return dist


@njit(cache=True)
def touching(indptr, indices, mask):
    """(n,) bool: the vertices with a neighbour in ``mask`` (the graph is symmetric: the
    neighbours of the mask's vertices), from the mask's rows only."""
    n = mask.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for v in range(n):
        if mask[v]:
            for j in range(indptr[v], indptr[v + 1]):
                out[indices[j]] = True
    return out


@njit(cache=True)
def _root(parent, v):
    """The root of ``v`` in the union-find forest ``parent``, halving the path on the way."""
    while parent[v] != v:
        parent[v] = parent[parent[v]]
        v = parent[v]
    return v


@njit(cache=True)
def seeded_components(indptr, indices, allowed, window, seeds):
    """(n,) bool: the ``allowed`` vertices connected to an allowed seed by edges whose two ends are
    allowed and share a ``window`` number (all one number: connected through allowed vertices).

    One sweep over the vertices in index order, joining each allowed vertex with its neighbours
    of lower index across such edges (union-find, the lowest index the root): the graph is read
    in sequence, where a breadth-first search reads it in the order it reaches the vertices. Its
    cost is the allowed vertices, where the search's is what it reaches: the caller picks."""
    n = allowed.shape[0]
    parent = np.empty(n, dtype=np.int32)
    for v in range(n):
        parent[v] = v
    for v in range(n):
        if allowed[v]:
            rv = _root(parent, v)
            for j in range(indptr[v], indptr[v + 1]):
                w = indices[j]
                if w < v and allowed[w] and window[w] == window[v]:
                    rw = _root(parent, w)
                    if rw < rv:
                        parent[rv] = rw
                        rv = rw
                    elif rv < rw:
                        parent[rw] = rv
    hit = np.zeros(n, dtype=np.bool_)
    for i in range(seeds.shape[0]):
        s = seeds[i]
        if allowed[s]:
            hit[_root(parent, s)] = True
    out = np.zeros(n, dtype=np.bool_)
    for v in range(n):
        if allowed[v]:
            out[v] = hit[_root(parent, v)]
    return out


@njit(cache=True)
def _nearest_square(points, first, last, q0, q1, q2, best):
    """The smallest of ``best`` and the squared distances (d0 * d0 + d1 * d1) + d2 * d2 from (q0, q1, q2)
    to ``points[first:last]``."""
    for t in range(first, last):
        d0 = q0 - points[t, 0]
        d1 = q1 - points[t, 1]
        d2 = q2 - points[t, 2]
        s = d0 * d0 + d1 * d1 + d2 * d2
        if s < best:
            best = s
    return best


@njit(cache=True)
def nearest_distances(points, near, lo, cell, dims, span):
    """(p,) the distance from each of ``points`` (p, 3) to the nearest of ``near`` (b, 3) among those
    in the cubes up to ``span`` away from its own on a grid of side ``cell`` from ``lo`` (``dims``
    cubes a side, covering both sets; inf if none): every one of ``near`` within ``span * cell`` of a
    point is among them. Its own cube first, then the others that could hold a nearer one. The
    distance is scipy's cKDTree's to the bit: sqrt((d0 * d0 + d1 * d1) + d2 * d2) of the nearest
    (blending.clearance)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    m = near.shape[0]
    key = np.empty(m, dtype=np.int64)
    start = np.zeros(nx * ny * nz + 1, dtype=np.int64)
    for j in range(m):
        ix = min(max(int(math.floor((near[j, 0] - lo[0]) / cell)), 0), nx - 1)
        iy = min(max(int(math.floor((near[j, 1] - lo[1]) / cell)), 0), ny - 1)
        iz = min(max(int(math.floor((near[j, 2] - lo[2]) / cell)), 0), nz - 1)
        key[j] = (ix * ny + iy) * nz + iz
        start[key[j] + 1] += 1
    for k in range(nx * ny * nz):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    by_cell = np.empty((m, 3))
    for j in range(m):
        i = fill[key[j]]
        fill[key[j]] = i + 1
        for c in range(3):
            by_cell[i, c] = near[j, c]
    slack = 1e-6 * cell  # a cube's bounds are rounded: it is skipped only when clearly too far
    out = np.empty(points.shape[0])
    for i in range(points.shape[0]):
        q0, q1, q2 = points[i, 0], points[i, 1], points[i, 2]
        ix = min(max(int(math.floor((q0 - lo[0]) / cell)), 0), nx - 1)
        iy = min(max(int(math.floor((q1 - lo[1]) / cell)), 0), ny - 1)
        iz = min(max(int(math.floor((q2 - lo[2]) / cell)), 0), nz - 1)
        own = (ix * ny + iy) * nz + iz
        best = _nearest_square(by_cell, start[own], start[own + 1], q0, q1, q2, np.inf)
        for x in range(max(ix - span, 0), min(ix + span + 1, nx)):
            gx = max(lo[0] + x * cell - q0, q0 - (lo[0] + (x + 1) * cell), 0.0)
            gx = max(gx - slack, 0.0)
            if gx * gx >= best:
                continue
            for y in range(max(iy - span, 0), min(iy + span + 1, ny)):
                gy = max(lo[1] + y * cell - q1, q1 - (lo[1] + (y + 1) * cell), 0.0)
                gy = max(gy - slack, 0.0)
                if gx * gx + gy * gy >= best:
                    continue
                for z in range(max(iz - span, 0), min(iz + span + 1, nz)):
                    k = (x * ny + y) * nz + z
                    if k == own or start[k] == start[k + 1]:
                        continue
                    gz = max(lo[2] + z * cell - q2, q2 - (lo[2] + (z + 1) * cell), 0.0)
                    gz = max(gz - slack, 0.0)
                    if gx * gx + gy * gy + gz * gz >= best:
                        continue
                    best = _nearest_square(by_cell, start[k], start[k + 1], q0, q1, q2, best)
        out[i] = math.sqrt(best)
    return out


@njit(cache=True)
def face_cell_boxes(vertex_cx, vertex_cy, corners):
    """(cx0, cx1, cy0, cy1) (m,) int16: the smallest and largest of ``vertex_cx`` and ``vertex_cy`` (n,)
    int16 over each face's corners (``corners`` (3, m), one row a corner) (the screen grid's boxes,
    plugins/_screen_raycast.py)."""
    m = corners.shape[1]
    cx0 = np.empty(m, dtype=np.int16)
    cx1 = np.empty(m, dtype=np.int16)
    cy0 = np.empty(m, dtype=np.int16)
    cy1 = np.empty(m, dtype=np.int16)
    for f in range(m):
        a, b, c = corners[0, f], corners[1, f], corners[2, f]
        xa, xb, xc = vertex_cx[a], vertex_cx[b], vertex_cx[c]
        ya, yb, yc = vertex_cy[a], vertex_cy[b], vertex_cy[c]
        cx0[f] = min(min(xa, xb), xc)
        cx1[f] = max(max(xa, xb), xc)
        cy0[f] = min(min(ya, yb), yc)
        cy1[f] = max(max(ya, yb), yc)
    return cx0, cx1, cy0, cy1


@njit(cache=True)
def codes_match(owner, carried, watch, cid, related, codes):
    """True if ``blending._owner_codes(owner, carried, watch, cid, related)`` equals ``codes``
    (stopping at the first difference)."""
    for i in range(watch.shape[0]):
        v = watch[i]
        o = owner[v]
        blocked = o != -1
        for r in range(related.shape[0]):
            if o == related[r]:
                blocked = False
        code = (1 if blocked else 0) | (2 if carried[v] else 0) | (4 if o == cid else 0)
        if code != codes[i]:
            return False
    return True


@njit(cache=True)
def between_planes(vertices, origin0, normal0, origin1, normal1, tol, referenced):
    """(s0, s1, inside) of :func:`sdeform.regions.segment_between_planes`: each vertex's signed
    distances to the two planes (``x.n - o.n``, summed by coordinates in order) and whether it is
    referenced and on the positive side of both within ``tol``; one pass."""
    n = vertices.shape[0]
    s0 = np.empty(n)
    s1 = np.empty(n)
    inside = np.empty(n, dtype=np.bool_)
    c0 = origin0[0] * normal0[0] + origin0[1] * normal0[1] + origin0[2] * normal0[2]
    c1 = origin1[0] * normal1[0] + origin1[1] * normal1[1] + origin1[2] * normal1[2]
    for i in range(n):
        x0, x1, x2 = vertices[i, 0], vertices[i, 1], vertices[i, 2]
        a = x0 * normal0[0] + x1 * normal0[1] + x2 * normal0[2] - c0
        b = x0 * normal1[0] + x1 * normal1[1] + x2 * normal1[2] - c1
        s0[i] = a
        s1[i] = b
        inside[i] = a >= -tol and b >= -tol and referenced[i]
    return s0, s1, inside


@njit(cache=True)
def binding_features(vertices, order, groups, T, frame_of, threshold, n_frames, out):
    """Fill ``out`` (n, 7) float32 with :func:`sdeform.binding.bind_vertices`' sorted features: row i is
    vertex ``order[i]`` of group ``groups[i]``, in the local coordinates of frame ``frame_of[group]``
    (``x @ T[k, :3] + T[k, 3]``, summed in that order); slabs (groups 1 .. K-1) with the stretch ratio
    where the rest width exceeds ``threshold[slab]``, the identity group K+1 zero. Each row depends on
    that row's vertex and group only."""
    K = n_frames
    for i in range(order.shape[0]):
        g = groups[i]
        if g == K + 1:
            for c in range(7):
                out[i, c] = 0.0
            continue
        k = frame_of[g]
        v = order[i]
        x0, x1, x2 = vertices[v, 0], vertices[v, 1], vertices[v, 2]
        alpha = x0 * T[k, 0, 0] + x1 * T[k, 1, 0] + x2 * T[k, 2, 0] + T[k, 3, 0]
        beta = x0 * T[k, 0, 1] + x1 * T[k, 1, 1] + x2 * T[k, 2, 1] + T[k, 3, 1]
        gamma = x0 * T[k, 0, 2] + x1 * T[k, 1, 2] + x2 * T[k, 2, 2] + T[k, 3, 2]
        out[i, 0] = 1.0
        out[i, 1] = beta
        out[i, 2] = gamma
        if 1 <= g <= K - 1:
            d_rest = x0 * T[k, 0, 3] + x1 * T[k, 1, 3] + x2 * T[k, 2, 3] + T[k, 3, 3]
            r = 0.0
            alpha_fixed = alpha
            if d_rest > threshold[g - 1]:
                r = alpha / d_rest
                alpha_fixed = 0.0
            out[i, 3] = r
            out[i, 4] = r * beta
            out[i, 5] = r * gamma
            out[i, 6] = alpha_fixed
        else:
            out[i, 3] = 0.0
            out[i, 4] = 0.0
            out[i, 5] = 0.0
            out[i, 6] = alpha


@njit(cache=True, fastmath={"nnan", "ninf", "nsz"})
def _smallest(values, m):
    """The smallest of ``values[:m]`` (m >= 1), all finite: a reduction the compiler vectorises
    (the flags say no NaN, infinity or sign of zero to keep; a minimum of finite numbers is exact
    in any order)."""
    low = values[0]
    for k in range(1, m):
        low = min(low, values[k])
    return low


@njit(cache=True)
def nearest_origin(points, origins_by_coordinate, block, out):
    """Fill ``out`` (n,) with the index of the origin nearest each point: the smallest squared
    distance ``(x0 - p0)^2 + (x1 - p1)^2 + (x2 - p2)^2`` in float64, the lowest index among equal
    ones (numpy's argmin over the same sums). ``origins_by_coordinate`` (3, K): one row per
    coordinate. The origins are taken in runs of ``block`` consecutive ones, each in a sphere:
    the run whose centre is nearest first, then only the runs whose sphere could hold an origin
    as near as the best so far (with a margin far above rounding), each origin of a run visited
    exactly as brute force would. Each row depends on that point only. For finite inputs (the
    caller sends NaNs to numpy's argmin, which names the first NaN)."""
    ox, oy, oz = origins_by_coordinate[0], origins_by_coordinate[1], origins_by_coordinate[2]
    K = ox.shape[0]
    nb = (K + block - 1) // block
    cx = np.empty(nb)
    cy = np.empty(nb)
    cz = np.empty(nb)
    rad = np.empty(nb)
    for b in range(nb):
        s, e = b * block, min(K, (b + 1) * block)
        lo0, lo1, lo2 = ox[s], oy[s], oz[s]
        hi0, hi1, hi2 = ox[s], oy[s], oz[s]
        for j in range(s, e):
            lo0, hi0 = min(lo0, ox[j]), max(hi0, ox[j])
            lo1, hi1 = min(lo1, oy[j]), max(hi1, oy[j])
            lo2, hi2 = min(lo2, oz[j]), max(hi2, oz[j])
        cx[b], cy[b], cz[b] = 0.5 * (lo0 + hi0), 0.5 * (lo1 + hi1), 0.5 * (lo2 + hi2)
        r = 0.0
        for j in range(s, e):
            a, c, d = ox[j] - cx[b], oy[j] - cy[b], oz[j] - cz[b]
            r = max(r, math.sqrt(a * a + c * c + d * d))
        rad[b] = r * (1.0 + 1e-9)
    centre = np.empty(nb)
    dist = np.empty(block)
    for i in range(points.shape[0]):
        x0, x1, x2 = points[i, 0], points[i, 1], points[i, 2]
        for b in range(nb):  # (vectorised: no branch)
            a, c, d = x0 - cx[b], x1 - cy[b], x2 - cz[b]
            centre[b] = a * a + c * c + d * d
        first = 0
        for b in range(1, nb):
            if centre[b] < centre[first]:
                first = b
        best = np.inf
        best_j = K
        for step in range(nb + 1):
            b = first if step == 0 else step - 1
            if step > 0:
                if b == first:
                    continue
                # skip the run if its sphere lies wholly farther than the best: |x - c| > r + sqrt(best),
                # both sides widened by far more than their rounding
                reach = rad[b] + math.sqrt(best)
                slack = 1e-9 * (reach + math.sqrt(centre[b]))
                if centre[b] > (reach + slack) * (reach + slack):
                    continue
            s = b * block
            m = min(K, s + block) - s
            for k in range(m):  # (vectorised)
                a, c, d = x0 - ox[s + k], x1 - oy[s + k], x2 - oz[s + k]
                dist[k] = a * a + c * c + d * d
            low = _smallest(dist, m)
            if low <= best:  # the run's first origin that near; the lowest index among equal ones
                k = 0
                while dist[k] != low:
                    k += 1
                if low < best or s + k < best_j:
                    best, best_j = low, s + k
        out[i] = best_j


@njit(cache=True)
def side_labels(indptr, indices, roi, start_value, end_value, components, roi_label, start_label, end_label):
    """(region (n,) int8, unreached (n,) bool) of :func:`sdeform.regions.label_sides` before its
    unreached components are labelled: the border (outside vertices with a ROI neighbour) seeds
    START where ``start_value < end_value``, else END; an outside vertex takes the side whose seeds
    are fewer rings away through outside vertices, and where both are as near, START where
    ``start_value < end_value``, else END (the seeds' rule); vertices no seed reaches are END
    and marked unreached.

    One breadth-first search from both sides' seeds: each vertex keeps its ring and the sides
    (bits 1: START, 2: END) whose seeds are that near, the union of those of its neighbours one
    ring nearer (all of them are expanded before it is). The border is found from the smaller of
    the ROI and the outside.

    The search stops once no vertex waiting to be expanded carries one of the sides: that side's
    flood has reached all it can, so the other side's would label every vertex still unreached
    whose piece of the outside it reaches, which are those of the mesh's ``components`` (n,) that
    hold ROI vertices (a piece of the outside in such a component touches the ROI, so it holds
    seeds; and none of END's, or END's flood would have reached it). A small curve's far side
    (a foot's toes) is searched, and as many rings of the rest, not the whole mesh.
    """
    n = roi.shape[0]
    n_roi = 0
    for v in range(n):
        if roi[v]:
            n_roi += 1
    sides = np.zeros(n, dtype=np.int8)
    ring = np.full(n, -1, dtype=np.int32)
    queue = np.empty(n - n_roi, dtype=np.int64)
    tail = 0
    if n_roi <= n - n_roi:  # the outside neighbours of ROI vertices
        for v in range(n):
            if roi[v]:
                for j in range(indptr[v], indptr[v + 1]):
                    w = indices[j]
                    if not roi[w] and ring[w] < 0:
                        ring[w] = 0
                        queue[tail] = w
                        tail += 1
    else:  # the outside vertices with a ROI neighbour
        for v in range(n):
            if not roi[v]:
                for j in range(indptr[v], indptr[v + 1]):
                    if roi[indices[j]]:
                        ring[v] = 0
                        queue[tail] = v
                        tail += 1
                        break
    waiting_start = 0  # vertices queued, not yet expanded, carrying each side
    waiting_end = 0
    for i in range(tail):
        v = queue[i]
        if start_value[v] < end_value[v]:
            sides[v] = 1
            waiting_start += 1
        else:
            sides[v] = 2
            waiting_end += 1
    head = 0
    while head < tail and waiting_start > 0 and waiting_end > 0:
        v = queue[head]
        head += 1
        bits = sides[v]
        if bits & 1:
            waiting_start -= 1
        if bits & 2:
            waiting_end -= 1
        nxt = ring[v] + 1
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            if roi[w]:
                continue
            if ring[w] < 0:
                ring[w] = nxt
                sides[w] = bits
                queue[tail] = w
                tail += 1
                if bits & 1:
                    waiting_start += 1
                if bits & 2:
                    waiting_end += 1
            elif ring[w] == nxt:  # waiting: one ring beyond the one being expanded
                gained = bits & ~sides[w]
                if gained & 1:
                    waiting_start += 1
                if gained & 2:
                    waiting_end += 1
                sides[w] |= bits
    # the side still flooding, if one is: its flood would reach what is left of ROI components
    rest = 1 if waiting_start > 0 else (2 if waiting_end > 0 else 0)
    holds_roi = np.zeros(components.max() + 1 if rest else 0, dtype=np.bool_)  # (a side flooding: n > 0)
    if rest:
        for v in range(n):
            if roi[v]:
                holds_roi[components[v]] = True
    region = np.empty(n, dtype=np.int8)
    unreached = np.zeros(n, dtype=np.bool_)
    for v in range(n):
        if roi[v]:
            region[v] = roi_label
            continue
        b = sides[v]
        if ring[v] < 0 and rest and holds_roi[components[v]]:
            b = rest
        if b == 1 or (b == 3 and start_value[v] < end_value[v]):
            region[v] = start_label
        else:
            region[v] = end_label
            if b == 0:
                unreached[v] = True
    return region, unreached


@njit(cache=True)
def sort_by_group(group, n_groups):
    """(order, inverse, groups, bounds) of a stable sort of the vertices by ``group`` (n,) in
    [0, n_groups): a counting sort, the same as ``np.argsort(group, kind="stable")`` (groups int32:
    4 bytes a vertex of every binding)."""
    n = group.shape[0]
    bounds = np.zeros(n_groups + 1, dtype=np.int64)
    for v in range(n):
        bounds[group[v] + 1] += 1
    for g in range(n_groups):
        bounds[g + 1] += bounds[g]
    fill = bounds[:-1].copy()
    order = np.empty(n, dtype=np.intp)
    inverse = np.empty(n, dtype=np.intp)
    groups = np.empty(n, dtype=np.int32)
    for v in range(n):
        g = group[v]
        i = fill[g]
        fill[g] = i + 1
        order[i] = v
        inverse[v] = i
        groups[i] = g
    return order, inverse, groups, bounds


@njit(cache=True)
def gather_rows(features, inverse, order, out):
    """``out[i] = features[inverse[order[i]]]`` for (n, 7) float32 features stored by column: each
    sorted row of a new binding from its vertex's row in the old one, a column at a time."""
    for c in range(features.shape[1]):
        for i in range(order.shape[0]):
            out[i, c] = features[inverse[order[i]], c]


@njit(cache=True)
def window_reach(indptr, indices, window, seeds):
    """(n,) bool: the vertices a breadth-first search from ``seeds`` reaches along edges whose two
    ends share a ``window`` number (int32; negative: not to be entered) (regions.cut_along_path)."""
    n = window.shape[0]
    reached = np.zeros(n, dtype=np.bool_)
    queue = np.empty(n, dtype=np.int32)
    tail = 0
    for i in range(seeds.shape[0]):
        s = seeds[i]
        if window[s] >= 0 and not reached[s]:
            reached[s] = True
            queue[tail] = s
            tail += 1
    head = 0
    while head < tail:
        v = queue[head]
        head += 1
        wv = window[v]
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            if window[w] == wv and not reached[w]:
                reached[w] = True
                queue[tail] = w
                tail += 1
    return reached


@njit(cache=True)
def nearest_sample(points, samples):
    """(a,) int64 index of the nearest of ``samples`` (k, d) to each of ``points`` (a, d), the first
    of equals (regions.nearest_sample)."""
    a, d = points.shape
    k = samples.shape[0]
    out = np.empty(a, dtype=np.int64)
    for i in range(a):
        best = np.inf
        arg = 0
        for j in range(k):
            s = 0.0
            for c in range(d):
                t = points[i, c] - samples[j, c]
                s += t * t
            if s < best:
                best = s
                arg = j
        out[i] = arg
    return out


@njit(cache=True, error_model="numpy", inline="always")
def _pixel(vertices, u, view):
    """(x, y, depth): the pixel of vertex ``u`` through ``view`` (eye 3, right 3, up 3, forward 3,
    focal, half width, half height), summed coordinate by coordinate as regions._pixels does with
    numpy (not finite, or meaningless, for a vertex not in front of the eye: ``error_model="numpy"``,
    no error for a zero depth)."""
    p0, p1, p2 = vertices[u, 0] - view[0], vertices[u, 1] - view[1], vertices[u, 2] - view[2]
    depth = p0 * view[9] + p1 * view[10] + p2 * view[11]
    x = view[12] * (p0 * view[3] + p1 * view[4] + p2 * view[5]) / depth + view[13]
    y = -view[12] * (p0 * view[6] + p1 * view[7] + p2 * view[8]) / depth + view[14]
    return x, y, depth


#: Cells of the grid of :func:`_pixel_bands_into` at most this many a side.
_GRID_SIDE = 512
#: Slack of :func:`_cell_candidates`' test, relative to the squared distances it compares: far
#: above their rounding (and the pixels'), so a sample it leaves out is farther than another for
#: every point of the cell, after rounding too.
_GRID_SLACK = 1e-7


@njit(cache=True)
def _cell_candidates(samples, bx0, by0, bx1, by1, out):
    """Write to ``out`` the samples, ascending, that may be the nearest to a point of the box
    [bx0, bx1] x [by0, by1], and return how many: every sample but those farther than the sample
    ``i`` nearest the box's centre at all four corners (by more than the slack). ``|p - s_j|^2 -
    |p - s_i|^2`` is affine in p, so positive at the corners means positive over the box: ``j``
    is never the nearest there."""
    k = samples.shape[0]
    cx, cy = 0.5 * (bx0 + bx1), 0.5 * (by0 + by1)
    i = 0
    best = np.inf
    for j in range(k):
        dx, dy = cx - samples[j, 0], cy - samples[j, 1]
        d = dx * dx + dy * dy
        if d < best:
            best, i = d, j
    size = (bx1 - bx0) ** 2 + (by1 - by0) ** 2  # (the squared distances vary by about this over the box)
    m = 0
    for j in range(k):
        keep = j == i
        if not keep:
            for corner in range(4):
                px = bx0 if corner & 1 == 0 else bx1
                py = by0 if corner & 2 == 0 else by1
                ax, ay = px - samples[j, 0], py - samples[j, 1]
                bx, by = px - samples[i, 0], py - samples[i, 1]
                dj, di = ax * ax + ay * ay, bx * bx + by * by
                if not dj - di > _GRID_SLACK * (dj + di + size):
                    keep = True
                    break
        if keep:
            out[m] = j
            m += 1
    return m


#: Candidates a cell of :func:`_pixel_bands_into` holds in place (measured without a branch).
_CELL_SLOTS = 4


@njit(cache=True, error_model="numpy")
def _pixel_bands_into(vertices, rows, view, samples, out, by_vertex):
    """Write the band of each vertex of ``rows`` (:func:`pixel_bands`) to ``out[i]``, or with
    ``by_vertex`` to ``out[rows[i]]``. The screen (and the samples) are cut into square cells about
    the samples' spacing wide; a vertex's pixel is measured only against its cell's candidates
    (:func:`_cell_candidates`, found when a pixel first lands in the cell), in ascending order: the
    nearest sample, the first of equals, as a search over all samples finds it. A cell holds up to
    ``_CELL_SLOTS`` of them in place, the last repeated (measured again, it changes nothing); a cell
    with more, a pixel off the grid or not finite are measured against all samples.
    (``error_model="numpy"``: a zero depth divides without an error, and is excluded after.)"""
    k = samples.shape[0]
    lo_x, hi_x, lo_y, hi_y = 0.0, 2.0 * view[13], 0.0, 2.0 * view[14]
    for j in range(k):
        lo_x, hi_x = min(lo_x, samples[j, 0]), max(hi_x, samples[j, 0])
        lo_y, hi_y = min(lo_y, samples[j, 1]), max(hi_y, samples[j, 1])
    spacing = 0.0 if k < 2 else math.sqrt((samples[1, 0] - samples[0, 0]) ** 2 + (samples[1, 1] - samples[0, 1]) ** 2)
    cell = max(spacing, (hi_x - lo_x) / (_GRID_SIDE - 2), (hi_y - lo_y) / (_GRID_SIDE - 2), 1e-9)
    per_cell = 1.0 / cell
    x0, y0 = lo_x - cell, lo_y - cell
    nx = min(int((hi_x - x0) / cell) + 2, _GRID_SIDE)
    ny = min(int((hi_y - y0) / cell) + 2, _GRID_SIDE)
    wide, high = float(nx), float(ny)
    count = np.full(nx * ny, -1, dtype=np.int32)  # a cell's candidates (-1: not found yet) ...
    slots = np.empty((nx * ny, _CELL_SLOTS), dtype=np.int32)  # ... held in place when few
    found = np.empty(k, dtype=np.int32)
    pad = 1e-6 * cell  # far above the rounding of a pixel's place in the grid
    sx = np.ascontiguousarray(samples[:, 0])
    sy = np.ascontiguousarray(samples[:, 1])
    for i in range(rows.shape[0]):
        v = rows[i]
        at = v if by_vertex else i
        x, y, depth = _pixel(vertices, v, view)
        if not depth > 0.0:
            out[at] = -1
            continue
        gx = (x - x0) * per_cell
        gy = (y - y0) * per_cell
        c = -1
        if 0.0 <= gx < wide and 0.0 <= gy < high:
            ix, iy = int(gx), int(gy)
            c = iy * nx + ix
            if count[c] < 0:
                m = _cell_candidates(samples, x0 + ix * cell - pad, y0 + iy * cell - pad,
                                     x0 + (ix + 1) * cell + pad, y0 + (iy + 1) * cell + pad, found)
                count[c] = m
                for t in range(_CELL_SLOTS):
                    slots[c, t] = found[min(t, m - 1)]
            if count[c] > _CELL_SLOTS:
                c = -1
        best = np.inf
        arg = 0
        if c >= 0:
            for t in range(_CELL_SLOTS):
                j = slots[c, t]
                dx = x - sx[j]
                dy = y - sy[j]
                s = dx * dx + dy * dy
                nearer = s < best
                best = s if nearer else best
                arg = j if nearer else arg
        else:
            for j in range(k):
                dx = x - sx[j]
                dy = y - sy[j]
                s = dx * dx + dy * dy
                if s < best:
                    best = s
                    arg = j
        out[at] = arg


@njit(cache=True)
def pixel_bands(vertices, rows, view, samples):
    """(r,) int64 the nearest of ``samples`` (k >= 2, 2 pixels; the first of equals) to each vertex
    of ``rows`` seen through ``view`` (eye 3, right 3, up 3, forward 3, focal, half width, half
    height), -1 for a vertex not in front of the eye: the projection summed coordinate by
    coordinate, as regions.pixel_bands does with numpy (:func:`_pixel_bands_into`)."""
    out = np.empty(rows.shape[0], dtype=np.int64)
    _pixel_bands_into(vertices, rows, view, samples, out, False)
    return out


@njit(cache=True)
def pixel_band_codes(vertices, rows, view, samples, code):
    """Fill ``code`` (n,) with each vertex's band (:func:`pixel_bands`) for ``rows``, -2 elsewhere:
    the input of :func:`band_cut`."""
    for v in range(code.shape[0]):
        code[v] = -2
    _pixel_bands_into(vertices, rows, view, samples, code, True)


@njit(cache=True)
def _grown(a, size):
    """``a`` copied into an array twice as long (its first ``size`` entries kept)."""
    b = np.empty(2 * a.shape[0], dtype=a.dtype)
    b[:size] = a[:size]
    return b


@njit(cache=True, error_model="numpy")
def edge_lengths(vertices, indptr, indices, rows, view, on_screen):
    """The lengths of the edges from each of ``rows`` to its neighbours, row after row: between
    the ends' pixels through ``view`` (:func:`_pixel`) when ``on_screen``, else in model space;
    the sums of numpy's norm, in its order (regions._long_edge_length)."""
    total = 0
    for i in range(rows.shape[0]):
        total += indptr[rows[i] + 1] - indptr[rows[i]]
    out = np.empty(total)
    q = 0
    for i in range(rows.shape[0]):
        v = rows[i]
        if on_screen:
            x, y, _ = _pixel(vertices, v, view)
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            if on_screen:
                xw, yw, _ = _pixel(vertices, w, view)
                dx, dy = x - xw, y - yw
                out[q] = math.sqrt(dx * dx + dy * dy)
            else:
                dx = vertices[v, 0] - vertices[w, 0]
                dy = vertices[v, 1] - vertices[w, 1]
                dz = vertices[v, 2] - vertices[w, 2]
                out[q] = math.sqrt(dx * dx + dy * dy + dz * dz)
            q += 1
    return out


@njit(cache=True)
def _join(forest, a, b):
    """Join the trees of ``a`` and ``b`` in the union-find ``forest`` (the lower root the root)."""
    ra, rb = _root(forest, a), _root(forest, b)
    if ra != rb:
        forest[max(ra, rb)] = min(ra, rb)


@njit(cache=True)
def band_cut(indptr, indices, code, seeds, sorted_rows, thin_share):
    """(n,) bool: :func:`sdeform.regions.cut_along_path` from each vertex's band ``code`` (n,)
    (-2 outside the ROI, -1 a ROI vertex without a band, kept, else its band).

    A vertex is kept when it is unplaced, or connected to a ``seeds`` vertex by edges whose two
    ends lie in one window of two bands, ``(band + shift) // 2`` for shift 0 or 1; of the rest, a
    piece (connected through left-out vertices) with at least ``thin_share`` of its vertices next
    to kept ones is kept too. ``sorted_rows``: each CSR row lists its neighbours in ascending order.

    Windows are unions of whole bands, so a vertex's fate is its band piece's (its component
    through edges within its band). One union-find sweep over the ROI in index order finds the
    band pieces (joining each vertex with its lower neighbours of its band, the lowest index the
    root, so no vertex hangs from a higher one) and notes the edges between bands (few: the
    bands' borders); a pass in index order numbers the pieces (a vertex's parent has its number
    already); both window series and the pieces left out are then components of the small graph
    of band pieces; a last pass writes each vertex's fate."""
    n = code.shape[0]
    outside = code.dtype.type(-2)
    parent = np.empty(n, dtype=np.int32)
    across = np.empty(indptr[n], dtype=np.int64)  # positions in ``indices`` of edges between bands
    m = 0  # (or between a band and an unplaced vertex), each once, from its higher end
    for v in range(n):
        bv = code[v]
        if bv == outside:
            continue
        parent[v] = v
        rv = v
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            if w >= v:
                if sorted_rows:
                    break
                continue
            bw = code[w]
            if bw == bv:
                if bv < 0:
                    continue  # both unplaced
                pw = parent[w]
                if pw == rv:  # (the usual case: w hangs from v's root already)
                    continue
                rw = _root(parent, pw)
                if rw < rv:
                    parent[rv] = rw
                    rv = rw
                elif rv < rw:
                    parent[rw] = rv
            elif bw != outside:
                across[m] = j
                m += 1
    # number the band pieces in the order of their roots: parent[v] becomes ~(v's piece)
    k = 0
    piece_band = np.empty(1024, dtype=np.int64)
    size = np.empty(1024, dtype=np.int64)
    for v in range(n):
        bv = code[v]
        if bv < 0:
            continue
        p = parent[v]
        if p == v:
            if k == size.shape[0]:
                piece_band = _grown(piece_band, k)
                size = _grown(size, k)
            piece_band[k] = bv
            size[k] = 1
            parent[v] = ~k
            k += 1
        else:
            c = parent[p]  # (p < v: numbered already)
            parent[v] = c
            size[~c] += 1
    # the edges' ends and their band pieces (-1: unplaced)
    ea = np.empty(m, dtype=np.int64)
    eb = np.empty(m, dtype=np.int64)
    pa = np.empty(m, dtype=np.int64)
    pb = np.empty(m, dtype=np.int64)
    v = 0
    for e in range(m):
        j = across[e]
        while indptr[v + 1] <= j:  # (the row holding j: the positions ascend)
            v += 1
        w = indices[j]
        ea[e], eb[e] = v, w
        pa[e] = ~parent[v] if code[v] >= 0 else -1
        pb[e] = ~parent[w] if code[w] >= 0 else -1
    seeded = np.zeros(k, dtype=np.bool_)
    for i in range(seeds.shape[0]):
        if code[seeds[i]] >= 0:
            seeded[~parent[seeds[i]]] = True
    kept = np.zeros(k, dtype=np.bool_)
    forest = np.empty(k, dtype=np.int64)
    hit = np.empty(k, dtype=np.bool_)
    for shift in range(2):
        for c in range(k):
            forest[c] = c
            hit[c] = False
        for e in range(m):
            a, b = pa[e], pb[e]
            if a >= 0 and b >= 0 and (piece_band[a] + shift) // 2 == (piece_band[b] + shift) // 2:
                _join(forest, a, b)
        for c in range(k):
            if seeded[c]:
                hit[_root(forest, c)] = True
        for c in range(k):
            if hit[_root(forest, c)]:
                kept[c] = True
    left = 0
    for c in range(k):
        if not kept[c]:
            left += 1
    if left:
        # the pieces left out: band pieces joined by edges between two left-out ones
        for c in range(k):
            forest[c] = c
        for e in range(m):
            a, b = pa[e], pb[e]
            if a >= 0 and b >= 0 and not kept[a] and not kept[b]:
                _join(forest, a, b)
        # their vertices next to a kept one (unplaced or of a kept band piece), each counted once
        touching = np.zeros(k, dtype=np.int64)
        marked = np.zeros(n, dtype=np.bool_)
        for e in range(m):
            a, b = pa[e], pb[e]
            if a >= 0 and not kept[a] and (b < 0 or kept[b]) and not marked[ea[e]]:
                marked[ea[e]] = True
                touching[_root(forest, a)] += 1
            if b >= 0 and not kept[b] and (a < 0 or kept[a]) and not marked[eb[e]]:
                marked[eb[e]] = True
                touching[_root(forest, b)] += 1
        total = np.zeros(k, dtype=np.int64)
        for c in range(k):
            if not kept[c]:
                total[_root(forest, c)] += size[c]
        sliver = np.zeros(k, dtype=np.bool_)
        for c in range(k):
            if not kept[c]:
                root = _root(forest, c)
                sliver[c] = touching[root] / total[root] >= thin_share
        for c in range(k):
            kept[c] = kept[c] or sliver[c]
    out = np.empty(n, dtype=np.bool_)
    for v in range(n):
        bv = code[v]
        out[v] = bv == -1 or (bv >= 0 and kept[~parent[v]])
    return out


@njit(cache=True)
def nearest_vertices(vertices, referenced, points):
    """(p,) the referenced vertex nearest to each point: the smallest ``d0^2 + d1^2 + d2^2``, the lowest
    index among equal ones (``Mesh.nearest_vertices``). Every vertex against every point, the points
    innermost (independent: the compiler vectorises them); -1 for a point when no vertex is referenced."""
    p = points.shape[0]
    best = np.full(p, np.inf)
    found = np.full(p, -1, dtype=np.int64)
    for v in range(vertices.shape[0]):
        if not referenced[v]:
            continue
        x0, x1, x2 = vertices[v, 0], vertices[v, 1], vertices[v, 2]
        for j in range(p):
            d0 = x0 - points[j, 0]
            d1 = x1 - points[j, 1]
            d2 = x2 - points[j, 2]
            d = d0 * d0 + d1 * d1 + d2 * d2
            if d < best[j]:
                best[j] = d
                found[j] = v
    return found


#: Points a block of the slab test: their coordinates copied by column, so the test of each plane
#: vectorises over them (a point at a time, its planes in a short loop, took four times as long).
_SLAB_BLOCK = 512


@njit(cache=True)
def _slab_block(points, s, e, normals, offsets, columns, out):
    """``out[:e - s]`` = the slab of points s..e-1: how many of the planes (unit ``normals``, ``offsets``
    o_j . n_j) each lies on or in front of, ``x . n_j >= o_j . n_j`` with each dot product summed
    ``(x0 n0 + x1 n1) + x2 n2``."""
    m = e - s
    c0, c1, c2 = columns[0, :m], columns[1, :m], columns[2, :m]
    for i in range(m):
        c0[i], c1[i], c2[i] = points[s + i, 0], points[s + i, 1], points[s + i, 2]
    o = out[:m]
    o[:] = 0
    for j in range(normals.shape[0]):
        n0, n1, n2, offset = normals[j, 0], normals[j, 1], normals[j, 2], offsets[j]
        for i in range(m):
            o[i] += ((c0[i] * n0 + c1[i] * n1) + c2[i] * n2) >= offset


@njit(cache=True)
def _plane_offsets(origins, normals):
    offsets = np.empty(normals.shape[0])
    for j in range(normals.shape[0]):
        offsets[j] = (origins[j, 0] * normals[j, 0] + origins[j, 1] * normals[j, 1]) + origins[j, 2] * normals[j, 2]
    return offsets


@njit(cache=True)
def slab_sums(points, origins, normals, weights, k):
    """((k,) the sum of the ``weights`` of each slab's points, (k, 3) the sum of weight times point):
    the slab test of the skeleton source's ``slab_of`` (how many of the planes, ``origins`` and unit
    ``normals`` (k - 1, 3), a point lies on or in front of) and the sums in one pass over the points,
    added in their order (as its ``np.bincount`` and sparse product add them: the same bits)."""
    offsets = _plane_offsets(origins, normals)
    total = np.zeros(k)
    sums = np.zeros((k, 3))
    a = points.shape[0]
    columns = np.empty((3, _SLAB_BLOCK))
    slab = np.empty(_SLAB_BLOCK, dtype=np.int64)
    for s in range(0, a, _SLAB_BLOCK):
        e = min(a, s + _SLAB_BLOCK)
        _slab_block(points, s, e, normals, offsets, columns, slab)
        for i in range(e - s):
            g, w = slab[i], weights[s + i]
            total[g] += w
            sums[g, 0] += w * points[s + i, 0]
            sums[g, 1] += w * points[s + i, 1]
            sums[g, 2] += w * points[s + i, 2]
    return total, sums
