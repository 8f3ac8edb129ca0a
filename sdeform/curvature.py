"""Principal curvatures, directions and the curvature derivative tensor of a mesh.

The estimator is Rusinkiewicz' (2004, "Estimating curvatures and their
derivatives on triangle meshes"): per face, the second fundamental form is
the least-squares fit to the change of the vertex normals along the three
edges, and the derivative tensor the fit to the change of the (projected)
vertex curvature tensors along them; both are rotated into each corner
vertex's tangent frame and averaged with Voronoi corner-area weights
(Meyer et al. 2003 for acute triangles; in an obtuse one the acute corners
get their Voronoi cells clipped to the triangle and the obtuse corner the
rest, as trimesh2 does). Everything is vectorised over faces and
corners; results are cached per (immutable) :class:`sdeform.Mesh`.

Sign convention: with outward normals, a convex surface has positive
curvature (a sphere of radius r has k1 = k2 = 1/r).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

__all__ = ["Curvature", "curvature", "compute_curvature", "max_vertex_normals", "corner_areas"]


@dataclass(frozen=True, eq=False)
class Curvature:
    """Per-vertex differential geometry of a mesh.

    Attributes
    ----------
    normals : (n, 3) float64 unit vertex normals (angle/edge-weighted, Max 1999).
    pdir1, pdir2 : (n, 3) float64 unit principal directions, ``pdir2 = normal x pdir1``.
    k1, k2 : (n,) float64 principal curvatures, ``|k1| >= |k2|``.
    dcurv : (n, 4) float64 curvature derivative tensor C = (P, Q, S, T) in the
        (pdir1, pdir2) frame: C(x, x, x) = P u^3 + 3 Q u^2 v + 3 S u v^2 + T v^3.
    point_areas : (n,) float64 Voronoi area of each vertex.
    feature_size : float, the length that makes thresholds dimensionless:
        1% of the reciprocal of the 10th-percentile |curvature|, at most 5% of
        the bounding radius (the rule of Rusinkiewicz' rtsc).
    """

    normals: np.ndarray
    pdir1: np.ndarray
    pdir2: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    dcurv: np.ndarray
    point_areas: np.ndarray
    feature_size: float
    #: (3n, 3): normals, pdir1, pdir2 stacked, so one product with the eye
    #: gives all three dot products per vertex (the per-view fast path).
    frame_stack: np.ndarray
    #: (3n,): the same dot products with each vertex's own position.
    frame_offsets: np.ndarray
    #: (n,): squared norm of each vertex position.
    sq_norms: np.ndarray


_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def curvature(mesh) -> Curvature:
    """The cached :class:`Curvature` of ``mesh`` (computed on first use)."""
    cached = _CACHE.get(mesh)
    if cached is None:
        cached = compute_curvature(mesh.vertices, mesh.faces, mesh.radius)
        _CACHE[mesh] = cached
    return cached


#: Faces per block. Every pass works on blocks of faces so that temporaries
#: stay small and are reused by the allocator: touching fresh memory for
#: mesh-sized temporaries costs more here than the arithmetic. Inside a
#: block, vectors are tuples of three contiguous coordinate arrays.
BLOCK = 32768


def _blocks(count: int):
    for start in range(0, count, BLOCK):
        yield start, min(start + BLOCK, count)


# -- 3-vectors as (x, y, z) tuples of 1-D arrays ---------------------------------

def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scaled(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def _unit(a):
    length = np.sqrt(_dot(a, a))
    inv = np.divide(1.0, length, out=np.zeros_like(length), where=length > 0)
    return _scaled(a, inv)


def _rows(a: np.ndarray):
    return (np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]), np.ascontiguousarray(a[:, 2]))


def _take(columns, index):
    return (columns[0][index], columns[1][index], columns[2][index])


def _stack(a) -> np.ndarray:
    return np.stack(a, axis=1)


def _add_counts(out: np.ndarray, index: np.ndarray, *values) -> None:
    """out[index[i], j] += values[j][i] (one bincount per column)."""
    n = out.shape[0]
    for j, val in enumerate(values):
        if out.ndim == 1:
            out += np.bincount(index, weights=val, minlength=n)
        else:
            out[:, j] += np.bincount(index, weights=val, minlength=n)


def _solve_tridiagonal(diag, off, rhs, scale):
    """Solve symmetric tridiagonal systems (one per row) by elimination; zeros where singular.

    diag : list of d (k,) arrays; off : list of d-1 (k,) arrays; rhs : list of d (k,).
    A pivot below 1e-9 * scale marks the system singular (a degenerate face).
    """
    d = len(diag)
    cp, dp = [None] * d, [None] * d
    ok = np.ones_like(scale, dtype=bool)
    pivot = diag[0]
    for i in range(d):
        if i:
            pivot = diag[i] - off[i - 1] * cp[i - 1]
        ok &= pivot > 1e-9 * scale
        inv = np.divide(1.0, pivot, out=np.zeros_like(pivot), where=ok)
        cp[i] = off[i] * inv if i < d - 1 else None
        dp[i] = (rhs[i] - (off[i - 1] * dp[i - 1] if i else 0.0)) * inv
    x = [None] * d
    x[d - 1] = dp[d - 1]
    for i in range(d - 2, -1, -1):
        x[i] = dp[i] - cp[i] * x[i + 1]
    return [np.where(ok, xi, 0.0) for xi in x]


# -- per-face geometry -----------------------------------------------------------

@dataclass
class _FaceBlock:
    """Frames and edge coordinates of a block of faces."""

    faces: np.ndarray  # (k, 3) int64
    t: tuple  # unit first edge
    b: tuple  # in-plane perpendicular, t x b = face normal
    eu: list  # three (k,) edge j (opposite corner j) coordinates along t
    ev: list  # ... along b
    moments: tuple  # sum eu^2, sum eu ev, sum ev^2
    weights: list  # three (k,) corner areas / point area (filled after pass 1)
    valid: np.ndarray  # (k,) face has area


def _face_block(cols, faces: np.ndarray):
    p = [_take(cols, faces[:, j]) for j in range(3)]
    e = [_sub(p[2], p[1]), _sub(p[0], p[2]), _sub(p[1], p[0])]  # e[j] opposite corner j
    fn = _cross(e[0], e[1])
    twice_area = np.sqrt(_dot(fn, fn))
    t = _unit(e[0])
    b = _unit(_cross(fn, t))
    eu = [_dot(x, t) for x in e]
    ev = [_dot(x, b) for x in e]
    moments = (eu[0] ** 2 + eu[1] ** 2 + eu[2] ** 2, eu[0] * ev[0] + eu[1] * ev[1] + eu[2] * ev[2],
               ev[0] ** 2 + ev[1] ** 2 + ev[2] ** 2)
    l2 = [_dot(x, x) for x in e]
    valid = twice_area > 0
    block = _FaceBlock(faces, t, b, eu, ev, moments, [], valid)
    return block, e, l2, fn, 0.5 * twice_area


def _corner_normal_weights(l2):
    """Per corner 1 / (product of its two squared edge lengths) (Max 1999)."""
    prods = (l2[1] * l2[2], l2[2] * l2[0], l2[0] * l2[1])  # corner j touches the edges not opposite it
    return [np.divide(1.0, p, out=np.zeros_like(p), where=p > 0) for p in prods]


def _corner_areas(e, l2, area, valid):
    """Three (k,) Voronoi areas of the corners, clipped to the triangle; they sum to the face area."""
    ew = [l2[j] * (l2[(j + 1) % 3] + l2[(j + 2) % 3] - l2[j]) for j in range(3)]  # > 0 iff corner j acute
    total = ew[0] + ew[1] + ew[2]
    scale = 0.5 * area / np.where(total != 0, total, 1.0)
    out = [scale * (ew[(j + 1) % 3] + ew[(j + 2) % 3]) for j in range(3)]
    done = np.zeros(area.shape, dtype=bool)
    for j in range(3):
        rows = np.flatnonzero((ew[j] <= 0) & ~done)
        if rows.size == 0:
            continue
        done[rows] = True
        j1, j2 = (j + 1) % 3, (j + 2) % 3
        ar = area[rows]
        ej, ej1, ej2 = _take(e[j], rows), _take(e[j1], rows), _take(e[j2], rows)
        d2, d1 = _dot(ej, ej2), _dot(ej, ej1)
        c1 = np.divide(-0.25 * l2[j2][rows] * ar, d2, out=np.zeros_like(ar), where=d2 != 0)
        c2 = np.divide(-0.25 * l2[j1][rows] * ar, d1, out=np.zeros_like(ar), where=d1 != 0)
        out[j1][rows], out[j2][rows], out[j][rows] = c1, c2, ar - c1 - c2
    return [np.where(valid, o, 0.0) for o in out]


def max_vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n, 3) unit vertex normals, face normals weighted per corner as in Max (1999).

    The curvature fit uses these (Rusinkiewicz 2004); shading and pictures use the
    area-weighted :func:`sdeform.mesh.vertex_normals`.
    """
    normals, _, _ = _normals_and_areas(_rows(np.asarray(vertices, dtype=np.float64)),
                                       np.asarray(faces, dtype=np.int64), keep=False)
    return _stack(normals)


def corner_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) Voronoi area of each face corner clipped to its triangle; they sum to the face area."""
    cols = _rows(np.asarray(vertices, dtype=np.float64))
    faces = np.asarray(faces, dtype=np.int64)
    out = np.zeros((len(faces), 3))
    for s, e in _blocks(len(faces)):
        block, edges, l2, _, area = _face_block(cols, faces[s:e])
        out[s:e] = np.stack(_corner_areas(edges, l2, area, block.valid), axis=1)
    return out


def _normals_and_areas(cols, faces, keep=True):
    n = cols[0].shape[0]
    normals = np.zeros((n, 3))
    point_areas = np.zeros(n)
    blocks, areas = [], []
    for s, e in _blocks(len(faces)):
        block, edges, l2, fn, area = _face_block(cols, faces[s:e])
        inv = _corner_normal_weights(l2)
        for j in range(3):
            _add_counts(normals, block.faces[:, j], *_scaled(fn, inv[j]))
        ca = _corner_areas(edges, l2, area, block.valid)
        for j in range(3):
            _add_counts(point_areas, block.faces[:, j], ca[j])
        if keep:
            blocks.append(block)
            areas.append(ca)
    normals = _unit(_rows(normals))
    inv_area = np.divide(1.0, point_areas, out=np.zeros(n), where=point_areas > 0)
    for block, ca in zip(blocks, areas):
        block.weights = [ca[j] * inv_area[block.faces[:, j]] for j in range(3)]
    return normals, point_areas, blocks


# -- changes of frame (rtsc's rot_coord_sys, proj_curv, proj_dcurv) ---------------

def _rotate_frame(u, v, new_normal):
    """Rotate orthonormal tangent frames (u, v) by the smallest rotation taking u x v to ``new_normal``.

    Opposite normals flip the frame.
    """
    old = _cross(u, v)
    ndot = _dot(old, new_normal)
    perp = _sub(new_normal, _scaled(old, ndot))
    flipped = ndot <= -1.0
    inv = 1.0 / np.where(flipped, 1.0, 1.0 + ndot)
    dperp = _scaled((old[0] + new_normal[0], old[1] + new_normal[1], old[2] + new_normal[2]), inv)
    su, sv = _dot(u, perp), _dot(v, perp)
    ru = _sub(u, _scaled(dperp, su))
    rv = _sub(v, _scaled(dperp, sv))
    if flipped.any():
        ru = tuple(np.where(flipped, -a, r) for a, r in zip(u, ru))
        rv = tuple(np.where(flipped, -a, r) for a, r in zip(v, rv))
    return ru, rv


def _frame_cosines(from_u, from_v, to_u, to_v):
    """Coordinates, in the source axes, of the target axes rotated into the source plane."""
    ru, rv = _rotate_frame(to_u, to_v, _cross(from_u, from_v))
    return _dot(ru, from_u), _dot(ru, from_v), _dot(rv, from_u), _dot(rv, from_v)


def _project_tensor(ku, kuv, kv, u1, v1, u2, v2):
    """A symmetric 2-tensor (ku, kuv, kv) expressed in a rotated frame."""
    new_ku = ku * u1 * u1 + kuv * (2.0 * u1 * v1) + kv * v1 * v1
    new_kuv = ku * u1 * u2 + kuv * (u1 * v2 + u2 * v1) + kv * v1 * v2
    new_kv = ku * u2 * u2 + kuv * (2.0 * u2 * v2) + kv * v2 * v2
    return new_ku, new_kuv, new_kv


def _project_cubic(P, Q, S, T, u1, v1, u2, v2):
    """A symmetric 3-tensor (P, Q, S, T) expressed in a rotated frame."""
    u1u1, v1v1, u2u2, v2v2 = u1 * u1, v1 * v1, u2 * u2, v2 * v2
    return (P * u1u1 * u1 + 3.0 * Q * u1u1 * v1 + 3.0 * S * u1 * v1v1 + T * v1v1 * v1,
            P * u1u1 * u2 + Q * (u1u1 * v2 + 2.0 * u2 * u1 * v1) + S * (u2 * v1v1 + 2.0 * u1 * v1 * v2) + T * v1v1 * v2,
            P * u1 * u2u2 + Q * (u2u2 * v1 + 2.0 * u1 * u2 * v2) + S * (u1 * v2v2 + 2.0 * u2 * v2 * v1) + T * v1 * v2v2,
            P * u2u2 * u2 + 3.0 * Q * u2u2 * v2 + 3.0 * S * u2 * v2v2 + T * v2v2 * v2)


# -- the estimator -----------------------------------------------------------------

def compute_curvature(vertices: np.ndarray, faces: np.ndarray, radius: float) -> Curvature:
    """Estimate per-vertex curvature and its derivative (Rusinkiewicz 2004), uncached.

    Parameters
    ----------
    vertices : (n, 3) float64.
    faces : (m, 3) int64.
    radius : bounding radius, caps the feature size.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = v.shape[0]
    cols = _rows(v)
    normals, point_areas, blocks = _normals_and_areas(cols, f)

    # Initial tangent frame per vertex: an incident edge made orthogonal to the normal.
    edge = np.zeros((n, 3))
    for block in blocks:
        fc = block.faces
        for j in range(3):
            edge[fc[:, j]] = v[fc[:, (j + 1) % 3]] - v[fc[:, j]]
    d1 = _cross(_rows(edge), normals)
    tiny = _dot(d1, d1) <= (1e-15 * max(float(radius), 1e-300)) ** 2
    if tiny.any():  # no usable edge (isolated or degenerate vertex): any tangent
        alt = _cross((np.where(np.abs(normals[0]) < 0.9, 1.0, 0.0), np.where(np.abs(normals[0]) < 0.9, 0.0, 1.0),
                      np.zeros(n)), normals)
        d1 = tuple(np.where(tiny, a, x) for a, x in zip(alt, d1))
    d1 = _unit(d1)
    d2 = _cross(normals, d1)

    # Pass 2: second fundamental form per face from the change of the normals
    # along its edges (Rusinkiewicz' equation 4), into each corner's vertex frame.
    ku, kuv, kv = np.zeros(n), np.zeros(n), np.zeros(n)
    for block in blocks:
        fc, t, b, eu, ev = block.faces, block.t, block.b, block.eu, block.ev
        nc = [_take(normals, fc[:, j]) for j in range(3)]
        r0 = r1 = r2 = 0.0
        for j in range(3):
            dn = _sub(nc[(j + 2) % 3], nc[(j + 1) % 3])
            dnu, dnv = _dot(dn, t), _dot(dn, b)
            r0 = r0 + dnu * eu[j]
            r1 = r1 + dnu * ev[j] + dnv * eu[j]
            r2 = r2 + dnv * ev[j]
        a, ab, bb = block.moments
        scale = a + bb
        e_, f_, g_ = _solve_tridiagonal([a, a + bb, bb], [ab, ab], [r0, r1, r2], scale)
        for j in range(3):
            vj = fc[:, j]
            u1, v1, u2, v2 = _frame_cosines(t, b, _take(d1, vj), _take(d2, vj))
            w = block.weights[j]
            c1, c12, c2 = _project_tensor(e_, f_, g_, u1, v1, u2, v2)
            ku += np.bincount(vj, weights=c1 * w, minlength=n)
            kuv += np.bincount(vj, weights=c12 * w, minlength=n)
            kv += np.bincount(vj, weights=c2 * w, minlength=n)

    # Principal curvatures and directions: eigen-decomposition of each 2x2 tensor.
    mean = 0.5 * (ku + kv)
    root = np.hypot(0.5 * (ku - kv), kuv)
    phi = 0.5 * np.arctan2(2.0 * kuv, ku - kv)  # axis of the larger eigenvalue
    c, s = np.cos(phi), np.sin(phi)
    hi = (c * d1[0] + s * d2[0], c * d1[1] + s * d2[1], c * d1[2] + s * d2[2])
    k_hi, k_lo = mean + root, mean - root
    swap = np.abs(k_lo) > np.abs(k_hi)
    k1 = np.where(swap, k_lo, k_hi)
    k2 = np.where(swap, k_hi, k_lo)
    lo = _cross(normals, hi)
    d1 = _unit(tuple(np.where(swap, x, y) for x, y in zip(lo, hi)))
    d2 = _cross(normals, d1)

    # Pass 3: derivative tensor per face from the change of the vertex tensors
    # (projected into the face frame) along its edges, back into the corners.
    dc = [np.zeros(n) for _ in range(4)]
    for block in blocks:
        fc, t, b, eu, ev = block.faces, block.t, block.b, block.eu, block.ev
        fk, cosines = [], []
        for j in range(3):
            vj = fc[:, j]
            u1, v1, u2, v2 = _frame_cosines(_take(d1, vj), _take(d2, vj), t, b)
            # The way back is the inverse rotation: its cosines are these, transposed.
            cosines.append((u1, u2, v1, v2))
            fk.append(_project_tensor(k1[vj], 0.0, k2[vj], u1, v1, u2, v2))
        r = [0.0, 0.0, 0.0, 0.0]
        for j in range(3):
            p, q = fk[(j + 2) % 3], fk[(j + 1) % 3]
            d0, dd1, dd2 = p[0] - q[0], p[1] - q[1], p[2] - q[2]
            uj, vj_ = eu[j], ev[j]
            r[0] = r[0] + uj * d0
            r[1] = r[1] + vj_ * d0 + 2.0 * uj * dd1
            r[2] = r[2] + 2.0 * vj_ * dd1 + uj * dd2
            r[3] = r[3] + vj_ * dd2
        a, ab, bb = block.moments
        C = _solve_tridiagonal([a, 2.0 * a + bb, a + 2.0 * bb, bb], [ab, 2.0 * ab, ab], r, a + bb)
        for j in range(3):
            vj = fc[:, j]
            w = block.weights[j]
            for i, val in enumerate(_project_cubic(*C, *cosines[j])):
                dc[i] += np.bincount(vj, weights=val * w, minlength=n)

    normals_a, pdir1, pdir2 = _stack(normals), _stack(d1), _stack(d2)
    dcurv = np.stack(dc, axis=1)
    feature = _feature_size(k1, k2, point_areas > 0, radius)
    stack = np.concatenate([normals_a, pdir1, pdir2])
    offsets = np.concatenate([_dot(normals, cols), _dot(d1, cols), _dot(d2, cols)])
    sq = _dot(cols, cols)
    for arr in (normals_a, pdir1, pdir2, k1, k2, dcurv, point_areas, stack, offsets, sq):
        arr.flags.writeable = False
    return Curvature(normals_a, pdir1, pdir2, k1, k2, dcurv, point_areas, feature, stack, offsets, sq)


def _feature_size(k1: np.ndarray, k2: np.ndarray, used: np.ndarray, radius: float) -> float:
    """1% of 1 / (10th percentile of |k|), capped at 5% of the bounding radius (rtsc).

    rtsc samples 500 random vertices; all used vertices are taken here, so
    the value is deterministic and identical for a mesh and a scaled copy.
    """
    samples = np.abs(np.concatenate([k1[used], k2[used]]))
    cap = 0.05 * float(radius)
    if samples.size == 0:
        return cap
    which = int(0.1 * samples.size)
    tenth = float(np.partition(samples, which)[which])
    if not tenth > 0:
        return cap
    return min(0.01 / tenth, cap)
