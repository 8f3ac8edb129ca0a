"""The ``sketch`` handle source: from a stroke on the screen to a bound surface curve."""

from __future__ import annotations

import gc
import weakref

import numpy as np
import pytest
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

import sdeform
from sdeform.curves import catmull_rom, resample_polyline
from sdeform.shapes import block, cylinder
from sdeform_builtins import _open3d_raycast as raycast
from sdeform_builtins.sources import stroke as source_stroke
from sdeform_apps.pictures import figures
from sdeform_apps.pictures.figures import region_colors
from sdeform_builtins.sources.stroke import filter_stroke, select_from_stroke

# -- helpers ----------------------------------------------------------------------------


def stroke_between(camera, a, b, n=200):
    """A straight stroke (n, 2) from the pixel of 3D point a to that of b."""
    px, _ = camera.project(np.array([a, b], dtype=np.float64))
    return np.linspace(px[0], px[1], n)


def connected_pieces(mesh, vertices) -> int:
    """Number of connected pieces of the sub-mesh graph induced by ``vertices``."""
    sub = mesh.vertex_adjacency[vertices][:, vertices]
    return csgraph.connected_components(sub, directed=False)[0]


@pytest.fixture(scope="module")
def horse():
    from sdeform_test_support import model_path

    return sdeform.load_mesh(model_path("horse.ply"))


# The horse stands along y with z up, facing +y; its hind legs are the pieces of the mesh
# below the belly (z < -0.02) behind the middle (y < -0.04), told apart by x: the near leg
# (seen from +x) at x ~ 0.033, the far one at x ~ -0.0025.
def hind_legs(mesh):
    v = mesh.vertices
    low = (v[:, 2] < -0.02) & (v[:, 1] < -0.04)
    return low & (v[:, 0] > 0.02), low & (v[:, 0] < 0.015)


def leg_axis(mesh, leg, z_top=-0.028, z_bottom=-0.062, n=30):
    """(n, 3) centroids of horizontal slices of a leg, top to bottom."""
    v = mesh.vertices
    return np.array([v[leg & (np.abs(v[:, 2] - z) < 0.002)].mean(axis=0) for z in np.linspace(z_top, z_bottom, n)])


def hind_leg_view(mesh):
    """A camera from the near side, turned so that the far hind leg hides right behind the near one,
    and a stroke down the near hind leg."""
    near, far = hind_legs(mesh)
    a, b = leg_axis(mesh, near), leg_axis(mesh, far)
    direction = (a - b).mean(axis=0)
    direction[2] = 0
    direction /= np.linalg.norm(direction)
    target = 0.5 * (a.mean(axis=0) + b.mean(axis=0))
    cam = sdeform.Camera.look_at(target + 0.35 * direction, target, up=(0, 0, 1), fov_y=30)
    stroke, _ = cam.project(a)
    return cam, resample_polyline(stroke, 120)


def back_stroke(mesh, camera, y0=-0.07, y1=0.03, n=40):
    """A stroke along the horse's back seen from the side, a little below its silhouette."""
    v = mesh.vertices[mesh.referenced]
    top = []
    for y in np.linspace(y0, y1, n):
        s = v[np.abs(v[:, 1] - y) < 0.002]
        top.append(s[np.argmax(s[:, 2])] - (0.0, 0.0, 0.006))
    px, _ = camera.project(np.array(top))
    return px


def cut_rings(mesh, centres, half_width=0.002):
    """The mesh without the faces whose centroid is within ``half_width`` of y = c, for each c."""
    centroid = mesh.vertices[mesh.faces].mean(axis=1)
    drop = np.zeros(mesh.n_faces, dtype=bool)
    for c in centres:
        drop |= np.abs(centroid[:, 1] - c) < half_width
    return sdeform.Mesh(mesh.vertices, mesh.faces[~drop], name="cut horse"), mesh.faces[drop]


def side_camera():
    return sdeform.Camera.look_at((0.4, 0.0, 0.0), (0.0, 0.0, 0.0), up=(0, 0, 1), fov_y=40)


