"""A sample third-party sdeform plugin: a handle source, a blend scheme, a constraint and a command.

Registered through the entry point ``sample = "sdeform_sample_plugin"`` in the
group ``sdeform`` (see this folder's pyproject.toml). It only uses sdeform's
public API: ``sdeform.hookimpl``, ``sdeform.HandleSpec``, ``sdeform.Command``
(whose ``apply`` / ``revert`` map a ``sdeform.DocumentState`` to the next),
``sdeform.Parameter`` for its blend's settings, the region labels and
``sdeform.serial`` for arrays in sessions.
"""

from __future__ import annotations

import numpy as np

import sdeform
from sdeform import (END, ROI, START, Command, ConstraintViolation, HandleError, HandleSpec, Parameter, SessionError,
                     check_parameters)
from sdeform.serial import decode_array, encode_array

VERSION = "1.2"
_AXES = {"x": 0, "y": 1, "z": 2}


class AxisSource:
    """``doc.add_handle("sample-axis", axis="x", start=0.2, end=0.6, n_points=4)``.

    A skeleton curve along a world axis: the ROI is the slab of vertices whose
    coordinate lies between the ``start`` and ``end`` fractions of the mesh's
    extent on that axis; control points are the centroids of ``n_points``
    equal sub-slabs; vertices below are START, above are END.
    """

    name = "sample-axis"
    version = VERSION

    def create(self, mesh, axis: str = "x", start: float = 0.25, end: float = 0.75, n_points: int = 4):
        if axis not in _AXES:
            raise HandleError(f"sample-axis: axis must be 'x', 'y' or 'z', got {axis!r}")
        if not 0.0 <= start < end <= 1.0:
            raise HandleError(f"sample-axis: need 0 <= start < end <= 1, got start={start}, end={end}")
        if int(n_points) < 2:
            raise HandleError(f"sample-axis: n_points must be at least 2, got {n_points}")
        coord = mesh.vertices[:, _AXES[axis]]
        low, high = coord.min(), coord.max()
        a, b = low + start * (high - low), low + end * (high - low)
        region = np.where(coord < a, START, np.where(coord > b, END, ROI)).astype(np.int8)
        edges = np.linspace(a, b, int(n_points) + 1)
        inside = region == ROI
        slab = np.clip(np.searchsorted(edges, coord[inside], side="right") - 1, 0, int(n_points) - 1)
        counts = np.bincount(slab, minlength=int(n_points))
        if (counts == 0).any():
            raise HandleError(f"sample-axis: some of the {n_points} slabs between {a:g} and {b:g} hold no vertex")
        sums = np.stack([np.bincount(slab, weights=mesh.vertices[inside, i], minlength=int(n_points))
                         for i in range(3)], axis=1)
        points = sums / counts[:, None]
        return [HandleSpec(points, region, kind="skeleton")]


class LinearBlend:
    """``doc.set_blend(curve, "sample-linear", radius=0.3)``: weight 1 - d / (radius R), zero beyond.

    ``d`` is the rest distance to the linked control point, ``R`` the mesh's
    bounding radius; weights are zero outside ``context.allowed``.
    """

    name = "sample-linear"
    version = VERSION
    parameters = (Parameter("radius", float, 0.25, minimum=0.0, above_minimum=True,
                            help="reach of the blend, in bounding radii"),)

    def validate(self, **params) -> dict:
        return check_parameters(f"blend scheme {self.name!r}", self.parameters, params)

    def precompute(self, context, radius: float = 0.25) -> np.ndarray:
        reach = radius * context.mesh.radius
        d = np.linalg.norm(context.mesh.vertices - context.joint, axis=1)
        return np.where(context.allowed, np.clip(1.0 - d / reach, 0.0, 1.0), 0.0)


class Leash:
    """``doc.set_constraint(curve, "sample-leash", reach=0.5)``: refuse an edit that pulls the curve too far.

    An edit is refused (``ConstraintViolation``, the document stays as it was)
    when any frame of the curve would move further from its rest place than
    ``reach`` times the curve's rest length. The frames are left as they are.
    """

    name = "sample-leash"
    version = VERSION
    parameters = (Parameter("reach", float, 1.0, minimum=0.0, above_minimum=True,
                            help="how far frames may move, in rest curve lengths"),)

    def validate(self, **params) -> dict:
        return check_parameters(f"constraint {self.name!r}", self.parameters, params)

    def adjust_frames(self, frames, rest_frames, radii, reach: float = 1.0):
        rest = np.asarray(rest_frames.positions)
        length = np.linalg.norm(np.diff(rest, axis=0), axis=1).sum()
        moved = np.linalg.norm(np.asarray(frames.positions) - rest, axis=1).max()
        if moved > reach * length:
            raise ConstraintViolation(f"sample-leash: the curve would move {moved:.3g}, more than {reach:g} times "
                                      f"its rest length ({length:.3g})")
        return frames


class OffsetCurve(Command):
    """Translate every control point of a curve by ``offset`` (undo restores the exact old points)."""

    name = "sample-offset"
    version = VERSION

    def __init__(self, curve_id: int, old_points, new_points):
        self.curve_id = int(curve_id)
        self.old_points = np.array(old_points, dtype=np.float64)
        self.new_points = np.array(new_points, dtype=np.float64)
        self.label = f"Offset curve {self.curve_id}"

    def apply(self, state):
        return state.with_curve_fields(self.curve_id, control_points=self.new_points)

    def revert(self, state):
        return state.with_curve_fields(self.curve_id, control_points=self.old_points)

    def is_noop(self) -> bool:
        return np.array_equal(self.old_points, self.new_points)

    def to_dict(self) -> dict:
        return {"curve": self.curve_id, "old": encode_array(self.old_points), "new": encode_array(self.new_points)}

    @classmethod
    def from_dict(cls, data: dict, n_vertices: int = 0) -> "OffsetCurve":
        if not isinstance(data, dict) or set(data) != {"curve", "old", "new"} or type(data["curve"]) is not int:
            raise SessionError("sample-offset: needs curve (int), old and new")
        old = decode_array(data["old"], "sample-offset old points", dtype="<f8", ndim=2)
        new = decode_array(data["new"], "sample-offset new points", dtype="<f8", ndim=2)
        if old.shape != new.shape or old.shape[1:] != (3,) or not (np.isfinite(old).all() and np.isfinite(new).all()):
            raise SessionError("sample-offset: old and new points must be finite (k, 3) arrays of one shape")
        return cls(data["curve"], old, new)


def offset_curve(doc, curve_id: int, offset) -> bool:
    """Push a sample-offset command on ``doc``: move the whole curve by ``offset`` (3,)."""
    curve = doc.curves[curve_id]
    offset = np.asarray(offset, dtype=np.float64).reshape(3)
    return doc.push(OffsetCurve(curve_id, curve.control_points, curve.control_points + offset))


@sdeform.hookimpl
def sdeform_handle_sources():
    return [AxisSource()]


@sdeform.hookimpl
def sdeform_blend_schemes():
    return [LinearBlend()]


@sdeform.hookimpl
def sdeform_constraints():
    return [Leash()]


@sdeform.hookimpl
def sdeform_commands():
    return [OffsetCurve]
