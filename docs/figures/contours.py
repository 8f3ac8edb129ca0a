"""Chapter 6 measured: ``SDEFORM_MODELS=... .venv/bin/python docs/figures/contours.py``.

Prints the tables of docs/math.md ("Chapter 6"): the two falloffs and the two
regions of a suggestive-contour handle compared by dragging every line of a
view, and the faces the rtsc feature-size sample changes; draws
docs/images/contours-homer-falloffs.png (Homer's lip line: its weights and the
drag under each falloff).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import sdeform
from sdeform.curvature import curvature
from sdeform.lines import DEFAULT_THRESHOLD, extract_lines
from sdeform.protocols import ROI
from sdeform_apps.pictures import LineItem, MeshItem, polyline_segments, render_meshes, save_png, side_by_side
from sdeform_apps.pictures.weights import weight_colors

IMAGES = Path(__file__).resolve().parent.parent / "images"
MODELS = Path(os.environ.get("SDEFORM_MODELS", Path(__file__).resolve().parents[3] / "shared" / "models"))
#: Homer's lip line from the front (as in tests/plugins/test_suggestive_contours.py).
MOUTH = np.array([0.5, 0.757, 0.571])


def front_camera(mesh, side: bool = False):
    center, R = mesh.bounding_sphere
    offset = np.array([4.5 * R, 0.7 * R, 0.0]) if side else np.array([0.0, 0.0, 4.5 * R])
    return sdeform.Camera.look_at(center + offset, center, fov_y=30, width=700, height=700)


def lift(doc, cid, amount):
    """Move the curve's two middle control points along the surface normal by ``amount``."""
    c = doc.curves[cid]
    mid = c.n_points // 2
    mesh = doc.mesh
    normal = mesh.vertex_normals[np.argmin(np.linalg.norm(mesh.vertices - c.control_points[mid], axis=1))]
    doc.move_control_points(cid, {mid: c.control_points[mid] + amount * normal,
                                  mid - 1: c.control_points[mid - 1] + amount * normal})


def drag_every_line(mesh, camera, **params):
    """Per line: worst |log edge stretch|, edges stretched or shrunk past 20%, vertices moving > 10% of the most."""
    e = mesh.edges
    rest = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    doc = sdeform.Document(mesh)
    ids = doc.add_handle("suggestive-contours", camera=camera, **params)
    rows = []
    for cid in ids:
        before = np.array(doc.positions)
        lift(doc, cid, 0.03 * mesh.radius)
        now = np.linalg.norm(doc.positions[e[:, 0]] - doc.positions[e[:, 1]], axis=1)
        strain = np.abs(np.log(now / rest))
        moved = np.linalg.norm(doc.positions - before, axis=1)
        rows.append((strain.max(), int((strain > np.log(1.2)).sum()), int((moved > 0.1 * moved.max()).sum())))
        doc.undo()
    return np.array(rows)


def falloff_table() -> None:
    print("| mesh, view | max_rings | falloff | region | lines | worst edge stretch (median over lines) | "
          "edges past 20% (sum) | vertices moving > 10% (sum) |")
    print("|---|---|---|---|---|---|---|---|")
    cases = [("homer.obj", False, K, f, "rings") for K in (6, 10) for f in ("thesis", "gaussian")]
    cases += [("cow.obj", False, K, f, "rings") for K in (6, 10) for f in ("thesis", "gaussian")]
    cases += [("homer.obj", True, 10, "thesis", r) for r in ("rings", "planes")]
    for name, side, K, falloff, region in cases:
        mesh = sdeform.load_mesh(MODELS / name)
        rows = drag_every_line(mesh, front_camera(mesh, side), max_rings=K, falloff=falloff, region=region)
        print(f"| {name[:-4]}, {'side' if side else 'front'} | {K} | {falloff} | {region} | {len(rows)} | "
              f"{np.exp(np.median(rows[:, 0])):.2f}x | {int(rows[:, 1].sum())} | {int(rows[:, 2].sum())} |")


def rtsc_sample_feature_size(mesh) -> float:
    """rtsc's own estimate: 500 vertices drawn by its linear congruential generator from a zero seed."""
    c = curvature(mesh)
    n, state, samples = mesh.n_vertices, 0, []
    for _ in range(min(n, 500)):
        state = (1664525 * state + 1013904223) % 2 ** 32
        samples += [abs(c.k1[state % n]), abs(c.k2[state % n])]
    tenth = np.sort(samples)[int(0.1 * len(samples))]
    return min(0.01 / tenth, 0.05 * mesh.radius)


def feature_size_table() -> None:
    print("\n| mesh | feature size, all vertices | rtsc's 500-vertex sample | view | suggestive faces | "
          "faces that differ |")
    print("|---|---|---|---|---|---|")
    for name in ("cow.obj", "homer.obj"):
        mesh = sdeform.load_mesh(MODELS / name)
        ours, sampled = curvature(mesh).feature_size, rtsc_sample_feature_size(mesh)
        center, R = mesh.bounding_sphere
        for view, d in {"front": (0, 0, 1), "side": (1, 0.15, 0), "above": (-0.6, 0.8, 0.5)}.items():
            eye = center + 3.5 * R * np.asarray(d) / np.linalg.norm(d)
            a = extract_lines(mesh, eye)
            b = extract_lines(mesh, eye, threshold=DEFAULT_THRESHOLD * (ours / sampled) ** 2)  # = rtsc's threshold
            fa = set(a.faces[a.kind == "suggestive"].tolist())
            fb = set(b.faces[b.kind == "suggestive"].tolist())
            print(f"| {name[:-4]} | {ours:.5g} | {sampled:.5g} | {view} | {len(fa)} | {len(fa ^ fb)} |")


def falloff_figure(path: Path) -> None:
    mesh = sdeform.load_mesh(MODELS / "homer.obj")
    camera = front_camera(mesh)
    center, R = mesh.bounding_sphere
    close = sdeform.Camera.look_at(MOUTH + np.array([0.0, 0.05 * R, 0.55 * R]), MOUTH, fov_y=30, width=420, height=420)
    panels, labels = [], []
    for falloff in ("thesis", "gaussian"):
        doc = sdeform.Document(mesh)
        ids = doc.add_handle("suggestive-contours", camera=camera, max_rings=6, falloff=falloff)
        cid = next(i for i in ids if np.linalg.norm(doc.curves[i].control_points - MOUTH, axis=1).min() < 0.1 * R)
        c = doc.curves[cid]
        curve_line = LineItem(polyline_segments(doc.frame_field(cid).positions), color=(1.0, 0.85, 0.0),
                              radius=0.003 * R)
        panels.append(render_meshes([MeshItem(mesh.vertices, mesh.faces, weight_colors(c.influence)), curve_line], close))
        labels.append(f"{falloff} weights")
        lift(doc, cid, 0.03 * R)
        panels.append(render_meshes([MeshItem(doc.positions, mesh.faces)], close))
        labels.append(f"{falloff} lifted")
    save_png(path, side_by_side(panels, labels))


if __name__ == "__main__":
    falloff_table()
    feature_size_table()
    falloff_figure(IMAGES / "contours-homer-falloffs.png")
    print("\nwrote", IMAGES / "contours-homer-falloffs.png")
