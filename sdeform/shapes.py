"""Procedural meshes for the demo, tests and benchmarks: blocks, tubes, sheets."""

from __future__ import annotations

import numpy as np

from .mesh import Mesh


def _grid_faces(nu: int, nv: int, offset: int = 0, wrap_u: bool = False) -> np.ndarray:
    """Triangles of an nu x nv vertex grid (row-major, u fastest), optionally closed in u."""
    cols = nu if wrap_u else nu - 1
    i, j = np.meshgrid(np.arange(cols), np.arange(nv - 1), indexing="xy")
    i, j = i.ravel(), j.ravel()
    a = j * nu + i
    b = j * nu + (i + 1) % nu
    c = (j + 1) * nu + (i + 1) % nu
    d = (j + 1) * nu + i
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]) + offset


def _weld(vertices: np.ndarray, faces: np.ndarray, name: str) -> Mesh:
    """Merge coincident vertices (to 1e-9 of the extent) so grids join into one surface."""
    scale = np.ptp(vertices, axis=0).max()
    keys = np.round(vertices / (scale * 1e-9)).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    remap = np.empty_like(order)
    remap[order] = np.arange(order.size)
    return Mesh(vertices[first[order]], remap[inverse.ravel()][faces], name=name)


def block(size=(4.0, 1.0, 1.0), divisions=(64, 16, 16), name: str = "block") -> Mesh:
    """A closed box centred at the origin, each side a fine grid of triangles.

    Parameters
    ----------
    size : (3,) lengths along x, y, z.
    divisions : (3,) number of grid cells along x, y, z.
    """
    sx, sy, sz = (float(s) / 2 for s in size)
    nx, ny, nz = (int(d) for d in divisions)
    xs, ys, zs = np.linspace(-sx, sx, nx + 1), np.linspace(-sy, sy, ny + 1), np.linspace(-sz, sz, nz + 1)
    verts, faces, offset = [], [], 0

    def add(points: np.ndarray, nu: int, nv: int, flip: bool):
        nonlocal offset
        f = _grid_faces(nu, nv, offset)
        faces.append(f[:, ::-1] if flip else f)
        verts.append(points)
        offset += len(points)

    for value, flip in ((-sz, True), (sz, False)):  # z faces: u = x, v = y
        X, Y = np.meshgrid(xs, ys, indexing="xy")
        add(np.stack([X.ravel(), Y.ravel(), np.full(X.size, value)], 1), nx + 1, ny + 1, flip)
    for value, flip in ((-sy, False), (sy, True)):  # y faces: u = x, v = z
        X, Z = np.meshgrid(xs, zs, indexing="xy")
        add(np.stack([X.ravel(), np.full(X.size, value), Z.ravel()], 1), nx + 1, nz + 1, flip)
    for value, flip in ((-sx, True), (sx, False)):  # x faces: u = y, v = z
        Y, Z = np.meshgrid(ys, zs, indexing="xy")
        add(np.stack([np.full(Y.size, value), Y.ravel(), Z.ravel()], 1), ny + 1, nz + 1, flip)
    return _weld(np.concatenate(verts), np.concatenate(faces), name)


def cylinder(radius: float = 0.5, length: float = 4.0, segments: int = 48, rings: int = 96,
             caps: bool = True, axis: int = 0, name: str = "cylinder") -> Mesh:
    """A tube of ``radius`` along a world axis, centred at the origin, optionally capped."""
    theta = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    s = np.linspace(-length / 2, length / 2, rings + 1)
    T, S = np.meshgrid(theta, s, indexing="xy")
    local = np.stack([S.ravel(), radius * np.cos(T.ravel()), radius * np.sin(T.ravel())], 1)
    faces = [_grid_faces(segments, rings + 1, 0, wrap_u=True)]
    verts = [local]
    if caps:
        n = len(local)
        centers = np.array([[-length / 2, 0, 0], [length / 2, 0, 0]])
        verts.append(centers)
        ring0 = np.arange(segments)
        ring1 = rings * segments + np.arange(segments)
        nxt = np.roll(np.arange(segments), -1)
        faces.append(np.stack([np.full(segments, n), ring0[nxt], ring0], 1))
        faces.append(np.stack([np.full(segments, n + 1), ring1, ring1[nxt]], 1))
    v = np.concatenate(verts)
    v = np.roll(v, axis, axis=1)
    return Mesh(v, np.concatenate(faces), name=name)


