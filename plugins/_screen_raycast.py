"""First hits of a few camera rays on a mesh without building a BVH: a screen grid, then Möller–Trumbore.

A stroke on a freshly posed figure casts a few hundred rays against a mesh
seen once; Open3D's scene would first build its BVH, O(m log m) with a large
constant (280 ms at 345,928 faces), for rays that touch a few hundred faces.
Here every ray starts at the camera's eye, so the faces can be culled on
screen instead, in a few O(m) numpy passes (docs/sketching.md, "Ray casting"):

1. The vertices are projected with the camera. A face wholly in front of the
   eye projects inside the 2D box of its projected corners (a perspective
   map keeps segments straight where the depth is positive); a face wholly
   behind it cannot be hit (every camera ray moves forward); a face that
   crosses the eye's plane has no bounded projection and is tried against
   every ray.
2. The rectangle of the rays' pixels is cut into square cells about the
   size of a projected face; summed-area tables of the cells that hold a
   ray (a coarse one, then the cells') keep only the faces whose box covers
   one of them.
3. Those faces are expanded (``np.repeat``) to the cells their boxes cover
   and joined to the rays of each cell (rays sorted by cell, ``searchsorted``).
4. Each candidate (ray, face) pair gets the exact Möller–Trumbore test in
   float64 (both facings, t > 0), and each ray keeps its nearest hit.

The answer is the one a BVH gives: culling only drops pairs that cannot
meet, and each ray also marks the cells within a margin of its pixel, so
rounding never drops one. Hit points are as exact as the float64 arithmetic
(Open3D's scene works in float32).
"""

from __future__ import annotations

import weakref

import numpy as np

from sdeform.compiled import setup_kernel

#: Face boxes are widened by this many pixels, so a ray through a box's edge stays a candidate.
BOX_MARGIN = 1e-3
#: Cells are the typical projected face size, clamped to this range (pixels) ...
MIN_CELL, MAX_CELL = 1.0, 64.0
#: ... estimated on at most this many faces.
CELL_SAMPLE = 4096
#: The grid has at most this many cells a side (cell numbers are int16) and in all (its table's size).
MAX_SIDE, MAX_CELLS = 16384, 1 << 22
#: Faces are first culled on a grid of this many by this many cells (a power of two).
COARSE = 8
#: Beyond this many candidate (ray, face) pairs the grid gives up (a BVH pays off there, and the
#: exact test's arrays would take hundreds of MB): a camera inside a dense mesh, thousands of rays.
MAX_PAIRS = 1 << 20


def first_hits_from_eye(vertices, faces, camera, directions, pixels) -> tuple[np.ndarray, np.ndarray] | None:
    """Distance (r,) float64 (inf for a miss) and face (r,) int64 (-1) of the first hit of each camera ray,
    or None if that takes more than ``MAX_PAIRS`` candidate pairs.

    Parameters
    ----------
    vertices : (n, 3) float64 mesh vertices.
    faces : (m, 3) int mesh faces.
    camera : sdeform.Camera; every ray starts at ``camera.eye``.
    directions : (r, 3) float64 unit directions of the rays.
    pixels : (r, 2) float64 pixels the rays go through, anywhere on the
        camera's image plane (``camera.project(eye + directions)``, so
        every ray must point forward); a ray is only tested against the
        faces whose projection covers its pixel.
    """
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    r = len(directions)
    distance = np.full(r, np.inf)
    triangle = np.full(r, -1, dtype=np.int64)
    if r == 0:
        return distance, triangle
    eye = np.asarray(camera.eye, dtype=np.float64)
    # Vertices relative to the eye, one row per coordinate (3, n): rows are what both steps read.
    relative = np.subtract(np.asarray(vertices, dtype=np.float64).T, eye[:, None], order="C")
    pairs = candidate_pairs(relative, np.asarray(faces), camera, pixels)
    if pairs is None:
        return None
    ray, face = pairs
    if len(ray) == 0:
        return distance, triangle
    t = moller_trumbore(relative, np.take(faces, face, axis=0), np.take(directions, ray, axis=0))
    hit = np.isfinite(t)
    ray, face, t = ray[hit], face[hit], t[hit]
    order = np.lexsort((t, ray))
    first = order[np.concatenate([[True], ray[order][1:] != ray[order][:-1]])] if len(order) else order
    distance[ray[first]] = t[first]
    triangle[ray[first]] = face[first]
    return distance, triangle