# -- the stroke filter (algorithm 1) ------------------------------------------------------------


def test_filter_keeps_the_point_where_the_running_mean_reaches_delta():
    stroke = np.stack([np.arange(100.0), np.zeros(100)], axis=1)
    kept = filter_stroke(stroke, 5.0)
    # From a kept point the mean of the next m points is (m+1)/2 away: it reaches 5 at m = 9.
    assert np.array_equal(kept[:-1, 0], np.arange(0.0, 99.0, 9.0))
    assert np.array_equal(kept[-1], stroke[-1])


def test_filter_removes_jitter_but_keeps_both_ends():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 300.0, 900)
    stroke = np.stack([t, 40 * np.sin(t / 60)], axis=1) + rng.normal(scale=1.5, size=(900, 2))
    kept = filter_stroke(stroke, 5.0)
    assert np.array_equal(kept[0], stroke[0]) and np.array_equal(kept[-1], stroke[-1])
    seg = np.linalg.norm(np.diff(kept, axis=0), axis=1)
    assert len(kept) < 120
    # Every segment but the joined tail is at least a few pixels long; the raw stroke's are not.
    assert seg[:-1].min() > 2.0 and np.linalg.norm(np.diff(stroke, axis=0), axis=1).min() < 1.0
    assert seg[-1] >= 2.5


def test_filter_with_zero_delta_keeps_every_point():
    stroke = np.random.default_rng(2).uniform(0, 100, size=(50, 2))
    assert np.array_equal(filter_stroke(stroke, 0.0), stroke)


# -- ray casting ----------------------------------------------------------------------------


def test_ray_cast_scene_is_built_once_per_mesh_and_freed_with_it():
    mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
    first = raycast.scene_for(mesh)
    assert raycast.scene_for(mesh) is first
    other = block((2.0, 1.0, 1.0), (8, 4, 4))
    assert raycast.scene_for(other) is not first
    # The cache holds neither the mesh nor, once the mesh is gone, its scene.
    mesh_ref, scene_ref = weakref.ref(mesh), weakref.ref(first)
    del mesh, first
    gc.collect()
    assert mesh_ref() is None and scene_ref() is None
    assert raycast.scene_for(other) is raycast.scene_for(other)


def test_ray_cast_hits_at_the_right_distance_and_face():
    mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
    origins = np.array([[0.3, 0.2, 5.0], [0.3, 0.2, 5.0], [5.0, 0.1, -0.2]])
    directions = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    hits = raycast.cast_rays(mesh, origins, directions)
    assert hits.hit.tolist() == [True, False, True]
    assert np.allclose(hits.distance[[0, 2]], [4.5, 4.0], atol=1e-6)
    assert np.allclose(hits.points[0], [0.3, 0.2, 0.5], atol=1e-6)
    face = mesh.vertices[mesh.faces[hits.triangle[0]]]
    assert np.allclose(face[:, 2], 0.5)
    assert hits.triangle[1] == -1 and np.isnan(hits.points[1]).all()


def test_pixels_outside_the_image_never_hit():
    mesh = block((4.0, 1.0, 1.0), (8, 4, 4))
    cam = sdeform.Camera.look_at((0, 0, 4), (0, 0, 0), fov_y=60, width=100, height=100)
    # The block is wider than the view: a ray through x = -5 would meet it, but nobody sees that pixel.
    hits = raycast.cast_pixels(mesh, cam, [[50, 50], [-5, 50], [105, 50]])
    assert hits.hit.tolist() == [True, False, False]


# -- what a stroke selects --------------------------------------------------------------------


