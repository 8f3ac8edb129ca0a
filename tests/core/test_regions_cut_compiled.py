"""The compiled cut along a stroke (sdeform._setup_jit: band_cut, the bands' screen grid, the edge
lengths) against the numpy and scipy code it stands for: the same vertices, bands and lengths, on
random bands (pieces left out, slivers put back, vertices without a band), on shuffled vertex
orders and rows, and through cut_along_path with and without a camera."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import sdeform
from sdeform import regions
from sdeform.compiled import setup_kernel
from sdeform.shapes import block, l_shape, u_shape

pytestmark = pytest.mark.skipif(setup_kernel("band_cut") is None, reason="numba is not installed")


def shuffled(mesh: sdeform.Mesh, seed: int) -> sdeform.Mesh:
    """The mesh with its vertices renumbered at random (neighbours far apart in index)."""
    perm = np.random.default_rng(seed).permutation(mesh.n_vertices)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(mesh.n_vertices)
    return sdeform.Mesh(mesh.vertices[perm], inv[mesh.faces])


def random_codes(mesh: sdeform.Mesh, seed: int, width: float, unplaced: float) -> tuple[np.ndarray, np.ndarray]:
    """Bands along y ``width`` wide with noise at their borders, some vertices outside the ROI or
    without a band; seeds along the left arm's front."""
    rng = np.random.default_rng(seed)
    v = mesh.vertices
    code = np.floor((v[:, 1] - v[:, 1].min()) / width + rng.uniform(-0.4, 0.4, mesh.n_vertices)).astype(np.int64)
    code = np.maximum(code, 0)
    code[rng.random(mesh.n_vertices) < unplaced] = -1
    code[(v[:, 1] > v[:, 1].max() - 0.3) & (v[:, 0] > 0)] = -2  # the top of one arm: outside the ROI
    code[rng.random(mesh.n_vertices) < 0.02] = -2
    front = np.flatnonzero((np.abs(v[:, 0] + 0.25) < 0.1) & (v[:, 2] > 0.15))
    return code, rng.choice(front, 30, replace=False)


@pytest.mark.parametrize("seed", range(6))
def test_band_cut_keeps_what_the_window_searches_keep(seed):
    mesh = shuffled(u_shape(), seed)
    code, seeds = random_codes(mesh, seed, width=[0.3, 0.15, 0.6][seed % 3], unplaced=[0.0, 0.01][seed % 2])
    compiled = regions.keep_along_bands(mesh, code, seeds, compiled=True)
    reference = regions.keep_along_bands(mesh, code, seeds, compiled=False)
    assert np.array_equal(compiled, reference)
    roi = code != -2
    assert compiled[roi].any() and not compiled[roi].all()  # something left out ...
    assert not compiled[~roi].any()


def test_band_cut_puts_slivers_back_as_the_numpy_code_does():
    """Bands far narrower than the arms: many thin pieces cut off, some of them slivers."""
    mesh = shuffled(u_shape(), 7)
    for width in (0.05, 0.08, 0.12):
        code, seeds = random_codes(mesh, 3, width=width, unplaced=0.03)
        assert np.array_equal(regions.keep_along_bands(mesh, code, seeds, compiled=True),
                              regions.keep_along_bands(mesh, code, seeds, compiled=False))


@pytest.mark.parametrize("seed", range(3))
def test_band_cut_needs_no_sorted_rows(seed):
    mesh = shuffled(u_shape(), seed)
    code, seeds = random_codes(mesh, seed, width=0.3, unplaced=0.01)
    adj = mesh.vertex_adjacency
    rng = np.random.default_rng(seed)
    indices = adj.indices.copy()
    for v in range(mesh.n_vertices):  # each row's neighbours in a random order
        row = slice(adj.indptr[v], adj.indptr[v + 1])
        indices[row] = rng.permutation(indices[row])
    got = setup_kernel("band_cut")(adj.indptr, indices, code, seeds, False, regions.THIN_SHARE)
    assert np.array_equal(got, regions.keep_along_bands(mesh, code, seeds, compiled=False))
    assert not sp.csr_matrix((adj.data, indices, adj.indptr)).has_sorted_indices


def test_band_cut_with_every_piece_seeded_keeps_the_roi():
    mesh = l_shape()
    code = np.floor(mesh.vertices[:, 0] / 0.5).astype(np.int64) - int(np.floor(mesh.vertices[:, 0].min() / 0.5))
    seeds = np.arange(mesh.n_vertices)
    assert regions.keep_along_bands(mesh, code, seeds, compiled=True).all()


