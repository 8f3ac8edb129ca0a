"""Segmentation over the mesh topology: growing a ROI between two planes and
labelling the rest by the side it is reached from (thesis algorithms 2, 3)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from .compiled import setup_kernel
from .mesh import Mesh
from .protocols import END, ROI, START


def plane_values(points: np.ndarray, origin, normal) -> np.ndarray:
    """(n,) signed distances of points to the plane through ``origin`` with unit ``normal``."""
    normal = np.asarray(normal, dtype=np.float64)
    normal = normal / np.linalg.norm(normal)
    # x.n - o.n: one matrix-vector product, no (n, 3) temporary
    return np.asarray(points, dtype=np.float64) @ normal - float(np.dot(np.asarray(origin, dtype=np.float64), normal))


def grow_region(mesh: Mesh, inside: np.ndarray, seeds) -> np.ndarray:
    """(n,) bool: the vertices ``inside`` connected to a seed through inside vertices.

    This is algorithm 2 done at once: a breadth-first search over the vertex
    graph restricted to inside vertices, from the seeds. Growing over
    topology is what keeps out parts of the mesh that lie between the planes
    but are not reached from the stroke (the far horse leg).
    """
    inside = np.asarray(inside, dtype=bool)
    seeds = np.asarray(seeds, dtype=np.int64)
    seeds = seeds[inside[seeds]]
    if seeds.size == 0:
        return np.zeros(mesh.n_vertices, dtype=bool)
    if setup_kernel("ring_distances", mesh.n_vertices) is not None:
        return ring_distances(mesh, inside, seeds) >= 0
    # the search only expands inside vertices; the outside neighbours it
    # touches on the way are dropped by the mask
    return _reach(_outgoing_graph(mesh, inside), seeds) & inside


def ring_distances(mesh: Mesh, allowed: np.ndarray, seeds: np.ndarray, compiled: bool | None = None) -> np.ndarray:
    """(n,) int32 ring index of every vertex from the nearest of ``seeds`` through ``allowed`` vertices
    only (-1 where none reaches it; seeds not allowed are dropped).

    Compiled, one first-in-first-out breadth-first search over the vertex graph (its cost is what it
    reaches); else scipy's unweighted shortest paths on the graph restricted to ``allowed``: the
    same integers (``compiled`` forces one or the other).
    """
    allowed = np.asarray(allowed, dtype=bool)
    seeds = np.asarray(seeds, dtype=np.int64)
    seeds = seeds[allowed[seeds]]
    kernel = setup_kernel("ring_distances", mesh.n_vertices, compiled)
    adj = mesh.vertex_adjacency
    if kernel is not None:
        return kernel(adj.indptr, adj.indices, allowed, seeds)
    dist = np.full(mesh.n_vertices, -1, dtype=np.int32)
    if seeds.size:
        found = csgraph.dijkstra(_restricted_graph(mesh, allowed), directed=True, indices=seeds, unweighted=True,
                                 min_only=True)
        reached = np.isfinite(found)
        dist[reached] = found[reached].astype(np.int32)
    return dist


#: Breadth-first searches tried before :func:`_reach` labels all components instead.
_MAX_SEARCHES = 8


def _reach(graph: sp.csr_matrix, seeds: np.ndarray) -> np.ndarray:
    """(n,) bool: vertices reached from any of ``seeds`` along out-edges of ``graph``.

    ``graph`` is a :func:`_restricted_graph` or an :func:`_outgoing_graph`:
    symmetric among the vertices the search may expand, so reaching is being
    connected.

    One breadth-first search per component holding seeds (usually one): its
    cost is the size of what it reaches, where labelling every component
    costs the whole graph plus a transpose. Seeds spread over many
    components fall back to the component labels.
    """
    reached = np.zeros(graph.shape[0], dtype=bool)
    pending = np.asarray(seeds, dtype=np.int64)
    for _ in range(_MAX_SEARCHES):
        if pending.size == 0:
            return reached
        # directed=True: along out-edges, without the transposed copy the
        # undirected search builds
        reached[csgraph.breadth_first_order(graph, int(pending[0]), directed=True,
                                            return_predecessors=False)] = True
        pending = pending[~reached[pending]]
    if pending.size:
        # strong components: a vertex outside the searched set has edges one way only
        # (out of it in a restricted graph, into it in an outgoing one), so it stays alone
        _, labels = csgraph.connected_components(graph, directed=True, connection="strong")
        hit = np.zeros(labels.max() + 1, dtype=bool)
        hit[labels[pending]] = True
        reached |= hit[labels]
    return reached


def _row_entries(adj: sp.csr_matrix, rows: np.ndarray):
    """Positions in ``adj.indices`` of the given rows' entries, row after row, with each
    row's offset into that list and its length."""
    start = adj.indptr[rows]
    length = adj.indptr[rows + 1] - start
    offset = np.zeros(rows.size, dtype=np.intp)
    np.cumsum(length[:-1], out=offset[1:])
    pos = np.arange(int(length.sum()), dtype=np.intp)  # each row's start plus 0 .. length-1
    pos += np.repeat(start - offset, length)
    return pos, offset, length


