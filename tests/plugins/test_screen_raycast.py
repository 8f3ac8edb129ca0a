"""Camera rays cast through the screen grid (no BVH) give Open3D's hits: misses, back faces, grazing rays, posed meshes.

Open3D's scene works in float32 relative to the mesh's bounding centre and
the grid in float64, so distances and points are compared to 1e-5 R; at an
edge shared by two faces either may be named, so faces are checked by the
hit point lying on the face each one names.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform import shapes
from sdeform.curves import resample_polyline
from sdeform_builtins import _open3d_raycast as raycast
from sdeform_builtins import _screen_raycast as screen

TOLERANCE = 1e-5  # of the bounding radius


def random_camera(rng, mesh, inside: bool = False) -> sdeform.Camera:
    """A camera around ``mesh`` looking at a point near its centre, or inside it (next to a vertex)."""
    center, radius = mesh.bounding_sphere
    if inside:
        eye = 0.9 * mesh.vertices[rng.integers(mesh.n_vertices)] + 0.1 * center
    else:
        direction = rng.normal(size=3)
        eye = center + radius * rng.uniform(1.05, 4.0) * direction / np.linalg.norm(direction)
    return sdeform.Camera.look_at(eye, center + rng.normal(scale=0.3 * radius, size=3), up=rng.normal(size=3),
                                  fov_y=rng.uniform(20, 90), width=int(rng.integers(50, 900)),
                                  height=int(rng.integers(50, 700)))


def random_pixels(rng, camera, k: int) -> np.ndarray:
    """k pixels: a stroke (a resampled random polyline) and scattered ones, some outside the image,
    some on whole pixels (the grid's cell borders)."""
    size = np.array([camera.width, camera.height])
    stroke = resample_polyline(rng.uniform(0.1, 0.9, size=(4, 2)) * size, k // 2)
    scattered = rng.uniform(-0.1, 1.1, size=(k - k // 2, 2)) * size
    scattered[::2] = np.round(scattered[::2])
    return np.concatenate([stroke, scattered])


def open3d_hits(mesh, camera, pixels) -> raycast.RayHits:
    """What Open3D's scene gives for the camera rays through ``pixels`` (out-of-image pixels included)."""
    origins, directions = camera.rays(pixels)
    return raycast.cast_rays(mesh, origins, directions)


def grid_hits(mesh, camera, pixels) -> raycast.RayHits:
    _, directions = camera.rays(pixels)
    return raycast.cast_through_screen_grid(mesh, camera, directions, pixels)


def lies_on_named_face(mesh, hits) -> np.ndarray:
    """(h,) bool: each hit point lies on the face its hit names (within TOLERANCE R)."""
    a, b, c = (mesh.vertices[mesh.faces[hits.triangle[hits.hit], j]] for j in range(3))
    p = hits.points[hits.hit]
    # Barycentric coordinates of p in its triangle; p on the triangle's plane.
    e1, e2, w = b - a, c - a, p - a
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    w1, w2 = (w * e1).sum(1), (w * e2).sum(1)
    den = d11 * d22 - d12 ** 2
    s, t = (d22 * w1 - d12 * w2) / den, (d11 * w2 - d12 * w1) / den
    off_plane = np.linalg.norm(w - s[:, None] * e1 - t[:, None] * e2, axis=1)
    slack = TOLERANCE * mesh.radius / np.sqrt(np.minimum(d11, d22))
    return (s >= -slack) & (t >= -slack) & (s + t <= 1 + slack) & (off_plane <= TOLERANCE * mesh.radius)


def assert_same_hits(mesh, mine, reference) -> None:
    assert np.array_equal(mine.hit, reference.hit), np.flatnonzero(mine.hit != reference.hit)
    hit = reference.hit
    assert np.allclose(mine.distance[hit], reference.distance[hit], rtol=0, atol=TOLERANCE * mesh.radius)
    assert np.allclose(mine.points[hit], reference.points[hit], rtol=0, atol=TOLERANCE * mesh.radius)
    assert np.isinf(mine.distance[~hit]).all() and (mine.triangle[~hit] == -1).all()
    assert np.isnan(mine.points[~hit]).all()
    assert lies_on_named_face(mesh, mine).all() and lies_on_named_face(mesh, reference).all()


def back_facing(mesh, camera, hits) -> np.ndarray:
    """(n,) bool: the hit face turns its back to the ray (its normal along the ray)."""
    _, directions = camera.rays(camera.project(hits.points[hits.hit])[0])
    normals = mesh.face_normals[hits.triangle[hits.hit]]
    out = np.zeros(len(hits.hit), dtype=bool)
    out[hits.hit] = (normals * directions).sum(1) > 0
    return out


# -- the kernel ----------------------------------------------------------------------------------


def test_moller_trumbore_on_one_triangle():
    relative = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [2.0, 2.0, 2.0]])  # (3, n): z = 2 triangle
    triangle = np.array([[0, 1, 2]] * 5)
    directions = np.array([[0.0, 0.0, 1.0],  # through the corner: hits at t = 2
                           [0.2, 0.2, 1.0],  # inside
                           [0.8, 0.8, 1.0],  # beyond the hypotenuse
                           [0.0, 0.0, -1.0],  # away from the triangle
                           [1.0, 0.0, 0.0]])  # in the triangle's plane direction: parallel
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    t = screen.moller_trumbore(relative, triangle, directions)
    assert t[0] == pytest.approx(2.0)
    assert t[1] == pytest.approx(2.0 * np.sqrt(1.08))
    assert np.isinf(t[2:]).all()
    # The same triangle wound the other way (its back to the rays) is hit at the same t.
    assert np.allclose(screen.moller_trumbore(relative, triangle[:, ::-1], directions)[:2], t[:2])


def test_no_rays_and_rays_that_see_nothing():
    mesh = shapes.block((2.0, 1.0, 1.0), (8, 4, 4))
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0))
    assert len(grid_hits(mesh, cam, np.zeros((0, 2))).hit) == 0
    away = sdeform.Camera.look_at((0, 0, 5), (0, 0, 10))  # the block is behind the eye
    hits = grid_hits(mesh, away, [[400, 300], [10, 10]])
    assert not hits.hit.any() and (hits.triangle == -1).all()


