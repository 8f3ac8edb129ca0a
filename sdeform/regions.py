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
    """(n,) signed distances of points to the plane through ``origin`` with unit ``normal``:
    ``x.n - o.n``, summed by coordinates in order (the same bits as the compiled pass)."""
    normal = np.asarray(normal, dtype=np.float64)
    normal = normal / np.linalg.norm(normal)
    origin = np.asarray(origin, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    # by coordinates, no (n, 3) temporary; not a matrix-vector product, whose threads cost more
    # than the product on a loaded machine and whose rounding is the library's
    out = points[:, 0] * normal[0]
    out += points[:, 1] * normal[1]
    out += points[:, 2] * normal[2]
    out -= origin[0] * normal[0] + origin[1] * normal[1] + origin[2] * normal[2]
    return out


def touching(mesh: Mesh, mask: np.ndarray) -> np.ndarray:
    """(n,) bool: the vertices with an edge to a ``mask`` vertex (compiled from the mask's rows,
    else one sparse product: the same set)."""
    mask = np.asarray(mask, dtype=bool)
    adj = mesh.vertex_adjacency
    kernel = setup_kernel("touching", mesh.n_vertices)
    if kernel is not None:
        return kernel(adj.indptr, adj.indices, mask)
    return np.asarray(adj @ mask.astype(np.int8)).ravel() > 0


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
    n = mesh.n_vertices
    if 3 * np.count_nonzero(inside) > n:  # most of the mesh: a sweep in index order is cheaper
        sweep = setup_kernel("seeded_components", n)
        if sweep is not None:
            adj = mesh.vertex_adjacency
            return sweep(adj.indptr, adj.indices, inside, np.broadcast_to(np.int8(0), n), seeds)
    if setup_kernel("ring_distances", n) is not None:  # a search costs what it reaches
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


def label_sides(mesh: Mesh, roi: np.ndarray, start_value: np.ndarray, end_value: np.ndarray,
                compiled: bool | None = None) -> np.ndarray:
    """(n,) int8 region labels: ROI, or START / END by which side each vertex is reached from.

    Vertices outside the ROI are flooded over the topology from the ROI's
    border (algorithm 3): a border vertex behind the first plane
    (``start_value < end_value``) seeds START, else END; every other vertex
    takes the side whose seeds are fewer rings away through outside
    vertices, and where both sides' seeds are as near, the seeds' rule
    decides (START where ``start_value < end_value``): the labels depend on
    the mesh's shape and topology, never on its vertex order (docs/math.md,
    Segmentation). Components the flood never reaches are labelled per
    component by which plane they lie farther behind on average. Compiled
    (one breadth-first search from both sides' seeds), else scipy's shortest
    paths from each side's seeds: the same labels (``compiled`` forces one or
    the other).
    """
    n = mesh.n_vertices
    roi = np.asarray(roi, dtype=bool)
    start_value = np.ascontiguousarray(start_value, dtype=np.float64)
    end_value = np.ascontiguousarray(end_value, dtype=np.float64)
    if roi.all():
        region = np.full(n, ROI, dtype=np.int8)
        return region
    adj = mesh.vertex_adjacency
    kernel = setup_kernel("side_labels", n, compiled)
    if kernel is not None:
        region, unreached = kernel(adj.indptr, adj.indices, roi, start_value, end_value, mesh.components, ROI,
                                   START, END)
    else:
        region = np.full(n, END, dtype=np.int8)
        region[roi] = ROI
        outside = ~roi
        # the border: outside vertices with an edge to the ROI
        border = outside & touching(mesh, roi)
        behind_start = start_value < end_value
        seed_start = border & behind_start
        seed_end = border & ~behind_start
        graph = _restricted_graph(mesh, outside)
        d_start = _rings_of(graph, np.flatnonzero(seed_start))
        d_end = _rings_of(graph, np.flatnonzero(seed_end))
        take_start = outside & (d_start < np.inf) & ((d_start < d_end) | ((d_start == d_end) & behind_start))
        region[take_start] = START
        unreached = outside & (d_start == np.inf) & (d_end == np.inf)
    if unreached.any():
        idx = np.flatnonzero(unreached)
        comps = mesh.components[idx]
        behind = (start_value - end_value)[idx]
        uniq, inv = np.unique(comps, return_inverse=True)
        mean = np.bincount(inv, weights=behind) / np.bincount(inv)
        region[idx] = np.where(mean[inv] < 0, START, END)
    return region


def _rings_of(graph: sp.csr_matrix, seeds: np.ndarray) -> np.ndarray:
    """(n,) float64 rings from the nearest of ``seeds`` along out-edges of ``graph`` (inf where none reaches)."""
    if seeds.size == 0:
        return np.full(graph.shape[0], np.inf)
    return csgraph.dijkstra(graph, directed=True, indices=seeds, unweighted=True, min_only=True)


def segment_between_planes(mesh: Mesh, origin0, normal0, origin1, normal1, seeds,
                           tolerance: float = 1e-9, path: np.ndarray | None = None,
                           camera=None) -> np.ndarray:
    """(n,) int8 START / ROI / END labels for a handle between two cutting planes.

    Both normals face the ROI. The ROI is grown from ``seeds`` over vertices
    on the positive side of both planes (within ``tolerance`` times the
    bounding radius), the rest labelled by flooding. With ``path`` (the
    stroke the ROI was drawn along, in order: pixels of ``camera``, or model
    coordinates without one), the ROI keeps only what lies along the path
    (:func:`cut_along_path`).
    """
    v = mesh.vertices
    tol = tolerance * mesh.radius
    planes = setup_kernel("between_planes", mesh.n_vertices)
    if planes is not None:  # one pass: the same values as plane_values'
        o0, o1 = (np.asarray(o, dtype=np.float64) for o in (origin0, origin1))
        n0, n1 = (np.asarray(m, dtype=np.float64) / np.linalg.norm(np.asarray(m, dtype=np.float64))
                  for m in (normal0, normal1))
        s0, s1, inside = planes(np.ascontiguousarray(v, dtype=np.float64), o0, n0, o1, n1, tol, mesh.referenced)
    else:
        s0 = plane_values(v, origin0, normal0)
        s1 = plane_values(v, origin1, normal1)
        inside = (s0 >= -tol) & (s1 >= -tol) & mesh.referenced
    roi = grow_region(mesh, inside, seeds)
    if path is not None:
        roi = cut_along_path(mesh, roi, seeds, path, camera)
    return label_sides(mesh, roi, s0, s1)


#: The path of :func:`cut_along_path` is cut into this many bands ...
PATH_BANDS = 32
#: ... each at least this many of the ROI's long edges (95th percentile) long.
MIN_BAND_EDGES = 3.0
#: A piece left out is put back when this share of its vertices border kept ones (a sliver).
THIN_SHARE = 0.25


def _path_samples(path: np.ndarray, width: float) -> np.ndarray:
    """(k, d) points every ``width`` along ``path`` (arc length), its ends included."""
    path = np.asarray(path, dtype=np.float64)
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    at = np.linspace(0.0, along[-1], max(int(np.ceil(along[-1] / width)) + 1, 1))
    return np.stack([np.interp(at, along, path[:, i]) for i in range(path.shape[1])], axis=1)


def _view(camera) -> np.ndarray:
    """(15,) eye, right, up, forward, focal, half width, half height: a camera as :func:`pixel_bands` takes it."""
    right, up, forward = (np.asarray(b, dtype=np.float64) for b in camera.basis)
    return np.concatenate([np.asarray(camera.eye, dtype=np.float64), right, up, forward,
                           [camera.focal, 0.5 * camera.width, 0.5 * camera.height]])


def _pixels(view: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a, 2) pixels and (a,) depths of ``points`` through ``view`` (:func:`_view`), summed coordinate by
    coordinate (the compiled ``pixel_bands`` sums the same way, so both give the same bits;
    Camera.project's matrix products may differ from them in the last bit)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p0, p1, p2 = p[:, 0] - view[0], p[:, 1] - view[1], p[:, 2] - view[2]
    depth = p0 * view[9] + p1 * view[10] + p2 * view[11]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = view[12] * (p0 * view[3] + p1 * view[4] + p2 * view[5]) / depth + view[13]
        y = -view[12] * (p0 * view[6] + p1 * view[7] + p2 * view[8]) / depth + view[14]
    return np.stack([x, y], axis=1), depth


def pixel_bands(vertices: np.ndarray, rows: np.ndarray, view: np.ndarray, samples: np.ndarray,
                compiled: bool | None = None) -> np.ndarray:
    """(r,) int64 the nearest of ``samples`` ((k, 2) pixels, the first of equals) to each vertex of
    ``rows`` seen through ``view`` (:func:`_view`); -1 for a vertex not in front of the eye.
    Compiled in one pass, or numpy (:func:`_pixels`, :func:`nearest_sample`): the same bands."""
    kernel = setup_kernel("pixel_bands", len(rows), compiled)
    if kernel is not None:
        return kernel(vertices, np.asarray(rows, dtype=np.int64), view, np.ascontiguousarray(samples))
    pixels, depth = _pixels(view, vertices[rows])
    band = np.full(len(rows), -1, dtype=np.int64)
    ahead = depth > 0
    band[ahead] = nearest_sample(pixels[ahead], samples, compiled=False)
    return band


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
                   camera=None, compiled: bool | None = None) -> np.ndarray:
    """(n,) bool: the part of ``roi`` that lies along ``path``, not beside it.

    A region grown over the topology between two cutting planes also takes
    in a part that joins the drawn one only outside the stretch where it
    lies: the far fore leg of a horse seen from the side, reached from the
    near leg through the chest, lies between the same planes; so does the
    other leg of a stroke down one leg from the hip. So the ROI is cut into
    bands across the path (``path``: (p, 2) pixels of ``camera`` the stroke
    was drawn along, or (p, 3) model coordinates without a camera): about
    ``PATH_BANDS`` bands, each at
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

    Compiled (the bands in one pass, then :func:`keep_along_bands` in one sweep), else numpy and
    scipy: the same vertices (``compiled`` forces one or the other).
    """
    roi = np.asarray(roi, dtype=bool)
    seeds = np.asarray(seeds, dtype=np.int64)
    seeds = seeds[roi[seeds]]
    idx = np.flatnonzero(roi)
    path = np.asarray(path, dtype=np.float64)
    if idx.size == 0 or seeds.size == 0 or len(path) < 2:
        return roi
    view = None if camera is None else _view(camera)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    width = max(length / PATH_BANDS, MIN_BAND_EDGES * _long_edge_length(mesh, idx, view, compiled))
    if not width > 0 or length < 2 * width:
        return roi  # too short a path for two bands: nothing lies beside it
    samples = _path_samples(path, width)
    compiled = setup_kernel("band_cut", idx.size, compiled) is not None
    # each vertex's band: -2 outside the ROI, -1 for a vertex behind the eye (no pixel: it stays)
    code = np.empty(mesh.n_vertices, dtype=np.int8 if len(samples) < 127 else np.int32)
    if camera is not None and compiled:
        setup_kernel("pixel_band_codes")(mesh.vertices, idx, view, samples, code)
    else:
        code.fill(-2)
        code[idx] = (nearest_sample(mesh.vertices[idx], samples, compiled) if camera is None
                     else pixel_bands(mesh.vertices, idx, view, samples, compiled))
    return keep_along_bands(mesh, code, seeds, compiled)


def keep_along_bands(mesh: Mesh, code: np.ndarray, seeds: np.ndarray, compiled: bool | None = None) -> np.ndarray:
    """(n,) bool: what :func:`cut_along_path` keeps of a ROI cut into bands: ``code`` (n,) integers,
    -2 outside the ROI, -1 a ROI vertex without a band (kept), else its band (0, 1, ... along the
    path); ``seeds`` the ROI's seed vertices.

    A vertex is kept when it is connected to a seed by edges whose two ends lie in one window of
    two bands, ``(band + shift) // 2`` for shift 0 or 1; a piece of the rest (connected through
    left-out vertices) with at least ``THIN_SHARE`` of its vertices next to kept ones is kept too.
    Compiled, one sweep over the mesh (:func:`sdeform._setup_jit.band_cut`), or numpy and scipy,
    window by window: the same vertices (``compiled`` forces one or the other)."""
    code = np.asarray(code)
    seeds = np.asarray(seeds, dtype=np.int64)
    roi = code != -2
    seeds = seeds[roi[seeds]]
    kernel = setup_kernel("band_cut", mesh.n_vertices, compiled)
    if kernel is not None:
        adj = mesh.vertex_adjacency
        return kernel(adj.indptr, adj.indices, code, seeds, adj.has_sorted_indices, THIN_SHARE)
    idx = np.flatnonzero(roi)
    band = code[idx].astype(np.int64)
    placed = band >= 0
    kept = np.zeros(mesh.n_vertices, dtype=bool)
    kept[idx[~placed]] = True
    window = np.full(mesh.n_vertices, -1, dtype=np.int32)
    for shift in (0, 1):
        window[idx] = np.where(placed, (band + shift) // 2, -1)
        kept |= reach_within_windows(mesh, window, seeds, compiled=False)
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


def _long_edge_length(mesh: Mesh, rows: np.ndarray, view: np.ndarray | None = None,
                      compiled: bool | None = None) -> float:
    """The 95th percentile length of the edges from ``rows`` (at most ``EDGE_SAMPLE`` of them,
    evenly spread): between their ends' pixels through ``view`` (:func:`_view`), or in model
    space without one. Compiled, or numpy: the same lengths."""
    kernel = setup_kernel("edge_lengths", rows.size, compiled)
    rows = rows[::max(1, rows.size // EDGE_SAMPLE)]
    adj = mesh.vertex_adjacency
    v = mesh.vertices
    if kernel is not None:
        lengths = kernel(v, adj.indptr, adj.indices, np.ascontiguousarray(rows, dtype=np.int64),
                         np.zeros(15) if view is None else view, view is not None)
    else:
        pos, _, length = _row_entries(adj, rows)
        ends = np.concatenate([v[np.repeat(rows, length)], v[adj.indices[pos]]])
        if view is not None:
            ends = _pixels(view, ends)[0]
        lengths = np.linalg.norm(ends[:pos.size] - ends[pos.size:], axis=1)
    lengths = lengths[np.isfinite(lengths)]
    return float(np.percentile(lengths, 95)) if lengths.size else 0.0


def _pieces(mesh: Mesh, mask: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(r,) int64 the piece of ``mask`` (connected through ``mask`` vertices) each of its vertices
    ``rows`` lies in, numbered 0, 1, ...: the strong components of the restricted graph, whose
    outside rows (edges into the mask only, none back) are components of their own."""
    labels = csgraph.connected_components(_restricted_graph(mesh, mask), directed=True,
                                          connection="strong")[1][rows]
    return np.unique(labels, return_inverse=True)[1]


def reach_within_windows(mesh: Mesh, window: np.ndarray, seeds: np.ndarray,
                         compiled: bool | None = None) -> np.ndarray:
    """(n,) bool: the vertices connected to a seed by edges whose two ends share a ``window`` number
    ((n,) int32; negative: never entered). Compiled, one breadth-first search, or where most of the
    mesh is in a window one sweep in index order (as :func:`grow_region`); else scipy's components
    of that graph: the same vertices (``compiled`` forces one or the other)."""
    window = np.asarray(window, dtype=np.int32)
    seeds = np.asarray(seeds, dtype=np.int64)
    n = mesh.n_vertices
    kernel = setup_kernel("window_reach", n, compiled)
    adj = mesh.vertex_adjacency
    allowed = window >= 0
    if kernel is not None:
        if 3 * np.count_nonzero(allowed) > n:
            return setup_kernel("seeded_components", n, compiled)(adj.indptr, adj.indices, allowed, window, seeds)
        return kernel(adj.indptr, adj.indices, window, seeds)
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
