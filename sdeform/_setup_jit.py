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
def vertex_areas(vertices, faces, n_vertices):
    """(n,) a third of the area of each vertex's triangles, summed in face order (``np.bincount``'s)."""
    out = np.zeros(n_vertices)
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        e0, e1, e2 = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        g0, g1, g2 = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        n0 = e1 * g2 - e2 * g1
        n1 = e2 * g0 - e0 * g2
        n2 = e0 * g1 - e1 * g0
        third = 0.5 * math.sqrt(n0 * n0 + n1 * n1 + n2 * n2) / 3.0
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
def side_labels(indptr, indices, roi, start_value, end_value, roi_label, start_label, end_label):
    """(region (n,) int8, unreached (n,) bool) of :func:`sdeform.regions.label_sides` before its
    unreached components are labelled: the border (outside vertices with a ROI neighbour) seeds
    START where ``start_value < end_value``, else END; an outside vertex takes the side whose seeds
    are fewer rings away through outside vertices, and where both are as near, START where
    ``start_value < end_value``, else END (the seeds' rule); vertices no seed reaches are END
    and marked unreached.

    One breadth-first search from both sides' seeds: each vertex keeps its ring and the sides
    (bits 1: START, 2: END) whose seeds are that near, the union of those of its neighbours one
    ring nearer (all of them are expanded before it is). The border is found from the smaller of
    the ROI and the outside."""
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
    for i in range(tail):
        v = queue[i]
        sides[v] = 1 if start_value[v] < end_value[v] else 2
    head = 0
    while head < tail:
        v = queue[head]
        head += 1
        nxt = ring[v] + 1
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            if roi[w]:
                continue
            if ring[w] < 0:
                ring[w] = nxt
                sides[w] = sides[v]
                queue[tail] = w
                tail += 1
            elif ring[w] == nxt:
                sides[w] |= sides[v]
    region = np.empty(n, dtype=np.int8)
    unreached = np.zeros(n, dtype=np.bool_)
    for v in range(n):
        if roi[v]:
            region[v] = roi_label
        elif sides[v] == 1 or (sides[v] == 3 and start_value[v] < end_value[v]):
            region[v] = start_label
        else:
            region[v] = end_label
            if sides[v] == 0:
                unreached[v] = True
    return region, unreached


@njit(cache=True)
def seed_components(indptr, indices, allowed, seeds):
    """(n,) int32 which search reached each vertex (-1: none): from each allowed seed not reached
    yet, in order, a breadth-first search through ``allowed`` vertices. Vertices share a number
    exactly when they are connected through allowed vertices to the same seeds."""
    n = allowed.shape[0]
    comp = np.full(n, -1, dtype=np.int32)
    queue = np.empty(n, dtype=np.int32)
    label = 0
    for i in range(seeds.shape[0]):
        s = seeds[i]
        if not allowed[s] or comp[s] >= 0:
            continue
        comp[s] = label
        queue[0] = s
        head, tail = 0, 1
        while head < tail:
            v = queue[head]
            head += 1
            for j in range(indptr[v], indptr[v + 1]):
                w = indices[j]
                if comp[w] < 0 and allowed[w]:
                    comp[w] = label
                    queue[tail] = w
                    tail += 1
        label += 1
    return comp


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
def gather_rows(features, rows, out):
    """``out[i] = features[rows[i]]`` for (n, 7) float32 rows."""
    for i in range(rows.shape[0]):
        r = rows[i]
        for c in range(features.shape[1]):
            out[i, c] = features[r, c]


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


@njit(cache=True)
def pixel_bands(vertices, rows, view, samples):
    """(r,) int64 the nearest of ``samples`` (k, 2 pixels; the first of equals) to each vertex of
    ``rows`` seen through ``view`` (eye 3, right 3, up 3, forward 3, focal, half width, half height),
    -1 for a vertex not in front of the eye: the projection summed coordinate by coordinate, as
    regions.pixel_bands does with numpy."""
    out = np.empty(rows.shape[0], dtype=np.int64)
    k = samples.shape[0]
    e0, e1, e2 = view[0], view[1], view[2]
    for i in range(rows.shape[0]):
        v = rows[i]
        p0, p1, p2 = vertices[v, 0] - e0, vertices[v, 1] - e1, vertices[v, 2] - e2
        depth = p0 * view[9] + p1 * view[10] + p2 * view[11]
        if not depth > 0.0:
            out[i] = -1
            continue
        x = view[12] * (p0 * view[3] + p1 * view[4] + p2 * view[5]) / depth + view[13]
        y = -view[12] * (p0 * view[6] + p1 * view[7] + p2 * view[8]) / depth + view[14]
        best = np.inf
        arg = 0
        for j in range(k):
            dx = x - samples[j, 0]
            dy = y - samples[j, 1]
            s = dx * dx + dy * dy
            if s < best:
                best = s
                arg = j
        out[i] = arg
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
