"""Issue 13's armadillo: the thesis' figure 1.1 pose from seven linked curves, measured.

The scene is in armadillo_pose.py, the measures in scene_kit.py. Figures
measured when this was written (armadillo.obj, 43,243 vertices, 86,482 faces;
R is its bounding radius) are in the comments; the assertions keep a margin
above them where the issue's target is missed.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from armadillo_pose import LIMBS, LINKS, MODEL, STROKES, armadillo_pose
from scene_kit import border_steps, edge_ratios, end_frame_motion, inner_side, intersecting_faces, rigid_residual

pytestmark = pytest.mark.models
pytest.importorskip("open3d")


@pytest.fixture(scope="module")
def mesh():
    from sdeform_test_support import model_path

    return sdeform.load_mesh(model_path(MODEL))


@pytest.fixture(scope="module")
def pose(mesh):
    """The pose with the default blend (gaussian) and no constraint."""
    return armadillo_pose(mesh)


@pytest.fixture(scope="module")
def rings_pose(mesh):
    return armadillo_pose(mesh, blend="rings")


@pytest.fixture(scope="module")
def guarded_pose(mesh):
    """The same pose with self-intersection on the four limbs, in mode "fold" (the joints' bones kept
    on their sides of the joints' planes)."""
    return armadillo_pose(mesh, limb_constraints=(("self-intersection", {"mode": "fold"}),))


@pytest.fixture(scope="module")
def turned_pose(mesh):
    """The same pose with self-intersection on the four limbs in its default mode, "rotate"."""
    return armadillo_pose(mesh, limb_constraints=("self-intersection",))


def test_the_armadillo_stands_up_y_and_faces_plus_z(mesh):
    """What the strokes assume, read off the vertices: two feet at the lowest y, the tail at the back (-z)."""
    V = mesh.vertices
    extent = np.ptp(V, axis=0)
    assert np.argmax(extent) == 1  # tallest along y
    feet = V[V[:, 1] < V[:, 1].min() + 0.1 * extent[1]]
    assert (feet[:, 0] < -0.1 * extent[0]).sum() > 200 and (feet[:, 0] > 0.1 * extent[0]).sum() > 200
    assert not (np.abs(feet[:, 0]) < 0.05 * extent[0]).any()  # two feet apart, nothing between them
    back = V[np.argmin(V[:, 2])]  # the tail's tip: behind, below the waist, in the middle
    assert back[1] < V[:, 1].mean() and abs(back[0]) < 0.1 * extent[0]


def test_the_pose_is_seven_curves_from_strokes_linked_to_the_body(pose):
    doc, ids = pose.doc, pose.ids
    assert sorted(ids) == sorted(STROKES) and len(doc.curves) == 7
    assert {doc.curves[c].source for c in ids.values()} == {"sketch", "skeleton"}
    assert len(doc.links) == len(LINKS) == 6


def test_both_arms_are_raised_one_leg_lifted_and_the_head_turned(pose):
    mesh, doc, ids = pose.mesh, pose.doc, pose.ids
    V, P = mesh.vertices, doc.positions

    def end_rise(name):
        end = doc.curves[ids[name]].region == sdeform.END
        return (P[end, 1] - V[end, 1]).mean() / mesh.radius

    assert end_rise("left_arm") > 0.15 and end_rise("right_arm") > 0.15  # both hands go up (0.18 R, 0.39 R)
    assert end_rise("left_leg") > 0.08  # the left foot is lifted (0.098 R, its toes hang down)
    right = doc.curves[ids["right_leg"]].region == sdeform.END
    assert np.array_equal(P[right], V[right])  # the other foot stays
    rest_u = doc.deformer.rest_frame_field(ids["head"]).u[-1]
    u = doc.frame_field(ids["head"]).u[-1]
    turn = np.degrees(np.arctan2(rest_u[2] * u[0] - rest_u[0] * u[2], rest_u[[0, 2]] @ u[[0, 2]]))
    assert turn == pytest.approx(-30, abs=1e-6)  # about +y: the snout turns to the viewer's left
    for limb in LIMBS:  # rotate_joint keeps the bones
        curve = doc.curves[ids[limb]]
        bones = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1)  # noqa: E731
        np.testing.assert_allclose(bones(doc.posed_control_points(curve.id)), bones(curve.rest_control_points),
                                   rtol=1e-6)


def _outside(scene):
    inner = np.zeros(len(scene.mesh.faces), dtype=bool)
    for turn in scene.turns:
        inner |= inner_side(scene, turn)
    return ~inner


@pytest.mark.parametrize("scheme", ["gaussian", "rings"])
def test_edge_ratios_outside_the_inner_sides_of_the_bent_joints(scheme, pose, rings_pose):
    """The issue asks for no ratio above 3 or below 1/3 there. Measured: gaussian 2.40 max, 0.447 min;
    rings 2.40 max, 0.445 min. Before: both 0.254 min, two faces on the outer side of the right elbow
    where the elbow's slab planes cross inside the thick forearm (vertices bound to frames 117 and
    196 share a face), squeezed by the twist rotate_joint adds to keep the forearm's roll when it
    ramped from 0 at the elbow (half of it at the elbow now); and rings 3.39 max at the turned neck,
    from the seam of the head's ROI and from ring weights constant per ring."""
    scene = pose if scheme == "gaussian" else rings_pose
    V, P, F = scene.mesh.vertices, scene.doc.positions, scene.mesh.faces
    ratio = edge_ratios(V, P, F)
    keep = _outside(scene)
    assert keep.sum() > 0.8 * len(F)  # 83%
    assert np.nanmax(ratio[keep]) < 3.0 and np.nanmin(ratio[keep]) > 1 / 3


