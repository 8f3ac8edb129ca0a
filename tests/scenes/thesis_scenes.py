"""Scenes of the thesis' figures on the shared models, built through the public API (issue 18).

* Figure 5.7: the Stanford bunny's ear twisted and scaled (a sketch stroke along the ear).
* Figure 7.4: a horse leg with rigid segments bent at the knee (each leg's skeleton stroke of
  horse_walk.py, with three control points: hip, knee, fetlock).
* Section 7.6: the armadillo's arm bent 90 degrees at the elbow keeps its surface detail
  (:func:`arm_bend`, :func:`detail_change`; docs/math.md, Feature preservation).

The measures read the curve's rest frames and ROI through the Document and its deformer.
"""

from __future__ import annotations

import numpy as np

import sdeform
from horse_walk import STROKES as HORSE_STROKES
from horse_walk import X
from horse_walk import cameras as horse_cameras
from armadillo_pose import JOINT as ELBOW
from armadillo_pose import STROKES as ARMADILLO_STROKES
from armadillo_pose import cameras as armadillo_cameras
from scene_kit import Turn, build, inner_side, polyline, rigid_residual, rotation, tube_radius

BUNNY = "stanford-bunny.obj"
BUNNY_SIZE = 500
#: the bunny stands along +y; seen from +x (its back), the ear on the right of the picture leaves
#: the head at (268, 168) and ends at (350, 128): the stroke runs from base to tip
EAR_STROKE = polyline((268, 168), (310, 142), (350, 128))
EAR_POINTS = 4


def bunny_camera(mesh):
    from sdeform_apps.pictures import camera_for

    return camera_for(mesh.vertices, "side", BUNNY_SIZE, BUNNY_SIZE, direction=(1.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))


def bunny_ear(mesh, twist_degrees: float = 90.0, scale: float = 1.5, spread: float = 2.0):
    """(document, curve id): the ear's curve twisted and scaled at its tip, both spread over
    ``spread`` control points towards the head."""
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("sketch", stroke=EAR_STROKE, camera=bunny_camera(mesh), n_points=EAR_POINTS)[0]
    tip = doc.curves[cid].n_points - 1
    doc.set_twist(cid, tip, np.radians(twist_degrees), spread=spread)
    doc.set_scale(cid, tip, scale, spread=spread)
    return doc, cid


def tip_turn_and_growth(doc: sdeform.Document, cid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per vertex of the tip (the curve's END side: beyond its last frame), in the rest end frame:
    the angle (degrees) its offset across the curve turned by, the factor that offset grew by, and
    the change of its offset along the curve."""
    mesh, curve = doc.mesh, doc.curves[doc.curves[cid].id]
    rest = doc.deformer.rest_frame_field(cid)
    p, u, v, w = rest.positions[-1], rest.u[-1], rest.v[-1], rest.w[-1]
    tip = np.flatnonzero(curve.region == sdeform.END)
    before, after = mesh.vertices[tip] - p, doc.positions[tip] - p
    z0, z1 = before @ v + 1j * (before @ w), after @ v + 1j * (after @ w)
    return np.degrees(np.angle(z1 / z0)), np.abs(z1) / np.abs(z0), after @ u - before @ u


def horse_leg(mesh, leg: str, knee_degrees: float, rigid: bool = True):
    """(document, curve id): one leg's skeleton curve (hip, knee, fetlock), rigid-segments on or
    off, turned at the knee about the horse's left-right axis."""
    s = HORSE_STROKES[leg]
    doc = sdeform.Document(mesh)
    cid = doc.add_handle(s.source, stroke=s.pixels, camera=horse_cameras(mesh)[s.view], n_points=3)[0]
    if rigid:
        doc.set_constraint(cid, "rigid-segments")
    doc.rotate_joint(cid, 1, rotation(knee_degrees, X))
    return doc, cid


def bone_residuals(doc: sdeform.Document, cid: int) -> list[float]:
    """Per bone (control point i to i+1), the rigid residual of its ROI vertices (those bound to
    frames more than one tube radius from a joint along the curve) over the bone's rest length."""
    from scipy.spatial import cKDTree

    from sdeform.blending import frame_index

    mesh, curve = doc.mesh, doc.curves[cid]
    rest = doc.deformer.rest_frame_field(cid)
    roi = np.flatnonzero(curve.region == sdeform.ROI)
    nearest = cKDTree(rest.positions).query(mesh.vertices[roi])[1]
    points = curve.rest_control_points
    radius = tube_radius(mesh.vertices[roi], points)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(rest.positions, axis=0), axis=1))])
    s = arc[nearest]
    out = []
    for i in range(curve.n_points - 1):
        lo = arc[frame_index(curve, i)] + (radius if i > 0 else -np.inf)
        hi = arc[frame_index(curve, i + 1)] - (radius if i + 2 < curve.n_points else -np.inf)
        bone = roi[(s > lo) & (s < hi)]
        length = float(np.linalg.norm(points[i + 1] - points[i]))
        out.append(rigid_residual(mesh.vertices[bone], doc.positions[bone]) / length)
    return out