def test_block_straight_stroke_roi_is_exactly_the_vertices_between_the_planes():
    mesh = block()  # 4 x 1 x 1 along x
    cam = sdeform.Camera.look_at((0.3, 0.2, 6.0), (0.3, 0.2, 0.0), fov_y=45)
    a, b = (-1.03, 0.1, 0.5), (1.07, 0.1, 0.5)  # on the front face, between grid lines
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("sketch", stroke=stroke_between(cam, a, b), camera=cam)[0]
    curve = doc.curves[cid]
    # The planes the issue describes, worked out here on their own: through the hits, normal to
    # the stroke's direction, which on screen is the world x axis.
    x = mesh.vertices[:, 0]
    between = (x >= a[0]) & (x <= b[0])
    assert between.sum() > 1000
    assert np.array_equal(curve.region == sdeform.ROI, between)
    assert np.array_equal(curve.region == sdeform.START, x < a[0])
    assert np.array_equal(curve.region == sdeform.END, x > b[0])
    assert np.allclose(curve.control_points[[0, -1]], [a, b], atol=1e-6)
    assert curve.kind == "surface" and curve.n_points == 6


def test_cutting_planes_face_the_roi():
    mesh = block()
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), up=(1, 1, 0), fov_y=45)
    sel = select_from_stroke(mesh, stroke_between(cam, (-1.0, 0.0, 0.5), (1.2, 0.0, 0.5)), cam)
    o0, n0, o1, n1 = sel.planes
    assert np.allclose(n0, [1, 0, 0], atol=1e-9) and np.allclose(n1, [-1, 0, 0], atol=1e-9)
    roi = mesh.vertices[sel.roi]
    assert ((roi - o0) @ n0 >= -1e-9).all() and ((roi - o1) @ n1 >= -1e-9).all()


def test_surface_curve_lies_on_the_cylinder():
    mesh = cylinder(radius=0.5, length=4.0)
    # Rolled camera: the stroke runs diagonally across the image.
    cam = sdeform.Camera.look_at((0.0, 0.0, 8.0), (0.0, 0.0, 0.0), up=(1, 1, 0), fov_y=45)
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("sketch", stroke=stroke_between(cam, (-1.5, 0, 0.5), (1.5, 0, 0.5)), camera=cam,
                         n_points=7)[0]
    curve = doc.curves[cid]
    assert curve.n_points == 7
    assert raycast.distance_to_surface(mesh, curve.control_points).max() < 1e-5 * mesh.radius
    samples, _ = catmull_rom(curve.control_points, np.linspace(0, 1, 300))
    radial = np.hypot(samples[:, 1], samples[:, 2])
    assert np.abs(radial - 0.5).max() < 0.002 * 0.5
    # Control points at equal arc length along the stroke.
    gaps = np.linalg.norm(np.diff(curve.control_points, axis=0), axis=1)
    assert np.ptp(gaps) < 0.01 * gaps.mean()


def test_horse_stroke_down_the_near_hind_leg_leaves_the_far_leg_out(horse):
    cam, stroke = hind_leg_view(horse)
    near, far = hind_legs(horse)
    # The far leg really hides under the stroke: alone, it is hit by (nearly) every stroke ray.
    far_leg = sdeform.Mesh(horse.vertices, horse.faces[far[horse.faces].all(axis=1)])
    assert raycast.cast_pixels(far_leg, cam, stroke).hit.mean() > 0.9
    doc = sdeform.Document(horse)
    cid = doc.add_handle("sketch", stroke=stroke, camera=cam)[0]
    roi = doc.curves[cid].roi
    assert len(roi) > 800
    assert not far[roi].any()
    assert near[roi].all()
    assert connected_pieces(horse, roi) == 1
    # Without the topology the far leg would come along: it lies between the same planes.
    o0, n0, o1, n1 = select_from_stroke(horse, stroke, cam).planes
    v = horse.vertices
    between = ((v - o0) @ n0 >= 0) & ((v - o1) @ n1 >= 0)
    assert (between & far).sum() > 200


# The fore legs: below the chest (z < -0.02), in front of the middle (y > 0), told apart by x:
# the right one (seen from +x) at x ~ 0.03, the left one at x ~ 0.
def fore_legs(mesh):
    v = mesh.vertices
    low = (v[:, 2] < -0.02) & (v[:, 1] > 0.0)
    return low & (v[:, 0] > 0.015), low & (v[:, 0] < 0.01)