def _restricted_graph(mesh: Mesh, mask: np.ndarray) -> sp.csr_matrix:
    """(n, n) adjacency with only the edges that end in ``mask`` (no re-indexing).

    Rows of mask vertices hold exactly their edges to other mask vertices.
    Rows outside the mask may keep their edges into it (a large mask skips
    the row filter): nothing reaches those rows from the mask, so searches
    from mask vertices along out-edges (``directed=True``) see exactly the
    graph restricted to the mask. Built from the cached CSR arrays, no COO
    build and no sort; a small mask only visits its own rows' entries. The
    data are a view of the mesh's cached float64 ones, the type scipy's
    graph routines work in (any other is converted per call).
    """
    adj = mesh.vertex_adjacency
    n = mesh.n_vertices
    rows = np.flatnonzero(mask)
    if 4 * rows.size > n:
        keep = np.take(mask, mesh.adjacency_columns)
        indices = adj.indices[keep]
        # kept entries per row: its neighbours in the mask
        indptr = np.zeros(n + 1, dtype=adj.indptr.dtype)
        np.cumsum(adj @ mask.astype(np.int32), out=indptr[1:])
    else:
        pos, offset, length = _row_entries(adj, rows)
        cols = adj.indices[pos]
        keep = np.take(mask, cols)
        indices = cols[keep]
        kept = np.zeros(pos.size + 1, dtype=np.intp)
        np.cumsum(keep, out=kept[1:])
        per_row = kept[offset + length] - kept[offset]
        indptr = np.zeros(n + 1, dtype=adj.indptr.dtype)
        indptr[rows + 1] = per_row
        np.cumsum(indptr, out=indptr)
    return sp.csr_matrix((mesh.adjacency_ones[:indices.size], indices, indptr), shape=(n, n))


def _mixed_graph(mesh: Mesh, mask: np.ndarray) -> sp.csr_matrix:
    """The vertex graph restricted to ``mask`` for a search from mask vertices: compiled, only the
    mask's rows (the others are never reached from it), else :func:`_restricted_graph`. Either
    way the mask's rows hold exactly their edges inside it, in the same order."""
    kernel = setup_kernel("restricted_rows", mesh.n_vertices)
    if kernel is None:
        return _restricted_graph(mesh, mask)
    adj = mesh.vertex_adjacency
    indptr, indices = kernel(adj.indptr, adj.indices, np.asarray(mask, dtype=bool))
    n = mesh.n_vertices
    return sp.csr_matrix((mesh.adjacency_ones[:indices.size], indices, indptr), shape=(n, n))


def _outgoing_graph(mesh: Mesh, mask: np.ndarray) -> sp.csr_matrix:
    """(n, n) adjacency keeping every edge of the mask's vertices and none of the others'.

    A directed search from mask vertices expands only mask vertices: it
    reaches the mask's component(s) plus the outside vertices next to them,
    which the caller masks out. Cheaper than :func:`_restricted_graph` (a row
    filter only, whole rows at a time); the data are the cached ones.
    """
    adj = mesh.vertex_adjacency
    n = mesh.n_vertices
    rows = np.flatnonzero(mask)
    indptr = np.zeros(n + 1, dtype=adj.indptr.dtype)
    if 4 * rows.size > n:
        indices = adj.indices[np.repeat(mask, mesh.degrees)]
        np.cumsum(np.where(mask, mesh.degrees, 0), out=indptr[1:])
    else:
        pos, _, length = _row_entries(adj, rows)
        indices = adj.indices[pos]
        indptr[rows + 1] = length
        np.cumsum(indptr, out=indptr)
    return sp.csr_matrix((mesh.adjacency_ones[:indices.size], indices, indptr), shape=(n, n))


