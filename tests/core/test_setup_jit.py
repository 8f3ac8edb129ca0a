"""The compiled set-up passes (sdeform/_setup_jit.py) against their numpy code: the same bits, and
answers per row that do not depend on which rows share a call."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
import sdeform.compiled
from sdeform import regions
from sdeform.binding import bind_vertices, nearest_origin
from sdeform.compiled import setup_kernel
from sdeform.curves import catmull_rom_tangents
from sdeform.frames import rest_frames
from sdeform.mesh import bounding_sphere_numpy, vertex_areas
from sdeform.shapes import block, u_shape

pytestmark = pytest.mark.skipif(setup_kernel("vertex_areas") is None, reason="numba is not installed")


def noisy_block(seed: int) -> sdeform.Mesh:
    mesh = block(size=(4.0, 1.0, 1.0), divisions=(40, 8, 8))
    rng = np.random.default_rng(seed)
    return mesh.with_vertices(mesh.vertices + rng.normal(scale=0.02, size=mesh.vertices.shape))


@pytest.mark.parametrize("seed", range(3))
def test_bounding_sphere_and_areas_are_numpy_bits(seed):
    mesh = noisy_block(seed)
    center, radius = setup_kernel("bounding_sphere", compiled=True)(mesh.vertices, mesh.referenced)
    ref_center, ref_radius = bounding_sphere_numpy(mesh.vertices[mesh.referenced])
    assert np.array_equal(center, ref_center) and radius == ref_radius
    assert vertex_areas(mesh.vertices, mesh.faces, compiled=True).tobytes() == \
        vertex_areas(mesh.vertices, mesh.faces, compiled=False).tobytes()
    assert np.isclose(vertex_areas(mesh.vertices, mesh.faces).sum(),
                      0.5 * np.linalg.norm(np.cross(*(mesh.vertices[mesh.faces[:, i]] - mesh.vertices[mesh.faces[:, 0]]
                                                      for i in (1, 2))), axis=1).sum())


def test_unreferenced_vertices_stay_out_of_the_sphere(monkeypatch):
    monkeypatch.setattr(sdeform.compiled, "COMPILED_FROM", 0)  # the compiled pass on a small mesh
    mesh = block()
    far = np.vstack([mesh.vertices, [[100.0, 0.0, 0.0]]])
    center, radius = sdeform.Mesh(far, mesh.faces).bounding_sphere
    assert np.array_equal(center, block().bounding_sphere[0]) and radius == block().bounding_sphere[1]


@pytest.mark.parametrize("seed, K", [(0, 200), (1, 200), (2, 7), (3, 1500)])
def test_nearest_origin_is_the_exact_argmin_per_point(seed, K):
    rng = np.random.default_rng(seed)
    if K > 1000:  # a long smooth curve, points in a tube around it: most runs of origins skipped
        t = np.linspace(0.0, 40.0, K)
        origins = np.stack([t, 5 * np.sin(t / 6), 0.05 * t * t], axis=1) + 1e3
        points = origins[rng.integers(0, K, 3000)] + rng.normal(scale=2.0, size=(3000, 3))
    else:
        origins = np.cumsum(rng.normal(size=(K, 3)), axis=0) + 1e3
        points = origins.mean(0) + rng.normal(scale=10.0, size=(3000, 3))
    points[:50] = origins[rng.integers(0, K, 50)]  # on an origin
    points[50:60] = 0.5 * (origins[5] + origins[6])  # halfway: either is as near, the lower index wins
    d = ((points[:, None, :] - origins[None]) ** 2).sum(axis=2)
    ref = np.argmin(d, axis=1)
    got = nearest_origin(points, origins, compiled=True)
    assert np.array_equal(got, nearest_origin(points, origins, compiled=False))
    assert np.all(d[np.arange(len(points)), got] == d.min(axis=1))
    assert np.all(got[50:60] <= 6)
    subset = rng.permutation(len(points))[:777]  # any rows, any neighbours in the call
    assert np.array_equal(nearest_origin(points[subset], origins, compiled=True), got[subset])
    assert (got == ref).mean() > 0.999


@pytest.mark.parametrize("seed", range(3))
def test_binding_features_are_the_numpy_bits_and_per_row(seed):
    mesh = noisy_block(seed)
    v = mesh.vertices
    rng = np.random.default_rng(seed)
    pts = np.stack([np.linspace(-1.8, 1.8, 5), rng.normal(scale=0.1, size=5), rng.normal(scale=0.1, size=5)], 1)
    frames = rest_frames(pts, catmull_rom_tangents(pts), 60)
    x = v[:, 0]
    roi = np.flatnonzero(np.abs(x) < 1.5)
    start, end = np.flatnonzero(x <= -1.5), np.flatnonzero(x >= 1.5)
    carried = ((30, np.flatnonzero((x > 0.5) & (v[:, 1] > 0.3))),)
    a = bind_vertices(v, frames, roi, start, end, carried, compiled=True)
    b = bind_vertices(v, frames, roi, start, end, carried, compiled=False)
    for name in ("order", "groups", "bounds", "features", "rest_matrices"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    # a vertex's features depend on it alone: bind a subset and find the same rows
    keep = np.sort(rng.choice(mesh.n_vertices, mesh.n_vertices // 3, replace=False))
    sub = bind_vertices(v[keep], frames, np.flatnonzero(np.isin(keep, roi)), np.flatnonzero(np.isin(keep, start)),
                        np.flatnonzero(np.isin(keep, end)),
                        ((30, np.flatnonzero(np.isin(keep, carried[0][1]))),), compiled=True)
    full_rows = a.features[a.inverse[keep]]
    sub_rows = sub.features[sub.inverse]
    assert full_rows.tobytes() == sub_rows.tobytes()


@pytest.mark.parametrize("frac", [0.05, 0.5, 0.9])
def test_ring_distances_compiled_and_scipy_agree(frac):
    mesh = u_shape()
    rng = np.random.default_rng(int(frac * 10))
    allowed = rng.random(mesh.n_vertices) < frac + 0.1
    seeds = rng.choice(mesh.n_vertices, 5, replace=False)
    got = regions.ring_distances(mesh, allowed, seeds, compiled=True)
    assert np.array_equal(got, regions.ring_distances(mesh, allowed, seeds, compiled=False))
    assert np.all(got[~allowed] == -1)
    # rings: every reached vertex but the seeds has a neighbour one ring closer
    adj = mesh.vertex_adjacency.tocoo()
    reached = np.flatnonzero(got > 0)
    closer = np.zeros(mesh.n_vertices, dtype=bool)
    hit = (got[adj.row] > 0) & (got[adj.col] == got[adj.row] - 1)
    closer[adj.row[hit]] = True
    assert closer[reached].all()


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_a_binding_made_from_the_one_before_is_the_one_made_from_scratch(seed, compiled):
    """Rebinding from a previous binding (ownership, sides, carried sets and some positions changed)
    gives every array of a fresh binding bit for bit."""
    mesh = noisy_block(seed)
    rng = np.random.default_rng(seed + 10)
    v = np.array(mesh.vertices)
    n = len(v)
    pts = np.stack([np.linspace(-1.8, 1.8, 5), rng.normal(scale=0.1, size=5), rng.normal(scale=0.1, size=5)], 1)
    frames = rest_frames(pts, catmull_rom_tangents(pts), 60)
    x = v[:, 0]

    def sets(lo, hi, carried_frames):
        roi = np.flatnonzero((x > lo) & (x < hi) & (rng.random(n) < 0.95))
        rest = np.setdiff1d(np.arange(n), roi)
        start, end = rest[x[rest] <= lo], rest[x[rest] >= hi]
        carried = tuple((k, np.flatnonzero(rng.random(n) < 0.05)) for k in carried_frames)
        return roi, start, end, carried

    roi1, s1, e1, c1 = sets(-1.5, 1.5, [30])
    first = bind_vertices(v, frames, roi1, s1, e1, c1, compiled=compiled)
    mask1 = np.zeros(n, dtype=bool)
    mask1[roi1] = True
    v2 = v.copy()
    moved = rng.choice(n, n // 20, replace=False)
    v2[moved] += rng.normal(scale=0.01, size=(len(moved), 3))
    v2[moved[:5]] = -0.0 * v2[moved[:5]]  # signs of zero count as a change of position
    for lo, hi, carried_frames, positions in ((-1.4, 1.6, [30], v), (-1.5, 1.2, [12, 30], v2), (-1.5, 1.5, [], v2)):
        roi2, s2, e2, c2 = sets(lo, hi, carried_frames)
        again = bind_vertices(positions, frames, roi2, s2, e2, c2, compiled=compiled,
                              previous=(first, v, mask1))
        fresh = bind_vertices(positions, frames, roi2, s2, e2, c2, compiled=compiled)
        for name in ("order", "inverse", "groups", "bounds", "features", "rest_matrices", "carried_frames"):
            assert getattr(again, name).tobytes() == getattr(fresh, name).tobytes(), name



def test_owners_of_added_curves_are_those_of_a_fresh_deformer():
    """A new curve's ROI is put over the owners before it (the latest wins), as a fresh count does."""
    from sdeform.deformer import Deformer

    mesh = block(size=(4.0, 1.0, 1.0), divisions=(40, 8, 8))
    doc = sdeform.Document(mesh)
    doc.add_handle("polyline", points=[[-1.8, 0, 0], [0, 0, 0], [1.0, 0, 0]])
    doc.positions
    doc.add_handle("polyline", points=[[-0.5, 0, 0], [0.8, 0, 0], [1.8, 0, 0]])  # over the first one's end
    got = doc.deformer.owners(list(doc.curves.values()))
    fresh = Deformer(mesh).owners(list(doc.curves.values()))
    assert np.array_equal(got, fresh)
    assert set(np.unique(got).tolist()) == {-1, *doc.curves}
    doc.undo()  # fewer curves: counted again
    assert np.array_equal(doc.deformer.owners(list(doc.curves.values())),
                          Deformer(mesh).owners(list(doc.curves.values())))