@pytest.mark.parametrize("source", ["sketch", "skeleton"])
def test_horse_stroke_down_the_near_fore_leg_from_above_leaves_the_far_one_out(horse, source):
    """The editor's opening view (from the horse's right, 20 degrees round to the front, 15 above),
    a stroke from the chest down the near fore leg: the planes through the stroke's ends tilt with
    the view, so the region between them joins both fore legs through the chest (before the
    region was cut along the stroke, 1,173 vertices of the far leg below its top third came
    along); only the near one lies along the stroke."""
    near, far = fore_legs(horse)
    cam = sdeform.Camera.look_at(0.335 * np.array([0.908, 0.330, 0.259]), (0, 0, 0), up=(0, 0, 1),
                                 fov_y=45, width=960, height=800)
    leg, _ = cam.project(leg_axis(horse, near, z_top=-0.02, z_bottom=-0.066))
    stroke = np.vstack([leg[:1] - (0.0, 40.0), leg])  # from the chest, 40 pixels above the leg
    doc = sdeform.Document(horse)
    cid = doc.add_handle(source, stroke=resample_polyline(stroke, 120), camera=cam)[0]
    roi = doc.curves[cid].roi
    # Between the cutting planes the far leg is there, all the way down ...
    o0, n0, o1, n1 = select_from_stroke(horse, stroke, cam).planes
    v = horse.vertices
    between = ((v - o0) @ n0 >= 0) & ((v - o1) @ n1 >= 0)
    assert (between & far & (v[:, 2] < -0.04)).sum() > 300
    # ... but the region takes the near leg only: none of the far one below its top third.
    assert (near & between)[roi].sum() > 0.9 * (near & between).sum()
    assert not (far & (v[:, 2] < -0.035))[roi].any()
    assert connected_pieces(horse, roi) == 1
    # Bent below the hip, the near hoof swings, the far leg below its top stays where it was (out
    # of the region, it is on the start's side, the chest's: it no longer bends with the near leg).
    still = far & (v[:, 2] < -0.035)
    assert (doc.curves[cid].region[still] == sdeform.START).all()
    doc.rotate_joint(cid, 1, turn_about_x(30.0))
    p = doc.positions
    assert np.abs(p[still] - v[still]).max() < 1e-9 * horse.radius
    hoof = near & (v[:, 2] < -0.06)
    assert np.linalg.norm(p[hoof] - v[hoof], axis=1).min() > 0.01


def turn_about_x(degrees):
    a = np.radians(degrees)
    return np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])


def test_horse_leg_drag_moves_the_hoof_not_the_body_and_undo_is_exact(horse):
    cam, stroke = hind_leg_view(horse)
    doc = sdeform.Document(horse)
    cid = doc.add_handle("sketch", stroke=stroke, camera=cam)[0]
    curve = doc.curves[cid]
    before = np.array(doc.positions)
    lowest = int(np.argmin(curve.control_points[:, 2]))
    assert lowest == curve.n_points - 1
    move = np.array([0.0, 0.015, 0.004])
    doc.move_control_points(cid, {lowest: curve.control_points[lowest] + move})
    after = np.array(doc.positions)
    v = horse.vertices
    hoof = (curve.region == sdeform.END) & (v[:, 2] < -0.068)
    body = v[:, 2] > -0.01
    assert hoof.sum() > 50 and body.sum() > 20000
    assert (curve.region[body] == sdeform.START).all()
    assert np.abs(after[body] - v[body]).max() < 1e-9 * horse.radius
    shift = np.linalg.norm(after[hoof] - v[hoof], axis=1)
    assert shift.min() > 0.5 * np.linalg.norm(move)
    doc.undo()
    assert np.array_equal(doc.positions, before)
    doc.redo()
    assert np.array_equal(doc.positions, after)


