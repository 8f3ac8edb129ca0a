"""Cameras that frame what a picture shows, from named views."""

from __future__ import annotations

import numpy as np

import sdeform

from .items import RenderError, coordinates

#: view -> (direction from the target to the eye, up).
VIEWS = {
    "front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "side": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "top": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
    "iso": ((0.55, 0.45, 1.0), (0.0, 1.0, 0.0)),
}


def camera_for(vertices, view: str = "front", width: int = 800, height: int = 600, fov_y: float = 30.0,
               margin: float = 1.08, direction=None, up=None) -> sdeform.Camera:
    """A camera that frames the bounding sphere of ``vertices`` (n, 3) from a named view.

    ``view`` is ``"front"`` (looking down -z), ``"side"`` (down -x), ``"top"``
    (down -y) or ``"iso"`` (from the front, right and above). ``direction``
    (from the mesh towards the eye) and ``up``, if given, replace the named
    view's. The sphere, enlarged by ``margin``, fits both the vertical and
    horizontal field of view.
    """
    if view not in VIEWS:
        raise RenderError(f"unknown view {view!r}; choose one of {', '.join(VIEWS)}")
    v = coordinates(vertices, "camera_for vertices", (3,))
    if len(v) == 0:
        raise RenderError("camera_for needs at least one vertex")
    lo, hi = v.min(axis=0), v.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = float(np.sqrt(((v - center) ** 2).sum(axis=1).max())) or 1.0
    half_v = np.radians(fov_y) / 2
    half_h = np.arctan(np.tan(half_v) * width / height)
    distance = margin * radius / np.sin(min(half_v, half_h))
    direction = np.asarray(VIEWS[view][0] if direction is None else direction, dtype=np.float64)
    up = np.asarray(VIEWS[view][1] if up is None else up, dtype=np.float64)
    if direction.shape != (3,) or not np.linalg.norm(direction) > 0:
        raise RenderError(f"camera direction must be a non-zero 3-vector, got {direction.tolist()}")
    eye = center + distance * direction / np.linalg.norm(direction)
    return sdeform.Camera.look_at(eye, center, up, fov_y=fov_y, width=width, height=height)
