"""Issue 13's horse: a walk built only from sketch and skeleton strokes, measured.

The scene is in horse_walk.py (seven curves, six links, the walk), the
measures in scene_kit.py. Figures measured when this was written (horse.ply,
48,485 vertices, 96,966 faces; R is its bounding radius) are in the comments;
the assertions keep a margin above them where the issue's target is missed.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from horse_walk import KNEE, LEGS, LINKS, MODEL, STROKES, WALK, X, Z, cameras, horse_walk
from scene_kit import (Stroke, Turn, border_steps, build, edge_ratios, end_frame_motion, inner_side,
                       intersecting_faces, polyline, rigid_residual)

pytestmark = pytest.mark.models
pytest.importorskip("open3d")


@pytest.fixture(scope="module")
def mesh():
    from sdeform_test_support import model_path

    return sdeform.load_mesh(model_path(MODEL))


@pytest.fixture(scope="module")
def walk(mesh):
    """The walk with the default blend (gaussian) and self-intersection on the four legs."""
    return horse_walk(mesh)


@pytest.fixture(scope="module")
def rings_walk(mesh):
    return horse_walk(mesh, blend="rings")


def test_the_horse_stands_up_z_and_faces_plus_y(mesh):
    """What the strokes assume, read off the vertices: four hooves at the lowest z, the head highest, at +y."""
    from scipy.cluster.vq import kmeans2

    V = mesh.vertices
    extent = np.ptp(V, axis=0)
    assert np.argmax(extent) == 1 and extent[2] > extent[0]  # long along y, tall along z, narrow along x
    low = V[V[:, 2] < V[:, 2].min() + 0.1 * extent[2]]
    centres, label = kmeans2(low[:, :2], 4, seed=1, minit="++")
    spread = max(np.ptp(low[label == k], axis=0).max() for k in range(4))
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2)[np.triu_indices(4, 1)]
    assert spread < 0.1 * extent[1] < gaps.min()  # four separate thin columns: the legs stand on -z
    top = V[V[:, 2] > V[:, 2].max() - 0.2 * extent[2]]
    assert top[:, 1].min() > V[:, 1].mean()  # the highest part, the head, is at the +y end


def test_the_walk_is_seven_curves_from_strokes_linked_to_the_body(walk):
    doc, ids = walk.doc, walk.ids
    assert sorted(ids) == sorted(STROKES) and len(doc.curves) == 7
    assert {doc.curves[c].source for c in ids.values()} == {"sketch", "skeleton"}
    assert all(doc.curves[ids[name]].source == s.source for name, s in STROKES.items())
    assert len(doc.links) == len(LINKS) == 6
    assert all(("self-intersection" in dict(doc.curves[ids[leg]].constraints)) for leg in LEGS)


def test_each_leg_is_bent_at_hip_and_knee_keeping_its_bones(walk):
    """rotate_joint keeps every bone length (1e-6 relative); the diagonal pairs swing opposite ways."""
    doc, ids = walk.doc, walk.ids
    for leg, (hip, knee) in WALK.items():
        curve = doc.curves[ids[leg]]
        rest, posed = curve.rest_control_points, doc.posed_control_points(ids[leg])
        bones = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1)  # noqa: E731
        np.testing.assert_allclose(bones(posed), bones(rest), rtol=1e-6)
        np.testing.assert_allclose(posed[0], rest[0], atol=1e-12)  # the hip turns about itself
        assert _bend(posed) - _bend(rest) == pytest.approx(knee, abs=1e-6), leg  # the knee's turn, exactly
        assert np.sign(posed[KNEE][1] - rest[KNEE][1]) == np.sign(hip), leg  # forward legs forward (+y)


def _bend(points):
    """Signed angle (degrees, about x) from the bone before the knee to the bone after it, in the y-z plane."""
    a, b = (points[KNEE] - points[KNEE - 1])[1:], (points[KNEE + 1] - points[KNEE])[1:]
    return np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b))


def _inner(scene, curves=None):
    """Faces on the inner side of a bent joint of these curves (default: every turned one)."""
    inner = np.zeros(len(scene.mesh.faces), dtype=bool)
    for turn in scene.turns:
        if curves is None or turn.curve in curves:
            inner |= inner_side(scene, turn)
    return inner


def _outside(scene):
    """Faces outside the inner sides of the bent joints (legs, neck, and the tail's turn over the croup)."""
    return ~_inner(scene)


def _seam_faces(scene, name):
    """Faces with a vertex in the curve's ROI or in its blend: its seam with the rest of the horse."""
    doc = scene.doc
    cid = scene.ids[name]
    owner = doc.deformer.owners(list(doc.curves.values()))
    touched = (owner == cid) | (doc.blend_weights(cid) > 0)
    return touched[scene.mesh.faces].any(axis=1)


@pytest.mark.parametrize("scheme", ["gaussian", "rings"])
def test_edge_ratios_outside_the_inner_sides_of_the_bent_joints(scheme, walk, rings_walk):
    """The issue asks for no ratio above 3 or below 1/3 there. Measured (the tail's seam included): gaussian
    2.05 max / 0.55 min, rings 2.12 / 0.55; before the joint zone was measured across the ROI's
    border plane and the child's ROI continued the side's blend factor, the tail's seam tore (10.5)
    and, away from it, a sliver at the back of the left hind leg reached 2.99."""
    scene = walk if scheme == "gaussian" else rings_walk
    V, P, F = scene.mesh.vertices, scene.doc.positions, scene.mesh.faces
    ratio = edge_ratios(V, P, F)
    keep = _outside(scene)
    assert keep.sum() > 0.8 * len(F)  # 82%
    assert np.nanmax(ratio[keep]) < 3.0 and np.nanmin(ratio[keep]) > 1 / 3
    assert np.nanmin(ratio[_inner(scene, LEGS)]) > 0.1  # the legs' inner sides compress (to 0.14), they do not collapse


@pytest.mark.parametrize("degrees", [8, 20])
def test_the_tail_seam_does_not_tear(mesh, walk, degrees):
    """horse.ply has no tail: the "tail" is a patch over the croup whose ROI meets the unowned skin
    and the left hind leg's ROI, where the side's blend fades (the zone's reach, the clearance
    before the leg's ROI). Its own ROI continues that fade from the border, so the seam stays
    whole: at 8 degrees 2.05 max (10.5 before, 157 faces above 3), at 20 degrees 2.20 (4.7 with the
    side's factor taken from the nearest border vertex alone, 0.30 and 0.51 on neighbours). The
    inner side of the turn, in front of the patch, compresses (to 0.05 at 20 degrees)."""
    scene = walk if degrees == 8 else horse_walk(mesh, turns=[Turn("tail", 0, degrees, X)])
    V, P, F = scene.mesh.vertices, scene.doc.positions, scene.mesh.faces
    ratio = edge_ratios(V, P, F)
    seam = _seam_faces(scene, "tail") & ~_inner(scene, ("tail",))
    tail_moved = np.linalg.norm(P - V, axis=1)[F[seam]].max() / scene.mesh.radius
    assert tail_moved > 0.01 * degrees / 8  # the tail really turned (0.04 R at 8 degrees)
    assert np.nanmax(ratio[seam]) < 3.0 and np.nanmin(ratio[seam]) > 1 / 3


def test_a_neck_sketched_from_the_other_side_does_not_tear(mesh):
    """The same neck drawn in the right view: its stroke starts at a different slant, so its ROI's
    border is a cutting plane about 50 degrees from the first bone. The joint zone is measured across
    that plane, so turning the head 15 degrees keeps every edge outside the neck's inner side
    within 3x: 1.53 max, 0.54 min (4.4 max, 0.20 min with the zone across the plane normal to the
    first bone). The slanted zone reaches further along the bone, and so does the inner side's
    compression (0.34 at 1.55 tube radii along it): the inner side is taken two radii deep here."""
    strokes = dict(STROKES, neck=Stroke("skeleton", "right", polyline((400, 228), (430, 205), (458, 182)), 5))
    scene = build(mesh, cameras(mesh), strokes, LINKS, turns=[Turn("neck", 0, 15, Z)])
    V, P, F = scene.mesh.vertices, scene.doc.positions, scene.mesh.faces
    ratio = edge_ratios(V, P, F)
    keep = ~inner_side(scene, scene.turns[0], reach=2.0)
    assert (_seam_faces(scene, "neck") & keep).sum() > 1000
    assert np.nanmax(ratio[keep]) < 3.0 and np.nanmin(ratio[keep]) > 1 / 3


@pytest.fixture(scope="module")
def free_walk(mesh):
    """The walk without any constraint on the legs."""
    return horse_walk(mesh, leg_constraints=())


def test_fewer_than_a_thousandth_of_the_triangles_intersect(walk, free_walk):
    """With self-intersection on the legs: 3 faces (0.003%), the same 3 as at rest (and without the
    constraint). It turns 16 planes of the right fore leg, whose carpus bends 75 degrees, by up to
    4.8 degrees: the largest edge ratio outside the inner sides is 1.81 with it, 2.00 without. In mode
    "fold" also 3 (edge ratios 2.00 max, 0.530 min). Never more than without the constraint."""
    F = walk.mesh.faces
    posed = intersecting_faces(walk.doc.positions, F)
    assert len(posed) / len(F) < 1e-3
    assert len(posed) <= 10
    assert len(posed) <= len(intersecting_faces(free_walk.doc.positions, F))


def test_blend_weights_have_no_step_at_any_childs_roi_border(walk):
    """Across every edge from a child's own ROI to its start side the weight changes no faster than the
    joint zone's transition (0.75 per zone radius): the ROI continues the side's fades. Measured
    0.75-0.90 (the tail 70, the left hind leg 4.8 and the neck 1.2 before)."""
    steps = border_steps(walk)
    assert len(steps) == 6
    assert max(steps.values()) < 1.0, steps


def test_the_parts_nobody_posed_stay_and_the_ends_move_rigidly(walk):
    """Vertices no posed curve has a share in are exactly at rest (19,416 of them: the trunk between the
    joint zones); the head moves rigidly with the neck's last frame, each hoof with its leg's."""
    mesh, doc, ids = walk.mesh, walk.doc, walk.ids
    V, P = mesh.vertices, doc.positions
    owner = doc.deformer.owners(list(doc.curves.values()))
    touched = np.zeros(mesh.n_vertices, dtype=bool)
    for name, cid in ids.items():
        if name != "body":  # the body is not posed
            w = doc.blend_weights(cid)
            touched |= (w > 0) & ((owner == cid) | (doc.curves[cid].region != sdeform.ROI))
    still = ~touched
    assert still.sum() > 15000 and (owner[still] == ids["body"]).sum() > 12000
    assert np.array_equal(P[still], V[still])
    for name in ("neck", *LEGS):
        cid = ids[name]
        end = (doc.curves[cid].region == sdeform.END) & np.isin(owner, [-1, ids["body"]])
        assert end.sum() > 50, name
        assert np.linalg.norm(P[end] - V[end], axis=1).max() > 0.05 * mesh.radius, name
        assert rigid_residual(V[end], P[end]) < 1e-6 * mesh.radius, name
        assert np.abs(end_frame_motion(doc, cid, V[end]) - P[end]).max() < 1e-6 * mesh.radius, name


def test_a_saved_and_reopened_walk_has_the_same_positions_bit_for_bit(walk, tmp_path):
    path = tmp_path / "walk.sdeform"
    walk.doc.save(path)
    reopened = sdeform.open_session(path)
    assert reopened.positions.tobytes() == walk.doc.positions.tobytes()
    for cid in walk.ids.values():
        assert reopened.posed_control_points(cid).tobytes() == walk.doc.posed_control_points(cid).tobytes()
    assert reopened.links == walk.doc.links
    assert len(reopened.history.commands) == len(walk.doc.history.commands)
