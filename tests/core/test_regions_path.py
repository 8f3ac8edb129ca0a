"""Cutting a stroke's region along its path (sdeform.regions.cut_along_path): what lies beside the
path is left out and takes the side algorithm 3 gives it; nothing of a region that follows the
path is lost, around a bend or where bands narrow either."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform import regions
from sdeform.compiled import setup_kernel
from sdeform.shapes import l_shape, u_shape


def seeds_along(mesh, path, reach):
    """Vertices within ``reach`` of the polyline ``path`` (what a stroke's rays would hit)."""
    v = mesh.vertices
    near = np.zeros(mesh.n_vertices, dtype=bool)
    for a, b in zip(path[:-1], path[1:]):
        d = b - a
        t = np.clip((v - a) @ d / (d @ d), 0.0, 1.0)
        near |= np.linalg.norm(v - (a + t[:, None] * d), axis=1) < reach
    return np.flatnonzero(near)


def test_the_other_arm_of_a_u_is_left_out_on_the_side_of_the_end():
    mesh = u_shape()  # arms along y at x ~ -0.25 and 0.25, joined by the base at y < 0.4
    v = mesh.vertices
    path = np.array([[-0.25, 3.35, 0.2], [-0.25, 0.15, 0.2]])  # down the front of the left arm
    seeds = seeds_along(mesh, path, 0.03)
    region = regions.segment_between_planes(mesh, path[0], (0, -1, 0), path[1], (0, 1, 0), seeds)
    # Between the planes, over the topology, both arms are one piece (through the base) ...
    roi = region == sdeform.ROI
    right = (v[:, 0] > 0) & (v[:, 1] > 0.8) & (v[:, 1] < 3.3)
    assert roi[right].all()
    cut = regions.segment_between_planes(mesh, path[0], (0, -1, 0), path[1], (0, 1, 0), seeds, path=path)
    left = (v[:, 0] < 0) & (v[:, 1] > 0.2) & (v[:, 1] < 3.35)
    assert (cut[left] == sdeform.ROI).all()
    # ... cut along the path, the right arm above the base is out, on the side of the path's end.
    assert (cut[right] == sdeform.END).all()
    assert np.array_equal(regions.cut_along_path(mesh, roi, seeds, path), cut == sdeform.ROI)


def test_drawn_the_other_way_the_left_out_arm_is_on_the_side_of_the_start():
    mesh = u_shape()
    v = mesh.vertices
    path = np.array([[-0.25, 0.15, 0.2], [-0.25, 3.35, 0.2]])  # up the left arm from the base
    seeds = seeds_along(mesh, path, 0.03)
    cut = regions.segment_between_planes(mesh, path[0], (0, 1, 0), path[1], (0, -1, 0), seeds, path=path)
    assert (cut[(v[:, 0] > 0) & (v[:, 1] > 0.8)] == sdeform.START).all()


def test_a_region_that_follows_a_bent_path_loses_nothing():
    mesh = l_shape()  # trunk along x at y = 0, branch up y at x = 0
    # along the top of the trunk, then up the inner side of the branch: a right-angle bend
    path = np.array([[-1.9, 0.3, 0.0], [-0.3, 0.3, 0.0], [-0.3, 2.2, 0.0]])
    seeds = seeds_along(mesh, path, 0.03)
    roi = mesh.referenced.copy()
    assert np.array_equal(regions.cut_along_path(mesh, roi, seeds, path), roi)


def test_a_path_too_short_for_two_bands_keeps_the_region():
    mesh = u_shape()
    path = np.array([[-0.25, 1.0, 0.2], [-0.25, 1.05, 0.2]])
    roi = mesh.referenced.copy()
    assert np.array_equal(regions.cut_along_path(mesh, roi, seeds_along(mesh, path, 0.03), path), roi)


@pytest.mark.skipif(setup_kernel("window_reach") is None, reason="numba is not installed")
@pytest.mark.parametrize("seed", range(3))
def test_compiled_window_search_reaches_what_the_components_do(seed):
    mesh = u_shape()
    rng = np.random.default_rng(seed)
    allowed = rng.random(mesh.n_vertices) < 0.9
    window = (mesh.vertices[:, 1] // 0.3).astype(np.int64) + rng.integers(0, 2, mesh.n_vertices)
    window[~allowed] = -1
    seeds = rng.choice(mesh.n_vertices, 20, replace=False)
    compiled = regions.reach_within_windows(mesh, window, seeds, compiled=True)
    reference = regions.reach_within_windows(mesh, window, seeds, compiled=False)
    assert np.array_equal(compiled, reference) and compiled.any() and not compiled.all()


@pytest.mark.skipif(setup_kernel("nearest_sample") is None, reason="numba is not installed")
@pytest.mark.parametrize("seed", range(3))
def test_compiled_nearest_sample_is_the_numpy_answer(seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(5000, 2))
    samples = np.round(rng.normal(size=(17, 2)), 1)
    points[:50] = samples[rng.integers(0, 17, 50)]  # on a sample ...
    samples = np.concatenate([samples, samples[:3]])  # ... which may come twice: the first is taken
    compiled = regions.nearest_sample(points, samples, compiled=True)
    assert np.array_equal(compiled, regions.nearest_sample(points, samples, compiled=False))
    assert compiled.max() < 17


@pytest.mark.skipif(setup_kernel("pixel_bands") is None, reason="numba is not installed")
def test_compiled_pixel_bands_are_the_numpy_bands_and_skip_what_is_behind_the_eye():
    mesh = u_shape()
    camera = sdeform.Camera.look_at((-0.25, 1.7, 0.0), (-0.25, 3.0, 0.0), up=(0, 0, 1), fov_y=90)  # inside an arm
    rows = np.arange(mesh.n_vertices)
    samples = np.stack([np.full(12, 400.0), np.linspace(50, 550, 12)], axis=1)
    view = regions._view(camera)
    compiled = regions.pixel_bands(mesh.vertices, rows, view, samples, compiled=True)
    assert np.array_equal(compiled, regions.pixel_bands(mesh.vertices, rows, view, samples, compiled=False))
    behind = (mesh.vertices - camera.eye) @ np.asarray(camera.basis[2]) <= 0
    assert behind.any() and (compiled[behind] == -1).all() and (compiled[~behind] >= 0).all()
    assert len(np.unique(compiled[~behind])) > 6
