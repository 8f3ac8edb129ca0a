"""Curves as data: control points, twist, scale, region and settings of one handle."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .errors import CurveError
from .protocols import END, ROI, START


def _frozen(a, dtype) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class Curve:
    """One handle: a curve, its edits, and the part of the mesh it binds.

    Immutable: every edit makes a new Curve (``curve.replace(...)``), so an
    undo step holds only the few small arrays it changed and the old and new
    curves can share everything else.

    Attributes
    ----------
    id : int, unique within its document, never reused.
    kind : ``"surface"`` or ``"skeleton"``.
    rest_control_points, control_points : (k, 3) float64.
    twist : (k,) float64 angles in radians at each control point.
    twist_spread : (k,) float64, how many control points each angle spreads over.
    scale : (k, 2) float64 factors of the v and w axes at each control point.
    scale_spread : (k,) float64.
    roll : float, a uniform twist offset (set by ``transform_curve``).
    region : (n,) int8, START / ROI / END label of every mesh vertex.
    n_frames : K, frames along the curve.
    blend : (scheme name, params) used at linked ends.
    constraints : tuple of (name, params) pairs, sorted by name.
    source : name of the handle source that made it.
    influence : (n,) float64 factor on the displacement of each vertex, or None (all 1).
    """

    id: int
    kind: str
    rest_control_points: np.ndarray
    control_points: np.ndarray
    twist: np.ndarray
    twist_spread: np.ndarray
    scale: np.ndarray
    scale_spread: np.ndarray
    region: np.ndarray
    roll: float = 0.0
    n_frames: int = 200
    blend: tuple = ("gaussian", ())
    constraints: tuple = ()
    source: str = ""
    influence: np.ndarray | None = None

    def __post_init__(self):
        k = np.asarray(self.rest_control_points).shape[0]
        for name, dtype in (("rest_control_points", np.float64), ("control_points", np.float64),
                            ("twist", np.float64), ("twist_spread", np.float64),
                            ("scale", np.float64), ("scale_spread", np.float64), ("region", np.int8)):
            value = getattr(self, name)
            if not (isinstance(value, np.ndarray) and not value.flags.writeable and value.dtype == dtype):
                object.__setattr__(self, name, _frozen(value, dtype))
        if self.influence is not None and not (isinstance(self.influence, np.ndarray) and not self.influence.flags.writeable):
            object.__setattr__(self, "influence", _frozen(self.influence, np.float64))
        if self.control_points.shape != (k, 3) or self.scale.shape != (k, 2) or self.twist.shape != (k,):
            raise CurveError(f"curve {self.id}: control point arrays disagree in length")
        object.__setattr__(self, "roll", float(self.roll))
        object.__setattr__(self, "n_frames", int(self.n_frames))

    @classmethod
    def new(cls, curve_id: int, control_points, region, kind: str = "surface", n_frames: int = 200,
            source: str = "", **settings) -> "Curve":
        """A fresh, unedited curve through ``control_points``."""
        cp = np.asarray(control_points, dtype=np.float64)
        k = cp.shape[0]
        return cls(
            id=int(curve_id), kind=kind, rest_control_points=cp, control_points=cp,
            twist=np.zeros(k), twist_spread=np.ones(k), scale=np.ones((k, 2)),
            scale_spread=np.ones(k), region=region, n_frames=n_frames, source=source, **settings,
        )

    def replace(self, **changes) -> "Curve":
        return dataclasses.replace(self, **changes)

    @property
    def n_points(self) -> int:
        return self.control_points.shape[0]

    @property
    def roi(self) -> np.ndarray:
        """(a,) int64 indices of the vertices in this curve's region of interest."""
        return np.flatnonzero(self.region == ROI)

    @property
    def start_side(self) -> np.ndarray:
        """(b,) int64 vertices on the first cutting plane's side."""
        return np.flatnonzero(self.region == START)

    @property
    def end_side(self) -> np.ndarray:
        """(c,) int64 vertices on the last cutting plane's side."""
        return np.flatnonzero(self.region == END)

    def constraint_params(self, name: str) -> dict | None:
        for n, params in self.constraints:
            if n == name:
                return dict(params)
        return None

    @property
    def is_edited(self) -> bool:
        """True if anything moves the mesh: points, twist, scale or roll."""
        return not (
            np.array_equal(self.control_points, self.rest_control_points)
            and not self.twist.any() and np.all(self.scale == 1.0) and self.roll == 0.0
        )
