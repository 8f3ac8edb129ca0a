"""Curves as data: control points, twist, scale, region and settings of one handle."""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from .errors import CurveError
from .protocols import END, ROI, START

#: The frame axes a curve's ``scale`` columns scale, in column order: the cross-section's v and w,
#: then u, along the curve (docs/math.md, Scale).
SCALE_AXES = ("v", "w", "u")
#: The ``axis`` names of ``Document.set_scale`` -> the scale columns they set.
SCALE_COLUMNS = {"both": [0, 1], "v": [0], "w": [1], "u": [2], "all": [0, 1, 2]}


def _frozen(a, dtype) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.flags.writeable = False
    return arr


def _sparse(value, n_vertices: int, what: str) -> tuple:
    """``(indices, values)`` as frozen (a,) int64 and (a, 3) float64 arrays, checked."""
    try:
        indices, values = value
    except (TypeError, ValueError):
        raise CurveError(f"{what} must be (indices, (a, 3) values)") from None
    if isinstance(indices, np.ndarray) and not indices.flags.writeable and indices.dtype == np.int64 \
            and isinstance(values, np.ndarray) and not values.flags.writeable and values.dtype == np.float64 \
            and values.shape == (indices.shape[0], 3):
        return value if isinstance(value, tuple) else (indices, values)
    indices, values = _frozen(indices, np.int64).reshape(-1), _frozen(values, np.float64)
    if values.shape != (indices.shape[0], 3):
        raise CurveError(f"{what}: {indices.shape[0]} indices for values of shape {values.shape}")
    if indices.size and (indices.min() < 0 or indices.max() >= n_vertices):
        raise CurveError(f"{what}: indices outside [0, {n_vertices})")
    if not np.isfinite(values).all():
        raise CurveError(f"{what}: values are not finite")
    return indices, values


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
    scale : (k, 3) float64 factors of the v, w and u axes at each control point: columns
        :data:`SCALE_AXES` (v and w scale the cross-section, u along the curve; docs/math.md, Scale).
    scale_spread : (k,) float64.
    roll : float, a uniform twist offset (set by ``transform_curve``).
    region : (n,) int8, START / ROI / END label of every mesh vertex.
    n_frames : K, frames along the curve.
    blend : (scheme name, params) used at linked ends.
    constraints : tuple of (name, params) pairs, sorted by name.
    source : name of the handle source that made it.
    influence : (n,) float64 factor on the displacement of each vertex, or None (all 1).
    posed_at : None for a curve bound to the rest mesh; for one made on a posed figure,
        ``(indices (a,) int64, positions (a, 3) float64)``: where the vertices that were not at
        rest were when it was made. Its rest control points, region and binding are in that pose.
    held : None, or ``(indices (b,) int64, offsets (b, 3) float64)``: the displacement, in the
        curve's own space, that keeps the vertices it took over where they were when it was made
        (docs/skeletons.md, A new curve on a posed figure).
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
    posed_at: tuple | None = None
    held: tuple | None = None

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
        for name in ("posed_at", "held"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _sparse(value, self.region.shape[0], f"curve {self.id} {name}"))
        if self.control_points.shape != (k, 3) or self.scale.shape != (k, len(SCALE_AXES)) or self.twist.shape != (k,):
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
            twist=np.zeros(k), twist_spread=np.ones(k), scale=np.ones((k, len(SCALE_AXES))),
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

    @functools.cached_property
    def scales_along(self) -> bool:
        """True if any control point scales the curve along itself (its own value: a curve is
        immutable, and every drag event asks each curve of a figure)."""
        return bool((self.scale[:, 2] != 1).any())

    @property
    def is_edited(self) -> bool:
        """True if anything moves the mesh: points, twist, scale or roll."""
        return not (
            np.array_equal(self.control_points, self.rest_control_points)
            and not self.twist.any() and np.all(self.scale == 1.0) and self.roll == 0.0
        )


# -- links between control points of different curves -------------------------

#: One end of a link: (curve id, control point index).
Joint = tuple


def normalise_link(a: Joint, b: Joint) -> tuple[Joint, Joint]:
    """A link as an ordered pair of (curve id, index) tuples, smaller first."""
    a = (int(a[0]), int(a[1]))
    b = (int(b[0]), int(b[1]))
    return (a, b) if a <= b else (b, a)


@dataclass(frozen=True)
class Attachment:
    """A child curve's end fastened to a control point of its parent curve.

    When the parent moves, the child's vertices (and its descendants') are
    carried by the parent's frame at that control point; the child's own
    edits add on top (docs/skeletons.md).
    """

    child: int
    child_end: str  # "start" or "end", or "middle" for a link between two middle points
    parent: int
    parent_index: int


def end_of(curve: Curve, index: int) -> str | None:
    """"start" or "end" if ``index`` is the curve's first or last control point."""
    if index == 0:
        return "start"
    if index == curve.n_points - 1:
        return "end"
    return None


def attachments(curves: dict, links) -> list[Attachment]:
    """The parent/child relations the links define.

    A link from an end control point of one curve to a control point of
    another makes the first the child. When both are ends, or both are
    middle points, the curve created later (larger id) is the child; one
    hanging by a middle point is carried there, with no end to blend. A
    curve has at most one parent per end (and one by its middle); cycles are
    cut at the link that would close them (links are taken in sorted order).
    """
    result: list[Attachment] = []
    parent_of: dict[int, int] = {}
    taken: set[tuple[int, str]] = set()

    def ancestors(cid):
        seen = set()
        while cid in parent_of and cid not in seen:
            seen.add(cid)
            cid = parent_of[cid]
        return seen | {cid}

    for (ca, ia), (cb, ib) in sorted(links):
        if ca not in curves or cb not in curves:
            continue
        ea, eb = end_of(curves[ca], ia), end_of(curves[cb], ib)
        if ea and eb:
            child, cend, parent, pidx = (cb, eb, ca, ia) if cb > ca else (ca, ea, cb, ib)
        elif ea:
            child, cend, parent, pidx = ca, ea, cb, ib
        elif eb:
            child, cend, parent, pidx = cb, eb, ca, ia
        else:
            child, cend, parent, pidx = (cb, "middle", ca, ia) if cb > ca else (ca, "middle", cb, ib)
        if (child, cend) in taken or child in ancestors(parent):
            continue
        taken.add((child, cend))
        parent_of.setdefault(child, parent)
        result.append(Attachment(child, cend, parent, pidx))
    return result


def linked_ends(curves: dict, links) -> dict[tuple[int, str], list[Joint]]:
    """For each (curve, "start"/"end") end that is linked, the joints it is linked to."""
    out: dict[tuple[int, str], list[Joint]] = {}
    for a, b in sorted(links):
        for (c, i), other in ((a, b), (b, a)):
            if c in curves:
                end = end_of(curves[c], i)
                if end:
                    out.setdefault((c, end), []).append(other)
    return out