def label_sides(mesh: Mesh, roi: np.ndarray, start_value: np.ndarray, end_value: np.ndarray) -> np.ndarray:
    """(n,) int8 region labels: ROI, or START / END by which side each vertex is reached from.

    Vertices outside the ROI are flooded over the topology from the ROI's
    border (algorithm 3): a border vertex behind the first plane
    (``start_value < end_value``) seeds START, else END; every other vertex
    takes the label of the nearest seed in rings. Components the flood
    never reaches are labelled per component by which plane they lie
    farther behind on average.
    """
    n = mesh.n_vertices
    roi = np.asarray(roi, dtype=bool)
    region = np.full(n, END, dtype=np.int8)
    region[roi] = ROI
    outside = ~roi
    if not outside.any():
        return region
    # the border: outside vertices with an edge to the ROI
    border = outside & (np.asarray(mesh.vertex_adjacency @ roi.astype(np.int32)).ravel() > 0)
    seed_start = border & (start_value < end_value)
    seed_end = border & ~seed_start
    idx = np.flatnonzero(outside)
    # What each side's seeds reach over the outside: most vertices are reached
    # from one side only and take its label at once; the flood (one search from
    # all seeds, each vertex taking its nearest seed's side) runs only where
    # both sides reach.
    components = setup_kernel("seed_components", n)
    if components is not None:  # one compiled search per piece of the outside the seeds reach
        adj = mesh.vertex_adjacency
        seeds = np.flatnonzero(border)
        comp = components(adj.indptr, adj.indices, outside, seeds)
        pieces = np.zeros(int(comp.max(initial=-1)) + 2, dtype=bool)  # by piece + 1: unreached at 0
        pieces[comp[seeds[seed_start[seeds]]] + 1] = True
        from_start = pieces[comp + 1]
        pieces[:] = False
        pieces[comp[seeds[seed_end[seeds]]] + 1] = True
        from_end = pieces[comp + 1]
    else:
        graph = _restricted_graph(mesh, outside)
        from_start = _reach(graph, np.flatnonzero(seed_start))
        from_end = _reach(graph, np.flatnonzero(seed_end))
    label = np.where(from_start[idx], START, END).astype(np.int8)
    mixed = from_start & from_end
    if mixed.any():
        # (the nearest seed's side where both are as near is the search's order: scipy's, kept as it
        # was; what both sides reach is whole components of the outside, the same graph there)
        seeds = np.flatnonzero(border & mixed)
        _, _, source = csgraph.dijkstra(_mixed_graph(mesh, mixed), directed=True, indices=seeds,
                                        unweighted=True, min_only=True, return_predecessors=True)
        m = mixed[idx]
        label[m] = np.where(seed_start[source[idx[m]]], START, END)
    unreached = ~(from_start | from_end)[idx]
    if unreached.any():
        comps = mesh.components[idx[unreached]]
        behind = (start_value - end_value)[idx[unreached]]
        uniq, inv = np.unique(comps, return_inverse=True)
        mean = np.bincount(inv, weights=behind) / np.bincount(inv)
        label[unreached] = np.where(mean[inv] < 0, START, END)
    region[idx] = label
    return region


def segment_between_planes(mesh: Mesh, origin0, normal0, origin1, normal1, seeds,
                           tolerance: float = 1e-9, path: np.ndarray | None = None,
                           to_path_space=None) -> np.ndarray:
    """(n,) int8 START / ROI / END labels for a handle between two cutting planes.

    Both normals face the ROI. The ROI is grown from ``seeds`` over vertices
    on the positive side of both planes (within ``tolerance`` times the
    bounding radius), the rest labelled by flooding. With ``path`` (the
    stroke the ROI was drawn along, in order, in the coordinates
    ``to_path_space`` maps points to), the ROI keeps only what lies along the
    path (:func:`cut_along_path`).
    """
    v = mesh.vertices
    s0 = plane_values(v, origin0, normal0)
    s1 = plane_values(v, origin1, normal1)
    tol = tolerance * mesh.radius
    inside = (s0 >= -tol) & (s1 >= -tol) & mesh.referenced
    roi = grow_region(mesh, inside, seeds)
    if path is not None:
        roi = cut_along_path(mesh, roi, seeds, path, to_path_space)
    return label_sides(mesh, roi, s0, s1)


#: The path of :func:`cut_along_path` is cut into this many bands ...
PATH_BANDS = 32
#: ... each at least this many of the ROI's long edges (95th percentile) long.
MIN_BAND_EDGES = 3.0
#: A piece left out is put back when this share of its vertices border kept ones (a sliver).
THIN_SHARE = 0.25


