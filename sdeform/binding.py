"""Binding vertices to a frame field and reconstructing them (thesis 5.2, docs/math.md, Binding and reconstruction).

Every vertex bound to a curve falls in one *group* with its own 7x3 matrix
built from the deformed frames, and carries 7 features
``f = (1, beta, gamma, r, r*beta, r*gamma, alpha_fixed)``; its deformed
position is ``f @ M[group]``. Groups:

* ``0``: the start side, moved rigidly with the first frame;
* ``1 .. K-1``: slab k = group-1 between planes pi_k and pi_{k+1}, with the
  stretch ratio r of equation 5.4 (``alpha_fixed = 0``);
* ``K``: the end side, moved rigidly with the last frame;
* ``K+1``: vertices this curve does not move;
* ``K+2+i``: vertices carried rigidly by frame ``carried_frames[i]`` (the
  descendants of a child curve attached at that control point).

The kernel computes *displacements*: ``f @ (M[group] - M_rest[group])``,
since ``f @ M_rest`` is the rest position by construction. So an unedited
curve (or any group whose frame did not change) displaces by exactly zero,
and the products run in float32 (half the memory traffic of float64, which
is what the update's time is) with errors proportional to the motion, not
to the coordinates. Bound vertices are stored sorted by group, so one update
is one small product per group into contiguous slices, then one gather into
vertex order.
Slab vertices whose distance to the next plane is degenerate (inside a bend,
past the planes' intersection) keep their alpha instead of a ratio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .compiled import frame_kernel, setup_kernel
from .frames import FrameField

N_FEATURES = 7


@dataclass(frozen=True)
class Binding:
    """Per-curve setup: vertices sorted by group with their features.

    Attributes
    ----------
    order : (n,) int64 vertex index at each sorted position.
    inverse : (n,) intp sorted position of each vertex (``order[inverse] == arange(n)``).
    bounds : (K+3,) int64 group start offsets into the sorted arrays.
    groups : (n,) int32 group of each sorted position.
    features : (n, 7) float32 sorted features, stored by column (Fortran order): the per-frame sum
        reads them by column (``posesum.Support``), over the whole binding without a copy.
    rest_matrices : (G, 7, 3) float64 group matrices of the rest frames.
    n_frames : K.
    carried_frames : (c,) int64 frame index of each carried group.
    """

    order: np.ndarray
    inverse: np.ndarray
    bounds: np.ndarray
    groups: np.ndarray
    features: np.ndarray
    rest_matrices: np.ndarray
    n_frames: int
    carried_frames: np.ndarray

    @property
    def identity_group(self) -> int:
        return self.n_frames + 1

    def vertices_in(self, group_lo: int, group_hi: int) -> np.ndarray:
        """Vertex indices in groups [group_lo, group_hi)."""
        return self.order[self.bounds[group_lo]:self.bounds[group_hi]]


def nearest_origin(points: np.ndarray, origins: np.ndarray, chunk: int = 512, compiled: bool | None = None) -> np.ndarray:
    """(n,) index of the nearest of a few (K ~ 200) ``origins`` to each point.

    Exact in float64: the smallest ``(x0 - p0)^2 + (x1 - p1)^2 + (x2 - p2)^2``, the lowest index
    among equal ones, compiled (runs of about 1.5 sqrt(K) consecutive origins bounded by spheres:
    only the runs that could hold a nearer origin are searched, a few of them along a curve) or
    in numpy (``compiled=False``, or without numba: the same sums, ``chunk`` points at a time,
    and the same answer). Each point's answer depends on that point alone, so a binding's rows
    never depend on which rows share a call.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    origins = np.ascontiguousarray(origins, dtype=np.float64)
    n = points.shape[0]
    out = np.empty(n, dtype=np.intp)
    if n == 0:
        return out
    kernel = setup_kernel("nearest_origin", n, compiled)
    if kernel is not None and np.isfinite(origins).all() and np.isfinite(points).all():
        run = int(np.clip(1.5 * np.sqrt(len(origins)), 16, 128))  # the speed's best balance, not the answer's
        kernel(points, np.ascontiguousarray(origins.T), run, out)
        return out
    for s in range(0, n, chunk):
        x = points[s:s + chunk]
        d = np.subtract.outer(x[:, 0], origins[:, 0])
        d *= d
        for c in (1, 2):
            e = np.subtract.outer(x[:, c], origins[:, c])
            e *= e
            d += e
        np.argmin(d, axis=1, out=out[s:s + chunk])
    return out


