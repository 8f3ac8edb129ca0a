"""Draw the pictures of docs/skeletons.md with the current code: ``.venv/bin/python docs/figures/skeletons.py``.

Writes docs/images/skeleton-tee.png, skeleton-u-weights.png and (with the
shared models, ``SDEFORM_MODELS``) skeleton-armadillo.png through the
pictures API (docs/pictures.md).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import sdeform
from sdeform.shapes import t_shape, u_shape
from sdeform_apps.pictures import (LineItem, MarkerItem, MeshItem, camera_for, polyline_segments, render_meshes,
                                   save_png, side_by_side)
from sdeform_apps.pictures.weights import render_blend_weights

IMAGES = Path(__file__).resolve().parent.parent / "images"
MODELS = Path(os.environ.get("SDEFORM_MODELS", Path(__file__).resolve().parents[3] / "shared" / "models"))


def rot_z(deg: float) -> np.ndarray:
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])


def posed(doc: sdeform.Document, camera) -> np.ndarray:
    """The posed mesh with every curve and its control points, seen through ``camera``."""
    items = [MeshItem(doc.positions, doc.mesh.faces)]
    for cid in doc.curves:
        items.append(LineItem(polyline_segments(doc.frame_field(cid).positions)))
        items.append(MarkerItem(doc.posed_control_points(cid)))
    return render_meshes(items, camera)


def tee_figure(path: Path) -> None:
    mesh = t_shape()
    camera = camera_for(mesh.vertices, "front", 420, 360)
    panels = []
    for linked in (None, True, False):
        doc = sdeform.Document(mesh)
        trunk = doc.add_handle("polyline", points=[[-2, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])[0]
        branch = doc.add_handle("polyline", points=[[0, 0.35, 0], [0, 1.0, 0], [0, 1.65, 0], [0, 2.3, 0]])[0]
        if linked:
            doc.link((branch, 0), (trunk, 2))
        if linked is not None:
            doc.rotate_joint(trunk, 2, rot_z(45))  # the trunk's right half turns about its middle
            doc.rotate_joint(branch, 1, rot_z(-40))  # and the branch bends at its elbow
        panels.append(posed(doc, camera))
    save_png(path, side_by_side(panels, ["rest", "linked", "unlinked"]))


def u_weights_figure(path: Path) -> None:
    mesh = u_shape()
    camera = camera_for(mesh.vertices, "front", 360, 420)
    panels = []
    for scheme in ("gaussian", "rings"):
        doc = sdeform.Document(mesh)
        x = -0.25
        lower = doc.add_handle("polyline", points=[[x, 0.45, 0], [x, 1.1, 0], [x, 1.8, 0]])[0]
        upper = doc.add_handle("polyline", points=[[x, 1.85, 0], [x, 2.6, 0], [x, 3.4, 0]])[0]
        doc.link((upper, 0), (lower, 2))
        doc.set_blend(upper, scheme)
        doc.rotate_joint(upper, 0, rot_z(-40))
        panels.append(render_blend_weights(doc, upper, camera, positions=doc.positions))
    save_png(path, side_by_side(panels, ["gaussian", "rings"]))


def armadillo_figure(path: Path) -> bool:
    source = MODELS / "armadillo.obj"
    if not source.exists():
        return False
    mesh = sdeform.load_mesh(source)
    camera = camera_for(mesh.vertices, "front", 500, 500)

    def stroke(*corners, n=20):
        return np.concatenate([np.linspace(a, b, n) for a, b in zip(corners[:-1], corners[1:])])

    strokes = {"body": stroke((250, 295), (250, 165)), "left_arm": stroke((165, 170), (130, 150), (105, 108)),
               "right_arm": stroke((335, 170), (372, 150), (398, 108)),
               "left_leg": stroke((218, 300), (192, 360), (192, 415)),
               "right_leg": stroke((285, 300), (318, 360), (325, 415))}
    doc = sdeform.Document(mesh)
    ids = {name: doc.add_handle("skeleton", stroke=s, camera=camera, n_points=4)[0] for name, s in strokes.items()}
    for limb, at in (("left_arm", 2), ("right_arm", 2), ("left_leg", 0), ("right_leg", 0)):
        doc.link((ids[limb], 0), (ids["body"], at))
    skeleton = posed(doc, camera)
    doc.rotate_joint(ids["left_arm"], 0, rot_z(-50))
    weights = render_blend_weights(doc, ids["left_arm"], camera, positions=doc.positions)
    save_png(path, side_by_side([skeleton, weights, posed(doc, camera)], ["skeleton", "arm weights", "pose"]))
    return True


if __name__ == "__main__":
    tee_figure(IMAGES / "skeleton-tee.png")
    u_weights_figure(IMAGES / "skeleton-u-weights.png")
    print("wrote skeleton-tee.png, skeleton-u-weights.png" +
          (", skeleton-armadillo.png" if armadillo_figure(IMAGES / "skeleton-armadillo.png") else
           f" (no armadillo.obj in {MODELS})"))
