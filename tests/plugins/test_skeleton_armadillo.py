"""A five-curve skeleton sketched on the armadillo: raising an arm."""

import numpy as np
import pytest

import sdeform

pytest.importorskip("open3d")


def rot_z(deg):
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])


def stroke(*corners, n=20):
    return np.concatenate([np.linspace(a, b, n) for a, b in zip(corners[:-1], corners[1:])])


@pytest.fixture(scope="module")
def skeleton(request):
    from sdeform_test_support import model_path

    mesh = sdeform.load_mesh(model_path("armadillo.obj"))
    from sdeform_apps.pictures import camera_for

    cam = camera_for(mesh.vertices, "front", 500, 500)  # the armadillo faces +z
    strokes = {  # drawn over the 500 x 500 front view
        "body": stroke((250, 295), (250, 165)),
        "left_arm": stroke((165, 170), (130, 150), (105, 108)),
        "right_arm": stroke((335, 170), (372, 150), (398, 108)),
        "left_leg": stroke((218, 300), (192, 360), (192, 415)),
        "right_leg": stroke((285, 300), (318, 360), (325, 415)),
    }
    doc = sdeform.Document(mesh)
    ids = {name: doc.add_handle("skeleton", stroke=s, camera=cam, n_points=4)[0] for name, s in strokes.items()}
    for limb, at in (("left_arm", 2), ("right_arm", 2), ("left_leg", 0), ("right_leg", 0)):
        doc.link((ids[limb], 0), (ids["body"], at))
    return mesh, doc, ids


def test_raising_an_arm_leaves_the_other_limbs_and_bends_the_shoulder_smoothly(skeleton):
    mesh, doc, ids = skeleton
    V = mesh.vertices
    arm = doc.curves[ids["left_arm"]]
    p0 = arm.control_points[0]
    R = rot_z(-50)  # raise the (viewer's left) arm about its shoulder point
    doc.transform_curve(arm.id, R, p0 - R @ p0)
    try:
        P = doc.positions
        owner = doc.deformer.owners(list(doc.curves.values()))
        for limb in ("right_arm", "left_leg", "right_leg"):
            sel = owner == ids[limb]
            assert sel.sum() > 1000
            assert np.abs(P[sel] - V[sel]).max() < 1e-4 * mesh.radius, limb
        hand = owner == ids["left_arm"]
        assert np.abs(P[hand] - V[hand]).max() > 0.2 * mesh.radius  # the arm did go up
        f = mesh.faces
        ratio = np.linalg.norm(P[f[:, [1, 2, 0]]] - P[f], axis=2) / np.linalg.norm(V[f[:, [1, 2, 0]]] - V[f], axis=2)
        shoulder = np.linalg.norm(V[f].mean(1) - p0, axis=1) < 0.25 * mesh.radius
        moved = np.linalg.norm(P[f].mean(1) - V[f].mean(1), axis=1) > 1e-3 * mesh.radius
        assert (shoulder & moved).sum() > 100  # the shoulder region follows
        # no edge stretched 3x, none collapsed (the armpit folds, as skin does: ~0.3)
        assert np.nanmax(ratio[shoulder]) < 3.0 and np.nanmin(ratio[shoulder]) > 0.2
    finally:
        doc.undo()
    assert np.array_equal(doc.positions, V)  # undo: back to rest exactly
