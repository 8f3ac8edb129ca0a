"""A pinhole camera: projection of points to pixels and rays through pixels."""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

from .errors import SdeformError


class CameraError(SdeformError):
    """A camera was given an impossible eye, target, up vector or size."""


@dataclass(frozen=True)
class Camera:
    """A perspective camera looking from ``eye`` at ``target``.

    Pixels have their origin at the top-left corner, x to the right and y
    down, as in screen and image coordinates. ``fov_y`` is the vertical
    field of view in degrees.
    """

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov_y: float = 45.0
    width: int = 800
    height: int = 600

    def __post_init__(self):
        for name in ("eye", "target", "up"):
            try:
                value = np.asarray(getattr(self, name), dtype=np.float64)
            except (TypeError, ValueError, OverflowError):
                value = np.full(1, np.nan)
            if value.shape != (3,) or not np.isfinite(value).all():
                raise CameraError(f"camera {name} must be 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(x) for x in value))
        if isinstance(self.fov_y, (bool, np.bool_)) or not isinstance(self.fov_y, Real) \
                or not 0.0 < float(self.fov_y) < 180.0:
            raise CameraError(f"camera fov_y must be in (0, 180) degrees, got {self.fov_y!r}")
        for name in ("width", "height"):  # integers: no "x", 2.5 or True
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, Integral) or not 1 <= value <= 1 << 16:
                raise CameraError(f"camera {name} must be an integer in [1, 65536], got {value!r}")
        if int(self.width) < 1 or int(self.height) < 1:
            raise CameraError(f"camera size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "fov_y", float(self.fov_y))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        forward = np.subtract(self.target, self.eye)
        if np.linalg.norm(forward) == 0:
            raise CameraError("camera eye and target coincide")
        if np.linalg.norm(np.cross(forward, self.up)) <= 1e-12 * np.linalg.norm(forward) * np.linalg.norm(self.up):
            raise CameraError(f"camera up {self.up} is parallel to the view direction")

    @classmethod
    def look_at(cls, eye, target, up=(0, 1, 0), fov_y: float = 45.0, width: int = 800, height: int = 600) -> "Camera":
        """A camera at ``eye`` looking at ``target`` with ``up`` roughly up on screen."""
        return cls(tuple(eye), tuple(target), tuple(up), fov_y, width, height)

    @property
    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit (right, up, forward) vectors of the view, right-handed on screen."""
        forward = np.subtract(self.target, self.eye)
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        return right, up, forward

    @property
    def focal(self) -> float:
        """Focal length in pixels."""
        return 0.5 * self.height / np.tan(np.radians(self.fov_y) / 2)

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) and depths (n,) along the view direction of 3D points.

        Points behind the eye get a negative depth and meaningless pixels.
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3) - np.asarray(self.eye)
        right, up, forward = self.basis
        depth = p @ forward
        with np.errstate(divide="ignore", invalid="ignore"):
            x = self.focal * (p @ right) / depth + 0.5 * self.width
            y = -self.focal * (p @ up) / depth + 0.5 * self.height
        return np.stack([x, y], axis=1), depth

    def rays(self, pixels) -> tuple[np.ndarray, np.ndarray]:
        """Origins (n, 3) and unit directions (n, 3) of the rays through pixels."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        right, up, forward = self.basis
        dx = (px[:, 0] - 0.5 * self.width) / self.focal
        dy = -(px[:, 1] - 0.5 * self.height) / self.focal
        d = forward + dx[:, None] * right + dy[:, None] * up
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        origins = np.broadcast_to(np.asarray(self.eye), d.shape).copy()
        return origins, d

    def unproject(self, pixels, depth) -> np.ndarray:
        """3D points (n, 3) at the given view depths under the pixels."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        depth = np.broadcast_to(np.asarray(depth, dtype=np.float64), (len(px),))
        right, up, forward = self.basis
        dx = (px[:, 0] - 0.5 * self.width) / self.focal
        dy = -(px[:, 1] - 0.5 * self.height) / self.focal
        d = forward + dx[:, None] * right + dy[:, None] * up
        return np.asarray(self.eye) + depth[:, None] * d

    def to_dict(self) -> dict:
        return {
            "eye": list(self.eye), "target": list(self.target), "up": list(self.up),
            "fov_y": self.fov_y, "width": self.width, "height": self.height,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Camera":
        return cls(tuple(data["eye"]), tuple(data["target"]), tuple(data["up"]),
                   float(data["fov_y"]), int(data["width"]), int(data["height"]))