def path_bands(points: np.ndarray, path: np.ndarray, width: float, compiled: bool | None = None) -> np.ndarray:
    """(a,) int64 band of each of ``points`` along ``path`` (both (., d)): the index of the nearest of
    the samples placed every ``width`` along it (arc length; the first of equals), so band k lies
    about k * width along it."""
    path = np.asarray(path, dtype=np.float64)
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    at = np.linspace(0.0, along[-1], max(int(np.ceil(along[-1] / width)) + 1, 1))
    samples = np.stack([np.interp(at, along, path[:, i]) for i in range(path.shape[1])], axis=1)
    return nearest_sample(np.asarray(points, dtype=np.float64), samples, compiled)


#: Points per block of the numpy nearest-sample search (a block's distances to every sample at once).
_NEAREST_BLOCK = 16_384


def nearest_sample(points: np.ndarray, samples: np.ndarray, compiled: bool | None = None) -> np.ndarray:
    """(a,) int64 index of the nearest of a few ``samples`` (k, d) to each of ``points`` (a, d), the
    first of equals. Compiled, or numpy by blocks: the same indices."""
    kernel = setup_kernel("nearest_sample", len(points), compiled)
    if kernel is not None:
        return kernel(np.ascontiguousarray(points), np.ascontiguousarray(samples))
    out = np.empty(len(points), dtype=np.int64)
    for start in range(0, len(points), _NEAREST_BLOCK):
        block = points[start:start + _NEAREST_BLOCK]
        squared = ((block[:, None, :] - samples[None, :, :]) ** 2).sum(axis=2)
        out[start:start + len(block)] = np.argmin(squared, axis=1)
    return out


