"""The ``skeleton`` handle source: slab centroids of the sketched ROI as a curve inside the mesh."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.curves import catmull_rom
from sdeform.shapes import cylinder
from sdeform_builtins import _open3d_raycast as raycast
from sdeform_builtins.sources.stroke import select_from_stroke
from sdeform_builtins.sources.skeleton import skeleton_control_points, slab_of, slab_planes
from test_sketch import hind_leg_view, hind_legs  # the occluded-leg view both sources are tested on


def stroke_between(camera, a, b, n=300):
    px, _ = camera.project(np.array([a, b], dtype=np.float64))
    return np.linspace(px[0], px[1], n)


def slab_middles(surface_points):
    """Middles along x of the slabs of a surface curve running along x."""
    origins, _ = slab_planes(surface_points)
    bounds = np.concatenate([[surface_points[0, 0]], origins[:, 0], [surface_points[-1, 0]]])
    return 0.5 * (bounds[1:] + bounds[:-1])


@pytest.mark.parametrize("up", [(0, 1, 0), (1, 1, 0), (1, -0.3, 0)])
def test_skeleton_curve_lies_on_the_cylinder_axis(up):
    radius = 0.5
    mesh = cylinder(radius=radius, length=4.0)
    cam = sdeform.Camera.look_at((0.0, 0.0, 8.0), (0.0, 0.0, 0.0), up=up, fov_y=45)
    stroke = stroke_between(cam, (-1.51, 0, radius), (1.49, 0, radius))
    doc = sdeform.Document(mesh)
    sid = doc.add_handle("skeleton", stroke=stroke, camera=cam)[0]
    cid = doc.add_handle("sketch", stroke=stroke, camera=cam)[0]
    skel, surf = doc.curves[sid], doc.curves[cid]
    assert skel.kind == "skeleton" and skel.n_points == 6
    samples, _ = catmull_rom(skel.control_points, np.linspace(0.0, 1.0, 400))
    assert np.hypot(samples[:, 1], samples[:, 2]).max() < 0.02 * radius
    # ... while the surface curve of the same stroke lies on the surface,
    surf_samples, _ = catmull_rom(surf.control_points, np.linspace(0.0, 1.0, 400))
    assert np.abs(np.hypot(surf_samples[:, 1], surf_samples[:, 2]) - radius).max() < 0.002 * radius
    assert raycast.distance_to_surface(mesh, surf.control_points).max() < 1e-5 * mesh.radius
    # ... and both bind the same vertices.
    assert np.array_equal(skel.region, surf.region)


def test_skeleton_points_are_the_centres_of_the_slabs():
    """On a cylinder the slab centroid lies halfway between the slab's planes."""
    mesh = cylinder(radius=0.5, length=4.0, rings=192)
    cam = sdeform.Camera.look_at((0.0, 0.0, 8.0), (0.0, 0.0, 0.0), fov_y=45)
    sel = select_from_stroke(mesh, stroke_between(cam, (-1.51, 0, 0.5), (1.49, 0, 0.5)), cam)
    points = skeleton_control_points(mesh, sel.roi, sel.control_points)
    middles = slab_middles(sel.control_points)
    spacing = 4.0 / 192
    assert np.abs(points[:, 0] - middles).max() < spacing
    # The planes sit halfway in curve parameter: between the middle control points exactly
    # halfway, and the end slabs about half as long as the others.
    origins, _ = slab_planes(sel.control_points)
    cx = sel.control_points[:, 0]
    assert np.allclose(origins[1:-1, 0], 0.5 * (cx[1:-2] + cx[2:-1]), atol=1e-9)
    chord = np.diff(cx).mean()
    assert 0.4 * chord < origins[0, 0] - cx[0] < 0.5 * chord
    assert 0.4 * chord < cx[-1] - origins[-1, 0] < 0.5 * chord


def test_centroids_are_area_weighted_so_sampling_density_does_not_pull_them():
    base = cylinder(radius=0.5, length=4.0, rings=600)
    v = np.array(base.vertices)
    u = (v[:, 0] + 2.0) / 4.0
    v[:, 0] = -2.0 + 4.0 * u ** 3  # rings crowd at the -x end
    mesh = sdeform.Mesh(v, base.faces)
    cam = sdeform.Camera.look_at((0.0, 0.0, 8.0), (0.0, 0.0, 0.0), fov_y=45)
    sel = select_from_stroke(mesh, stroke_between(cam, (-1.51, 0, 0.5), (1.49, 0, 0.5)), cam)
    points = skeleton_control_points(mesh, sel.roi, sel.control_points)
    middles = slab_middles(sel.control_points)
    assert np.abs(points[:, 0] - middles).max() < 0.006  # the ring spacing is up to 0.02 here
    # A plain vertex average would be pulled towards the dense rings.
    x = mesh.vertices[sel.roi]
    slab = slab_of(x, sel.control_points)
    plain = np.array([x[slab == j, 0].mean() for j in range(len(middles))])
    assert np.abs(plain - middles).max() > 0.015


