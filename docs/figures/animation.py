"""Draw the pictures of docs/animation.md with the current code: ``.venv/bin/python docs/figures/animation.py``.

Writes docs/images/animation-strip.png (a keyed T: three keys and the in-betweens
the spline gives) and animation-bend.png (half-way through a 90 degree bend of a
tube: the keys' curves interpolated, and the two keys' vertices blended) through
the pictures API (docs/pictures.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import sdeform
from sdeform.shapes import cylinder, t_shape
from sdeform_apps.pictures import (LineItem, MarkerItem, MeshItem, camera_for, polyline_segments, render_meshes,
                                   save_png, side_by_side)

IMAGES = Path(__file__).resolve().parent.parent / "images"


def rot_z(deg: float) -> np.ndarray:
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])


def at(doc: sdeform.Document, t: float, camera, curves: bool = True) -> np.ndarray:
    """The figure posed at time ``t`` with its curves there (the document goes there and back: one undo)."""
    moved = doc.apply_pose(t)
    items = [MeshItem(doc.positions, doc.mesh.faces)]
    if curves:
        for cid in doc.curves:
            items.append(LineItem(polyline_segments(doc.frame_field(cid).positions)))
            items.append(MarkerItem(doc.posed_control_points(cid)))
    image = render_meshes(items, camera)
    if moved:
        doc.undo()
    return image


def strip_figure(path: Path) -> None:
    mesh = t_shape()
    doc = sdeform.Document(mesh)
    trunk = doc.add_handle("polyline", points=[[-2, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])[0]
    branch = doc.add_handle("polyline", points=[[0, 0.35, 0], [0, 1.0, 0], [0, 1.65, 0], [0, 2.3, 0]])[0]
    doc.link((branch, 0), (trunk, 2))
    doc.set_key(0)
    doc.rotate_joint(trunk, 2, rot_z(45))
    doc.rotate_joint(branch, 1, rot_z(-50))
    doc.set_key(1)
    doc.rotate_joint(trunk, 2, rot_z(-80))
    doc.rotate_joint(branch, 1, rot_z(90))
    doc.set_key(2)
    frames = [doc.positions_at(t) for t in np.linspace(0, 2, 9)]
    camera = camera_for(np.concatenate(frames), "front", 300, 320)
    times = [0.0, 0.5, 1.0, 1.5, 2.0]
    panels = [at(doc, t, camera) for t in times]
    labels = [f"{t:g} s" + (" (key)" if t in doc.keys else "") for t in times]
    save_png(path, side_by_side(panels, labels))


def bend_figure(path: Path) -> None:
    mesh = cylinder(radius=0.5, length=4.0, segments=32, rings=64, caps=True)
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=[[-2.0, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])[0]
    doc.set_key(0)
    doc.rotate_joint(cid, 2, rot_z(90))
    doc.set_key(1)
    blend = 0.5 * (doc.positions_at(0) + doc.positions_at(1))
    camera = camera_for(np.concatenate([doc.positions_at(0), doc.positions_at(1)]), "front", 360, 360)
    panels = [at(doc, 0, camera), at(doc, 0.5, camera), render_meshes([MeshItem(blend, mesh.faces)], camera),
              at(doc, 1, camera)]
    save_png(path, side_by_side(panels, ["key at 0 s", "0.5 s: curves interpolated", "0.5 s: vertices blended",
                                         "key at 1 s"]))


if __name__ == "__main__":
    IMAGES.mkdir(exist_ok=True)
    strip_figure(IMAGES / "animation-strip.png")
    bend_figure(IMAGES / "animation-bend.png")
    print("wrote", IMAGES / "animation-strip.png", IMAGES / "animation-bend.png")