def cut_along_path(mesh: Mesh, roi: np.ndarray, seeds: np.ndarray, path: np.ndarray,
                   to_path_space=None) -> np.ndarray:
    """(n,) bool: the part of ``roi`` that lies along ``path``, not beside it.

    A region grown over the topology between two cutting planes also takes
    in a part that joins the drawn one only outside the stretch where it
    lies: the far fore leg of a horse seen from the side, reached from the
    near leg through the chest, lies between the same planes; so does the
    other leg of a stroke down one leg from the hip. So the ROI is cut into
    bands across the path (``path``: (p, d) points the stroke was drawn
    along, in the coordinates ``to_path_space`` maps (a, 3) points to, e.g.
    pixels; None: model coordinates): about ``PATH_BANDS`` bands, each at
    least ``MIN_BAND_EDGES`` long edges of the ROI long, so that a ring
    around a limb stays connected inside one. A vertex is kept when, within
    a window of two neighbouring bands around it, it is connected to a seed:
    every band of the near leg is (its ring holds seeds), the far leg's are
    not. Windows of two bands, in two staggered series, keep a piece cut off
    inside one band whenever the next band joins it to a seed. A piece left
    out that is a sliver (at least ``THIN_SHARE`` of its vertices next to
    kept ones: bands narrow on the concave side of a curved path, far from
    it) is put back. The rest lie outside the ROI, and algorithm 3 gives
    them their side like any other vertex there (:func:`label_sides`).
    """
    roi = np.asarray(roi, dtype=bool)
    seeds = np.asarray(seeds, dtype=np.int64)
    seeds = seeds[roi[seeds]]
    idx = np.flatnonzero(roi)
    path = np.asarray(path, dtype=np.float64)
    if idx.size == 0 or seeds.size == 0 or len(path) < 2:
        return roi
    space = (lambda p: p) if to_path_space is None else to_path_space
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    width = max(length / PATH_BANDS, MIN_BAND_EDGES * _long_edge_length(mesh, idx, space))
    if not width > 0 or length < 2 * width:
        return roi  # too short a path for two bands: nothing lies beside it
    coords = space(mesh.vertices[idx])
    placed = np.isfinite(coords).all(axis=1)  # (a point behind a camera has no pixel: it stays)
    band = np.zeros(idx.size, dtype=np.int64)
    band[placed] = path_bands(coords[placed], path, width)
    kept = np.zeros(mesh.n_vertices, dtype=bool)
    kept[idx[~placed]] = True
    window = np.full(mesh.n_vertices, -1, dtype=np.int32)
    for shift in (0, 1):
        window[idx] = np.where(placed, (band + shift) // 2, -1)
        kept |= reach_within_windows(mesh, window, seeds)
        if kept[idx].all():
            return kept
    rows = np.flatnonzero(roi & ~kept)
    adj = mesh.vertex_adjacency
    pos, _, count = _row_entries(adj, rows)
    touching = np.bincount(np.repeat(np.arange(rows.size), count), weights=kept[adj.indices[pos]],
                           minlength=rows.size) > 0
    piece_of = _pieces(mesh, roi & ~kept, rows)
    share = np.bincount(piece_of, weights=touching) / np.bincount(piece_of)
    kept[rows[share[piece_of] >= THIN_SHARE]] = True
    return kept


#: Edges of at most this many ROI vertices (evenly spread) measure the ROI's edge length.
EDGE_SAMPLE = 2_000


def _long_edge_length(mesh: Mesh, rows: np.ndarray, space) -> float:
    """The 95th percentile length, in the coordinates ``space`` maps points to, of the edges
    from ``rows`` (at most ``EDGE_SAMPLE`` of them, evenly spread)."""
    rows = rows[::max(1, rows.size // EDGE_SAMPLE)]
    adj = mesh.vertex_adjacency
    pos, _, length = _row_entries(adj, rows)
    if pos.size == 0:
        return 0.0
    v = mesh.vertices
    ends = space(np.concatenate([v[np.repeat(rows, length)], v[adj.indices[pos]]]))
    lengths = np.linalg.norm(ends[:pos.size] - ends[pos.size:], axis=1)
    lengths = lengths[np.isfinite(lengths)]
    return float(np.percentile(lengths, 95)) if lengths.size else 0.0


def _pieces(mesh: Mesh, mask: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(r,) int64 the connected piece of ``mask`` each of its vertices ``rows`` (ascending) lies in,
    numbered 0, 1, ... in the order of their first vertex."""
    kernel = setup_kernel("seed_components", mesh.n_vertices)
    if kernel is not None:
        adj = mesh.vertex_adjacency
        labels = kernel(adj.indptr, adj.indices, mask, rows)[rows]
    else:
        labels = csgraph.connected_components(_restricted_graph(mesh, mask), directed=True,
                                              connection="weak")[1][rows]
    _, first, piece_of = np.unique(labels, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[piece_of]


def reach_within_windows(mesh: Mesh, window: np.ndarray, seeds: np.ndarray,
                         compiled: bool | None = None) -> np.ndarray:
    """(n,) bool: the vertices connected to a seed by edges whose two ends share a ``window`` number
    ((n,) int32; negative: never entered). Compiled, one breadth-first search; else scipy's
    components of that graph: the same vertices (``compiled`` forces one or the other)."""
    window = np.asarray(window, dtype=np.int32)
    seeds = np.asarray(seeds, dtype=np.int64)
    kernel = setup_kernel("window_reach", mesh.n_vertices, compiled)
    adj = mesh.vertex_adjacency
    if kernel is not None:
        return kernel(adj.indptr, adj.indices, window, seeds)
    allowed = window >= 0
    rows = np.flatnonzero(allowed)
    pos, _, length = _row_entries(adj, rows)
    cols = adj.indices[pos]
    src = np.repeat(rows, length)
    keep = allowed[cols] & (window[cols] == window[src])
    n = mesh.n_vertices
    graph = sp.csr_matrix((np.ones(int(keep.sum()), dtype=np.int8), (src[keep], cols[keep])), shape=(n, n))
    _, labels = csgraph.connected_components(graph, directed=False)
    hit = np.zeros(labels.max() + 1, dtype=bool)
    hit[labels[seeds]] = True
    return hit[labels] & allowed


def vertex_rings(mesh: Mesh, seeds: np.ndarray, allowed: np.ndarray, max_rings: int) -> np.ndarray:
    """(n,) int64 breadth-first ring index from ``seeds`` through ``allowed`` vertices; -1 beyond.

    Ring 0 is the seeds; ring k the allowed vertices first reached from ring
    k-1 over an edge. Vertices not allowed are never entered, so a ring
    cannot bridge through them. One sparse product per ring.
    """
    seeds = np.asarray(seeds, dtype=bool) & np.asarray(allowed, dtype=bool)
    dist = np.full(mesh.n_vertices, -1, dtype=np.int64)
    dist[seeds] = 0
    frontier = seeds.astype(np.int8)
    adj = mesh.vertex_adjacency
    for ring in range(1, int(max_rings) + 1):
        new = (np.asarray(adj @ frontier).ravel() > 0) & (dist < 0) & allowed
        if not new.any():
            break
        dist[new] = ring
        frontier = new.astype(np.int8)
    return dist
