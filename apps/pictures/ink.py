"""Ink lines over the shaded mesh: contours and suggestive contours (offscreen PNG), and 2D strokes.

The mesh is drawn through :func:`.render.render_picture`; the lines are then
painted in 2D on top, like the ink lines of an NPR renderer, where the
picture's z-buffer shows nothing of the mesh in front of them. Drawing lines
in 2D keeps thousands of segments cheap and gives them a constant width in
pixels::

    from sdeform_apps.pictures.ink import render_lines
    render_lines(mesh, camera, extract_lines(mesh, camera), "lines.png")
"""

from __future__ import annotations

import numpy as np

from sdeform.lines import Lines, Polyline

from .items import MeshItem, rgb
from .png import save_png
from .render import render_picture

#: Ink colours: contours black, suggestive contours dark blue.
LINE_COLORS = {"contour": (0.02, 0.02, 0.02), "suggestive": (0.05, 0.22, 0.75)}

#: How far behind the mesh's z-buffer a line point still shows, as a share of the mesh's radius:
#: the lines lie on the faceted surface, which the pixel centres sample a little off them.
VISIBILITY_TOLERANCE = 0.005


def paint_segments(image: np.ndarray, pixels, color, width: float = 2.0) -> np.ndarray:
    """Paint 2D segments (s, 2, 2) into ``image`` (H, W, 3) uint8 in place, ``width`` pixels wide."""
    seg = np.asarray(pixels, dtype=np.float64).reshape(-1, 2, 2)
    seg = seg[np.isfinite(seg).all(axis=(1, 2))]
    if len(seg) == 0:
        return image
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    steps = np.maximum(np.ceil(length * 2).astype(np.int64), 1)  # a sample every half pixel
    owner = np.repeat(np.arange(len(seg)), steps + 1)
    local = np.arange(owner.size) - np.repeat(np.cumsum(steps + 1) - (steps + 1), steps + 1)
    t = local / np.repeat(steps, steps + 1)
    q = seg[owner, 0] + t[:, None] * (seg[owner, 1] - seg[owner, 0])
    r = int(np.ceil(width / 2))
    oy, ox = np.mgrid[-r:r + 1, -r:r + 1]
    disc = (ox ** 2 + oy ** 2) <= (width / 2) ** 2 + 1e-9
    cols = (np.floor(q[:, 0])[:, None] + ox[disc][None]).astype(np.int64).ravel()
    rows = (np.floor(q[:, 1])[:, None] + oy[disc][None]).astype(np.int64).ravel()
    ok = (rows >= 0) & (rows < image.shape[0]) & (cols >= 0) & (cols < image.shape[1])
    image[rows[ok], cols[ok]] = np.round(rgb(color, "ink color") * 255).astype(np.uint8)
    return image


def paint_polyline(image: np.ndarray, points, color, width: float = 2.0) -> np.ndarray:
    """Paint a 2D polyline (k, 2) of pixels into ``image`` (H, W, 3) uint8 in place, ``width`` pixels wide."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) == 1:
        p = np.concatenate([p, p])
    return paint_segments(image, np.stack([p[:-1], p[1:]], axis=1), color, width)


def _as_segments(lines) -> list[tuple[np.ndarray, str]]:
    """(segments (s, 2, 3), kind) groups from Lines or a list of polylines."""
    if isinstance(lines, Lines):
        return [(lines.segments[lines.kind == k], k) for k in np.unique(lines.kind)]
    out = []
    for line in lines:
        if isinstance(line, Polyline):
            out.append((np.stack([line.points[:-1], line.points[1:]], axis=1), line.kind))
        else:  # (points, kind) or plain points
            pts, kind = (line if isinstance(line, tuple) else (line, "contour"))
            pts = np.asarray(pts, dtype=np.float64)
            out.append((np.stack([pts[:-1], pts[1:]], axis=1), kind))
    return out


def render_lines(mesh, camera, lines, path=None, positions=None, colors=None, width: float = 2.0,
                 mesh_colors=None, extra_items=(), hidden: bool = False) -> np.ndarray:
    """The shaded mesh seen through ``camera`` with ``lines`` inked over it; (H, W, 3) uint8.

    Parameters
    ----------
    mesh : sdeform.Mesh (its faces; ``positions`` (n, 3) replaces its vertices, e.g. a posed document).
    lines : a :class:`sdeform.lines.Lines`, or a list of :class:`sdeform.lines.Polyline` (or (points, kind) pairs).
    colors : kind -> RGB in [0, 1], defaults :data:`LINE_COLORS`; or one RGB for all.
    width : line width in pixels.
    mesh_colors : optional (n, 3) per-vertex colours of the mesh.
    extra_items : more render items (e.g. control point markers) drawn with the mesh.
    hidden : draw hidden parts of the lines too.
    """
    shown = mesh if positions is None else mesh.with_vertices(positions)
    base = MeshItem(shown.vertices, shown.faces) if mesh_colors is None else \
        MeshItem(shown.vertices, shown.faces, colors=mesh_colors)
    picture = render_picture([base, *extra_items], camera)
    image = picture.image
    for segments, kind in _as_segments(lines):
        if len(segments) == 0:
            continue
        if not hidden:
            seen = picture.visible(segments.mean(axis=1), VISIBILITY_TOLERANCE * shown.radius)
            segments = segments[seen]
        if colors is None:
            color = LINE_COLORS.get(str(kind), (0.0, 0.0, 0.0))
        elif isinstance(colors, dict):
            color = colors.get(str(kind), (0.0, 0.0, 0.0))
        else:
            color = colors
        pixels, _ = camera.project(segments.reshape(-1, 3))
        paint_segments(image, pixels.reshape(-1, 2, 2), color, width)
    if path is not None:
        save_png(path, image)
    return image