@pytest.mark.parametrize("frac", [0.01, 0.5])
def test_touching_is_the_sparse_product(frac, monkeypatch):
    """The vertices with an edge into a mask: compiled from the mask's rows, the sparse product's set."""
    from sdeform import regions
    from sdeform.shapes import u_shape

    mesh = u_shape()
    mask = np.random.default_rng(int(100 * frac)).random(mesh.n_vertices) < frac
    want = np.asarray(mesh.vertex_adjacency @ mask.astype(np.int8)).ravel() > 0
    assert np.array_equal(regions.touching(mesh, mask), want)  # numpy below COMPILED_FROM
    monkeypatch.setattr(sdeform.compiled, "COMPILED_FROM", 0)
    assert np.array_equal(regions.touching(mesh, mask), want)


@pytest.mark.parametrize("seed", range(4))
def test_nearest_distances_are_the_kd_trees_bits(seed):
    """The clearance's distances by cubes around each point: the KD-tree's, bit for bit, wherever
    they are below the reach (points on blocked vertices, halfway between two, far from all)."""
    from sdeform.blending import nearest_distances

    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-3, 3)
    near = (rng.random((int(rng.integers(1, 3000)), 3)) * 10 + 100) * scale
    points = (rng.random((int(rng.integers(20, 4000)), 3)) * 10 + 100) * scale
    points[:10] = near[rng.integers(0, len(near), 10)]
    points[10:20] = 0.5 * (near[0] + near[-1])
    points[20:30] += 50 * scale  # far from all of them
    reach = rng.uniform(0.05, 3.0) * scale
    got = nearest_distances(points, near, reach, compiled=True)
    want = nearest_distances(points, near, reach, compiled=False)
    assert np.array_equal(np.minimum(got, reach), np.minimum(want, reach))
    assert (got[:10] == 0).all() and (got < reach).any() and (want == np.inf).any()


