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
from horse_walk import KNEE, LEGS, LINKS, MODEL, STROKES, WALK, horse_walk
from scene_kit import edge_ratios, end_frame_motion, inner_side, intersecting_faces, rigid_residual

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


def _inner(scene, curves=("neck", *LEGS)):
    """Faces on the inner side of a bent joint of these curves."""
    inner = np.zeros(len(scene.mesh.faces), dtype=bool)
    for turn in scene.turns:
        if turn.curve in curves:
            inner |= inner_side(scene, turn)
    return inner


def _outside(scene, exclude_tail=True):
    """Faces outside the inner sides of the bent joints of the legs and the neck and, by default,
    away from everything the tail moves (the croup patch has no inner side to speak of: see
    test_the_tail_seam_tears)."""
    mesh, doc = scene.mesh, scene.doc
    keep = ~_inner(scene)
    if exclude_tail:
        tail = scene.ids["tail"]
        owner = doc.deformer.owners(list(doc.curves.values()))
        touched = (owner == tail) | (doc.blend_weights(tail) > 0)
        keep &= ~touched[mesh.faces].any(axis=1)
    return keep


@pytest.mark.parametrize("scheme", ["gaussian", "rings"])
def test_edge_ratios_outside_the_inner_sides_of_the_bent_joints(scheme, walk, rings_walk):
    """The issue asks for no ratio above 3 (or below 1/3) there. Measured, away from the tail's seam:
    gaussian 2.99 max / 0.57 min, rings 2.88 / 0.57: the target holds, barely. The maxima are one
    sliver (shortest rest edge 0.2% R) on the ROI border at the back of the left hind leg's top:
    its start-side vertex takes 0.20 of the leg's motion (transition 0.35 times the joint zone's
    reach 0.61), its ROI vertices the transition alone (0.40, 0.35), without the reach factor
    (3.56 with the hip turned 25 degrees instead of 20). Elsewhere every ratio is below 2.5."""
    scene = walk if scheme == "gaussian" else rings_walk
    V, P, F = scene.mesh.vertices, scene.doc.positions, scene.mesh.faces
    ratio = edge_ratios(V, P, F)
    keep = _outside(scene)
    assert keep.sum() > 0.8 * len(F)  # 82%
    assert np.nanmax(ratio[keep]) < 3.0 and np.nanmin(ratio[keep]) > 1 / 3
    worst = np.nanmax(ratio, axis=1) > 2.5
    assert (keep & worst).sum() <= 2  # one seam sliver, counted from both its faces at most
    assert np.nanmin(ratio[_inner(scene, LEGS)]) > 0.1  # the legs' inner sides compress (to 0.14), they do not collapse


def test_the_tail_seam_tears(walk):
    """horse.ply has no tail: the "tail" is a patch over the croup, and its ROI border is no tube
    section. Turned 8 degrees it stretches edges 10.5x (157 faces above 3x, some squeezed to 0.06x)
    where its ROI meets the unowned skin and the left hind leg's ROI (the largest stretch is 1.5x at
    1 degree, 2.1x at 2, 3.4x at 3, 6.3x at 5): the ROI's
    share of the motion is the joint zone's transition alone, the side's is also multiplied by the
    zone's reach and by the fade near unrelated ROIs."""
    V, P, F = walk.mesh.vertices, walk.doc.positions, walk.mesh.faces
    ratio = np.nanmax(edge_ratios(V, P, F), axis=1)
    seam = _outside(walk, exclude_tail=False) & ~_outside(walk)
    assert 3.0 < ratio[seam].max() < 12.0


def test_fewer_than_a_thousandth_of_the_triangles_intersect(walk):
    """With self-intersection on the legs: 3 faces (0.003%), the same 3 as at rest; the constraint
    turns no plane in this walk (the legs' circles of influence never meet), so it changes nothing."""
    F = walk.mesh.faces
    posed = intersecting_faces(walk.doc.positions, F)
    assert len(posed) / len(F) < 1e-3
    assert len(posed) <= 10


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