def assign_slabs(points: np.ndarray, frames: FrameField, compiled: bool | None = None) -> np.ndarray:
    """(n,) group of each point among 0 (before pi_0) .. K (after pi_{K-1}).

    The nearest frame origin p_j decides between the slabs on either side of
    pi_j by the sign of the point's distance to pi_j.
    """
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    j = nearest_origin(points, frames.positions, compiled=compiled)
    # (x - p_j).u_j as x.u_j - p_j.u_j: no (n, 3) difference; written out by coordinates, so each
    # point's side depends on that point alone (as its nearest origin does)
    points = np.asarray(points, dtype=np.float64)
    u, p = frames.u, frames.positions
    uj = u[j]
    side = points[:, 0] * uj[:, 0] + points[:, 1] * uj[:, 1]
    side += points[:, 2] * uj[:, 2]
    side -= (p[:, 0] * u[:, 0] + p[:, 1] * u[:, 1] + p[:, 2] * u[:, 2])[j]
    # slab j (group j+1) in front of pi_j, slab j-1 behind it: group 0 is the
    # start side (behind pi_0), group K the end side (in front of pi_{K-1})
    group = j + 1
    group -= side < 0
    return group


def bind_vertices(vertices: np.ndarray, frames: FrameField, roi, start, end, carried=(),
                  compiled: bool | None = None, previous: tuple | None = None) -> Binding:
    """Bind a curve's vertices to its rest frame field.

    Parameters
    ----------
    vertices : (n, 3) float64 rest positions of the whole mesh.
    frames : the rest frame field (K frames).
    roi : (a,) int vertex indices deformed by the frames (ROI owned by the curve).
    start, end : (b,), (c,) int vertex indices moved rigidly with the first / last frame.
    carried : sequence of (frame index, (d,) int vertex indices) moved rigidly
        with that frame; they take precedence over roi, start and end.
        Every other vertex is left where it is.
    compiled : the features' compiled pass (True) or numpy's (False): the same bits; by default
        compiled where numba is there.
    previous : (binding, its vertices, its (n,) bool roi mask) of an earlier binding to these very
        ``frames``: the vertices whose position and group did not change keep their features, and
        those of its ROI still in the ROI at the same position their slab. The result is the
        binding made from scratch, bit for bit: every vertex's slab and features depend on its
        position and group alone (nearest origins, sides and local coordinates row by row).
    """
    n = vertices.shape[0]
    K = frames.n_frames
    roi = np.asarray(roi, dtype=np.int64)
    group = np.full(n, K + 1, dtype=np.int64)
    group[np.asarray(start, dtype=np.int64)] = 0
    group[np.asarray(end, dtype=np.int64)] = K
    if previous is not None:
        old, old_vertices, old_roi = previous
        old_group = old.groups[old.inverse]
        same = np.ones(n, dtype=bool) if old_vertices is vertices else _same_rows(vertices, old_vertices)
        # an old ROI vertex's group is its slab unless it was carried
        kept = roi[old_roi[roi] & same[roi] & (old_group[roi] <= K)]
        group[kept] = old_group[kept]
        fresh = roi[~(old_roi[roi] & same[roi] & (old_group[roi] <= K))]
        group[fresh] = assign_slabs(np.take(vertices, fresh, axis=0), frames, compiled)
    else:  # (numpy's take of rows: about four times faster than indexing them, 1 ms at 120,000)
        group[roi] = assign_slabs(np.take(vertices, roi, axis=0), frames, compiled)
    carried_frames = np.array([int(k) for k, _ in carried], dtype=np.int64)
    for i, (_, idx) in enumerate(carried):
        group[np.asarray(idx, dtype=np.int64)] = K + 2 + i
    G = K + 2 + len(carried_frames)
    order, inverse, groups, bounds = _sort_by_group(group, G, compiled)

    # Local coordinates of every moved vertex in its group's frame: (alpha, beta,
    # gamma) along (u, v, w) and, for slabs, the rest width d_rest (equation
    # 5.4), which is affine in the vertex as well; then the features. Row by
    # row, each from its own vertex and group only (compiled, or by groups in numpy: the same bits).
    features = _FeatureMaker(vertices, frames, carried_frames, compiled)
    if previous is None:
        feats = features(order, groups, bounds)
    else:
        changed = (group != old_group) | ~same
        if not np.array_equal(old.carried_frames, carried_frames):  # the carried groups' frames moved
            changed |= (group >= K + 2) | (old_group >= K + 2)
        rows = np.flatnonzero(changed)
        # each sorted row from the old sorted row of its vertex: both orders run by group, then
        # vertex, so for the groups that stayed this gather reads the old rows in sequence
        gather = setup_kernel("gather_rows", n, compiled)
        if gather is not None:
            feats = np.empty((n, N_FEATURES), dtype=np.float32, order="F")
            gather(old.features, old.inverse, order, feats)
        else:
            feats = np.asfortranarray(np.take(old.features, np.take(old.inverse, order), axis=0))
        if rows.size:
            feats[inverse[rows]] = features.of_rows(rows, group[rows])
    # The identity group keeps zero features: it never moves.
    rest_matrices = group_matrices(frames, carried_frames)
    for arr in (order, inverse, bounds, groups, feats, rest_matrices, carried_frames):
        arr.flags.writeable = False
    return Binding(order, inverse, bounds, groups, feats, rest_matrices, K, carried_frames)


