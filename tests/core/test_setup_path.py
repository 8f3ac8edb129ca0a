"""The stroke-to-binding setup path against straightforward references.

The fast versions (brute-force nearest origin in chunks, restricted graphs
built from the CSR arrays, breadth-first reach instead of component labels,
affine local coordinates) must give exactly what the obvious
implementations give, on random inputs and on meshes in several pieces.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

import sdeform
import sdeform.compiled
from sdeform import regions
from sdeform.binding import assign_slabs, bind_vertices, local_maps, nearest_origin, slab_terms
from sdeform.curves import catmull_rom_tangents
from sdeform.frames import rest_frames
from sdeform.shapes import block


def pieces(n_pieces: int = 12, seed: int = 0) -> sdeform.Mesh:
    """Several shuffled, disjoint blocks: a mesh in many components with scattered vertex order."""
    rng = np.random.default_rng(seed)
    verts, faces, off = [], [], 0
    for i in range(n_pieces):
        b = block(size=(2.0, 1.0, 1.0), divisions=(6, 3, 3))
        verts.append(b.vertices + [3.0 * i, 0.0, 0.0])
        faces.append(b.faces + off)
        off += b.n_vertices
    v, f = np.concatenate(verts), np.concatenate(faces)
    perm = rng.permutation(len(v))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(v))
    return sdeform.Mesh(v[perm], inv[f])


@pytest.mark.parametrize("seed", range(5))
def test_nearest_origin_matches_a_kd_tree(seed):
    rng = np.random.default_rng(seed)
    origins = np.cumsum(rng.normal(size=(200, 3)), axis=0) * 3.0 + 1e3  # far from 0: centring matters
    points = origins.mean(0) + rng.normal(scale=20.0, size=(5000, 3))
    dist, ref = cKDTree(origins).query(points)
    got = nearest_origin(points, origins, chunk=97)
    # the nearest up to float32 rounding of squared distances in the points' extent
    extent = np.ptp(np.concatenate([points, origins]), axis=0).max()
    mine = np.linalg.norm(points - origins[got], axis=1)
    assert np.all(mine ** 2 - dist ** 2 <= 1e-6 * extent ** 2)
    assert (got == ref).mean() > 0.999
    assert nearest_origin(points[:0], origins).shape == (0,)


def test_assign_slabs_sides_of_the_nearest_plane():
    pts = np.array([[0.0, 0, 0], [1, 0.2, 0], [2, 0.5, 0], [3, 0.4, 0.1]])
    frames = rest_frames(pts, catmull_rom_tangents(pts), 50)
    rng = np.random.default_rng(3)
    x = rng.uniform([-1, -1, -1], [4, 1.5, 1], size=(3000, 3))
    j = cKDTree(frames.positions).query(x)[1]
    side = np.einsum("ij,ij->i", x - frames.positions[j], frames.u[j])
    ref = np.clip(np.where(side >= 0, j, j - 1) + 1, 0, 50)
    assert np.array_equal(assign_slabs(x, frames), ref)


def test_local_maps_give_frame_coordinates_and_rest_widths():
    pts = np.array([[0.0, 0, 0], [1, 1, 0], [2, 1, 1], [3, 0, 1]])
    frames = rest_frames(pts, catmull_rom_tangents(pts), 30)
    T = local_maps(frames)
    A, B, C, D = slab_terms(frames)
    rng = np.random.default_rng(4)
    x = rng.normal(size=(10, 3))
    for k in (0, 7, 28):
        d = x - frames.positions[k]
        loc = x @ T[k, :3] + T[k, 3]
        beta, gamma = d @ frames.v[k], d @ frames.w[k]
        assert np.allclose(loc[:, 0], d @ frames.u[k])
        assert np.allclose(loc[:, 1], beta)
        assert np.allclose(loc[:, 2], gamma)
        assert np.allclose(loc[:, 3], (A[k] - beta * B[k] - gamma * C[k]) / D[k])


def test_bound_features_reconstruct_the_rest_positions():
    mesh = block(divisions=(24, 6, 6))
    v = mesh.vertices
    pts = np.stack([np.linspace(-1.6, 1.6, 5), [0, 0.1, 0.2, 0.1, 0], np.zeros(5)], axis=1)
    frames = rest_frames(pts, catmull_rom_tangents(pts), 40)
    x = v[:, 0]
    roi = np.flatnonzero(np.abs(x) < 1.6)
    start, end = np.flatnonzero(x <= -1.6), np.flatnonzero(x >= 1.6)
    b = bind_vertices(v, frames, roi, start, end)
    rebuilt = np.einsum("ij,ijk->ik", b.features.astype(np.float64), b.rest_matrices[b.groups])
    moved = b.groups != b.identity_group
    assert np.allclose(rebuilt[moved], v[b.order][moved], atol=1e-5 * mesh.radius)


@pytest.mark.parametrize("frac", [0.03, 0.2, 0.6, 0.95])
def test_restricted_graph_keeps_exactly_the_edges_inside(frac):
    """Rows of mask vertices: exactly their edges inside; every edge ends in the mask."""
    mesh = pieces()
    mask = np.random.default_rng(int(frac * 100)).random(mesh.n_vertices) < frac
    g = regions._restricted_graph(mesh, mask)
    coo = mesh.vertex_adjacency.tocoo()
    keep = mask[coo.row] & mask[coo.col]
    ref = sp.csr_matrix((np.ones(keep.sum()), (coo.row[keep], coo.col[keep])), shape=g.shape)
    inside = sp.diags(mask.astype(float)) @ g  # the mask's rows
    assert (inside != ref).nnz == 0
    assert mask[g.indices].all()
    assert g.dtype == np.float64


@pytest.mark.parametrize("n_seeds", [1, 3, 40])
def test_reach_matches_component_labels(n_seeds):
    """One search per seeded component, or the component-label fallback past 8 of them."""
    mesh = pieces(n_pieces=60)
    inside = np.random.default_rng(n_seeds).random(mesh.n_vertices) < 0.8
    seeds = np.random.default_rng(7).choice(np.flatnonzero(inside), n_seeds, replace=False)
    graph = regions._restricted_graph(mesh, inside)
    coo = mesh.vertex_adjacency.tocoo()
    keep = inside[coo.row] & inside[coo.col]
    exact = sp.csr_matrix((np.ones(keep.sum()), (coo.row[keep], coo.col[keep])), shape=graph.shape)
    _, labels = csgraph.connected_components(exact, directed=False)
    ref = np.isin(labels, labels[seeds])
    assert np.array_equal(regions._reach(graph, seeds), ref)
    assert np.array_equal(regions.grow_region(mesh, inside, seeds), ref & inside)


@pytest.mark.parametrize("frac", [0.2, 0.8])
def test_grow_region_compiled_sweep_and_search_match_scipy(frac, monkeypatch):
    """Compiled, a sweep in index order where most vertices are inside, a breadth-first search
    where few are: the seeds' components either way, as scipy's searches give them."""
    mesh = pieces(n_pieces=60)
    inside = np.random.default_rng(int(frac * 10)).random(mesh.n_vertices) < frac
    seeds = np.random.default_rng(5).choice(np.flatnonzero(inside), 12, replace=False)
    want = regions.grow_region(mesh, inside, seeds)
    assert want.sum() > 12
    with monkeypatch.context() as m:
        m.setattr(sdeform.compiled, "COMPILED_FROM", 0)
        assert np.array_equal(regions.grow_region(mesh, inside, seeds), want)
        adj = mesh.vertex_adjacency
        got = sdeform.compiled.setup_kernel("seeded_components")(adj.indptr, adj.indices, inside,
                                                                 np.zeros(mesh.n_vertices, np.int8), seeds)
        assert np.array_equal(got, want)
        got = sdeform.compiled.setup_kernel("ring_distances")(adj.indptr, adj.indices, inside, seeds.astype(np.int64))
        assert np.array_equal(got >= 0, want)


def test_plane_values_compiled_pass_is_numpy_bits():
    """The cutting planes' distances and the between-planes mask in one compiled pass: the same
    bits as plane_values."""
    from sdeform._setup_jit import between_planes

    v = np.random.default_rng(2).normal(size=(5000, 3))
    o0, o1 = np.array([0.1, -0.2, 0.3]), np.array([-0.4, 0.5, 0.0])
    n0, n1 = np.array([0.6, 0.0, 0.8]), np.array([0.0, -1.0, 0.0])
    referenced = np.random.default_rng(3).random(5000) < 0.9
    s0, s1, inside = between_planes(v, o0, n0, o1, n1, 1e-3, referenced)
    assert np.array_equal(s0, regions.plane_values(v, o0, n0))
    assert np.array_equal(s1, regions.plane_values(v, o1, n1))
    assert np.array_equal(inside, (s0 >= -1e-3) & (s1 >= -1e-3) & referenced)


def label_sides_reference(mesh, roi, start_value, end_value):
    """Algorithm 3 the plain way: the exact outside graph, each side's rings from its border seeds;
    the nearer side wins, and where both are as near, the side the seeds' rule gives the vertex."""
    from sdeform.protocols import END, ROI, START

    outside = ~roi
    coo = mesh.vertex_adjacency.tocoo()
    keep = outside[coo.row] & outside[coo.col]
    graph = sp.csr_matrix((np.ones(keep.sum()), (coo.row[keep], coo.col[keep])), shape=(mesh.n_vertices,) * 2)
    near_roi = np.zeros(mesh.n_vertices, dtype=bool)
    near_roi[coo.row[roi[coo.col]]] = True
    border = outside & near_roi
    behind_start = start_value < end_value

    def rings(seeds):
        if not seeds.any():
            return np.full(mesh.n_vertices, np.inf)
        return csgraph.dijkstra(graph, directed=False, indices=np.flatnonzero(seeds), unweighted=True, min_only=True)

    d_start, d_end = rings(border & behind_start), rings(border & ~behind_start)
    region = np.full(mesh.n_vertices, END, dtype=np.int8)
    region[roi] = ROI
    reached = outside & (np.minimum(d_start, d_end) < np.inf)
    region[reached & ((d_start < d_end) | ((d_start == d_end) & behind_start))] = START
    for comp in np.unique(mesh.components[outside & ~reached]):
        sel = outside & ~reached & (mesh.components == comp)
        region[sel] = START if (start_value - end_value)[sel].mean() < 0 else END
    return region