def test_stroke_over_two_pieces_binds_both_and_bending_keeps_them_aligned(horse):
    mesh, removed = cut_rings(horse, [-0.02])
    comps = mesh.components[mesh.referenced]
    assert len(np.unique(comps)) == 2
    cam = side_camera()
    stroke = back_stroke(mesh, cam)
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("sketch", stroke=stroke, camera=cam)[0]
    curve = doc.curves[cid]
    roi = curve.region == sdeform.ROI
    assert len(np.unique(mesh.components[roi])) == 2
    # Facing border vertices: each border vertex behind the cut with its nearest across it.
    border = np.unique(removed.ravel())
    border = border[mesh.referenced[border]]
    v = mesh.vertices
    rear, front = border[v[border, 1] < -0.02], border[v[border, 1] > -0.02]
    assert roi[rear].all() and roi[front].all()
    gap, j = cKDTree(v[front]).query(v[rear])
    facing = front[j]
    width = gap.mean()
    # Bend the back by 8 degrees about the horse's width axis, just behind the cut.
    pts = curve.control_points
    k = int(np.searchsorted(pts[:, 1], -0.02))
    pivot = 0.5 * (pts[k - 2] + pts[k - 1])
    angle = np.radians(8.0)
    rot = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    doc.move_control_points(cid, {i: pivot + rot @ (pts[i] - pivot) for i in range(k - 1, curve.n_points)})
    p = doc.positions
    # The border moves by more than the cut is wide, the front of the horse by much more ...
    assert np.linalg.norm(p[front] - v[front], axis=1).mean() > width
    assert np.linalg.norm(p - v, axis=1).max() > 4 * width
    # ... yet the cut's two sides keep facing each other across the same gap.
    new_gap = np.linalg.norm(p[facing] - p[rear], axis=1)
    assert np.abs(new_gap - gap).max() < 0.05 * width


def test_stroke_grows_a_piece_hit_only_between_its_ends(horse):
    """Three pieces in a row: the middle one is hit by neither end of the stroke (docs/sketching.md, Meshes in several pieces)."""
    mesh, _ = cut_rings(horse, [-0.04, 0.0])
    assert len(np.unique(mesh.components[mesh.referenced])) == 3
    cam = side_camera()
    stroke = back_stroke(mesh, cam, -0.07, 0.03)
    sel = select_from_stroke(mesh, stroke, cam)
    v = mesh.vertices
    pieces = np.unique(mesh.components[sel.roi])
    assert len(pieces) == 3
    middle = (v[:, 1] > -0.038) & (v[:, 1] < -0.002) & mesh.referenced
    assert (sel.region[middle] == sdeform.ROI).mean() > 0.9


def test_control_point_over_a_gap_is_bridged():
    left, right = block((1.8, 1.0, 1.0), (18, 10, 10)), block((1.8, 1.0, 1.0), (18, 10, 10))
    vertices = np.concatenate([left.vertices - (1.1, 0, 0), right.vertices + (1.1, 0, 0)])
    mesh = sdeform.Mesh(vertices, np.concatenate([left.faces, right.faces + left.n_vertices]))
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov_y=50)
    stroke = stroke_between(cam, (-1.6, 0.1, 0.5), (1.6, 0.1, 0.5), n=300)
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("sketch", stroke=stroke, camera=cam, n_points=5)[0]
    curve = doc.curves[cid]
    sel = select_from_stroke(mesh, stroke, cam, n_points=5)
    assert sel.bridged.tolist() == [False, False, True, False, False]
    # In the gap, at the depth of the faces on both sides.
    assert np.allclose(curve.control_points[2], [0.0, 0.1, 0.5], atol=1e-6)
    assert np.allclose(curve.control_points[:, 2], 0.5, atol=1e-6)
    roi = curve.region == sdeform.ROI
    assert roi[:left.n_vertices].any() and roi[left.n_vertices:].any()


# -- bad input ---------------------------------------------------------------------------------