def _sort_by_group(group: np.ndarray, n_groups: int, compiled) -> tuple:
    """(order, inverse, groups, bounds) of the vertices sorted by group, stably (a counting sort
    compiled, else numpy's: the same arrays)."""
    kernel = setup_kernel("sort_by_group", group.shape[0], compiled)
    if kernel is not None:
        return kernel(group, n_groups)
    # A stable argsort of 16-bit keys is a radix sort in numpy: several times
    # faster than sorting int64.
    key = group.astype(np.int16) if n_groups < 2**15 else group
    order = np.argsort(key, kind="stable")
    groups = group[order].astype(np.int32)
    bounds = np.searchsorted(groups, np.arange(n_groups + 1)).astype(np.int64)
    inverse = np.empty(group.shape[0], dtype=np.intp)  # np.take converts any other index type per call
    inverse[order] = np.arange(group.shape[0])
    return order, inverse, groups, bounds


def _same_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) bool: rows of two (n, 3) float64 arrays with the same bits."""
    a = np.ascontiguousarray(a, dtype=np.float64).view(np.int64)
    b = np.ascontiguousarray(b, dtype=np.float64).view(np.int64)
    same = a[:, 0] == b[:, 0]
    same &= a[:, 1] == b[:, 1]
    same &= a[:, 2] == b[:, 2]
    return same


class _FeatureMaker:
    """The features of given rows (vertex, group) for one rest frame field and carried frames:
    compiled row by row, or in numpy group by group (the same bits)."""

    def __init__(self, vertices: np.ndarray, frames: FrameField, carried_frames: np.ndarray, compiled):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.K = frames.n_frames
        self.carried_frames = carried_frames
        self.T = local_maps(frames)
        chord = np.linalg.norm(frames.positions[1:] - frames.positions[:-1], axis=1)
        self.threshold = 0.05 * np.maximum(chord, 1e-300)
        self.kernel = setup_kernel("binding_features", self.vertices.shape[0], compiled)

    def __call__(self, order: np.ndarray, groups: np.ndarray, bounds: np.ndarray) -> np.ndarray:
        """(r, 7) float32 features of vertices ``order`` whose ``groups`` are sorted (``bounds``), stored
        by column (``Binding.features``)."""
        out = np.empty((order.shape[0], N_FEATURES), dtype=np.float32, order="F")
        if self.kernel is not None:
            self.kernel(self.vertices, order, groups, self.T, _frame_of(self.K, self.carried_frames),
                        self.threshold, self.K, out)
        else:
            _features_numpy(self.vertices[order], self.T, bounds.tolist(), groups, self.carried_frames,
                            self.threshold, out)
        return out

    def of_rows(self, rows: np.ndarray, groups: np.ndarray) -> np.ndarray:
        """(r, 7) float32 features of vertices ``rows`` in ``groups`` (any order)."""
        if self.kernel is not None:
            return self(rows, groups, None)
        by = np.argsort(groups, kind="stable")
        G = self.K + 2 + len(self.carried_frames)
        bounds = np.searchsorted(groups[by], np.arange(G + 1))
        out = np.empty((rows.shape[0], N_FEATURES), dtype=np.float32)
        out[by] = self(rows[by], groups[by], bounds)
        return out


def _frame_of(n_frames: int, carried_frames) -> np.ndarray:
    """(G,) int64 the frame whose local coordinates each group's features are in (the identity
    group's 0 is unused)."""
    K = n_frames
    return np.array([0, *range(K - 1), K - 1, 0, *np.asarray(carried_frames).tolist()], dtype=np.int64)


