"""What a picture can show: meshes, lines and point markers, and the triangles each is drawn as.

An item is a :class:`MeshItem`, :class:`LineItem` or :class:`MarkerItem`, or
a dict with the same fields (a dict with ``faces`` is a mesh, one with
``segments`` lines, one with ``points`` markers). Lines are drawn as tubes
and markers as balls, so that the rasterizer sees only triangles; their
default sizes are shares of the scene's radius, so a picture of a horse and
one of a block look alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from sdeform.errors import SdeformError

#: Mesh colour: a light clay grey-blue.
MESH_COLOR = (0.72, 0.74, 0.80)
#: Curve colour (orange) and control point colour (red).
CURVE_COLOR = (1.0, 0.45, 0.05)
POINT_COLOR = (0.85, 0.08, 0.12)

#: Default tube radius of a line and ball radius of a marker, as shares of the scene's radius.
LINE_RADIUS = 0.01
MARKER_RADIUS = 0.025


class RenderError(SdeformError):
    """A picture was asked of unusable geometry, colours or options."""


@dataclass
class MeshItem:
    """A triangle mesh to draw, lit, with smooth vertex normals.

    vertices : (n, 3) float; faces : (m, 3) int; colors : optional (n, 3)
    floats in [0, 1], one per vertex (otherwise ``color`` for all).
    """

    vertices: Any
    faces: Any
    colors: Any = None
    color: Sequence[float] = MESH_COLOR


@dataclass
class LineItem:
    """Line segments (s, 2, 3), drawn as tubes of ``radius`` (default: 1% of the scene radius).

    With ``xray`` the parts hidden behind meshes are still drawn, faded, so a
    curve inside a mesh stays visible.
    """

    segments: Any
    color: Sequence[float] = CURVE_COLOR
    radius: float | None = None
    xray: bool = True


@dataclass
class MarkerItem:
    """Points (p, 3) drawn as balls of ``radius`` (default: 2.5% of the scene radius).

    With ``xray`` the balls hidden behind meshes are still drawn, faded.
    """

    points: Any
    color: Sequence[float] = POINT_COLOR
    radius: float | None = None
    xray: bool = True


Item = MeshItem | LineItem | MarkerItem


def as_item(obj) -> Item:
    """An item from a dataclass item or a dict with keys faces / segments / points."""
    if isinstance(obj, (MeshItem, LineItem, MarkerItem)):
        return obj
    if isinstance(obj, dict):
        if "faces" in obj:
            kind = MeshItem
        elif "segments" in obj:
            kind = LineItem
        elif "points" in obj:
            kind = MarkerItem
        else:
            raise RenderError(f"render item needs 'faces', 'segments' or 'points', got keys {sorted(obj)}")
        try:
            return kind(**obj)
        except TypeError as exc:
            raise RenderError(f"render item {sorted(obj)}: {exc}") from None
    raise RenderError(f"cannot render a {type(obj).__name__}; use MeshItem, LineItem, MarkerItem or a dict")


def polyline_segments(points) -> np.ndarray:
    """(s, 2, 3) segments joining consecutive points of a (k, 3) polyline."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return np.stack([p[:-1], p[1:]], axis=1)


def rgb(value, what: str) -> np.ndarray:
    """(3,) float64 colour in [0, 1] from 3 numbers; a RenderError naming ``what`` otherwise."""
    c = np.asarray(value, dtype=np.float64).reshape(-1)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise RenderError(f"{what} must be 3 floats in [0, 1], got {value!r}")
    return np.clip(c, 0.0, 1.0)


def coordinates(value, what: str, last: tuple) -> np.ndarray:
    """A finite float64 array of shape (n, *last); a RenderError naming ``what`` otherwise."""
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != len(last) + 1 or a.shape[1:] != last:
        raise RenderError(f"{what} must have shape (n, {', '.join(map(str, last))}), got {a.shape}")
    if not np.isfinite(a).all():
        raise RenderError(f"{what} contain non-finite coordinates")
    return a