@pytest.mark.parametrize("cut", ["half a band", "both arms", "base"])
def test_label_sides_matches_one_flood_from_every_border_seed(cut, monkeypatch):
    """Bands across a U; half a band leaves the outside reached from both sides (the nearer side decides)."""
    from sdeform.shapes import u_shape

    mesh = u_shape()
    v = mesh.vertices
    if cut == "half a band":  # the front of one arm: the outside goes round it, reached from both sides
        roi = (v[:, 0] < 0) & (v[:, 1] > 1.5) & (v[:, 1] < 2.0) & (v[:, 2] > 0)
        s0, s1 = v[:, 1] - 1.5, 2.0 - v[:, 1]
    elif cut == "both arms":
        roi = (v[:, 1] > 1.5) & (v[:, 1] < 2.0)
        s0, s1 = v[:, 1] - 1.5, 2.0 - v[:, 1]
    else:
        roi = np.abs(v[:, 0]) < 0.1
        s0, s1 = v[:, 0] + 0.1, 0.1 - v[:, 0]
    got = regions.label_sides(mesh, roi, s0, s1)
    assert np.array_equal(got, label_sides_reference(mesh, roi, s0, s1))
    seeds = np.flatnonzero(~roi)[::7]
    with monkeypatch.context() as m:  # the compiled searches, on this small mesh too
        m.setattr(sdeform.compiled, "COMPILED_FROM", 0)
        assert np.array_equal(regions.label_sides(mesh, roi, s0, s1), got)
        grown = regions.grow_region(mesh, ~roi, seeds)
    with monkeypatch.context() as m:  # without the compiled searches: scipy's graphs, the same labels
        m.setattr(regions, "setup_kernel", lambda *args, **kwargs: None)
        assert np.array_equal(regions.label_sides(mesh, roi, s0, s1), got)
        assert np.array_equal(regions.grow_region(mesh, ~roi, seeds), grown)
    if cut == "half a band":
        from sdeform.protocols import END, START

        back = (v[:, 0] < 0) & (np.abs(v[:, 1] - 1.75) < 0.2) & (v[:, 2] < -0.1)
        assert set(np.unique(got[back]).tolist()) == {START, END}  # split where the two floods meet
    assert len(np.unique(got)) == 3