def _features_numpy(x: np.ndarray, T: np.ndarray, bounds: list, groups: np.ndarray, carried_frames,
                    threshold: np.ndarray, out: np.ndarray) -> None:
    """:func:`sdeform._setup_jit.binding_features` in numpy, group by group on the sorted rows ``x``
    (the same operations in the same order: the same bits)."""
    K = T.shape[0]
    loc = _local_coordinates(x, T, bounds, carried_frames, affine=True)
    out[:] = 0.0
    # Rigid groups: coordinates in the first / last / carrying frame.
    for g in (0, K, *range(K + 2, len(bounds) - 1)):
        s, e = bounds[g], bounds[g + 1]
        out[s:e, 0] = 1.0
        out[s:e, 1] = loc[s:e, 1]
        out[s:e, 2] = loc[s:e, 2]
        out[s:e, 6] = loc[s:e, 0]
    # Slabs: coordinates in frame k plus the stretch ratio r (equation 5.4).
    s, e = bounds[1], bounds[K]
    alpha, beta, gamma, d_rest = loc[s:e].T
    stretch = d_rest > threshold[groups[s:e] - 1]
    r = np.where(stretch, alpha / np.where(stretch, d_rest, 1.0), 0.0)
    np.stack([np.broadcast_to(1.0, r.shape), beta, gamma, r, r * beta, r * gamma, np.where(stretch, 0.0, alpha)],
             axis=1, out=out[s:e], casting="same_kind")


def _local_coordinates(x: np.ndarray, T: np.ndarray, bounds: list, carried_frames, affine: bool) -> np.ndarray:
    """(n, 4) ``x @ T[k]`` (plus the offset row if ``affine``) for sorted rows ``x``, with k
    each group's frame, group by group over contiguous slices; the identity group stays zero.
    Written out by coordinates (``x0 T0 + x1 T1 + x2 T2 + T3``, in that order), not a matrix
    product: every row gets the bits the compiled binding pass gives it, whatever rows share
    its slice."""
    K = T.shape[0]
    frame_of = _frame_of(K, carried_frames).tolist()
    out = np.zeros((x.shape[0], 4), dtype=np.float64)
    for g, k in enumerate(frame_of):
        s, e = bounds[g], bounds[g + 1]
        if e > s and g != K + 1:
            x0, x1, x2 = x[s:e, 0], x[s:e, 1], x[s:e, 2]
            for c in range(4):
                col = x0 * T[k, 0, c]
                col += x1 * T[k, 1, c]
                col += x2 * T[k, 2, c]
                if affine:
                    col += T[k, 3, c]
                out[s:e, c] = col
    return out


def local_maps(frames: FrameField) -> np.ndarray:
    """(K, 4, 4) affine maps ``[x, 1] @ T[k]`` -> (alpha, beta, gamma, d_rest) in frame k.

    alpha, beta, gamma are the coordinates of x - p_k along u_k, v_k, w_k;
    d_rest = (A_k - beta B_k - gamma C_k) / D_k is the rest distance from x
    to plane pi_{k+1} along u_k (equation 5.4), defined for k < K-1 (the
    last frame's column is zero).
    """
    p, u, v, w = frames.positions, frames.u, frames.v, frames.w
    K = frames.n_frames
    T = np.zeros((K, 4, 4))
    for c, axis in enumerate((u, v, w)):
        T[:, :3, c] = axis
        T[:, 3, c] = -dot_rows(p, axis)
    A, B, C, D = slab_terms(frames)
    T[:-1, :3, 3] = -(B[:, None] * v[:-1] + C[:, None] * w[:-1]) / D[:, None]
    T[:-1, 3, 3] = (A - B * T[:-1, 3, 1] - C * T[:-1, 3, 2]) / D
    return T


def slab_terms(frames: FrameField):
    """Per-slab A, B, C, D (K-1,) of docs/math.md (Binding and reconstruction), with D kept away from zero.

    Each a dot product of rows summed ``(x0 y0 + x1 y1) + x2 y2``, as the compiled group matrices
    sum them (``np.einsum`` sums in an order of its own that depends on the CPU)."""
    p, u, v, w = frames.positions, frames.u, frames.v, frames.w
    un = u[1:]
    A = dot_rows(p[1:] - p[:-1], un)
    B = dot_rows(v[:-1], un)
    C = dot_rows(w[:-1], un)
    D = dot_rows(u[:-1], un)
    D = np.where(np.abs(D) < D_FLOOR, np.copysign(D_FLOOR, D), D)
    return A, B, C, D


#: The smallest |D| of a slab (``slab_terms``): a slab whose planes are nearly orthogonal to its axis.
D_FLOOR = 1e-6


