"""Pictures of contours and suggestive contours drawn over the shaded mesh (offscreen PNG).

The mesh is shaded by a small numpy z-buffer rasterizer (:func:`rasterize`;
Open3D's offscreen renderer stalled on some meshes on the software-Vulkan
machines here, and a picture of a few hundred thousand faces needs no GPU);
curves and control points (``render.LineItem`` / ``MarkerItem``) are
rasterized with it. The lines are then painted in 2D on top, like the ink
lines of an NPR renderer, after hidden-line removal by ray casting: a
segment is drawn where nothing of the mesh lies between it and the eye.
Drawing lines in 2D keeps thousands of segments cheap and gives them a
constant width in pixels.

    from sdeform_apps.pictures.rasterize import render_lines
    render_lines(mesh, camera, extract_lines(mesh, camera), "lines.png")
"""

from __future__ import annotations

import numpy as np

from sdeform.lines import Lines, Polyline
from sdeform_builtins._open3d_raycast import visible_points  # TODO(pictures): z-buffer visibility

__all__ = ["render_lines", "rasterize", "visible_points", "paint_segments", "LINE_COLORS"]

#: The mesh's clay colour.
MESH_COLOR = (0.74, 0.76, 0.82)

#: Ink colours: contours black, suggestive contours dark blue.
LINE_COLORS = {"contour": (0.02, 0.02, 0.02), "suggestive": (0.05, 0.22, 0.75)}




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


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    from sdeform.mesh import vertex_normals

    return vertex_normals(v, f)


