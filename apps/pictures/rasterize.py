"""A z-buffer rasterizer in numpy: triangle meshes seen through an ``sdeform.Camera``, shaded, with their depth.

Pictures are drawn on the CPU because they must never hang: Open3D's
Filament renderer stalls for minutes on the software-Vulkan machines here,
while this draws a posed scan in a fraction of a second (docs/pictures.md).

Pixel (i, j), column i and row j, spans [i, i + 1) x [j, j + 1) of
``Camera.project``'s coordinates and is sampled at its centre, so a point
that ``camera.project`` puts at (x, y) lands in column ``floor(x)``, row
``floor(y)``. Every face is expanded to the pixel centres it covers at once
(no loop over faces), in passes of at most :data:`FRAGMENTS_PER_PASS`
pixels to bound the memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import sdeform
from sdeform.mesh import vertex_normals

#: Covered pixels (face x pixel) handled at once: about 150 MB of temporaries.
FRAGMENTS_PER_PASS = 1 << 21

#: Shading: ambient share, and the key light's direction from the viewer in (right, up, towards the eye).
AMBIENT = 0.32
KEY_LIGHT = (-0.35, 0.6, 1.0)


@dataclass(frozen=True)
class Raster:
    """What :func:`rasterize` drew, per pixel.

    Attributes
    ----------
    camera : the view.
    color : (H, W, 3) float64 shaded colour in [0, 1] (0 where nothing was drawn).
    depth : (H, W) float64 view depth (along the camera's forward axis) of the nearest surface, inf where none.
    mesh : (H, W) int64 index, in the list given to :func:`rasterize`, of the mesh seen there; -1 where none.
    """

    camera: sdeform.Camera
    color: np.ndarray
    depth: np.ndarray
    mesh: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        """(H, W) bool: some surface was drawn there."""
        return self.mesh >= 0

    def image(self, background=(1.0, 1.0, 1.0)) -> np.ndarray:
        """(H, W, 3) uint8 picture: the shaded surfaces over ``background`` (RGB in [0, 1])."""
        out = np.where(self.covered[..., None], self.color, np.asarray(background, dtype=np.float64))
        return np.round(np.clip(out, 0.0, 1.0) * 255).astype(np.uint8)

    def visible(self, points, tolerance: float, reach: int = 1) -> np.ndarray:
        """(p,) bool: the points (p, 3) are on screen and no drawn surface lies in front of them.

        A point is visible where its depth is at most the z-buffer's plus
        ``tolerance`` (world units). The z-buffer's depth is taken as the
        farthest within ``reach`` pixels of the point's pixel: a contour point
        sits where the depth jumps from the surface to what lies behind it,
        and its own pixel may be sampled on the near side of that jump.
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        H, W = self.depth.shape
        px, d = self.camera.project(p)
        with np.errstate(invalid="ignore"):
            on = (d > 0) & np.isfinite(px).all(axis=1) & (px[:, 0] >= 0) & (px[:, 0] < W) \
                & (px[:, 1] >= 0) & (px[:, 1] < H)
        ix = np.floor(np.where(on, px[:, 0], 0)).astype(np.int64)
        iy = np.floor(np.where(on, px[:, 1], 0)).astype(np.int64)
        farthest = np.full(len(p), -np.inf)
        for dy in range(-reach, reach + 1):  # (2 reach + 1)^2 shifts, each over all points
            for dx in range(-reach, reach + 1):
                farthest = np.maximum(farthest, self.depth[np.clip(iy + dy, 0, H - 1), np.clip(ix + dx, 0, W - 1)])
        return on & (d <= farthest + tolerance)


def rasterize(meshes, camera: sdeform.Camera) -> Raster:
    """Draw triangle meshes seen through ``camera`` with a z-buffer; the :class:`Raster`.

    ``meshes`` is a sequence of (vertices (n, 3), faces (m, 3), colours)
    tuples, colours (n, 3) per vertex or one RGB, all in [0, 1]. Shading is
    Lambert with a key light from the viewer's upper left plus ambient light,
    with smooth normals (``sdeform.mesh.vertex_normals``) and colours
    interpolated perspective-correctly; back faces are lit as front faces,
    since scans are often open. Faces reaching behind the eye are skipped.
    """
    H, W = camera.height, camera.width
    depth = np.full(H * W, np.inf)
    owner = np.full(H * W, -1, dtype=np.int64)
    face = np.zeros(H * W, dtype=np.int64)
    bary = np.zeros((H * W, 2))  # screen-space barycentrics of corners 1 and 2 of the face seen
    prepared = []
    for k, (vertices, faces, colors) in enumerate(meshes):
        v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        px, z = camera.project(v)
        prepared.append((v, f, colors, z))
        if len(f):
            _scan(f, px, z, W, H, k, depth, owner, face, bary)
    color = np.zeros((H * W, 3))
    for k, (v, f, colors, z) in enumerate(prepared):
        where = np.flatnonzero(owner == k)
        if len(where):
            color[where] = _shade(v, f, colors, z, face[where], bary[where], camera)
    return Raster(camera, color.reshape(H, W, 3), depth.reshape(H, W), owner.reshape(H, W))


def _scan(f, px, z, W, H, k, depth, owner, face, bary) -> None:
    """Z-buffer the faces ``f`` of mesh ``k`` into the per-pixel buffers, in place.

    Each face is cut into the rows of pixel centres it spans, each row into
    the run of centres inside the face, so only covered pixels are visited.
    """
    near = 1e-9 * max(1.0, float(np.abs(z[np.isfinite(z)]).max(initial=0.0)))
    in_front = (z > near) & np.isfinite(px).all(axis=1)
    ids = np.flatnonzero(in_front[f].all(axis=1))
    corners = f[ids]
    x, y = px[corners, 0], px[corners, 1]  # (m, 3) each
    y0 = np.clip(np.ceil(y.min(axis=1) - 0.5), 0, H).astype(np.int64)  # the rows whose centres it can cover
    y1 = np.clip(np.floor(y.max(axis=1) - 0.5), -1, H - 1).astype(np.int64)
    area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    keep = np.flatnonzero((y1 >= y0) & (x.max(axis=1) >= 0.5) & (x.min(axis=1) <= W - 0.5) & (np.abs(area2) > 1e-12))
    if len(keep) == 0:
        return
    ids, corners, x, y, y0, y1, area2 = ids[keep], corners[keep], x[keep], y[keep], y0[keep], y1[keep], area2[keep]
    # Barycentrics at u = cx - xa, v = cy - ya: b1 = e1 u - f1 v, b2 = g2 v - h2 u, b0 = 1 - b1 - b2;
    # 1 / depth = iz + b1 d1 + b2 d2 (depth is affine in 1 / z on screen).
    e1, f1 = (y[:, 2] - y[:, 0]) / area2, (x[:, 2] - x[:, 0]) / area2
    g2, h2 = (x[:, 1] - x[:, 0]) / area2, (y[:, 1] - y[:, 0]) / area2
    inv = 1.0 / z[corners]
    iz, d1, d2 = inv[:, 0], inv[:, 1] - inv[:, 0], inv[:, 2] - inv[:, 0]
    # One entry per (face, row): b_i = slope_i u + offset_i along the row; the run is where all three are >= 0.
    rows = y1 - y0 + 1
    rid = np.repeat(np.arange(len(ids)), rows)
    iy = y0[rid] + np.arange(rid.size) - np.repeat(np.cumsum(rows) - rows, rows)
    v = iy + (0.5 - y[rid, 0])
    slope = np.stack([h2 - e1, e1, -h2], axis=1)[rid]
    offset = np.stack([1.0 + (f1[rid] - g2[rid]) * v, -f1[rid] * v, g2[rid] * v], axis=1) + 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = -offset / slope
    rising, falling = slope > 0, slope < 0
    lo = np.where(rising, bound, -np.inf).max(axis=1)
    hi = np.where(falling, bound, np.inf).min(axis=1)
    hi[((~rising & ~falling) & (offset < 0)).any(axis=1)] = -np.inf  # a side the row never enters
    x0 = np.clip(np.ceil(np.maximum(lo + x[rid, 0], -1.0) - 0.5), 0, W).astype(np.int64)
    x1 = np.clip(np.floor(np.minimum(hi + x[rid, 0], W + 1.0) - 0.5), -1, W - 1).astype(np.int64)
    run = np.maximum(x1 - x0 + 1, 0)
    total = np.cumsum(run)
    start = 0
    while start < len(run):  # passes over the rows, each of at most FRAGMENTS_PER_PASS pixels
        base = total[start - 1] if start else 0
        stop = max(int(np.searchsorted(total, base + FRAGMENTS_PER_PASS, side="right")), start + 1)
        c = run[start:stop]
        row = np.repeat(np.arange(start, stop), c)
        ix = x0[row] + np.arange(row.size) - np.repeat(total[start:stop] - c - base, c)
        fid = rid[row]
        u = ix + (0.5 - x[fid, 0])
        b1 = e1[fid] * u - f1[fid] * v[row]
        b2 = g2[fid] * v[row] - h2[fid] * u
        pix = iy[row] * W + ix
        zz = 1.0 / (iz[fid] + b1 * d1[fid] + b2 * d2[fid])
        np.minimum.at(depth, pix, zz)
        win = zz <= depth[pix]  # the nearest fragment of its pixel so far (ties: any of them)
        pix = pix[win]
        owner[pix] = k
        face[pix] = ids[fid[win]]
        bary[pix, 0], bary[pix, 1] = b1[win], b2[win]
        start = stop


def _shade(v, f, colors, z, faces_seen, bary, camera) -> np.ndarray:
    """(p, 3) lit colours of the pixels that see faces ``faces_seen`` (p,) of one mesh at screen barycentrics."""
    corner = f[faces_seen]  # (p, 3)
    w = np.column_stack([1.0 - bary.sum(axis=1), bary])
    w /= z[corner]  # perspective-correct weights: screen barycentrics over depth, normalised
    w /= w.sum(axis=1, keepdims=True)
    w = w[:, None, :]

    def interpolate(values):  # (n, 3) per vertex -> (p, 3) at the pixels
        return np.matmul(w, values[corner])[:, 0]

    n = interpolate(vertex_normals(v, f))
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    to_eye = np.asarray(camera.eye) - interpolate(v)
    n *= np.where(np.einsum("pc,pc->p", n, to_eye) < 0, -1.0, 1.0)[:, None]
    right, up, forward = camera.basis
    light = KEY_LIGHT[0] * right + KEY_LIGHT[1] * up - KEY_LIGHT[2] * forward
    lambert = np.clip(n @ (light / np.linalg.norm(light)), 0.0, 1.0)
    col = np.asarray(colors, dtype=np.float64)
    base = col if col.ndim == 1 else interpolate(col)
    return np.clip(base * (AMBIENT + (1.0 - AMBIENT) * lambert[:, None]), 0.0, 1.0)