def dot_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) the dot products of the rows of two (k, 3) arrays, summed ``(a0 b0 + a1 b1) + a2 b2``."""
    return (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]) + a[:, 2] * b[:, 2]


def group_matrices(frames: FrameField, carried_frames=(), compiled: bool | None = None) -> np.ndarray:
    """(K+2+c, 7, 3) matrices of every group for the (deformed) frames (compiled when numba is there:
    a drag event asks for its curve's, and numpy's dozen assignments and the slab terms cost about
    0.05 ms; the same bits, ``compiled=False`` the reference)."""
    K = frames.n_frames
    p, u, v, w = frames.positions, frames.u, frames.v, frames.w
    carried_frames = np.asarray(carried_frames, dtype=np.int64)
    M = np.zeros((K + 2 + len(carried_frames), N_FEATURES, 3), dtype=np.float64)
    kernel = frame_kernel("fill_group_matrices", compiled)
    if kernel is not None:
        kernel(*(np.ascontiguousarray(a, dtype=np.float64) for a in (p, u, v, w, frames.u_axis)), carried_frames,
               D_FLOOR, M)
        return M  # the identity group K+1 stays zero
    rigid = np.concatenate([[0, K, ], K + 2 + np.arange(len(carried_frames))]).astype(np.int64)
    frame = np.concatenate([[0, K - 1], carried_frames]).astype(np.int64)
    A, B, C, D = slab_terms(frames)
    M[rigid, 0], M[rigid, 1], M[rigid, 2], M[rigid, 6] = p[frame], v[frame], w[frame], frames.u_axis[frame]
    M[1:K, 0] = p[:-1]
    M[1:K, 1] = v[:-1]
    M[1:K, 2] = w[:-1]
    M[1:K, 3] = (A / D)[:, None] * u[:-1]
    M[1:K, 4] = -(B / D)[:, None] * u[:-1]
    M[1:K, 5] = -(C / D)[:, None] * u[:-1]
    M[1:K, 6] = frames.u_axis[:-1]  # alpha_fixed: scaled along like the slab's stretch
    return M  # the identity group K+1 stays zero


def direction_features(binding: Binding, frames: FrameField, directions: np.ndarray) -> np.ndarray:
    """(n, 7) float32 sorted features of the derivative along each vertex's rest direction.

    Within its group a vertex's position is ``f(x) @ M``, so the deformation
    maps a rest direction d at x to ``J d = (df/dx . d) @ M``, and
    ``(df/dx . d) @ M_rest = d``. These are those derivatives: for rigid
    groups ``(0, d.v, d.w, 0, 0, 0, d.u)`` in the group's frame; for a slab
    vertex that stretches, the derivative of ``r = alpha / d_rest`` and its
    products too. The pose sum's displacement of them gives ``J d - d``,
    carried through the frames like the positions (docs/editor.md: shading normals
    without recomputing them from the triangles).

    ``frames`` are the rest frames the binding was built with; ``directions``
    (n, 3) are in vertex order.
    """
    K = binding.n_frames
    n = binding.order.shape[0]
    b = binding.bounds.tolist()
    d = np.asarray(directions, dtype=np.float64)[binding.order]
    # (d alpha, d beta, d gamma, d d_rest): the linear part of the same maps
    dloc = _local_coordinates(d, local_maps(frames), b, binding.carried_frames, affine=False)
    out = np.zeros((n, N_FEATURES), dtype=np.float32)
    out[:, 1] = dloc[:, 1]
    out[:, 2] = dloc[:, 2]
    out[:, 6] = dloc[:, 0]
    out[b[K + 1]:b[K + 2]] = 0.0  # the identity group never moves
    s, e = b[1], b[K]
    f = binding.features[s:e].astype(np.float64)
    k = binding.groups[s:e] - 1
    beta, gamma, r, alpha_fixed = f[:, 1], f[:, 2], f[:, 3], f[:, 6]
    A, B, C, D = slab_terms(frames)
    d_rest = (A[k] - beta * B[k] - gamma * C[k]) / D[k]
    # Which slot holds alpha: r (stretching) or alpha_fixed. Features alone
    # tell, except where alpha is 0 in both; there bind_vertices' rule decides.
    chord = np.linalg.norm(frames.positions[1:] - frames.positions[:-1], axis=1)
    stretch = np.where((r != 0) | (alpha_fixed != 0), alpha_fixed == 0,
                       d_rest > (0.05 * np.maximum(chord, 1e-300))[k])
    da, db, dg = dloc[s:e, 0], dloc[s:e, 1], dloc[s:e, 2]
    dr = np.where(stretch, (da - r * dloc[s:e, 3]) / np.where(stretch, d_rest, 1.0), 0.0)
    out[s:e, 3] = dr
    out[s:e, 4] = dr * beta + r * db
    out[s:e, 5] = dr * gamma + r * dg
    out[s:e, 6] = np.where(stretch, 0.0, da)
    out.flags.writeable = False
    return out