# -- equality with Open3D ------------------------------------------------------------------------


@pytest.mark.parametrize("make", [shapes.block, shapes.cylinder, shapes.t_shape, shapes.u_shape],
                         ids=["block", "cylinder", "T", "U"])
def test_grid_hits_are_open3d_hits_on_procedural_meshes(make):
    mesh = make()
    rng = np.random.default_rng(13)
    seen = np.zeros(4, dtype=int)  # hits, misses, back-face hits, hits from inside
    for trial in range(12):
        inside = trial % 4 == 0
        cam = random_camera(rng, mesh, inside)
        pixels = random_pixels(rng, cam, int(rng.integers(2, 400)))
        mine, reference = grid_hits(mesh, cam, pixels), open3d_hits(mesh, cam, pixels)
        assert_same_hits(mesh, mine, reference)
        seen += [mine.hit.sum(), (~mine.hit).sum(), back_facing(mesh, cam, mine).sum(), inside * mine.hit.sum()]
    assert (seen > 20).all(), seen


def test_grid_hits_are_open3d_hits_on_the_horse(models):
    mesh = sdeform.load_mesh(models("horse.ply"))
    rng = np.random.default_rng(7)
    seen = np.zeros(2, dtype=int)
    for trial in range(8):
        cam = random_camera(rng, mesh, inside=trial == 0)
        pixels = random_pixels(rng, cam, 400)
        mine = grid_hits(mesh, cam, pixels)
        assert_same_hits(mesh, mine, open3d_hits(mesh, cam, pixels))
        seen += [mine.hit.sum(), (~mine.hit).sum()]
    assert (seen > 100).all(), seen


def test_grid_hits_are_open3d_hits_on_a_posed_mesh():
    """A tube bent by a curve (a pose as the editor makes one), cast from where it now curls."""
    tube = shapes.cylinder(radius=0.3, length=4.0, segments=32, rings=64)
    doc = sdeform.Document(tube)
    cid = doc.add_handle("polyline", points=[[-1.9, 0, 0], [-0.6, 0, 0], [0.6, 0, 0], [1.9, 0, 0]])[0]
    points = doc.curves[cid].control_points
    doc.move_control_points(cid, {3: points[3] + (-0.8, 1.5, 0.4), 2: points[2] + (0.0, 0.6, 0.2)})
    posed = tube.with_vertices(doc.positions)
    assert np.abs(posed.vertices - tube.vertices).max() > 0.5  # really posed
    rng = np.random.default_rng(3)
    for trial in range(8):
        cam = random_camera(rng, posed, inside=trial == 0)
        pixels = random_pixels(rng, cam, 300)
        assert_same_hits(posed, grid_hits(posed, cam, pixels), open3d_hits(posed, cam, pixels))


def test_grazing_rays_along_a_tube_silhouette():
    """Rays within a fraction of a pixel of the tube's outline, where facets are seen edge-on."""
    tube = shapes.cylinder()
    rng = np.random.default_rng(5)
    for eye in [(0.3, 0.0, 6.0), (0.2, 0.1, 3.0), (-1.0, 2.0, 2.0)]:
        cam = sdeform.Camera.look_at(eye, (0.3, 0.0, 0.0), fov_y=40)
        e = np.asarray(eye)
        # Tangent points of the tube's circle (radius 0.5 in y, z) seen from the eye.
        angle, half = np.arctan2(e[2], e[1]), np.arccos(0.5 / np.hypot(e[1], e[2]))
        theta = angle + rng.choice([-1, 1], 400) * half
        outline = np.stack([rng.uniform(-1.5, 1.5, 400), 0.5 * np.cos(theta), 0.5 * np.sin(theta)], axis=1)
        pixels = cam.project(outline)[0] + rng.normal(scale=0.3, size=(400, 2))
        mine = grid_hits(tube, cam, pixels)
        assert_same_hits(tube, mine, open3d_hits(tube, cam, pixels))
        assert 0 < mine.hit.sum() < 400