@pytest.mark.parametrize("shape", ["u", "pieces", "pieces and a loose vertex"])
def test_label_sides_stopping_when_one_side_is_done_labels_as_the_whole_flood(shape, monkeypatch):
    """The compiled flood stops once one side has reached all it can: on bands of every width and
    direction (a side of a few rings, a side of the rest, several components, pieces no band
    touches, a vertex no face uses) the labels are those of both sides' floods to the end."""
    from sdeform.shapes import u_shape

    mesh = u_shape() if shape == "u" else pieces(4, seed=5)
    if shape == "pieces and a loose vertex":
        mesh = sdeform.Mesh(np.vstack([mesh.vertices, [[50.0, 50.0, 50.0]]]), mesh.faces)
    v = mesh.vertices
    rng = np.random.default_rng(11)
    monkeypatch.setattr(sdeform.compiled, "COMPILED_FROM", 0)
    for _ in range(25):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        t = v @ axis
        lo = rng.uniform(t.min(), t.max())
        hi = lo + rng.uniform(0.02, 0.3) * (t.max() - t.min())
        roi = (t > lo) & (t < hi)
        if shape != "u":  # the band across one piece only: the other pieces are reached by no seed
            roi &= mesh.components == mesh.components[np.argmin(np.abs(t - lo))]
        if not roi.any():
            continue
        s0, s1 = t - lo, hi - t
        got = regions.label_sides(mesh, roi, s0, s1, compiled=True)
        assert np.array_equal(got, label_sides_reference(mesh, roi, s0, s1))
        assert np.array_equal(got, regions.label_sides(mesh, roi, s0, s1, compiled=False))