@pytest.mark.parametrize("seed", range(3))
def test_owner_codes_match_compiled_and_in_numpy(seed, monkeypatch):
    """An end's watched owner codes compared in one compiled pass: the comparison of the numpy codes."""
    from sdeform import blending

    rng = np.random.default_rng(seed)
    n = 30_000
    owner = rng.integers(-1, 6, n)
    carried = rng.random(n) < 0.3
    watch = np.flatnonzero(rng.random(n) < 0.5)
    related = [1, 3]
    codes = blending._owner_codes(owner, carried, watch, 3, related)
    monkeypatch.setattr(sdeform.compiled, "COMPILED_FROM", 0)
    assert blending._codes_match(owner, carried, watch, 3, related, codes)
    wants = []
    for v, o in ((watch[0], 5), (watch[-1], 1), (watch[len(watch) // 2], 3), (watch[7], -1)):
        other = owner.copy()
        other[v] = o if owner[v] != o else 4
        wants.append(np.array_equal(blending._owner_codes(other, carried, watch, 3, related), codes))
        assert blending._codes_match(other, carried, watch, 3, related, codes) == wants[-1]
    assert False in wants  # some of the changes change a code


@pytest.mark.parametrize("compiled", [True, False])
def test_areas_near_a_mask_are_the_full_areas_there(compiled):
    """The skeleton source's areas from the faces around its ROI: the whole mesh's, bit for bit, at the ROI."""
    mesh = noisy_block(4)
    near = np.random.default_rng(4).random(mesh.n_vertices) < 0.05
    full = vertex_areas(mesh.vertices, mesh.faces, compiled=False)
    got = vertex_areas(mesh.vertices, mesh.faces, compiled=compiled, near=near)
    assert got[near].tobytes() == full[near].tobytes() and (got == 0).sum() > 0.5 * mesh.n_vertices


def test_the_skeleton_sources_areas_are_the_same_from_the_mesh_or_near_its_roi():
    """A ROI over most of the mesh takes the mesh's kept areas, a smaller one the faces around it: the
    same bits; a posed mesh computes its own (its areas are not the rest mesh's)."""
    from sdeform_builtins.sources.skeleton import roi_areas
    mesh = noisy_block(5)
    rng = np.random.default_rng(5)
    for share in (0.1, 0.9):
        roi = np.flatnonzero(rng.random(mesh.n_vertices) < share)
        near = np.zeros(mesh.n_vertices, dtype=bool)
        near[roi] = True
        expected = vertex_areas(mesh.vertices, mesh.faces, near=near)[roi]
        assert roi_areas(mesh, roi).tobytes() == expected.tobytes()
    assert "vertex_areas" in mesh.__dict__  # kept with the mesh
    posed = mesh.with_vertices(mesh.vertices * 2.0)
    assert np.allclose(posed.vertex_areas, 4.0 * mesh.vertex_areas)


def test_face_cell_boxes_are_numpy_gathers(monkeypatch):
    """The screen grid's per-face cell boxes in one compiled pass: the numpy extremes."""
    from sdeform_builtins import _screen_raycast as screen

    rng = np.random.default_rng(5)
    cx = rng.integers(-1, 300, 50_000).astype(np.int16)
    cy = rng.integers(-1, 300, 50_000).astype(np.int16)
    corners = rng.integers(0, 50_000, (3, 90_000))
    want = screen._face_cell_boxes(cx, cy, corners)  # compiled: 50,000 vertices
    monkeypatch.setattr(sdeform.compiled, "COMPILED_FROM", 10**9)
    numpy_boxes = screen._face_cell_boxes(cx, cy, corners)
    for a, b in zip(want, numpy_boxes):
        assert a.dtype == b.dtype == np.int16 and np.array_equal(a, b)


def test_the_nearest_vertex_search_compiled_and_in_numpy_agree_and_are_exact():
    """Mesh.nearest_vertices: every referenced vertex against every point (the KD-tree it replaces cost
    40 bytes a vertex): the compiled pass and numpy's blocks find the same vertex, the nearest, the
    lowest index among equally near ones, never an unreferenced one."""
    pytest.importorskip("numba")
    import sdeform.mesh
    rng = np.random.default_rng(3)
    v = rng.normal(size=(3 * sdeform.mesh.NEAREST_CHUNK + 17, 3))
    v[-1] = v[5]  # a duplicate of vertex 5: 5 wins the tie
    faces = rng.integers(0, len(v) - 2, size=(4000, 3))
    faces = np.vstack([faces, [[len(v) - 1, 5, 6]]])
    unused = np.setdiff1d(np.arange(len(v)), faces.ravel())
    assert unused.size  # some vertices are in no face
    mesh = sdeform.Mesh(v, faces)
    points = np.vstack([rng.normal(size=(64, 3)), v[5] + 1e-12, v[unused[:3]]])
    compiled = mesh.nearest_vertices(points, compiled=True)
    reference = mesh.nearest_vertices(points, compiled=False)
    assert np.array_equal(compiled, reference)
    used = np.flatnonzero(mesh.referenced)
    d = ((v[used][:, None, :] - points[None]) ** 2).sum(-1)
    assert np.array_equal(compiled, used[np.argmin(d, axis=0)])
    assert compiled[64] == 5 and not np.isin(compiled, unused).any()
