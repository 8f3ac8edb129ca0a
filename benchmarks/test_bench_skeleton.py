"""A five-curve sketched skeleton on the armadillo Loop-subdivided once
(172,966 vertices): per-frame update while raising an arm, and the link-time
precompute of both blend schemes."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform

pytest.importorskip("open3d")

STROKES = {  # over the 500 x 500 front view of camera_for(..., "front")
    "body": [(250, 295), (250, 165)],
    "left_arm": [(165, 170), (130, 150), (105, 108)],
    "right_arm": [(335, 170), (372, 150), (398, 108)],
    "left_leg": [(218, 300), (192, 360), (192, 415)],
    "right_leg": [(285, 300), (318, 360), (325, 415)],
}
LINKS = (("left_arm", 2), ("right_arm", 2), ("left_leg", 0), ("right_leg", 0))


def stroke(corners, n=20):
    return np.concatenate([np.linspace(a, b, n) for a, b in zip(corners[:-1], corners[1:])])


def skeleton_document(mesh, scheme="gaussian", link=True):
    from sdeform_apps.pictures import camera_for

    cam = camera_for(mesh.vertices, "front", 500, 500)
    doc = sdeform.Document(mesh)
    ids = {k: doc.add_handle("skeleton", stroke=stroke(s), camera=cam, n_points=4)[0] for k, s in STROKES.items()}
    for name, _ in LINKS:
        doc.set_blend(ids[name], scheme)
    if link:
        for name, at in LINKS:
            doc.link((ids[name], 0), (ids["body"], at))
    doc.positions
    return doc, ids


def rot_z(deg):
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])


def test_skeleton_update_172966(benchmark, armadillo_mesh):
    mesh = armadillo_mesh(1)
    doc, ids = skeleton_document(mesh)
    arm = ids["left_arm"]
    rest = np.array(doc.curves[arm].rest_control_points)
    p0 = rest[0]
    angles = iter(np.tile(np.linspace(-5, -60, 40), 10**6))

    def update():
        R = rot_z(next(angles))
        doc.move_control_points(arm, {i: R @ (rest[i] - p0) + p0 for i in range(1, len(rest))}, drag="raise")
        return doc.positions

    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark(update)


@pytest.mark.parametrize("scheme", ["gaussian", "rings"])
def test_link_precompute_172966(benchmark, armadillo_mesh, scheme):
    """Linking the four limbs to the body: the blends are computed once, here."""
    mesh = armadillo_mesh(1)

    def setup():
        doc, ids = skeleton_document(mesh, scheme, link=False)
        return (doc, ids), {}

    def link(doc, ids):
        with doc.macro("Link skeleton"):
            for name, at in LINKS:
                doc.link((ids[name], 0), (ids["body"], at))

    benchmark.pedantic(link, setup=setup, rounds=3, iterations=1)
