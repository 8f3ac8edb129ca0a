"""The numpy z-buffer: depth and coverage against ray-plane intersections, nearest surface, shading, visibility."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.shapes import block
from sdeform_apps.pictures import rasterize as rasterize_module
from sdeform_apps.pictures.rasterize import rasterize

# A unit square in the plane z = 0 (two triangles), seen at a slant so perspective matters.
SQUARE_V = np.array([(-1.0, -1.0, 0.0), (1.0, -1.0, 0.0), (1.0, 1.0, 0.0), (-1.0, 1.0, 0.0)])
SQUARE_F = np.array([(0, 1, 2), (0, 2, 3)])
SLANT = sdeform.Camera.look_at((2.2, 0.4, 1.6), (0.0, 0.0, 0.0), (0, 1, 0), fov_y=50, width=160, height=120)


def _pixel_centres(camera):
    rows, cols = np.mgrid[0:camera.height, 0:camera.width]
    return np.stack([cols.ravel() + 0.5, rows.ravel() + 0.5], axis=1)


def _hits_on_plane_z0(camera):
    """World points (H*W, 3) where the pixel-centre rays meet the plane z = 0, and the rays' directions."""
    origins, directions = camera.rays(_pixel_centres(camera))
    t = -origins[:, 2] / directions[:, 2]
    return origins + t[:, None] * directions, directions


def test_coverage_and_depth_match_the_rays_through_the_pixel_centres():
    raster = rasterize([(SQUARE_V, SQUARE_F, (0.5, 0.5, 0.5))], SLANT)
    hits, _ = _hits_on_plane_z0(SLANT)
    inside = (np.abs(hits[:, 0]) < 1) & (np.abs(hits[:, 1]) < 1)
    margin = (np.abs(hits[:, 0]) > 0.98) | (np.abs(hits[:, 1]) > 0.98)  # pixel centres right on the edge: either
    covered = raster.covered.ravel()
    assert 3000 < covered.sum() < 0.9 * covered.size
    assert np.array_equal(covered[~margin], inside[~margin])
    forward = SLANT.basis[2]
    expected = (hits - np.asarray(SLANT.eye)) @ forward
    assert np.allclose(raster.depth.ravel()[covered], expected[covered], rtol=1e-9)
    assert np.isinf(raster.depth.ravel()[~covered]).all() and (raster.mesh.ravel()[~covered] == -1).all()


def test_colours_are_interpolated_perspective_correctly():
    # Red grows linearly with x across the square, green falls; the lighting is the same all over a plane,
    # so red / (red + green) at a pixel is the x of the point the pixel sees.
    s = (SQUARE_V[:, 0] + 1) / 2
    colors = np.stack([s, 1 - s, np.zeros(4)], axis=1)
    raster = rasterize([(SQUARE_V, SQUARE_F, colors)], SLANT)
    hits, _ = _hits_on_plane_z0(SLANT)
    seen = raster.covered.ravel()
    rgb = raster.color.reshape(-1, 3)[seen]
    share = rgb[:, 0] / (rgb[:, 0] + rgb[:, 1])
    assert np.allclose(share, (hits[seen, 0] + 1) / 2, atol=1e-9)
    # Screen-space interpolation would be off by far more at this slant.
    assert np.abs(share - 0.5).max() > 0.4


def test_the_nearest_surface_wins_in_either_order():
    near = (SQUARE_V + (0.0, 0.0, 1.0), SQUARE_F, (0.9, 0.1, 0.1))
    far = (4.0 * SQUARE_V + (0.3, 0.0, -1.0), SQUARE_F, (0.1, 0.1, 0.9))
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), fov_y=50, width=120, height=100)
    a, b = rasterize([near, far], cam), rasterize([far, near], cam)
    assert np.array_equal(a.depth, b.depth) and np.array_equal(a.color, b.color)
    assert a.mesh[50, 60] == 0 and b.mesh[50, 60] == 1  # the near square, whichever its place in the list
    assert a.color[50, 60, 0] > 3 * a.color[50, 60, 2]
    assert a.depth[50, 60] == pytest.approx(4.0)
    assert a.mesh[50, 5] == 1 and a.depth[50, 5] == pytest.approx(6.0)  # outside the near square, the far one