def voxel_surface(occupied: np.ndarray, spacing: float = 0.1, origin=(0.0, 0.0, 0.0),
                  name: str = "voxels") -> Mesh:
    """The closed boundary surface of a boolean voxel grid, as one welded triangle mesh.

    Every face between a filled and an empty voxel becomes two triangles with
    outward normals, so unions of boxes come out fused (one surface, no
    internal walls): T- and U-shapes for skeleton tests.
    """
    occ = np.pad(np.asarray(occupied, dtype=bool), 1)
    org = np.asarray(origin, dtype=np.float64) - spacing
    quads = []
    corners = {  # the 4 corners of the +axis face of a voxel, counter-clockwise seen from outside
        0: np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 0, 1]]),
        1: np.array([[0, 1, 0], [0, 1, 1], [1, 1, 1], [1, 1, 0]]),
        2: np.array([[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]),
    }
    for axis in range(3):
        a = occ
        b = np.roll(occ, -1, axis=axis)
        for sign, mask in ((1, a & ~b), (-1, ~a & b)):
            idx = np.argwhere(mask)
            c = corners[axis]
            if sign < 0:  # face seen from the other side: the filled voxel is the next one
                c = c[::-1]
            quads.append(idx[:, None, :] + c[None, :, :])
    q = np.concatenate(quads)  # (f, 4, 3) integer lattice corners
    flat = q.reshape(-1, 3)
    key = (flat[:, 0] * (occ.shape[1] + 2) + flat[:, 1]) * (occ.shape[2] + 2) + flat[:, 2]
    uniq, inverse = np.unique(key, return_inverse=True)
    first = np.zeros(uniq.size, dtype=np.int64)
    first[inverse] = np.arange(flat.shape[0])
    vertices = org + spacing * flat[first].astype(np.float64)
    quad = inverse.reshape(-1, 4)
    faces = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]])
    return Mesh(vertices, faces, name=name)


def t_shape(spacing: float = 0.05, name: str = "T") -> Mesh:
    """A trunk 4 long along x (0.6 x 0.6 section, centred at the origin) and a
    0.6 x 0.6 branch fused on top of its middle, reaching y = 2.3."""
    n = lambda length: int(round(length / spacing))  # noqa: E731
    occ = np.zeros((n(4.0), n(2.6), n(0.6)), dtype=bool)
    occ[:, : n(0.6), :] = True
    mid = n(2.0)
    occ[mid - n(0.3): mid + n(0.3), :, :] = True
    return voxel_surface(occ, spacing, origin=(-2.0, -0.3, -0.3), name=name)


def l_shape(spacing: float = 0.05, name: str = "L") -> Mesh:
    """A trunk along x from -2 to 0.3 (0.6 x 0.6 section, axis y = z = 0) and a
    0.6 x 0.6 branch fused on top of its right end (axis x = z = 0), reaching y = 2.3."""
    n = lambda length: int(round(length / spacing))  # noqa: E731
    occ = np.zeros((n(2.3), n(2.6), n(0.6)), dtype=bool)
    occ[:, : n(0.6), :] = True
    occ[n(1.7):, :, :] = True
    return voxel_surface(occ, spacing, origin=(-2.0, -0.3, -0.3), name=name)


def u_shape(spacing: float = 0.05, gap: float = 0.1, name: str = "U") -> Mesh:
    """Two parallel arms along y (0.4 x 0.4, 3 long) a ``gap`` apart, joined at
    the bottom by a base along x: close in space, far along the surface."""
    n = lambda length: int(round(length / spacing))  # noqa: E731
    w, g = n(0.4), n(gap)
    occ = np.zeros((2 * w + g, n(3.4), w), dtype=bool)
    occ[:, : n(0.4), :] = True  # base
    occ[:w, :, :] = True  # left arm
    occ[w + g:, :, :] = True  # right arm
    return voxel_surface(occ, spacing, origin=(-(w + g / 2) * spacing, 0.0, -0.2), name=name)
