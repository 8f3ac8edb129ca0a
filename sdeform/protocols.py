"""What plugin components look like: handle sources, blend schemes, constraints."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import Any, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from .errors import CommandError, HandleError

#: Region labels of a handle: which side of the curve's ROI a vertex is on,
#: or FIXED for vertices the curve never moves (e.g. beyond a ring limit).
START, ROI, END, FIXED = 0, 1, 2, 3


@dataclass
class HandleSpec:
    """What a handle source produces: one curve and the part of the mesh it binds.

    Attributes
    ----------
    control_points : (k, 3) float64
        Rest control points, k >= 2.
    region : (n,) int8
        For every mesh vertex: ``ROI`` (1) if bound to the curve, else
        ``START`` (0) or ``END`` (2), the cutting plane whose side it is on.
    kind : str
        ``"surface"`` or ``"skeleton"``.
    params : dict
        Settings to carry on the curve (e.g. ``blend``), msgpack-serialisable.
    influence : (n,) float64 in [0, 1], optional
        Per-vertex factor on the curve's displacement (1 = full, the
        default); e.g. a ring-geodesic falloff around a line.
    """

    control_points: np.ndarray
    region: np.ndarray
    kind: str = "surface"
    params: dict = field(default_factory=dict)
    influence: np.ndarray | None = None

    def validate(self, n_vertices: int, source: str) -> "HandleSpec":
        cp = np.asarray(self.control_points, dtype=np.float64)
        if cp.ndim != 2 or cp.shape[1] != 3 or cp.shape[0] < 2:
            raise HandleError(f"handle source {source!r} produced control points of shape {cp.shape}; need (k>=2, 3)")
        if not np.isfinite(cp).all():
            raise HandleError(f"handle source {source!r} produced non-finite control points")
        region = np.asarray(self.region)
        if region.shape != (n_vertices,):
            raise HandleError(f"handle source {source!r} produced a region of shape {region.shape}, mesh has {n_vertices} vertices")
        if region.dtype.kind in "iub":  # the labels are the integers START..FIXED: a range check (isin: 0.6 ms)
            labelled = region.size == 0 or (region.min() >= START and region.max() <= FIXED)
        else:
            labelled = np.isin(region, (START, ROI, END, FIXED)).all()
        if not labelled:
            raise HandleError(f"handle source {source!r} produced region labels other than 0, 1, 2, 3")
        if not (region == ROI).any():
            raise HandleError(f"handle source {source!r} produced an empty region of interest")
        if self.kind not in ("surface", "skeleton"):
            raise HandleError(f"handle source {source!r} produced unknown curve kind {self.kind!r}")
        influence = None
        if self.influence is not None:
            influence = np.asarray(self.influence, dtype=np.float64)
            if influence.shape != (n_vertices,) or not np.isfinite(influence).all():
                raise HandleError(f"handle source {source!r} produced a bad influence array")
            if influence.size and not (influence.min() >= 0.0 and influence.max() <= 1.0):
                raise HandleError(f"handle source {source!r} produced influence outside [0, 1] "
                                  f"({influence.min():g}..{influence.max():g})")
        return HandleSpec(cp, region.astype(np.int8), self.kind, dict(self.params), influence)


@runtime_checkable
class HandleSource(Protocol):
    """Turns a request into handle specs. Found by ``name``."""

    name: str
    version: str

    def create(self, mesh, **params: Any) -> list[HandleSpec]:
        """Return the handles for this request; raise HandleError if there are none."""


@dataclass(frozen=True)
class BlendContext:
    """What a blend scheme sees when a curve end is linked (all at rest).

    Attributes
    ----------
    mesh : the rest Mesh.
    curve : the Curve whose end is linked.
    end : ``"start"`` or ``"end"``.
    joint : (3,) rest position of the linked end control point.
    linked_points : (m, 3) rest positions of the control points it is linked to.
    allowed : (n,) bool, vertices that may take a weight: that end's side, less
        the vertices of curves not linked there and of the curve's children.
    seeds : (n,) bool, the vertices of that side touching the curve's ROI.
    blocked : (n,) bool, vertices of other curves' ROIs not linked at this end. The weights are
        kept while ``allowed``, ``seeds`` and ``blocked`` next to ``allowed`` stay the same
        (docs/skeletons.md, Decisions and limits): a scheme reads ``blocked`` there only.
    """

    mesh: Any
    curve: Any
    end: str
    joint: np.ndarray
    linked_points: np.ndarray
    allowed: np.ndarray
    seeds: np.ndarray
    blocked: np.ndarray


@runtime_checkable
class BlendScheme(Protocol):
    """Weights with which a linked curve end's rigid motion spreads over its side.

    ``precompute`` runs when a link is made or the scheme changes (not per
    frame); the deformer keeps its result and only multiplies by it.
    """

    name: str
    version: str
    #: The settings ``validate`` takes, with defaults and ranges (see :class:`Parameter`).
    parameters: Sequence["Parameter"]

    def validate(self, **params: Any) -> dict:
        """Return the checked parameters (defaults filled in); raise CommandError."""

    def precompute(self, context: BlendContext, **params: Any) -> np.ndarray:
        """Return (n,) float64 weights in [0, 1], zero where not ``context.allowed``."""


@dataclass(frozen=True)
class PosedCurve:
    """What a constraint's ``adjust_positions`` sees of one posed curve (per frame).

    Attributes
    ----------
    curve : the Curve.
    binding : its ``sdeform.binding.Binding`` (vertices sorted by group: start side, slabs, end side).
    bound_positions : (n, 3) float64 the positions the curve is bound to (the rest mesh's, or a pose's).
    rest_frames, frames : its rest and current FrameField (K frames), in the curve's own space.
    world : (L (3, 3), t (3,)) taking the curve's own space to the world (identity without a parent).
    radii : (K,) its circles of influence (thesis 5.5).
    joint_frames : (k,) int the frame nearest each control point.
    """

    curve: Any
    binding: Any
    bound_positions: np.ndarray
    rest_frames: Any
    frames: Any
    world: tuple
    radii: np.ndarray
    joint_frames: np.ndarray


@runtime_checkable
class Constraint(Protocol):
    """Reshapes a curve, adjusts its frames, or vetoes an edit with a reason."""

    name: str
    version: str
    #: The settings ``validate`` takes, with defaults and ranges (see :class:`Parameter`).
    parameters: Sequence["Parameter"]

    def validate(self, **params: Any) -> dict:
        """Return the checked parameters (defaults filled in); raise CommandError."""

    def tangents(self, control_points: np.ndarray, tangents: np.ndarray, **params: Any) -> np.ndarray:
        """Return the Hermite tangents (k, 3) the curve should use."""

    def adjust_frames(self, frames, rest_frames, radii: np.ndarray, **params: Any):
        """Return the frames to deform with; raise ConstraintViolation to refuse."""

    # Optional: ``adjust_positions(positions, posed: PosedCurve, **params) -> positions``, called per
    # frame on the (n, 3) read-only deformed positions of the whole figure once every curve's term is
    # summed, for a curve that is not at rest; return them unchanged or a new array.


@dataclass(frozen=True)
class Parameter:
    """One setting of a component, declared so that apps list and edit it without copying it.

    ``kind`` is ``float``, ``int``, ``bool`` or ``str``. Numbers lie in
    [``minimum``, ``maximum``] (either bound may be None); with
    ``above_minimum`` the minimum itself is excluded. ``choices`` lists the
    allowed values of a ``str`` setting. A ``default`` of None means the
    component derives the value from others (``help`` says how).
    """

    name: str
    kind: type
    default: Any
    help: str = ""
    minimum: float | None = None
    maximum: float | None = None
    above_minimum: bool = False
    choices: tuple = ()

    def describe(self) -> str:
        """The allowed values in words: "a number in (0, 1]", "'rotate' or 'block'", ..."""
        if self.choices:
            return " or ".join(repr(c) for c in self.choices)
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "text"
        what = "an integer" if self.kind is int else "a number"
        low, high = self.minimum, self.maximum
        if low is not None and (low == 0 and self.above_minimum or self.kind is int and low == 1 and not self.above_minimum):
            what, low = f"a positive {what.split()[1]}", None
        if low is not None:
            what += f" {'above' if self.above_minimum else 'at least'} {low:g}"
        if high is not None:
            what += f"{' and' if low is not None else ''} no larger than {high:g}"
        return what

    def check(self, value: Any, owner: str) -> Any:
        """``value`` converted to ``kind``; CommandError naming ``owner`` and the setting if it is not allowed."""
        refuse = CommandError(f"{owner}: {self.name} must be {self.describe()}, got {value!r}")
        if self.kind is bool:
            if not isinstance(value, (bool, np.bool_)):
                raise refuse
            return bool(value)
        if self.kind is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise refuse
            return value
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
            raise refuse
        if self.kind is int:
            if not isinstance(value, Integral):
                raise refuse
            number = int(value)
        else:
            number = float(value)
            if not math.isfinite(number):
                raise refuse
        low, high = self.minimum, self.maximum
        if low is not None and (number < low or (self.above_minimum and number == low)):
            raise refuse
        if high is not None and number > high:
            raise refuse
        return number


def check_parameters(owner: str, schema: Sequence[Parameter], params: Mapping[str, Any]) -> dict:
    """The settings ``params`` checked against ``schema``, defaults filled in; CommandError naming ``owner``.

    A value of None keeps a setting whose default is None (derived by the component).
    """
    known = {p.name: p for p in schema}
    extra = sorted(set(params) - set(known))
    if extra:
        takes = ", ".join(known) or "no parameters"
        raise CommandError(f"{owner}: unknown parameters {extra}; it takes {takes}")
    out = {}
    for name, parameter in known.items():
        value = params.get(name, parameter.default)
        out[name] = None if value is None and parameter.default is None else parameter.check(value, owner)
    return out