def candidate_pairs(relative, faces, camera, pixels) -> tuple[np.ndarray, np.ndarray] | None:
    """(ray, face) int64 index pairs (p,) whose face could meet the ray through the pixel
    (None if there would be more than ``MAX_PAIRS``).

    ``relative`` (3, n) are the vertices minus the eye, by rows; ``pixels``
    (r, 2) are finite. Every pair that meets is among them (steps 1 to 3 of
    the module's docstring); some that do not are too, for the exact test.
    """
    right, up, forward = camera.basis
    depth = _dot(forward, relative)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        x = camera.focal * _dot(right, relative) / depth + 0.5 * camera.width
        y = -camera.focal * _dot(up, relative) / depth + 0.5 * camera.height
    # Corners as rows (3, m): the per-face extremes are then three contiguous rows,
    # ten times faster than a reduction over the columns of an (m, 3) array.
    corners = _corners_of(faces)
    crossing = np.zeros(0, dtype=np.int64)
    front = None
    if not (depth > 0).all():
        nearest, farthest = _corner_extremes(np.take(depth, corners))
        crossing = np.flatnonzero((nearest <= 0) & (farthest > 0))
        front = np.flatnonzero(nearest > 0)
        corners = corners[:, front]
    r = len(pixels)

    # The grid covers the rays' pixels (not the image: a pixel may lie anywhere).
    origin = pixels.min(axis=0) - 2 * BOX_MARGIN
    extent = pixels.max(axis=0) + 2 * BOX_MARGIN - origin
    cell = max(_cell_size(x, y, corners), float(extent.max()) / MAX_SIDE,
               float(np.sqrt(extent[0] * extent[1] / MAX_CELLS)))
    nx, ny = (int(e // cell) + 1 for e in extent)
    # Cells of the vertices, clipped one cell beyond the grid on each side (-1 and n):
    # a box clipped there still covers the cells it covers inside the grid. (A vertex
    # in the eye's plane may have no pixel; no face left in ``corners`` uses it.)
    with np.errstate(invalid="ignore"):
        vertex_cx = np.clip(np.floor((x - origin[0]) / cell), -1, nx).astype(np.int16)
        vertex_cy = np.clip(np.floor((y - origin[1]) / cell), -1, ny).astype(np.int16)
    cx0, cx1, cy0, cy1 = _face_cell_boxes(vertex_cx, vertex_cy, corners)

    # A ray marks the cells within BOX_MARGIN of its pixel (up to four), so a pixel
    # on a cell's border still meets a face whose box ends there.
    ray_cell_x = ((pixels[:, 0, None] + [-BOX_MARGIN, BOX_MARGIN] - origin[0]) // cell).astype(np.int64)
    ray_cell_y = ((pixels[:, 1, None] + [-BOX_MARGIN, BOX_MARGIN] - origin[1]) // cell).astype(np.int64)
    marked = np.repeat(ray_cell_y, 2, axis=1).ravel() * nx + np.tile(ray_cell_x, 2).ravel()
    marks = np.unique(marked * r + np.repeat(np.arange(r), 4), sorted=True)  # (cell, ray), sorted by cell
    mark_cell, mark_ray = marks // r, marks % r
    mark_cx, mark_cy = mark_cell % nx, mark_cell // nx

    # Keep the faces whose box covers a marked cell: first on a grid of COARSE x COARSE
    # cells (a small table, cheap to look up for every face), then on the cells; before
    # either, the boxes must meet the marked cells' bounding box (int16 comparisons).
    low_x, high_x, low_y, high_y = mark_cx.min(), mark_cx.max(), mark_cy.min(), mark_cy.max()
    keep = np.flatnonzero((cx0 <= high_x) & (cx1 >= low_x) & (cy0 <= high_y) & (cy1 >= low_y))
    cx0, cx1 = np.clip(cx0[keep], low_x, high_x), np.clip(cx1[keep], low_x, high_x)
    cy0, cy1 = np.clip(cy0[keep], low_y, high_y), np.clip(cy1[keep], low_y, high_y)
    shift = COARSE.bit_length() - 1
    covered = _covers_marked(mark_cx >> shift, mark_cy >> shift, cx0 >> shift, cx1 >> shift,
                             cy0 >> shift, cy1 >> shift)
    keep, cx0, cx1, cy0, cy1 = (a[covered] for a in (keep, cx0, cx1, cy0, cy1))
    covered = _covers_marked(mark_cx, mark_cy, cx0, cx1, cy0, cy1)
    keep = keep[covered]
    kept_faces = keep if front is None else front[keep]
    cx0, cy0 = cx0[covered].astype(np.int64), cy0[covered].astype(np.int64)
    width_cells = cx1[covered].astype(np.int64) - cx0 + 1
    n_cells = width_cells * (cy1[covered].astype(np.int64) - cy0 + 1)

    # A face covering more cells than there are rays is cheaper tried against every ray.
    large = n_cells > r
    dense = np.concatenate([crossing, kept_faces[large]])
    small = ~large
    kept_faces, n_cells, cx0, cy0, width_cells = (a[small] for a in (kept_faces, n_cells, cx0, cy0, width_cells))
    if len(dense) * r + n_cells.sum() > MAX_PAIRS:  # the expansion below, before the pairs
        return None

    # Expand each face to its cells: the k-th cell of a face is (cx0 + k % w, cy0 + k // w).
    entry_face = np.repeat(np.arange(len(kept_faces)), n_cells)
    k = np.arange(len(entry_face)) - np.repeat(np.cumsum(n_cells) - n_cells, n_cells)
    w = width_cells[entry_face]
    entry_cell = (cy0[entry_face] + k // w) * nx + cx0[entry_face] + k % w

    # Join with the rays that marked each cell.
    first = np.searchsorted(mark_cell, entry_cell, side="left")
    count = np.searchsorted(mark_cell, entry_cell, side="right") - first
    if len(dense) * r + count.sum() > MAX_PAIRS:
        return None
    pair_entry = np.repeat(np.arange(len(entry_cell)), count)
    offset = np.arange(len(pair_entry)) - np.repeat(np.cumsum(count) - count, count)
    pair_ray = mark_ray[first[pair_entry] + offset]
    pair_face = kept_faces[entry_face[pair_entry]]

    if len(dense):
        pair_ray = np.concatenate([pair_ray, np.tile(np.arange(r), len(dense))])
        pair_face = np.concatenate([pair_face, np.repeat(dense, r)])
    return pair_ray.astype(np.int64), pair_face.astype(np.int64)


def moller_trumbore(relative, triangles, directions) -> np.ndarray:
    """(p,) float64 ray parameter t > 0 where ray p meets triangle p (inf where it does not).

    ``relative`` (3, n) are vertices relative to the rays' common origin (by rows),
    ``triangles`` (p, 3) vertex indices and ``directions`` (p, 3) the rays'.
    Both facings count, as in Open3D's scene; a ray in the triangle's plane
    (zero determinant) misses it. Written out by coordinates: ``np.cross``
    on (p, 3) arrays took most of the time.
    """
    # v0 and the edges e1 = v1 - v0, e2 = v2 - v0, one coordinate array each.
    corners = np.ascontiguousarray(triangles.T)
    ax, ay, az = (np.take(c, corners[0]) for c in relative)
    e1x, e1y, e1z = (np.take(c, corners[1]) - a for c, a in zip(relative, (ax, ay, az)))
    e2x, e2y, e2z = (np.take(c, corners[2]) - a for c, a in zip(relative, (ax, ay, az)))
    dx, dy, dz = directions[:, 0], directions[:, 1], directions[:, 2]
    px, py, pz = dy * e2z - dz * e2y, dz * e2x - dx * e2z, dx * e2y - dy * e2x  # d x e2
    det = e1x * px + e1y * py + e1z * pz
    # s = origin - v0 = -v0; q = s x e1
    qx, qy, qz = az * e1y - ay * e1z, ax * e1z - az * e1x, ay * e1x - ax * e1y
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / det
        u = -(ax * px + ay * py + az * pz) * inverse
        v = (dx * qx + dy * qy + dz * qz) * inverse
        t = (e2x * qx + e2y * qy + e2z * qz) * inverse
        meets = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(meets, t, np.inf)


#: (3, m) corner rows of the last few face arrays, by the array's id (with a weak reference to it):
#: a posed figure is a new mesh each time but shares its faces with the rest mesh.
_CORNERS: dict = {}
_KEPT_CORNERS = 4


def _corners_of(faces) -> np.ndarray:
    """(3, m) the faces' corners as rows, read-only (cached per face array)."""
    hit = _CORNERS.get(id(faces))
    if hit is not None and hit[0]() is faces:
        return hit[1]
    corners = np.ascontiguousarray(np.asarray(faces).T)
    corners.flags.writeable = False
    try:
        ref = weakref.ref(faces)
    except TypeError:  # not an ndarray (a list): nothing to key on
        return corners
    while len(_CORNERS) >= _KEPT_CORNERS:
        del _CORNERS[next(iter(_CORNERS))]
    _CORNERS[id(faces)] = (ref, corners)
    return corners


def _covers_marked(mark_x, mark_y, x0, x1, y0, y1) -> np.ndarray:
    """(f,) bool: the cell box [x0, x1] x [y0, y1] (inclusive, in the grid) of each face holds a marked cell.

    A summed-area table of the marked cells answers each box with four look-ups.
    """
    if len(x0) == 0:
        return np.zeros(0, dtype=bool)
    stride = int(max(x1.max(), mark_x.max())) + 2
    rows = int(max(y1.max(), mark_y.max())) + 2
    table = np.zeros((rows, stride), dtype=np.int32)
    table[mark_y + 1, mark_x + 1] = 1
    table = table.cumsum(axis=0, dtype=np.int32).cumsum(axis=1, dtype=np.int32).ravel()
    left, right = x0.astype(np.int32), x1.astype(np.int32) + 1
    top, bottom = y0.astype(np.int32) * stride, (y1.astype(np.int32) + 1) * stride
    return (table[bottom + right] - table[top + right] - table[bottom + left] + table[top + left]) > 0


def _dot(axis, rows) -> np.ndarray:
    """(n,) dot products of the (3,) ``axis`` with the columns of ``rows`` (3, n).

    Written out rather than ``axis @ rows``: OpenBLAS threads that spin
    after a matrix product slowed the steps after it threefold on a busy
    machine.
    """
    return axis[0] * rows[0] + axis[1] * rows[1] + axis[2] * rows[2]


def _face_cell_boxes(vertex_cx, vertex_cy, corners) -> tuple:
    """(cx0, cx1, cy0, cy1) (m,) int16: the smallest and largest cell of each face's corners in x and y
    (compiled: one pass over the corners; else numpy's gathers, the same integers)."""
    kernel = setup_kernel("face_cell_boxes", vertex_cx.shape[0])
    if kernel is not None:
        return kernel(vertex_cx, vertex_cy, corners)
    return _corner_extremes(np.take(vertex_cx, corners)) + _corner_extremes(np.take(vertex_cy, corners))


def _corner_extremes(values) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest (m,) of the three rows of ``values`` (3, m)."""
    return (np.minimum(np.minimum(values[0], values[1]), values[2]),
            np.maximum(np.maximum(values[0], values[1]), values[2]))


def _cell_size(x, y, corners) -> float:
    """Cell side in pixels: about the median projected face box (on a sample of faces), so a face covers a few cells."""
    if corners.shape[1] == 0:
        return MAX_CELL
    sample = corners[:, ::max(1, corners.shape[1] // CELL_SAMPLE)]
    sx, sy = np.take(x, sample), np.take(y, sample)
    extent = np.maximum(np.ptp(sx, axis=0), np.ptp(sy, axis=0))
    extent = extent[np.isfinite(extent)]
    if len(extent) == 0:
        return MAX_CELL
    return float(np.clip(np.median(extent), MIN_CELL, MAX_CELL))