BAD_INPUTS = {
    "empty stroke": dict(stroke=np.zeros((0, 2))),
    "empty list": dict(stroke=[]),
    "no stroke": dict(stroke=None),
    "one point": dict(stroke=[[400.0, 300.0]]),
    "one point repeated": dict(stroke=[[400.0, 300.0]] * 5),
    "start misses": dict(stroke=np.linspace([40.0, 300.0], [400.0, 300.0], 50)),
    "end misses": dict(stroke=np.linspace([400.0, 300.0], [790.0, 300.0], 50)),
    "off screen": dict(stroke=np.linspace([-300.0, 300.0], [-100.0, 320.0], 50)),
    "NaN pixel": dict(stroke=[[300.0, 300.0], [np.nan, 300.0], [500.0, 300.0]]),
    "inf pixel": dict(stroke=[[300.0, 300.0], [np.inf, 300.0]]),
    "wrong shape": dict(stroke=np.zeros((10, 3))),
    "not numbers": dict(stroke=[["a", "b"], ["c", "d"]]),
    "shorter than delta": dict(stroke=[[400.0, 300.0], [401.0, 301.0], [402.0, 300.0]]),
    "n_points 1": dict(n_points=1),
    "n_points 0": dict(n_points=0),
    "n_points fraction": dict(n_points=2.5),
    "n_points text": dict(n_points="6"),
    "negative delta": dict(delta=-1.0),
    "NaN delta": dict(delta=float("nan")),
    "no camera": dict(camera=None),
    "not a camera": dict(camera="front"),
    "unknown option": dict(colour="red"),
}


@pytest.mark.parametrize("source", ["sketch", "skeleton"])
@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_is_a_handle_error_and_changes_nothing(case, source):
    mesh = block()
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov_y=45)
    doc = sdeform.Document(mesh)
    good = stroke_between(cam, (-1.0, 0.0, 0.5), (1.0, 0.0, 0.5))
    cid = doc.add_handle(source, stroke=good, camera=cam)[0]
    doc.move_control_points(cid, {5: doc.curves[cid].control_points[5] + (0.0, 0.3, 0.0)})
    before = np.array(doc.positions)
    n_curves, index = len(doc.curves), doc.history.index
    params = dict(stroke=good, camera=cam)
    params.update(BAD_INPUTS[case])
    with pytest.raises(sdeform.HandleError) as info:
        doc.add_handle(source, **params)
    assert source in str(info.value)
    assert len(doc.curves) == n_curves and doc.history.index == index
    assert np.array_equal(doc.positions, before)


def test_error_messages_say_what_was_wrong():
    mesh = block()
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov_y=45)
    doc = sdeform.Document(mesh)
    cases = [("start misses", "starts at pixel"), ("end misses", "ends at pixel"), ("off screen", "outside"),
             ("empty stroke", "empty"), ("one point", "single point"), ("NaN pixel", "non-finite"),
             ("n_points 1", "n_points"), ("unknown option", "colour")]
    for case, words in cases:
        params = dict(stroke=stroke_between(cam, (-1.0, 0.0, 0.5), (1.0, 0.0, 0.5)), camera=cam)
        params.update(BAD_INPUTS[case])
        with pytest.raises(sdeform.HandleError, match=words):
            doc.add_handle("sketch", **params)


def test_stroke_whose_planes_face_apart_is_refused():
    """Leaving x = 1 to the right and coming back to x = -1 from the left: no vertex is in front of both planes."""
    mesh = block()
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov_y=45)
    corners = np.array([[1.0, 0, 0.5], [1.3, 0, 0.5], [1.3, 0.3, 0.5], [-1.3, 0.3, 0.5], [-1.3, 0, 0.5],
                        [-1.0, 0, 0.5]])
    px, _ = cam.project(corners)
    stroke = resample_polyline(px, 400)
    doc = sdeform.Document(mesh)
    with pytest.raises(sdeform.HandleError, match="selects no vertex"):
        doc.add_handle("sketch", stroke=stroke, camera=cam)
    assert len(doc.curves) == 0 and doc.history.index == 0


# -- stored, not recomputed -----------------------------------------------------------------------


