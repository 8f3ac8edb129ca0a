"""Pictures of contours and suggestive contours drawn over the shaded mesh (offscreen PNG).

The mesh is shaded by :func:`sdeform_builtins.render.render_meshes` (Open3D,
offscreen); the lines are then painted in 2D on top, like the ink lines of
an NPR renderer, after hidden-line removal by ray casting: a segment is
drawn where nothing of the mesh lies between it and the eye. Drawing lines
in 2D keeps thousands of segments cheap (tubes would cost a sphere per
joint) and gives them a constant width in pixels.

    from sdeform_builtins.line_render import render_lines
    render_lines(mesh, camera, extract_lines(mesh, camera), "lines.png")
"""

from __future__ import annotations

import numpy as np

from .lines import Lines, Polyline

__all__ = ["render_lines", "visible_points", "paint_segments", "LINE_COLORS"]

#: Ink colours: contours black, suggestive contours dark blue.
LINE_COLORS = {"contour": (0.02, 0.02, 0.02), "suggestive": (0.05, 0.22, 0.75)}


def visible_points(mesh, camera, points, normals=None, tolerance: float | None = None) -> np.ndarray:
    """(p,) bool: the surface points (p, 3) are on screen and nothing of ``mesh`` hides them from the eye.

    A line point lies on the surface, at a grazing angle for a contour, so
    the ray to it would clip the faceted surface next to it: each point is
    first lifted off the surface along its ``normals`` (p, 3) (e.g. its
    face normal) by ``tolerance`` (default 0.5% of the bounding radius), and
    a first hit up to ``tolerance`` before it still counts as the point.
    """
    from .raycast import cast_rays

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, dtype=bool)
    tol = 0.005 * mesh.radius if tolerance is None else float(tolerance)
    pixels, depth = camera.project(p)
    on_screen = (depth > 0) & (pixels[:, 0] >= 0) & (pixels[:, 0] <= camera.width) \
        & (pixels[:, 1] >= 0) & (pixels[:, 1] <= camera.height)
    if normals is not None:
        p = p + tol * np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    eye = np.asarray(camera.eye, dtype=np.float64)
    to = p - eye
    dist = np.linalg.norm(to, axis=1)
    hits = cast_rays(mesh, np.broadcast_to(eye, p.shape), to / np.maximum(dist, 1e-300)[:, None])
    return on_screen & (~hits.hit | (hits.distance >= dist - tol))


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
    image[rows[ok], cols[ok]] = np.round(np.clip(np.asarray(color, dtype=np.float64), 0, 1) * 255).astype(np.uint8)
    return image


def _as_segments(lines) -> list[tuple[np.ndarray, np.ndarray | None, str]]:
    """(segments (s, 2, 3), faces (s,) or None, kind) groups from Lines or a list of polylines."""
    if isinstance(lines, Lines):
        return [(lines.segments[lines.kind == k], lines.faces[lines.kind == k], k) for k in np.unique(lines.kind)]
    out = []
    for line in lines:
        if isinstance(line, Polyline):
            out.append((np.stack([line.points[:-1], line.points[1:]], axis=1), line.faces, line.kind))
        else:  # (points, kind) or plain points
            pts, kind = (line if isinstance(line, tuple) else (line, "contour"))
            pts = np.asarray(pts, dtype=np.float64)
            out.append((np.stack([pts[:-1], pts[1:]], axis=1), None, kind))
    return out


def render_lines(mesh, camera, lines, path=None, positions=None, colors=None, width: float = 2.0,
                 mesh_colors=None, extra_items=(), hidden: bool = False) -> np.ndarray:
    """The shaded mesh seen through ``camera`` with ``lines`` inked over it; (H, W, 3) uint8.

    Parameters
    ----------
    mesh : sdeform.Mesh (its faces; ``positions`` (n, 3) replaces its vertices, e.g. a posed document).
    lines : a :class:`.lines.Lines`, or a list of :class:`.lines.Polyline` (or (points, kind) pairs).
    colors : kind -> RGB in [0, 1], defaults :data:`LINE_COLORS`; or one RGB for all.
    width : line width in pixels.
    mesh_colors : optional (n, 3) per-vertex colours of the mesh.
    extra_items : more render items (e.g. control point markers) drawn with the mesh.
    hidden : draw hidden parts of the lines too.
    """
    from .render import MeshItem, render_meshes, save_png

    shown = mesh if positions is None else mesh.with_vertices(positions)
    # Hidden-line removal first, the shading after: ray casting between two
    # offscreen renders in one process has been seen to stall Open3D here.
    strokes = []
    for segments, faces, kind in _as_segments(lines):
        if len(segments) == 0:
            continue
        if not hidden:
            normals = None if faces is None else shown.face_normals[faces]
            segments = segments[visible_points(shown, camera, segments.mean(axis=1), normals)]
        if colors is None:
            color = LINE_COLORS.get(str(kind), (0.0, 0.0, 0.0))
        elif isinstance(colors, dict):
            color = colors.get(str(kind), (0.0, 0.0, 0.0))
        else:
            color = colors
        pixels, _ = camera.project(segments.reshape(-1, 3))
        strokes.append((pixels.reshape(-1, 2, 2), color))
    image = render_meshes([MeshItem(shown.vertices, shown.faces, mesh_colors), *extra_items], camera)
    for pixels, color in strokes:
        paint_segments(image, pixels, color, width)
    if path is not None:
        save_png(path, image)
    return image