def rasterize(meshes, camera, background=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Shade triangle meshes seen through ``camera`` with a z-buffer, in numpy; (H, W, 3) uint8.

    ``meshes`` is a list of (vertices (n, 3), faces (m, 3), colours (n, 3) or
    one RGB, on_top) tuples; an ``on_top`` mesh (curves, markers) is drawn
    over everything before it. Lambert shading with a light from above-left
    of the viewer, smooth vertex normals, perspective-correct depth. Every
    face is expanded to the pixels of its bounding box at once (no loop
    over faces), so it suits the pictures' sizes (up to a few hundred
    thousand faces at 1000 x 1000 pixels).
    """
    H, W = camera.height, camera.width
    image = np.empty((H * W, 3))
    image[:] = np.asarray(background, dtype=np.float64)
    zbuf = np.full(H * W, np.inf)
    right, up, forward = camera.basis
    light = -forward + 0.6 * up - 0.35 * right
    light /= np.linalg.norm(light)
    for vertices, faces, colors, on_top in meshes:
        v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        if len(f) == 0:
            continue
        col = np.asarray(colors, dtype=np.float64)
        col = np.broadcast_to(col, (len(v), 3)) if col.ndim == 1 else col
        normals = _vertex_normals(v, f)
        px, depth = camera.project(v)
        ok = (depth[f] > 1e-9 * max(1.0, float(np.abs(depth).max()))).all(axis=1)
        f = f[ok]
        x, y, z = px[f, 0], px[f, 1], depth[f]  # (m, 3) each
        # pixel centres (i + 0.5, j + 0.5) inside each face's bounding box
        x0 = np.clip(np.floor(x.min(axis=1) - 0.5), 0, W - 1).astype(np.int64)
        x1 = np.clip(np.ceil(x.max(axis=1) - 0.5), 0, W - 1).astype(np.int64)
        y0 = np.clip(np.floor(y.min(axis=1) - 0.5), 0, H - 1).astype(np.int64)
        y1 = np.clip(np.ceil(y.max(axis=1) - 0.5), 0, H - 1).astype(np.int64)
        nx, ny = x1 - x0 + 1, y1 - y0 + 1
        area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
        keep = (nx > 0) & (ny > 0) & (np.abs(area2) > 1e-12)
        f, x, y, z, x0, y0, nx, ny, area2 = f[keep], x[keep], y[keep], z[keep], x0[keep], y0[keep], nx[keep], ny[keep], area2[keep]
        count = nx * ny
        fid = np.repeat(np.arange(len(f)), count)
        local = np.arange(fid.size) - np.repeat(np.cumsum(count) - count, count)
        ix = x0[fid] + local % nx[fid]
        iy = y0[fid] + local // nx[fid]
        cx, cy = ix + 0.5, iy + 0.5
        # barycentric coordinates of the pixel centres
        b1 = ((cx - x[fid, 0]) * (y[fid, 2] - y[fid, 0]) - (x[fid, 2] - x[fid, 0]) * (cy - y[fid, 0])) / area2[fid]
        b2 = ((x[fid, 1] - x[fid, 0]) * (cy - y[fid, 0]) - (cx - x[fid, 0]) * (y[fid, 1] - y[fid, 0])) / area2[fid]
        b0 = 1.0 - b1 - b2
        inside = (b0 >= -1e-9) & (b1 >= -1e-9) & (b2 >= -1e-9)
        fid, ix, iy, b0, b1, b2 = fid[inside], ix[inside], iy[inside], b0[inside], b1[inside], b2[inside]
        inv_z = b0 / z[fid, 0] + b1 / z[fid, 1] + b2 / z[fid, 2]
        zz = 1.0 / inv_z
        pix = iy * W + ix
        # nearest fragment per pixel
        order = np.lexsort((zz, pix))
        pix, zz, fid, b0, b1, b2 = pix[order], zz[order], fid[order], b0[order], b1[order], b2[order]
        first = np.concatenate([[True], pix[1:] != pix[:-1]])
        pix, zz, fid, b0, b1, b2 = pix[first], zz[first], fid[first], b0[first], b1[first], b2[first]
        win = np.ones(len(pix), dtype=bool) if on_top else zz < zbuf[pix]
        pix, zz, fid, b0, b1, b2 = pix[win], zz[win], fid[win], b0[win], b1[win], b2[win]
        corner = f[fid]
        w = np.stack([b0, b1, b2], axis=1)[:, :, None]
        n = (normals[corner] * w).sum(axis=1)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        point = (v[corner] * w).sum(axis=1)
        to_eye = np.asarray(camera.eye) - point
        n *= np.where(np.einsum("ij,ij->i", n, to_eye) < 0, -1.0, 1.0)[:, None]  # back faces lit as front
        lambert = np.clip(n @ light, 0.0, 1.0)
        c = (col[corner] * w).sum(axis=1)
        image[pix] = np.clip(c * (0.32 + 0.68 * lambert[:, None]), 0.0, 1.0)
        zbuf[pix] = np.where(on_top, zbuf[pix], zz)
    return np.round(image.reshape(H, W, 3) * 255).astype(np.uint8)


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


def _item_mesh(item, scene_radius: float):
    """(vertices, faces, colour, on_top) of a render item: a LineItem (tubes) or MarkerItem (spheres)."""
    from .render import LineItem, MarkerItem, marker_mesh, tube_mesh

    if isinstance(item, LineItem):
        radius = item.radius if item.radius is not None else 0.008 * scene_radius
        seg = np.asarray(item.segments, dtype=np.float64).reshape(-1, 2, 3)
        v, f = tube_mesh(seg, radius)
        jv, jf = marker_mesh(seg.reshape(-1, 3), radius)
        return np.concatenate([v, jv]), np.concatenate([f, jf + len(v)]), item.color, item.xray
    if isinstance(item, MarkerItem):
        radius = item.radius if item.radius is not None else 0.025 * scene_radius
        v, f = marker_mesh(np.asarray(item.points, dtype=np.float64).reshape(-1, 3), radius)
        return v, f, item.color, item.xray
    return item  # already (vertices, faces, colour, on_top)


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
    from .render import save_png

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
    base = MESH_COLOR if mesh_colors is None else mesh_colors
    meshes = [(shown.vertices, shown.faces, base, False)]
    for item in extra_items:
        meshes.append(_item_mesh(item, shown.radius))
    image = rasterize(meshes, camera)
    for pixels, color in strokes:
        paint_segments(image, pixels, color, width)
    if path is not None:
        save_png(path, image)
    return image
