"""The x-ray overlay's geometry: which curve samples and control points the model hides, and
where to draw them so they are on top of it. Pure numpy (no Open3D).

Open3D 0.20's materials have no "ignore depth" switch, so the overlay is drawn
in front of the model instead: every overlay vertex slides along its own ray
from the eye into a thin shell just in front of the model. A point moved along
its ray keeps its pixel, so the overlay covers exactly the pixels it would
cover at its true place, and the order inside the shell keeps nearer items on
top of farther ones. What the model hides is found with a coarse depth buffer
of the posed vertices (a few pixels a cell) and drawn dimmed.
"""

from __future__ import annotations

import numpy as np

import sdeform

#: Pixels per cell of the coarse depth buffer.
DEPTH_CELL_PX = 6.0
#: Most vertices splatted into it (a stride thins larger meshes).
DEPTH_MAX_POINTS = 60_000


def depth_buffer(camera: sdeform.Camera, vertices: np.ndarray, cell_px: float = DEPTH_CELL_PX) -> np.ndarray:
    """(rows, cols) nearest depth of ``vertices`` per cell of ``cell_px`` pixels (inf where none).

    A thinned, point-splatted stand-in for the rendered depth: cells of a few
    pixels are small enough for limbs and large enough that no cell inside the
    silhouette is left empty.
    """
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if len(v) > DEPTH_MAX_POINTS:
        v = v[:: int(np.ceil(len(v) / DEPTH_MAX_POINTS))]
    cols, rows = int(np.ceil(camera.width / cell_px)), int(np.ceil(camera.height / cell_px))
    buf = np.full(rows * cols, np.inf)
    pixels, depth = camera.project(v)
    c, r = np.floor(pixels[:, 0] / cell_px).astype(np.int64), np.floor(pixels[:, 1] / cell_px).astype(np.int64)
    ok = (depth > 0) & (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
    np.minimum.at(buf, r[ok] * cols + c[ok], depth[ok])
    return buf.reshape(rows, cols)


def hidden(camera: sdeform.Camera, buffer: np.ndarray, points: np.ndarray, slack: float,
           cell_px: float = DEPTH_CELL_PX) -> np.ndarray:
    """(k,) True where the model hides ``points``: deeper than ``slack`` behind the nearest surface near them.

    A point counts as seen when it is within ``slack`` of the front surface in its
    cell or the 8 around it (a curve drawn on the surface is seen).
    """
    pixels, depth = camera.project(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    rows, cols = buffer.shape
    c = np.clip(np.floor(pixels[:, 0] / cell_px).astype(np.int64), 0, cols - 1)
    r = np.clip(np.floor(pixels[:, 1] / cell_px).astype(np.int64), 0, rows - 1)
    padded = np.pad(buffer, 1, constant_values=np.inf)
    near = np.min(np.stack([padded[r + 1 + dr, c + 1 + dc] for dr in (-1, 0, 1) for dc in (-1, 0, 1)]), axis=0)
    return (depth > 0) & np.isfinite(near) & (depth > near + slack)


def to_front(camera: sdeform.Camera, points: np.ndarray, front: float, shell: float,
             depth_range: tuple[float, float]) -> np.ndarray:
    """``points`` slid along their rays to depths in [front, front + shell], in depth order; pixels kept.

    ``depth_range`` (near, far) is the span of true depths mapped onto the shell,
    the same for every overlay item so their order is kept between items.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    eye = np.asarray(camera.eye)
    _, depth = camera.project(p)
    lo, hi = depth_range
    t = np.clip((depth - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
    new_depth = front + shell * t
    return eye + (p - eye) * (new_depth / np.maximum(depth, 1e-12))[:, None]


def link_segments(doc: sdeform.Document) -> np.ndarray:
    """(m, 2, 3) the posed control points each link joins (for drawing links as lines)."""
    out = []
    for (ca, ia), (cb, ib) in sorted(doc.links):
        if ca in doc.curves and cb in doc.curves:
            out.append([doc.posed_control_points(ca)[ia], doc.posed_control_points(cb)[ib]])
    return np.asarray(out, dtype=np.float64).reshape(-1, 2, 3)