def test_intersecting_triangles_are_all_in_the_lifted_leg(pose, guarded_pose, turned_pose):
    """Measured: 229 faces (0.26%) without the constraint, all where the lifted leg's calf folds into the
    back of its thigh (every intersecting pair is a face of the thigh, slabs 49-98 of 200, against one
    of the shin, 102-138: the leg's skeleton is already bent 49 degrees at the knee at rest, so the 60
    degree turn bends it 107 degrees); 28 (0.032%) with self-intersection in mode "fold", the calf and
    the thigh meeting near the knee's plane. Mode "rotate" tears the shin instead: its circles of
    influence (0.08-0.18 R) are as large as its bones (0.10-0.20 R), so it turns 99 of the 200 planes by
    up to 101 degrees and 1,876 faces (2.17%) intersect, mostly within the shin. At rest no face
    intersects another."""
    F = pose.mesh.faces
    for scene, most in ((pose, 0.004), (guarded_pose, 0.001), (turned_pose, 0.025)):
        bad = intersecting_faces(scene.doc.positions, F)
        assert 0 < len(bad) / len(F) < most
        owner = scene.doc.deformer.owners(list(scene.doc.curves.values()))
        assert (owner[F[bad]] == scene.ids["left_leg"]).any(axis=1).all()


def test_with_self_intersection_fewer_than_a_thousandth_of_the_triangles_intersect(pose, guarded_pose):
    """The issue's target for the armadillo: fewer than 0.1% of the faces crossing a face they share
    no vertex with, with self-intersection (mode "fold") on the limbs: 28 faces, 0.032%; and never
    more than without the constraint (229)."""
    F = guarded_pose.mesh.faces
    guarded = len(intersecting_faces(guarded_pose.doc.positions, F))
    assert guarded / len(F) < 1e-3
    assert guarded <= len(intersecting_faces(pose.doc.positions, F))


def test_fold_mode_keeps_the_edge_ratios_outside_the_inner_sides_and_leaves_the_rest_still(pose, guarded_pose):
    """Mode "fold" only moves vertices of the bent limbs where they cross their joint's plane: outside the
    inner sides of the bent joints the edge ratios stay within 3x (measured 2.40 max, 0.543 min), and
    every vertex outside the limbs' slabs (their rigid ends included) is where it is without the
    constraint."""
    V, F = guarded_pose.mesh.vertices, guarded_pose.mesh.faces
    P, P0 = guarded_pose.doc.positions, pose.doc.positions
    ratio = edge_ratios(V, P, F)
    keep = _outside(guarded_pose)
    assert np.nanmax(ratio[keep]) < 3.0 and np.nanmin(ratio[keep]) > 1 / 3
    moved = np.any(P != P0, axis=1)
    slabs = np.zeros(len(V), dtype=bool)  # the posed limbs' slab vertices: what the clamp may move
    for limb in LIMBS:
        binding = guarded_pose.doc.deformer.binding(guarded_pose.ids[limb])
        slabs[binding.vertices_in(1, binding.n_frames)] = True
    assert moved.any() and not (moved & ~slabs).any()


def test_blend_weights_have_no_step_at_any_childs_roi_border(pose):
    """Across every edge from a child's own ROI to its start side the weight changes no faster than the
    joint zone's transition (0.75 per zone radius): the ROI continues the side's fades. Measured
    0.72-0.87 (the head 2.7, the legs 1.2 before)."""
    steps = border_steps(pose)
    assert len(steps) == 6
    assert max(steps.values()) < 1.0, steps


def test_the_parts_nobody_posed_stay_and_the_ends_move_rigidly(pose):
    """The right leg and every vertex no posed curve has a share in (10,015) are exactly at rest; the
    hands, the lifted foot, the snout and the tail's tip move rigidly with their curves' last frames."""
    mesh, doc, ids = pose.mesh, pose.doc, pose.ids
    V, P = mesh.vertices, doc.positions
    owner = doc.deformer.owners(list(doc.curves.values()))
    posed = {t.curve for t in pose.turns}
    touched = np.zeros(mesh.n_vertices, dtype=bool)
    for name in posed:
        cid = ids[name]
        touched |= (doc.blend_weights(cid) > 0) & ((owner == cid) | (doc.curves[cid].region != sdeform.ROI))
    still = ~touched
    assert still.sum() > 8000 and (owner[still] == ids["right_leg"]).sum() > 4000
    assert np.array_equal(P[still], V[still])
    right = owner == ids["right_leg"]
    assert np.array_equal(P[right], V[right])
    for name in posed:
        cid = ids[name]
        end = (doc.curves[cid].region == sdeform.END) & np.isin(owner, [-1, ids["body"]])
        assert end.sum() > 50, name
        assert rigid_residual(V[end], P[end]) < 1e-6 * mesh.radius, name
        assert np.abs(end_frame_motion(doc, cid, V[end]) - P[end]).max() < 1e-6 * mesh.radius, name


def test_a_saved_and_reopened_pose_has_the_same_positions_bit_for_bit(guarded_pose, tmp_path):
    path = tmp_path / "pose.sdeform"
    guarded_pose.doc.save(path)
    reopened = sdeform.open_session(path)
    assert reopened.positions.tobytes() == guarded_pose.doc.positions.tobytes()
    for cid in guarded_pose.ids.values():
        assert (reopened.posed_control_points(cid).tobytes()
                == guarded_pose.doc.posed_control_points(cid).tobytes())