def test_redo_and_sessions_never_segment_again(tmp_path, monkeypatch):
    mesh = block()
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov_y=45)
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("sketch", stroke=stroke_between(cam, (-1.0, 0.0, 0.5), (1.0, 0.0, 0.5)), camera=cam)[0]
    region = np.array(doc.curves[cid].region)
    doc.move_control_points(cid, {0: doc.curves[cid].control_points[0] + (0.0, 0.2, 0.0)})
    posed = np.array(doc.positions)

    def refuse(*args, **kwargs):
        raise AssertionError("segmentation ran again")

    monkeypatch.setattr(source_stroke, "segment_between_planes", refuse)
    monkeypatch.setattr(source_stroke, "cast_pixels", refuse)
    doc.undo()
    doc.undo()
    assert len(doc.curves) == 0
    doc.redo()
    doc.redo()
    assert np.array_equal(doc.curves[cid].region, region)
    assert np.array_equal(doc.positions, posed)
    doc.save(tmp_path / "s.sdeform")
    again = sdeform.open_session(tmp_path / "s.sdeform")
    assert np.array_equal(again.curves[cid].region, region)
    assert np.array_equal(again.positions, posed)


def test_camera_can_be_given_as_a_dict():
    mesh = block()
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov_y=45)
    stroke = stroke_between(cam, (-1.0, 0.0, 0.5), (1.0, 0.0, 0.5))
    doc = sdeform.Document(mesh)
    a = doc.add_handle("sketch", stroke=stroke, camera=cam)[0]
    b = doc.add_handle("sketch", stroke=stroke, camera=cam.to_dict())[0]
    assert np.array_equal(doc.curves[a].region, doc.curves[b].region)
    assert np.array_equal(doc.curves[a].control_points, doc.curves[b].control_points)


# -- pictures ---------------------------------------------------------------------------------


def test_region_colours_follow_figure_3_2():
    mesh = block()
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov_y=45)
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("sketch", stroke=stroke_between(cam, (-1.0, 0.0, 0.5), (1.0, 0.0, 0.5)), camera=cam)[0]
    curve = doc.curves[cid]
    colors = region_colors(mesh, curve)
    assert colors.shape == (mesh.n_vertices, 3) and (colors >= 0).all() and (colors <= 1).all()
    assert np.all(colors[curve.region == sdeform.START] == figures.START_COLOR)
    assert np.all(colors[curve.region == sdeform.END] == figures.END_COLOR)
    roi = curve.roi
    # Green dominates inside the ROI; red fades and blue grows from the start to the end (by slab).
    c = colors[roi]
    assert (c[:, 1] >= c[:, 0]).all() and (c[:, 1] >= c[:, 2]).all()
    slab = figures.slab_index(mesh, curve)[roi]
    order = np.argsort(slab)
    assert (np.diff(c[order, 0]) <= 1e-12).all() and (np.diff(c[order, 2]) >= -1e-12).all()
    # Along x on this block the slab index grows with x.
    assert np.corrcoef(slab, mesh.vertices[roi, 0])[0, 1] > 0.99


def test_segmentation_picture_shows_start_red_roi_green_end_blue(tmp_path):
    mesh = block()
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), fov_y=45, width=200, height=150)
    stroke = stroke_between(cam, (-1.0, 0.0, 0.5), (1.0, 0.0, 0.5))
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("sketch", stroke=stroke, camera=cam)[0]
    curve = doc.curves[cid]
    path = tmp_path / "segmentation.png"
    image = figures.render_segmentation(mesh, curve, cam, path, stroke=stroke).astype(int)
    assert path.exists() and image.shape == (150, 200, 3)

    def pixel(x, y=0.4):
        (px,), _ = cam.project([(x, y, 0.5)])
        return image[int(px[1]), int(px[0])]

    start, middle, end = pixel(-1.6), pixel(-0.5), pixel(1.6)
    assert start[0] > start[1] + 60 and start[0] > start[2] + 60
    # The ROI: green the brightest channel, shading from yellow-green to blue-green along the curve.
    late = pixel(0.6)
    assert middle[1] >= middle.max() and middle[1] > middle[2] + 40
    assert late[1] >= late.max() - 10 and late[2] > late[0] + 40 and middle[0] > late[0] + 40
    assert end[2] > end[0] + 60 and end[2] > end[1] + 40
    # The stroke is drawn over the picture, dark.
    (mid,), _ = cam.project([(0.3, 0.0, 0.5)])
    assert image[int(mid[1]), int(mid[0])].max() < 60
