"""Viewport gizmos on the selected control point: where they are, which part the mouse is on,
and what a drag of each part asks of the Document. Pure numpy (no Open3D).

Three gizmos, Blender's shapes:

* the **rotate ring**, a circle facing the camera round the selected point: dragging it
  turns the curve beyond the point about it (``Document.rotate_joint``) about the view
  axis, by the angle the cursor sweeps round the point on screen;
* the **twist ring**, a circle round the curve at the point, in the plane of the
  frame's v and w axes: dragging it twists the frames there (``Document.set_twist``) by
  the angle the cursor sweeps in that plane;
* **scale handles** at the ends of the frame's v and w axes, on their diagonal and on the
  tangent u: dragging one scales the cross-section along v, w or both, or the curve along
  itself (u: the limb gets longer; ``Document.set_scale``) by
  how far the cursor is from the point along the handle's direction on screen, relative
  to where the drag began.

Dragging a control point itself (no gizmo part under the cursor) turns the bone that
ends there about its joint, the control point before it, keeping its length
(:func:`bone_rotation`); Shift+drag stretches (the point moves freely in the view
plane, the old move).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import sdeform

#: Radius of the rotate ring on screen, in pixels (the other parts are sized from it).
RING_PX = 70.0
#: The twist ring's radius and the scale handles' distance, as fractions of the rotate ring's.
TWIST_RING = 0.55
SCALE_REACH = 0.85
#: On-screen radius of a scale handle, pixels.
HANDLE_PX = 6.0
#: Pixels of slack round a gizmo part that still pick it.
GIZMO_TOLERANCE_PX = 6.0
#: Smallest and largest scale factor a scale handle drag sets.
SCALE_LIMITS = (0.05, 20.0)
#: Below this |cos| between the view ray and the twist ring's axis the ring is seen edge-on
#: and its drag follows the cursor along the ring's on-screen tangent instead.
EDGE_ON_COS = 0.2

#: Gizmo parts in picking order (the small handles first, the big ring last).
PARTS = ("scale_v", "scale_w", "scale_both", "scale_u", "twist", "rotate")
SCALE_AXES = {"scale_v": "v", "scale_w": "w", "scale_both": "both", "scale_u": "u"}


def axis_angle(axis, angle: float) -> np.ndarray:
    """3x3 rotation by ``angle`` radians about the unit ``axis`` (right-handed, Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def rotation_between(a, b) -> np.ndarray:
    """The smallest 3x3 rotation turning direction ``a`` onto direction ``b`` (identity if either is 0)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na < 1e-300 or nb < 1e-300:
        return np.eye(3)
    a, b = a / na, b / nb
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.clip(a @ b, -1.0, 1.0))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # Opposite: half a turn about any axis perpendicular to a.
        other = np.eye(3)[int(np.argmin(np.abs(a)))]
        return axis_angle(np.cross(a, other), np.pi)
    return axis_angle(axis / s, float(np.arctan2(s, c)))


def bone_rotation(pivot, end, target) -> np.ndarray:
    """The rotation about ``pivot`` that turns the bone ``pivot -> end`` towards ``target`` (length kept)."""
    pivot = np.asarray(pivot, dtype=np.float64)
    return rotation_between(np.asarray(end) - pivot, np.asarray(target) - pivot)


@dataclass(frozen=True)
class Gizmo:
    """The gizmos of one selected control point, in world coordinates (posed).

    Attributes
    ----------
    center : (3,) the posed control point.
    u, v, w : (3,) unit frame axes at the point (u along the curve).
    size : the rotate ring's world radius (``RING_PX`` pixels at the point's depth).
    forward : (3,) the camera's view direction (the rotate ring's axis).
    rotate : False where nothing lies beyond the point (the curve's last point): no rotate ring.
    """

    center: np.ndarray
    u: np.ndarray
    v: np.ndarray
    w: np.ndarray
    size: float
    forward: np.ndarray
    rotate: bool = True

    def rotate_ring(self, n: int = 64) -> np.ndarray:
        """(n, 3) points of the rotate ring (a closed loop: the last joins the first)."""
        right = np.cross(self.forward, self.v if abs(self.forward @ self.v) < 0.9 else self.w)
        right /= np.linalg.norm(right)
        up = np.cross(right, self.forward)
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)[:, None]
        return self.center + self.size * (np.cos(a) * right + np.sin(a) * up)

    def twist_ring(self, n: int = 64) -> np.ndarray:
        """(n, 3) points of the twist ring round the curve (v at angle 0, w at 90 degrees)."""
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)[:, None]
        return self.center + TWIST_RING * self.size * (np.cos(a) * self.v + np.sin(a) * self.w)

    def handle_direction(self, part: str) -> np.ndarray:
        """The unit world direction of a scale handle from the point."""
        if part == "scale_v":
            return self.v
        if part == "scale_w":
            return self.w
        if part == "scale_u":
            return self.u
        d = self.v + self.w
        return d / np.linalg.norm(d)

    def handle(self, part: str) -> np.ndarray:
        """(3,) where a scale handle is drawn."""
        return self.center + SCALE_REACH * self.size * self.handle_direction(part)


def gizmo_for(doc: sdeform.Document, curve_id: int, index: int, camera: sdeform.Camera) -> Gizmo:
    """The gizmos of control point ``index`` of curve ``curve_id`` as the document poses it now."""
    curve = doc.curves[curve_id]
    center = np.asarray(doc.posed_control_points(curve_id)[index], dtype=np.float64)
    frames = doc.frame_field(curve_id)
    k = int(round(index / max(curve.n_points - 1, 1) * (frames.n_frames - 1)))
    u = _unit(frames.u[k])
    v = _unit(frames.v[k] - (frames.v[k] @ u) * u)
    w = np.cross(u, v)
    _, depth = camera.project(center[None])
    size = RING_PX * max(float(depth[0]), 1e-9) / camera.focal
    forward = camera.basis[2]
    return Gizmo(center, u, v, w, size, forward, rotate=index < curve.n_points - 1)


def _unit(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    return x / max(float(np.linalg.norm(x)), 1e-300)


def _distance_to_loop(pixel: np.ndarray, loop: np.ndarray) -> float:
    """Pixels from ``pixel`` to a closed on-screen polyline (m, 2)."""
    a, b = loop, np.roll(loop, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", pixel - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - pixel, axis=1)))


def pick_gizmo(gizmo: Gizmo, camera: sdeform.Camera, pixel, tolerance_px: float = GIZMO_TOLERANCE_PX) -> str | None:
    """The gizmo part under ``pixel`` (one of :data:`PARTS`), or None."""
    pixel = np.asarray(pixel, dtype=np.float64).reshape(2)
    for part in SCALE_AXES:
        at, depth = camera.project(gizmo.handle(part)[None])
        if depth[0] > 0 and np.linalg.norm(at[0] - pixel) <= HANDLE_PX + tolerance_px:
            return part
    for part, loop in (("twist", gizmo.twist_ring()), ("rotate", gizmo.rotate_ring() if gizmo.rotate else None)):
        if loop is None:
            continue
        at, depth = camera.project(loop)
        if (depth > 0).all() and _distance_to_loop(pixel, at) <= tolerance_px:
            return part
    return None


def screen_angle(camera: sdeform.Camera, center, pixel) -> float:
    """Angle (radians, x right, y down) of ``pixel`` round ``center``'s projection."""
    c = camera.project(np.asarray(center, dtype=np.float64)[None])[0][0]
    d = np.asarray(pixel, dtype=np.float64) - c
    return float(np.arctan2(d[1], d[0]))


def unwrap(angle: float, reference: float) -> float:
    """``angle`` plus whole turns, as close as possible to ``reference`` (a drag keeps turning past 180)."""
    return reference + (angle - reference + np.pi) % (2 * np.pi) - np.pi


def view_rotation(camera: sdeform.Camera, angle: float) -> np.ndarray:
    """The rotation about the view axis that turns the screen by ``angle`` (as :func:`screen_angle` counts)."""
    # Rotating by +angle about forward turns right towards forward x right = down: the
    # screen angle (x right, y down) grows by angle.
    return axis_angle(camera.basis[2], angle)


def twist_angle(gizmo: Gizmo, camera: sdeform.Camera, pixel, press_pixel) -> float:
    """Angle (radians) swept on the twist ring from ``press_pixel`` to ``pixel``.

    Measured in the ring's plane (the cursor's ray meets the plane), so the part of
    the surface under the cursor follows it; seen edge-on, the cursor's travel along
    the ring's on-screen tangent at the press point over the ring's radius.
    """
    origin, direction = camera.rays(np.asarray([press_pixel, pixel], dtype=np.float64).reshape(2, 2))
    u = gizmo.u
    cos = float(np.abs(direction @ u).min())
    if cos >= EDGE_ON_COS:
        s = ((gizmo.center - origin) @ u) / (direction @ u)
        q = origin + s[:, None] * direction - gizmo.center
        a = np.arctan2(q @ gizmo.w, q @ gizmo.v)
        return float(unwrap(a[1], a[0]) - a[0])
    # Edge-on: the ring point nearest the press, its tangent (v -> w sense) on screen.
    ring = gizmo.twist_ring()
    at, _ = camera.project(ring)
    i = int(np.argmin(np.linalg.norm(at - np.asarray(press_pixel, dtype=np.float64), axis=1)))
    tangent = at[(i + 1) % len(at)] - at[i - 1]
    length = np.linalg.norm(tangent)
    if length < 1e-9:
        return 0.0
    radius_px = TWIST_RING * RING_PX
    return float((np.asarray(pixel) - np.asarray(press_pixel)) @ (tangent / length) / radius_px)


def scale_ratio(gizmo: Gizmo, part: str, camera: sdeform.Camera, pixel, press_pixel) -> float:
    """How much a scale handle drag scales: the cursor's reach along the handle over the press's."""
    c = camera.project(gizmo.center[None])[0][0]
    h = camera.project(gizmo.handle(part)[None])[0][0]
    axis = h - c
    length2 = float(axis @ axis)
    if length2 < 1e-9:  # the handle points at the eye: nothing to drag along
        return 1.0
    reach = lambda p: float((np.asarray(p, dtype=np.float64) - c) @ axis) / length2  # noqa: E731
    start = reach(press_pixel)
    if abs(start) < 1e-3:
        return 1.0
    return reach(pixel) / start
