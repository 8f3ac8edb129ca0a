"""Draw the rest and posed figures of the scene tests into docs/images (run by hand, not by pytest).

    .venv/bin/python tests/scenes/make_pictures.py

writes docs/images/horse-walk.png and docs/images/armadillo-pose.png: for each
of two views, the rest figure with its curves where they were sketched, and
the posed figure with the curves where they are posed. Both panels of a view
share one camera, so sizes compare. Needs the shared models (SDEFORM_MODELS).
``make_pictures.py thesis`` draws only the thesis-results scenes (thesis_scenes.py):
docs/images/thesis-bunny-ear.png, docs/images/thesis-horse-leg.png and docs/images/thesis-armadillo-elbow.png.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
sys.path[:0] = [str(HERE), str(REPO / "tests")]

import sdeform  # noqa: E402
from sdeform_apps import pictures  # noqa: E402

from armadillo_pose import armadillo_pose  # noqa: E402
from horse_walk import horse_walk  # noqa: E402
from thesis_scenes import BUNNY, arm_bend, bunny_ear, horse_leg  # noqa: E402

PANEL = (640, 520)


def curve_items(doc, posed: bool, radius: float):
    items = []
    for cid in doc.curves:
        if posed:
            line, points = doc.frame_field(cid).positions, doc.posed_control_points(cid)
        else:
            line, points = doc.deformer.rest_frame_field(cid).positions, doc.curves[cid].rest_control_points
        items.append(pictures.LineItem(np.stack([line[:-1], line[1:]], axis=1), radius=radius))
        items.append(pictures.MarkerItem(points, radius=2.5 * radius))
    return items


def figure(scene, views, labels, path, margin=1.08):
    mesh, doc = scene.mesh, scene.doc
    rest, posed = mesh.vertices, doc.positions
    both = np.concatenate([rest, posed])
    radius = 0.006 * mesh.radius
    rows = []
    for (name, direction, up), (rest_label, posed_label) in zip(views, labels):
        cam = pictures.camera_for(both, name, *PANEL, margin=margin, direction=direction, up=up)
        panels = [pictures.render_meshes([pictures.MeshItem(rest, mesh.faces), *curve_items(doc, False, radius)], cam),
                  pictures.render_meshes([pictures.MeshItem(posed, mesh.faces), *curve_items(doc, True, radius)], cam)]
        rows.append(pictures.side_by_side(panels, labels=[rest_label, posed_label]))
    pictures.save_png(path, np.concatenate(rows, axis=0))
    print("wrote", path)


class Posed:
    """A document and its mesh, as :func:`figure` draws them."""

    def __init__(self, doc):
        self.doc, self.mesh = doc, doc.mesh


def thesis_figures(models: Path, images: Path):
    bunny = sdeform.load_mesh(models / BUNNY)
    doc, _ = bunny_ear(bunny)
    figure(Posed(doc), [("side", (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)), ("side", (0.0, 0.3, 1.0), (0.0, 1.0, 0.0))],
           [("rest, from behind", "ear twisted 90, scaled 1.5"), ("rest, left side", "ear twisted 90, scaled 1.5")],
           images / "thesis-bunny-ear.png", margin=0.9)
    horse = sdeform.load_mesh(models / "horse.ply")
    doc, _ = horse_leg(horse, "hind_left", 60.0)
    figure(Posed(doc), [("side", (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0))],
           [("rest, left side", "hock bent 60, rigid segments")],
           images / "thesis-horse-leg.png", margin=0.8)
    armadillo = sdeform.load_mesh(models / "armadillo.obj")
    scene, _ = arm_bend(armadillo, 90.0)
    figure(scene, [("side", (-1.0, 0.2, 0.3), (0.0, 1.0, 0.0)), ("side", (-0.3, 1.0, 0.2), (0.0, 0.0, -1.0))],
           [("rest, left side", "elbow bent 90"), ("rest, from above", "elbow bent 90")],
           images / "thesis-armadillo-elbow.png", margin=0.9)


def main():
    models = Path(os.environ.get("SDEFORM_MODELS", REPO.parent / "shared" / "models"))
    images = REPO / "docs" / "images"
    thesis_figures(models, images)
    if sys.argv[1:] == ["thesis"]:
        return
    horse = horse_walk(sdeform.load_mesh(models / "horse.ply"))
    figure(horse, [("side", (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), ("side", (-0.8, 0.9, 0.35), (0.0, 0.0, 1.0))],
           [("rest, right side", "walk, right side"), ("rest, from the front left", "walk, from the front left")],
           images / "horse-walk.png", margin=0.8)
    armadillo = armadillo_pose(sdeform.load_mesh(models / "armadillo.obj"))
    figure(armadillo, [("front", None, None), ("iso", None, None)],
           [("rest, front", "pose, front"), ("rest, front right", "pose, front right")],
           images / "armadillo-pose.png", margin=0.95)


if __name__ == "__main__":
    main()