def test_passes_of_any_size_draw_the_same_raster(monkeypatch):
    mesh = block((2.0, 1.0, 1.0), (12, 6, 6))
    cam = sdeform.Camera.look_at((2.5, 1.5, 4.0), (0, 0, 0), fov_y=40, width=150, height=110)
    whole = rasterize([(mesh.vertices, mesh.faces, (0.7, 0.7, 0.7))], cam)
    monkeypatch.setattr(rasterize_module, "FRAGMENTS_PER_PASS", 97)
    pieces = rasterize([(mesh.vertices, mesh.faces, (0.7, 0.7, 0.7))], cam)
    assert np.array_equal(whole.depth, pieces.depth) and np.array_equal(whole.color, pieces.color)


def test_lambert_shading_follows_the_light_and_back_faces_are_lit_as_front():
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), fov_y=40, width=80, height=80)
    front = rasterize([(SQUARE_V, SQUARE_F, (1.0, 1.0, 1.0))], cam)
    flipped = rasterize([(SQUARE_V, SQUARE_F[:, ::-1], (1.0, 1.0, 1.0))], cam)
    assert np.array_equal(front.color, flipped.color)
    right, up, forward = cam.basis
    light = np.array(rasterize_module.KEY_LIGHT) @ np.stack([right, up, -forward])
    lambert = light[2] / np.linalg.norm(light)  # the square faces the eye: its normal is +z
    ambient = rasterize_module.AMBIENT
    assert front.color[40, 40] == pytest.approx([ambient + (1 - ambient) * lambert] * 3)


def test_faces_behind_the_eye_and_empty_lists_draw_nothing():
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), fov_y=40, width=40, height=30)
    behind = rasterize([(SQUARE_V + (0.0, 0.0, 8.0), SQUARE_F, (0.5, 0.5, 0.5))], cam)
    empty = rasterize([], cam)
    for raster in (behind, empty):
        assert not raster.covered.any() and np.isinf(raster.depth).all()
        assert (raster.image((0.2, 0.4, 0.6)) == np.round(np.array([0.2, 0.4, 0.6]) * 255)).all()


def _icosphere_like(n=64):
    """A closed UV sphere of radius 1 (vertices, faces), fine enough for visibility tests."""
    from sdeform_apps.pictures.items import unit_sphere

    return unit_sphere(n, 2 * n)


def test_visible_points_follow_the_z_buffer():
    v, f = _icosphere_like()
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), fov_y=30, width=200, height=200)
    raster = rasterize([(v, f, (0.7, 0.7, 0.7))], cam)
    tol = 0.005
    assert raster.visible([(0, 0, 1.0), (0, 0, -1.0)], tol).tolist() == [True, False]
    # Points on the silhouette circle, where the surface turns away from the eye, are seen.
    eye = 5.0
    phi = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    z_contour = 1.0 / eye  # tangent points of a unit sphere seen from (0, 0, 5) lie at z = 1/5
    r = np.sqrt(1 - z_contour ** 2)
    contour = np.stack([r * np.cos(phi), r * np.sin(phi), np.full_like(phi, z_contour)], axis=1)
    assert raster.visible(contour, tol).all()
    # A little behind the silhouette, on the far side, they are hidden.
    far_side = np.stack([0.8 * np.cos(phi), 0.8 * np.sin(phi), np.full_like(phi, -0.6)], axis=1)
    assert not raster.visible(far_side, tol).any()
    # In front of the sphere, off screen, or behind the eye.
    assert raster.visible([(0.0, 0.0, 1.5)], tol).tolist() == [True]
    assert raster.visible([(50.0, 0.0, 0.0), (0.0, 0.0, 6.0)], tol).tolist() == [False, False]


def test_visible_reach_covers_the_depth_jump_at_the_silhouette():
    v, f = _icosphere_like()
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), fov_y=30, width=200, height=200)
    raster = rasterize([(v, f, (0.7, 0.7, 0.7))], cam)
    # Just inside the silhouette circle the pixel sees the sphere's front, well nearer than the contour point.
    phi = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    z_contour = 0.2
    r = np.sqrt(1 - z_contour ** 2)
    contour = np.stack([r * np.cos(phi), r * np.sin(phi), np.full_like(phi, z_contour)], axis=1)
    own_pixel = raster.visible(contour, 0.005, reach=0)
    assert not own_pixel.all()  # sampled on the near side of the jump, some would be lost ...
    assert raster.visible(contour, 0.005, reach=1).all()  # ... the farthest depth within a pixel keeps them
