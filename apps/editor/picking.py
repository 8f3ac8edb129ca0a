"""Picking and drag maths for the editor: cameras from OpenGL matrices, rays against spheres,
the drag plane facing the camera. Pure numpy; no Open3D."""

from __future__ import annotations

import numpy as np

import sdeform

#: Pixels of slack around a control point's drawn sphere that still pick it.
PICK_TOLERANCE_PX = 6.0


def camera_from_matrices(view: np.ndarray, projection: np.ndarray, width: int, height: int) -> sdeform.Camera:
    """The sdeform Camera matching an OpenGL view (world to eye) and projection matrix.

    The eye looks down its -z axis with +y up (OpenGL), so the camera sits at
    the view matrix's inverse translation, looks along -z and keeps y up; the
    vertical field of view comes from ``projection[1, 1] = 1 / tan(fov_y / 2)``.
    """
    view = np.asarray(view, dtype=np.float64).reshape(4, 4)
    projection = np.asarray(projection, dtype=np.float64).reshape(4, 4)
    model = np.linalg.inv(view)
    eye = model[:3, 3]
    forward = -model[:3, 2]
    up = model[:3, 1]
    fov_y = float(np.degrees(2.0 * np.arctan(1.0 / projection[1, 1])))
    return sdeform.Camera.look_at(eye, eye + forward, up, fov_y=fov_y, width=max(int(width), 1),
                                  height=max(int(height), 1))


def pixel_radius(camera: sdeform.Camera, centers: np.ndarray, radius: float) -> np.ndarray:
    """(n,) on-screen radius in pixels of spheres of world ``radius`` at ``centers``."""
    _, depth = camera.project(centers)
    with np.errstate(divide="ignore"):
        return np.where(depth > 0, camera.focal * radius / np.maximum(depth, 1e-300), 0.0)


def pick_sphere(camera: sdeform.Camera, centers, radius: float, pixel,
                tolerance_px: float = PICK_TOLERANCE_PX) -> int | None:
    """Index of the front-most sphere the ray through ``pixel`` hits, or None.

    The ray is cast against spheres of world ``radius`` at ``centers`` (k, 3),
    each grown by ``tolerance_px`` pixels at its depth so a click a few
    pixels off the drawn sphere still picks it. Spheres behind the eye are
    never hit.
    """
    centers = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    if len(centers) == 0:
        return None
    origin, direction = camera.rays(np.asarray(pixel, dtype=np.float64).reshape(1, 2))
    origin, direction = origin[0], direction[0]
    rel = centers - origin
    along = rel @ direction  # ray parameter of the closest approach
    miss = np.linalg.norm(rel - along[:, None] * direction, axis=1)
    _, depth = camera.project(centers)
    grown = radius + tolerance_px * np.maximum(depth, 0.0) / camera.focal
    hit = (along > 0) & (depth > 0) & (miss <= grown)
    if not hit.any():
        return None
    candidates = np.flatnonzero(hit)
    # Front-most entry point along the ray; a point exactly under the cursor wins ties.
    entry = along[candidates] - np.sqrt(np.maximum(grown[candidates] ** 2 - miss[candidates] ** 2, 0.0))
    return int(candidates[np.lexsort((miss[candidates], entry))[0]])


def drag_target(camera: sdeform.Camera, anchor, pixel) -> np.ndarray:
    """(3,) point under ``pixel`` on the plane through ``anchor`` facing the camera."""
    anchor = np.asarray(anchor, dtype=np.float64).reshape(3)
    origin, direction = camera.rays(np.asarray(pixel, dtype=np.float64).reshape(1, 2))
    _, _, forward = camera.basis
    denom = float(direction[0] @ forward)
    if abs(denom) < 1e-12:  # cannot happen for a pixel in a perspective view
        return anchor.copy()
    s = float((anchor - origin[0]) @ forward) / denom
    return origin[0] + s * direction[0]


def clean_stroke(pixels) -> np.ndarray:
    """(s, 2) stroke pixels without consecutive repeats (a still mouse sends some)."""
    p = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return p
    keep = np.concatenate([[True], np.any(np.diff(p, axis=0) != 0, axis=1)])
    return p[keep]