def test_rays_through_vertices_and_edges_of_a_grid_seen_head_on():
    """A block's front face seen square on: pixels exactly on projected vertices, where six faces meet."""
    mesh = shapes.block((2.0, 1.0, 1.0), (8, 4, 4))
    cam = sdeform.Camera.look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), fov_y=30, width=200, height=200)
    v = mesh.vertices
    front = v[np.isclose(v[:, 2], 0.5) & (np.abs(v[:, 0]) < 0.99) & (np.abs(v[:, 1]) < 0.49)]  # not the outline
    pixels = cam.project(front)[0]
    pixels = np.concatenate([pixels, 0.5 * (pixels[1:] + pixels[:-1]), [[100.0, 100.0]]])
    mine = grid_hits(mesh, cam, pixels)
    assert mine.hit.all()
    assert_same_hits(mesh, mine, open3d_hits(mesh, cam, pixels))
    assert np.allclose(mine.points[:, 2], 0.5)


# -- which way cast_pixels goes ------------------------------------------------------------------


def test_cast_pixels_on_a_new_mesh_builds_no_scene_and_matches_the_scene():
    mesh = shapes.block()  # 9,216 faces: up to 1,152 rays go through the grid
    cam = sdeform.Camera.look_at((1.0, 2.0, 6.0), (0.3, 0.0, 0.0), fov_y=50, width=300, height=200)
    pixels = random_pixels(np.random.default_rng(1), cam, 300)
    first = raycast.cast_pixels(mesh, cam, pixels)
    assert not raycast.has_scene(mesh)
    outside = ~raycast.in_view(cam, pixels)
    assert outside.any() and not first.hit[outside].any()  # the image's rule holds on both paths
    raycast.scene_for(mesh)
    assert_same_hits(mesh, first, raycast.cast_pixels(mesh, cam, pixels))


def test_cast_pixels_uses_a_built_scene_and_the_scene_for_many_rays(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the screen grid was used")

    cam = sdeform.Camera.look_at((1.0, 2.0, 6.0), (0.3, 0.0, 0.0), fov_y=50)
    small = shapes.block((2.0, 1.0, 1.0), (8, 4, 4))  # 320 faces
    built = shapes.block()
    raycast.scene_for(built)
    monkeypatch.setattr(raycast, "first_hits_from_eye", refuse)
    pixels = random_pixels(np.random.default_rng(2), cam, 100)
    raycast.cast_pixels(built, cam, pixels)
    raycast.cast_pixels(small, cam, pixels)  # 100 rays, 320 faces: fewer than 8 faces a ray
    assert raycast.has_scene(small)


def test_too_many_candidate_pairs_go_through_the_scene(monkeypatch):
    """A camera inside a dense mesh with many rays would pair every ray with every face crossing the
    eye's plane: past MAX_PAIRS the grid gives up and cast_pixels builds the scene instead."""
    mesh = shapes.block()
    cam = sdeform.Camera.look_at((0.1, 0.05, 0.0), (1.0, 0.2, 0.3), fov_y=60, width=300, height=200)  # inside
    pixels = random_pixels(np.random.default_rng(4), cam, 200)
    grid = grid_hits(mesh, cam, pixels)
    monkeypatch.setattr(screen, "MAX_PAIRS", 100)
    assert grid_hits(mesh, cam, pixels) is None
    hits = raycast.cast_pixels(mesh, cam, pixels)
    assert raycast.has_scene(mesh)
    visible = raycast.in_view(cam, pixels)
    assert_same_hits(mesh, hits[visible], grid[visible])
    assert hits[visible].hit.all() and not hits.hit[~visible].any()


def test_a_stroke_on_a_new_mesh_selects_what_it_selects_with_the_scene():
    """select_from_stroke casts its seeds and control points in one call, through the grid, to the same result."""
    from sdeform_builtins.sources.stroke import select_from_stroke

    mesh = shapes.cylinder()
    cam = sdeform.Camera.look_at((0.0, 1.0, 5.0), (0.0, 0.0, 0.0), fov_y=45)
    stroke = cam.project([[-1.5, 0.1, 0.5], [0.0, 0.3, 0.45], [1.5, 0.1, 0.5]])[0]
    stroke = resample_polyline(stroke, 80)
    fresh = select_from_stroke(mesh, stroke, cam, n_points=7)
    assert not raycast.has_scene(mesh)
    raycast.scene_for(mesh)
    warm = select_from_stroke(mesh, stroke, cam, n_points=7)
    assert np.array_equal(fresh.region, warm.region)
    assert np.array_equal(fresh.bridged, warm.bridged)
    assert np.allclose(fresh.control_points, warm.control_points, atol=TOLERANCE * mesh.radius)