#: The armadillo's left arm (the viewer's) turned at the elbow about x, the arm pose's axis.
ARM = "left_arm"
#: Uniform-Laplacian smoothing steps (lambda 1/2) of the base surface the detail stands on: about
#: 5 edge lengths (0.6 arm radii on armadillo.obj), wider than its bumps, narrower than the arm.
DETAIL_SMOOTHING = 30


def arm_bend(mesh, degrees: float = 90.0):
    """(scene, turn): the armadillo's left arm alone (its sketch stroke of armadillo_pose.py),
    bent ``degrees`` at the elbow."""
    turn = Turn(ARM, ELBOW, -degrees, (1.0, 0.0, 0.0))
    return build(mesh, armadillo_cameras(mesh), {ARM: ARMADILLO_STROKES[ARM]}, [], turns=[turn]), turn


def smoothed(mesh, steps: int = DETAIL_SMOOTHING, vertices=None) -> np.ndarray:
    """(n, 3) ``vertices`` (the mesh's by default) after ``steps`` of x <- (x + mean of the ring) / 2."""
    import scipy.sparse as sp

    adjacency = mesh.vertex_adjacency.astype(np.float64)
    mean = sp.diags(1.0 / np.maximum(np.asarray(adjacency.sum(axis=1)).ravel(), 1.0)) @ adjacency
    x = np.array(mesh.vertices if vertices is None else vertices, dtype=np.float64)
    for _ in range(steps):
        x = 0.5 * (x + mean @ x)
    return x


def detail_change(scene, turn, n_frames: int | None = None, steps: int = DETAIL_SMOOTHING,
                  inner: bool = False) -> float:
    """The RMS change of the surface detail's height over the arm's ROI (without the inner side of
    the elbow unless ``inner``), over the RMS height at rest (docs/math.md, Feature preservation).

    The detail is each vertex's offset from the smoothed surface, its height the offset along the
    smoothed surface's normal there. At rest the smoothed rest mesh is the base; posed, the base is
    that same smoothed mesh deformed by the same curves (bound to them as the mesh is), so the bend's
    own shape is in the base and only what the deformation does to the detail is measured.
    ``n_frames`` rebinds the curves with that many frames (figure 5.5's steps).
    """
    from sdeform.deformer import Deformer
    from sdeform.mesh import vertex_normals

    mesh, doc = scene.mesh, scene.doc
    curves = list(doc.curves.values())
    if n_frames is not None:
        curves = [c.replace(n_frames=n_frames) for c in curves]
    posed = doc.positions if n_frames is None else Deformer(mesh).positions(curves, doc.links)
    base = smoothed(mesh, steps)
    base_posed = Deformer(mesh.with_vertices(base)).positions(curves, doc.links)
    h0 = np.einsum("ij,ij->i", mesh.vertices - base, vertex_normals(base, mesh.faces))
    h1 = np.einsum("ij,ij->i", posed - base_posed, vertex_normals(base_posed, mesh.faces))
    region = doc.curves[scene.ids[turn.curve]].region == sdeform.ROI
    if not inner:
        region[mesh.faces[inner_side(scene, turn)].ravel()] = False
    return float(np.sqrt(np.mean((h1[region] - h0[region]) ** 2) / np.mean(h0[region] ** 2)))