def scene_radius(items: Sequence[Item]) -> float:
    """Radius about the bounding-box centre of everything the items hold (1 for an empty scene)."""
    pts = [np.asarray(it.vertices, np.float64).reshape(-1, 3) for it in items if isinstance(it, MeshItem)]
    pts += [np.asarray(it.segments, np.float64).reshape(-1, 3) for it in items if isinstance(it, LineItem)]
    pts += [np.asarray(it.points, np.float64).reshape(-1, 3) for it in items if isinstance(it, MarkerItem)]
    pts = [p for p in pts if len(p)]
    if not pts:
        return 1.0
    allp = np.concatenate(pts)
    center = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
    return float(np.sqrt(((allp - center) ** 2).sum(axis=1).max())) or 1.0


def item_radius(item: LineItem | MarkerItem, radius_of_scene: float) -> float:
    """The tube or ball radius of a line or marker item: its own, or its default share of the scene's."""
    if item.radius is not None:
        return float(item.radius)
    return (LINE_RADIUS if isinstance(item, LineItem) else MARKER_RADIUS) * radius_of_scene


def tube_mesh(segments, radius: float, sides: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of open tubes of ``radius`` around (s, 2, 3) segments."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    axis = seg[:, 1] - seg[:, 0]
    length = np.linalg.norm(axis, axis=1)
    seg, axis, length = seg[length > 0], axis[length > 0], length[length > 0]
    if len(seg) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    axis = axis / length[:, None]
    # Any vector not parallel to the axis gives the tube's cross-section basis.
    helper = np.where(np.abs(axis[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    a = np.cross(axis, helper)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(axis, a)
    theta = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = np.cos(theta)[None, :, None] * a[:, None] + np.sin(theta)[None, :, None] * b[:, None]  # (s, sides, 3)
    verts = seg[:, :, None, :] + radius * ring[:, None, :, :]  # (s, 2, sides, 3)
    i = np.arange(sides)
    j = (i + 1) % sides
    quad = np.concatenate([np.stack([i, j, sides + j], 1), np.stack([i, sides + j, sides + i], 1)])
    faces = quad[None] + (2 * sides * np.arange(len(seg)))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3)


def unit_sphere(rings: int = 8, sectors: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a latitude-longitude unit sphere: ``rings`` bands pole to pole, ``sectors`` around."""
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]  # the inner latitudes; the poles are added once each
    phi = np.linspace(0.0, 2 * np.pi, sectors, endpoint=False)
    band = np.stack([np.sin(theta)[:, None] * np.cos(phi), np.sin(theta)[:, None] * np.sin(phi),
                     np.broadcast_to(np.cos(theta)[:, None], (rings - 1, sectors))], axis=2).reshape(-1, 3)
    north, south = 0, 1 + band.shape[0]
    vertices = np.concatenate([[(0.0, 0.0, 1.0)], band, [(0.0, 0.0, -1.0)]])
    j = np.arange(sectors)
    k = (j + 1) % sectors
    row = 1 + sectors * np.arange(rings - 1)[:, None]  # first vertex of each inner latitude
    caps = [np.stack([np.full(sectors, north), 1 + j, 1 + k], 1),
            np.stack([np.full(sectors, south), row[-1] + k, row[-1] + j], 1)]
    upper, lower = row[:-1], row[1:]  # consecutive latitudes, quads between them
    quads = [np.stack([upper + j, lower + j, lower + k], 2).reshape(-1, 3),
             np.stack([upper + j, lower + k, upper + k], 2).reshape(-1, 3)]
    return vertices, np.concatenate(caps + quads).astype(np.int64)


def marker_mesh(points, radius: float, rings: int = 8, sectors: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of balls of ``radius`` centred at (p, 3) points."""
    unit_v, unit_f = unit_sphere(rings, sectors)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    verts = p[:, None, :] + radius * unit_v[None]
    faces = unit_f[None] + (len(unit_v) * np.arange(len(p)))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3)


def line_mesh(segments, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a line item: tubes, and small balls at the joints to close the gaps between them."""
    v, f = tube_mesh(segments, radius)
    if len(v) == 0:
        return v, f
    # The joints are a few pixels across: a coarse ball is round enough and keeps the face count low.
    joints = np.unique(np.asarray(segments, dtype=np.float64).reshape(-1, 3), axis=0)
    jv, jf = marker_mesh(joints, radius, rings=4, sectors=8)
    return np.concatenate([v, jv]), np.concatenate([f, jf + len(v)])