def half_band():
    """The U with the front half of a band across one arm as the ROI: its outside is one piece
    reached from both sides' borders."""
    from sdeform.shapes import u_shape

    mesh = u_shape()
    v = mesh.vertices
    roi = (v[:, 0] < 0) & (v[:, 1] > 1.5) & (v[:, 1] < 2.0) & (v[:, 2] > 0)
    return mesh, roi, v[:, 1] - 1.5, 2.0 - v[:, 1]


@pytest.mark.parametrize("compiled", [True, False])
def test_label_sides_breaks_ties_by_the_planes_not_by_the_order_of_the_vertices(compiled):
    """A vertex as many rings from both sides' borders takes the side whose plane it lies farther
    behind (the seeds' rule): the labels follow the mesh's shape and topology, so numbering its
    vertices another way labels every vertex the same."""
    from sdeform.protocols import END, START

    mesh, roi, s0, s1 = half_band()
    got = regions.label_sides(mesh, roi, s0, s1, compiled=compiled)
    # the ties: both sides' rings through the outside as near
    outside = ~roi
    graph = regions._restricted_graph(mesh, outside)
    border = outside & (np.asarray(mesh.vertex_adjacency @ roi.astype(np.int32)).ravel() > 0)
    d0 = regions._rings_of(graph, np.flatnonzero(border & (s0 < s1)))
    d1 = regions._rings_of(graph, np.flatnonzero(border & ~(s0 < s1)))
    tie = outside & (d0 == d1) & np.isfinite(d0)
    assert tie.sum() > 30 and (tie & (s0 < s1)).any() and (tie & ~(s0 < s1)).any()
    assert np.array_equal(got[tie], np.where(s0[tie] < s1[tie], START, END))
    assert (got[outside & (d0 < d1)] == START).all() and (got[outside & (d1 < d0)] == END).all()
    # the same mesh with its vertices numbered in a random order
    perm = np.random.default_rng(3).permutation(mesh.n_vertices)  # new vertex i is old vertex perm[i]
    where = np.empty_like(perm)
    where[perm] = np.arange(perm.size)
    shuffled = sdeform.Mesh(mesh.vertices[perm], where[mesh.faces])
    relabelled = regions.label_sides(shuffled, roi[perm], s0[perm], s1[perm], compiled=compiled)
    assert np.array_equal(relabelled, got[perm])


@pytest.mark.parametrize("frac", [0.03, 0.6])
def test_outgoing_graph_keeps_whole_rows_of_the_mask(frac):
    mesh = pieces()
    mask = np.random.default_rng(int(frac * 100) + 1).random(mesh.n_vertices) < frac
    g = regions._outgoing_graph(mesh, mask)
    adj = mesh.vertex_adjacency
    ref = sp.diags(mask.astype(float)) @ adj.astype(float)  # the mask's rows, all their edges
    assert (g != ref).nnz == 0
    assert g.dtype == np.float64


@pytest.mark.parametrize("frac", [0.2, 0.9])
def test_window_reach_sweep_and_search_agree(frac):
    """Connected within windows: the compiled sweep and the compiled search give the same vertices."""
    from sdeform.compiled import setup_kernel
    from sdeform.shapes import u_shape

    mesh = u_shape()
    rng = np.random.default_rng(int(frac * 10))
    allowed = rng.random(mesh.n_vertices) < frac
    window = np.where(allowed, (mesh.vertices[:, 1] // 0.3).astype(np.int32) + rng.integers(0, 2, mesh.n_vertices), -1)
    window = window.astype(np.int32)
    seeds = rng.choice(mesh.n_vertices, 40, replace=False).astype(np.int64)
    adj = mesh.vertex_adjacency
    sweep = setup_kernel("seeded_components")(adj.indptr, adj.indices, allowed, window, seeds)
    search = setup_kernel("window_reach")(adj.indptr, adj.indices, window, seeds)
    assert np.array_equal(sweep, search) and sweep.any() and not sweep[allowed].all()
    assert np.array_equal(regions.reach_within_windows(mesh, window, seeds, compiled=False), sweep)
    assert np.array_equal(regions.reach_within_windows(mesh, window, seeds, compiled=True), sweep)
