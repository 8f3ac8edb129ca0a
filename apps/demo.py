"""``sdeform demo``: bend and twist a mesh with one curve, write the four poses and a picture of them.

With no ``--mesh`` the mesh is a finely tessellated block (like the thesis'
figure 5.6). With ``--mesh PATH`` the curve runs along the principal axis of
the user's mesh. Everything goes through the public Document API; this module
only chooses the edits and draws the result.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

import numpy as np

import sdeform
from sdeform.errors import SdeformError

#: The four poses, in order: (file stem, label in the picture).
STATES = (("rest", "rest"), ("twisted", "twisted"), ("bent", "bent"), ("twisted_bent", "twisted + bent"))

#: The embedded block: 4 x 1 x 1, about 17k vertices (fine enough to bend smoothly).
BLOCK_SIZE = (4.0, 1.0, 1.0)
BLOCK_DIVISIONS = (120, 30, 30)

ROI_COLOR = (0.62, 0.70, 0.84)
RIGID_COLOR = (0.78, 0.76, 0.72)


class DemoError(SdeformError):
    """The demo could not be set up for this mesh or output folder."""


@dataclass(frozen=True)
class Axes:
    """Principal axes of a point set: centre, unit axes (3, 3) by decreasing spread, extent along the first."""

    center: np.ndarray
    axes: np.ndarray
    low: float
    high: float


def principal_axes(vertices) -> Axes:
    """Centre and principal axes (PCA) of (n, 3) vertices, right-handed, the second pointing up-ish."""
    v = np.asarray(vertices, dtype=np.float64)
    center = v.mean(axis=0)
    _, _, vt = np.linalg.svd(v - center, full_matrices=False)
    a1, a2 = vt[0], vt[1]
    # PCA signs are arbitrary; pick the ones a viewer expects (bend towards +y, axis along +x first).
    if a2 @ (0.0, 1.0, 0.0) < 0 or (abs(a2[1]) < 1e-9 and a2 @ (0.0, 0.0, 1.0) < 0):
        a2 = -a2
    if a1 @ (1.0, 0.0, 0.0) < 0 or (abs(a1[0]) < 1e-9 and a1 @ (0.0, 0.0, 1.0) < 0):
        a1 = -a1
    a3 = np.cross(a1, a2)
    s = (v - center) @ a1
    return Axes(center, np.stack([a1, a2, a3]), float(s.min()), float(s.max()))


def axis_points(mesh: sdeform.Mesh, n_points: int = 5, inset: float = 0.03) -> tuple[np.ndarray, Axes]:
    """(n_points, 3) points along the mesh's principal axis, ``inset`` of its length inside each extreme.

    The end points sit inside the mesh's extent so that both cutting planes
    cross real vertices.
    """
    used = mesh.vertices[np.unique(mesh.faces)]
    axes = principal_axes(used)
    length = axes.high - axes.low
    s = np.linspace(axes.low + inset * length, axes.high - inset * length, n_points)
    return axes.center + s[:, None] * axes.axes[0], axes


def bent_points(points: np.ndarray, normal: np.ndarray, angle: float) -> np.ndarray:
    """The control points bent into a circular arc of total ``angle`` radians, keeping their spacing.

    The arc lies in the plane of the polyline's direction and ``normal``, bends
    towards ``normal`` and keeps the middle point and its tangent in place.
    """
    points = np.asarray(points, dtype=np.float64)
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    length = chord[-1]
    direction = (points[-1] - points[0]) / np.linalg.norm(points[-1] - points[0])
    normal = np.asarray(normal, dtype=np.float64)
    normal = normal - (normal @ direction) * direction
    normal /= np.linalg.norm(normal)
    middle = 0.5 * (points[0] + points[-1])
    s = chord - 0.5 * length
    if abs(angle) < 1e-12:
        return middle + s[:, None] * direction
    radius = length / angle
    phi = s / radius
    return middle + (radius * np.sin(phi))[:, None] * direction + (radius * (1 - np.cos(phi)))[:, None] * normal


def _progress(message: str, started: float) -> None:
    print(f"[{time.perf_counter() - started:6.1f} s] {message}", flush=True)


def curve_polyline(control_points: np.ndarray, samples: int = 160) -> np.ndarray:
    """(samples, 3) points on the Catmull-Rom curve through the control points, for drawing."""
    positions, _ = sdeform.catmull_rom(control_points, np.linspace(0.0, 1.0, samples))
    return positions


def run_demo(mesh_path=None, out_dir="sdeform-demo", twist_degrees: float = 90.0, bend_degrees: float = 90.0,
             panel_size=(640, 480), n_points: int = 5, render: bool = True, log=print) -> dict:
    """Pose a mesh four ways with one curve and write PLY files, a PNG and a session to ``out_dir``.

    Returns a dict of the written paths (keys: the state names, ``"png"``,
    ``"session"``) and, under ``"document"``, the Document in its final
    (twisted and bent) pose.
    """
    started = time.perf_counter()
    say = (lambda message: _progress(message, started)) if log is print else log
    out = os.path.abspath(os.fspath(out_dir))
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise DemoError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from None

    if mesh_path is None:
        say(f"building a {BLOCK_SIZE[0]:g} x {BLOCK_SIZE[1]:g} x {BLOCK_SIZE[2]:g} block...")
        from sdeform.shapes import block

        mesh = block(BLOCK_SIZE, BLOCK_DIVISIONS, name="demo block")
    else:
        say(f"loading {mesh_path}...")
        mesh = sdeform.load_mesh(mesh_path)
    say(f"{mesh.n_vertices} vertices, {mesh.n_faces} triangles")
    points, axes = axis_points(mesh, n_points)

    say("binding a polyline handle along the principal axis...")
    doc = sdeform.Document(mesh)
    curve_id = doc.add_handle("polyline", points=points)[0]
    curve = doc.curves[curve_id]
    say(f"curve {curve_id}: {len(curve.control_points)} control points, {int(curve.roi.size)} vertices bound")

    twist, bend = np.radians(twist_degrees), np.radians(bend_degrees)
    last = len(curve.control_points) - 1
    arc = bent_points(curve.rest_control_points, axes.axes[1], bend)
    poses, curves, paths = {}, {}, {}

    def record(state: str) -> None:
        path = os.path.join(out, f"{state}.ply")
        doc.export_mesh(path)
        poses[state] = np.array(doc.positions)
        curves[state] = np.array(doc.curves[curve_id].control_points)
        paths[state] = path
        say(f"wrote {path}")

    record("rest")
    say(f"twisting by {twist_degrees:g} degrees...")
    doc.set_twist(curve_id, last, twist, spread=last)  # 0 at the first control point, full at the last
    record("twisted")
    doc.undo()
    say(f"bending by {bend_degrees:g} degrees...")
    doc.move_control_points(curve_id, {i: p for i, p in enumerate(arc)})
    record("bent")
    say("twisting the bent curve...")
    doc.set_twist(curve_id, last, twist, spread=last)
    record("twisted_bent")

    if hasattr(doc, "save"):
        session = os.path.join(out, "demo.sdeform")
        doc.save(session)
        paths["session"] = session
        say(f"wrote {session} (reopen with sdeform.open_session)")

    if render:
        say("rendering...")
        paths["png"] = os.path.join(out, "demo.png")
        render_states(mesh, doc.curves[curve_id].region, poses, curves, axes, paths["png"], panel_size)
        say(f"wrote {paths['png']}")
    say("done")
    paths["document"] = doc
    return paths


def render_states(mesh, region, poses: dict, curves: dict, axes: Axes, path, panel_size=(640, 480)) -> np.ndarray:
    """Render the poses side by side, each with its curve and control points, into a PNG; the image."""
    from sdeform_apps import pictures

    width, height = (int(x) for x in panel_size)
    colors = np.where((region == sdeform.ROI)[:, None], [ROI_COLOR], [RIGID_COLOR])
    # One camera for all four panels, so sizes compare: it frames every pose at once.
    every = np.concatenate(list(poses.values()) + list(curves.values()))
    a1, a2, a3 = axes.axes
    camera = pictures.camera_for(every, width=width, height=height, direction=0.45 * a1 + 0.4 * a2 + a3, up=a2,
                                 margin=1.02)
    images = []
    for state, _ in STATES:
        items = [
            pictures.MeshItem(poses[state], mesh.faces, colors=colors),
            pictures.LineItem(pictures.polyline_segments(curve_polyline(curves[state]))),
            pictures.MarkerItem(curves[state]),
        ]
        images.append(pictures.render_meshes(items, camera))
    picture = pictures.side_by_side(images, labels=[label for _, label in STATES])
    pictures.save_png(path, picture)
    return picture


def cmd_demo(args) -> int:
    width, height = args.panel_size
    run_demo(args.mesh, args.out, twist_degrees=args.twist, bend_degrees=args.bend, panel_size=(width, height))
    return 0


def _size(text: str) -> tuple[int, int]:
    import argparse

    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 640x480, got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"size must be at least 16x16, got {text!r}")
    return w, h


def add_subcommands(subparsers) -> None:
    """Add the ``demo`` verb to the ``sdeform`` command line."""
    p = subparsers.add_parser(
        "demo", help="twist and bend a mesh with one curve; write PLY files and a picture",
        description="Bind one curve along a mesh (the embedded block, or --mesh along its principal axis), "
                    "twist it, bend it, and write rest.ply, twisted.ply, bent.ply, twisted_bent.ply, "
                    "demo.png (the four poses side by side) and demo.sdeform (the session).")
    p.add_argument("--mesh", metavar="PATH", help="a mesh file (.ply .obj .off .stl .glb); default: a block")
    p.add_argument("--out", metavar="DIR", default="sdeform-demo", help="output folder (default: ./sdeform-demo)")
    p.add_argument("--twist", type=float, default=90.0, metavar="DEG", help="twist angle at the end (default 90)")
    p.add_argument("--bend", type=float, default=90.0, metavar="DEG", help="bend angle of the arc (default 90)")
    p.add_argument("--panel-size", type=_size, default=(640, 480), metavar="WxH",
                   help="size of each of the four pictures (default 640x480)")
    p.set_defaults(func=cmd_demo)


if __name__ == "__main__":  # pragma: no cover
    from sdeform_apps.cli import main

    sys.exit(main(["demo", *sys.argv[1:]]))