@pytest.mark.parametrize("drawn", ["screen", "model"])
def test_cut_along_path_compiled_and_numpy_agree(drawn):
    mesh = shuffled(u_shape(), 11)
    v = mesh.vertices
    path3 = np.array([[-0.25, 3.35, 0.2], [-0.25, 1.5, 0.25], [-0.25, 0.15, 0.2]])
    near = np.min([np.linalg.norm(v - p, axis=1) for p in np.linspace(path3[0], path3[-1], 200)], axis=0)
    seeds = np.flatnonzero(near < 0.04)
    roi = mesh.referenced.copy()
    camera, path = None, path3
    if drawn == "screen":
        camera = sdeform.Camera.look_at((0.6, 1.7, 6.0), (0.0, 1.7, 0.0), fov_y=40)
        path = camera.project(path3)[0]
    compiled = regions.cut_along_path(mesh, roi, seeds, path, camera, compiled=True)
    assert np.array_equal(compiled, regions.cut_along_path(mesh, roi, seeds, path, camera, compiled=False))
    right = (v[:, 0] > 0) & (v[:, 1] > 1.0) & (v[:, 1] < 3.3)  # the other arm, out ...
    assert compiled[right].mean() < 0.05 and compiled[(v[:, 0] < 0) & (v[:, 1] > 0.2)].all()  # ... the drawn one in


def test_edge_lengths_are_the_numpy_bits():
    mesh = shuffled(block(size=(4.0, 1.0, 1.0), divisions=(40, 8, 8)), 2)
    rows = np.arange(0, mesh.n_vertices, 3)
    camera = sdeform.Camera.look_at((0.5, 0.1, 0.0), (-2.0, 0.0, 0.2), fov_y=70)  # inside: some vertices behind
    view = regions._view(camera)
    assert ((mesh.vertices - camera.eye) @ np.asarray(camera.basis[2]) <= 0).any()
    for vw in (view, None):
        assert regions._long_edge_length(mesh, rows, vw, compiled=True) == \
            regions._long_edge_length(mesh, rows, vw, compiled=False)
    adj = mesh.vertex_adjacency
    got = setup_kernel("edge_lengths")(mesh.vertices, adj.indptr, adj.indices, rows, view, True)
    pos, _, length = regions._row_entries(adj, rows)
    ends = regions._pixels(view, np.concatenate([mesh.vertices[np.repeat(rows, length)],
                                                 mesh.vertices[adj.indices[pos]]]))[0]
    ref = np.linalg.norm(ends[:pos.size] - ends[pos.size:], axis=1)
    assert np.array_equal(got, ref, equal_nan=True)


@pytest.mark.parametrize("seed", range(4))
def test_pixel_bands_grid_gives_the_full_search_on_ties(seed):
    """Samples on a lattice (pixels on the bisectors of two samples, at equal distance from four),
    repeated samples, pixels off the screen and far away: the grid's candidates give the nearest
    sample, the first of equals, as the search over all samples does. The view (eye at 0, looking
    down z, focal 1) puts a point (x, y, 1) on the pixel (x, y) exactly, so the ties are exact."""
    rng = np.random.default_rng(seed)
    view = np.array([0, 0, 0, 1, 0, 0, 0, -1, 0, 0, 0, 1, 1.0, 400.0, 300.0]) - np.r_[np.zeros(13), 400.0, 300.0]
    lattice = np.stack(np.meshgrid(np.arange(100.0, 700.0, 40.0), np.arange(100.0, 500.0, 40.0)), axis=-1).reshape(-1, 2)
    samples = lattice[rng.permutation(len(lattice))[:30]]
    samples = np.concatenate([samples, samples[:4]])  # repeated: the first is the answer
    if seed == 3:  # a stroke's samples: along a line, evenly spaced
        samples = np.stack([np.linspace(150, 650, 34), np.linspace(120, 480, 34)], axis=1)
    pixels = np.concatenate([rng.uniform(-300, 1100, size=(4000, 2)),  # off the screen too
                             np.round(rng.uniform(80, 720, size=(4000, 2)) / 20) * 20,  # on bisectors
                             samples[rng.integers(0, len(samples), 200)],
                             [[1e9, -1e9], [-5e7, 3.0]]])
    points = np.concatenate([np.column_stack([pixels, np.ones(len(pixels))]), [[10.0, 10.0, -1.0]]])  # last: behind
    rows = np.arange(len(points))
    assert np.array_equal(regions._pixels(view, points[:-1])[0], pixels)
    compiled = regions.pixel_bands(points, rows, view, samples, compiled=True)
    reference = regions.pixel_bands(points, rows, view, samples, compiled=False)
    assert np.array_equal(compiled, reference)
    assert compiled[-1] == -1 and len(np.unique(compiled)) > 10