def test_slabs_are_between_the_halfway_planes():
    points = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    origins, normals = slab_planes(points)
    # Halfway in parameter: the duplicated end points make the end segments slower, 0.4375 not 0.5.
    assert np.allclose(origins[:, 0], [0.4375, 1.5, 2.5625]) and np.allclose(normals, [1, 0, 0])
    x = np.random.default_rng(3).uniform(-1, 4, size=(500, 3))
    expected = np.searchsorted(origins[:, 0], x[:, 0])
    assert np.array_equal(slab_of(x, points), expected)


@pytest.mark.parametrize("bend", [0.0, 1.5])
def test_the_compiled_slab_test_gives_numpys_slabs(bend):
    """The compiled slab sums and numpy's ``slab_of`` sum each dot product in one order: the same slab
    for every point (counted with weight 1), also for points exactly on a plane (an origin is on its
    plane: in front of it) and where a bent curve's planes cross."""
    pytest.importorskip("numba")
    from sdeform.compiled import setup_kernel
    rng = np.random.default_rng(5)
    points = np.array([[0.0, 0, 0], [1, 0.2, 0], [2, bend, 0.3], [3, 0, 1], [3.5, -bend, 1.2]]) \
        + rng.uniform(-0.01, 0.01, size=(5, 3))  # (no round numbers: the sums' order shows at the ties)
    origins, normals = slab_planes(points)
    x = np.concatenate([rng.uniform(-1, 4, size=(2000, 3)), origins])
    slab = slab_of(x, points)
    assert len(set(slab.tolist())) == len(points)  # every slab holds points
    if not bend:  # planes that do not cross: origin j is in front of planes 0..j, behind the rest
        assert np.array_equal(slab[-len(origins):], np.arange(1, len(origins) + 1))
    kernel = setup_kernel("slab_sums", compiled=True)
    for i in range(len(x)):  # each point alone: the slab it is counted in
        total, _ = kernel(x[i:i + 1], origins, normals, np.ones(1), len(points))
        assert total[slab[i]] == 1.0, i
    total, _ = kernel(x, origins, normals, np.ones(len(x)), len(points))
    assert np.array_equal(total, np.bincount(slab, minlength=len(points)).astype(float))


def test_horse_leg_skeleton_is_inside_the_near_leg(models):
    horse = sdeform.load_mesh(models("horse.ply"))
    cam, stroke = hind_leg_view(horse)
    near, far = hind_legs(horse)
    doc = sdeform.Document(horse)
    sid = doc.add_handle("skeleton", stroke=stroke, camera=cam)[0]
    skel = doc.curves[sid]
    assert not far[skel.roi].any()
    pts = skel.control_points
    scene = raycast.scene_for(horse)
    import open3d as o3d

    inside = scene.scene.compute_occupancy(o3d.core.Tensor((pts - scene.center).astype(np.float32))).numpy()
    assert inside.all()
    # Well inside: a good part of the leg's radius (about 6 mm) away from the surface, on average
    # half of it, where the surface curve's points are at distance zero.
    depth = raycast.distance_to_surface(horse, pts)
    assert depth.min() > 0.0012 and depth.mean() > 0.0025
    # The skeleton curve drives the leg: dragging its lowest point moves the hoof, not the body.
    before = np.array(doc.positions)
    doc.move_control_points(sid, {len(pts) - 1: pts[-1] + (0.0, 0.012, 0.0)})
    v = horse.vertices
    body = v[:, 2] > -0.01
    hoof = (skel.region == sdeform.END) & (v[:, 2] < -0.068)
    assert hoof.sum() > 50
    assert np.abs(doc.positions[body] - v[body]).max() < 1e-9 * horse.radius
    assert np.linalg.norm(doc.positions[hoof] - v[hoof], axis=1).min() > 0.006
    doc.undo()
    assert np.array_equal(doc.positions, before)


def test_the_compiled_slab_sums_give_numpys_bits():
    """The skeleton's weighted sums per slab, compiled in one pass or by numpy's count and sparse
    product: the same additions in the same order, the same bits (the T shape's vertices, some
    slabs empty)."""
    pytest.importorskip("numba")
    from sdeform.shapes import t_shape
    from sdeform_builtins.sources.skeleton import slab_sums
    mesh = t_shape()
    roi = np.arange(mesh.n_vertices)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    points = np.linspace(lo - 0.3 * (hi - lo), hi, 9) + np.random.default_rng(2).uniform(-0.05, 0.05, size=(9, 3))
    compiled, reference = slab_sums(mesh, roi, points, compiled=True), slab_sums(mesh, roi, points, compiled=False)
    assert (compiled[0] == 0).any() and (compiled[0] > 0).sum() >= 4  # empty slabs and full ones
    assert np.array_equal(compiled[0], reference[0]) and np.array_equal(compiled[1], reference[1])
