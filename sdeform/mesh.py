"""Triangle meshes: validated, read-only arrays with lazily cached topology."""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from .compiled import setup_kernel
from .errors import MeshError

#: Vertices per block of the numpy nearest-vertex search (block x points distances at a time).
NEAREST_CHUNK = 4096


class Mesh:
    """An immutable triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float
        Rest positions. Stored as read-only float64.
    faces : (m, 3) int
        Vertex indices of each triangle. Stored as read-only int64.
    name : str, optional
        Where the mesh came from, used in error messages.
    attributes : sdeform.attributes.MeshAttributes, optional
        What the file held besides positions and triangles (its polygons,
        texture coordinates, normals, colours, materials), for exports; the
        triangles must be its polygons' fan triangulation. ``None`` for a plain
        triangle mesh.

    Non-manifold edges, several components, holes, duplicated, unreferenced
    vertices and zero-area faces are all accepted: the deformation lives on
    curves, not on the surface. What is refused (with :class:`MeshError`) is
    what no operation could use: no vertices, no faces, non-finite
    coordinates, indices out of range, or all vertices at one point.
    """

    def __init__(self, vertices, faces, name: str = "mesh", attributes=None):
        self.name = str(name)
        try:
            v = np.array(vertices, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as exc:
            raise MeshError(f"{self.name}: vertices are not numbers ({exc})") from None
        try:
            f = np.array(faces, copy=True)
        except (TypeError, ValueError) as exc:
            raise MeshError(f"{self.name}: faces are not integers ({exc})") from None
        if v.ndim != 2 or v.shape[1] != 3:
            raise MeshError(f"{self.name}: vertices must be an (n, 3) array, got shape {v.shape}")
        if v.shape[0] == 0:
            raise MeshError(f"{self.name}: the mesh is empty (no vertices)")
        if f.size == 0:
            raise MeshError(f"{self.name}: the mesh has no faces")
        if f.ndim != 2 or f.shape[1] != 3:
            raise MeshError(f"{self.name}: faces must be an (m, 3) array of triangles, got shape {f.shape}")
        if not np.issubdtype(f.dtype, np.integer):
            if not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
                raise MeshError(f"{self.name}: face indices must be integers")
        f = f.astype(np.int64)
        bad = ~np.isfinite(v).all(axis=1)
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            raise MeshError(
                f"{self.name}: {int(bad.sum())} vertices have non-finite coordinates "
                f"(first: vertex {first} = {v[first].tolist()})"
            )
        out = (f < 0) | (f >= v.shape[0])
        if out.any():
            face = int(np.flatnonzero(out.any(axis=1))[0])
            raise MeshError(
                f"{self.name}: face indices out of range [0, {v.shape[0]}): "
                f"face {face} is {f[face].tolist()}"
            )
        used = np.zeros(v.shape[0], dtype=bool)
        used[f.ravel()] = True  # (np.unique here took a quarter of opening a session)
        extent = np.ptp(v[used], axis=0).max()
        if not extent > 0:
            raise MeshError(f"{self.name}: degenerate mesh (all vertices at one point)")
        v.flags.writeable = False
        f.flags.writeable = False
        if attributes is not None:
            attributes.check(v.shape[0], self.name)
            if attributes.triangle_corners.shape != f.shape or not np.array_equal(
                    attributes.corners[attributes.triangle_corners], f):
                raise MeshError(f"{self.name}: the triangles are not the fan triangulation of the attributes' polygons")
        self._vertices = v
        self._faces = f
        self._attributes = attributes

    @property
    def vertices(self) -> np.ndarray:
        """(n, 3) float64 rest positions, read-only."""
        return self._vertices

    @property
    def faces(self) -> np.ndarray:
        """(m, 3) int64 triangle indices, read-only."""
        return self._faces

    @property
    def attributes(self):
        """The file's polygons and attributes (:class:`sdeform.attributes.MeshAttributes`), or ``None``."""
        return self._attributes

    @property
    def n_vertices(self) -> int:
        return self._vertices.shape[0]

    @property
    def n_faces(self) -> int:
        return self._faces.shape[0]

    def __repr__(self) -> str:
        return f"Mesh({self.name!r}, {self.n_vertices} vertices, {self.n_faces} faces)"

    # -- derived, cached: the arrays never change, so neither do these ------

    @cached_property
    def edges(self) -> np.ndarray:
        """(e, 2) int64 unique undirected edges, smaller index first."""
        f = self._faces
        a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
        b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keep = lo != hi
        # one int64 key per edge: a 1-D unique is far faster than unique(axis=0)
        key = unique_ints(lo[keep] * np.int64(self.n_vertices) + hi[keep])
        return np.stack([key // self.n_vertices, key % self.n_vertices], axis=1)

    @cached_property
    def mean_edge_length(self) -> float:
        """Mean length of the mesh's edges (the unit of ring distances)."""
        e = self.edges
        return float(np.linalg.norm(self._vertices[e[:, 0]] - self._vertices[e[:, 1]], axis=1).mean())

    @cached_property
    def vertex_adjacency(self) -> sp.csr_matrix:
        """(n, n) symmetric CSR matrix, 1 where two vertices share an edge."""
        n = self.n_vertices
        e = self.edges
        data = np.ones(2 * len(e), dtype=np.int8)
        rows = np.concatenate([e[:, 0], e[:, 1]])
        cols = np.concatenate([e[:, 1], e[:, 0]])
        return sp.csr_matrix((data, (rows, cols)), shape=(n, n))

    @cached_property
    def adjacency_columns(self) -> np.ndarray:
        """(nnz,) intp ``vertex_adjacency.indices``: gathers by it skip numpy's per-call index conversion."""
        cols = self.vertex_adjacency.indices.astype(np.intp)
        cols.flags.writeable = False
        return cols

    @cached_property
    def adjacency_ones(self) -> np.ndarray:
        """(nnz,) float64 ones, read-only: the data of unweighted subgraphs of ``vertex_adjacency``."""
        ones = np.ones(self.vertex_adjacency.nnz)
        ones.flags.writeable = False
        return ones

    @cached_property
    def degrees(self) -> np.ndarray:
        """(n,) intp number of edges at each vertex."""
        deg = np.diff(self.vertex_adjacency.indptr).astype(np.intp)
        deg.flags.writeable = False
        return deg

    @cached_property
    def vertex_faces(self) -> sp.csr_matrix:
        """(n, m) CSR incidence matrix, 1 where a vertex is a corner of a face."""
        return vertex_face_incidence(self._faces, self.n_vertices)

    @cached_property
    def face_adjacency(self) -> sp.csr_matrix:
        """(m, m) CSR matrix, non-zero where two faces share at least one vertex."""
        vf = self.vertex_faces.astype(np.int32)
        adj = (vf.T @ vf).tocsr()
        adj.setdiag(0)
        adj.eliminate_zeros()
        return adj

    @cached_property
    def vertex_areas(self) -> np.ndarray:
        """(n,) float64 a third of the area of each vertex's triangles (:func:`vertex_areas`), read-only:
        a stroke over most of the mesh weighs its vertices by them (the skeleton source)."""
        areas = vertex_areas(self._vertices, self._faces)
        areas.flags.writeable = False
        return areas

    @cached_property
    def components(self) -> np.ndarray:
        """(n,) int64 connected-component label of each vertex (edge connectivity)."""
        _, labels = csgraph.connected_components(self.vertex_adjacency, directed=False)
        return labels.astype(np.int64)

    @cached_property
    def n_components(self) -> int:
        return int(self.components.max()) + 1

    @cached_property
    def referenced(self) -> np.ndarray:
        """(n,) bool, True for vertices used by at least one face."""
        mask = np.zeros(self.n_vertices, dtype=bool)
        mask[self._faces.ravel()] = True
        return mask

    def nearest_vertices(self, points, compiled: bool | None = None) -> np.ndarray:
        """(p,) int64 index of the referenced vertex nearest to each point (exact; the lowest index among
        equally near ones). For the few points a handle source asks about, every vertex is compared
        with every point in one compiled pass (0.5 s for 64 points at 10^7 vertices): a KD-tree over
        the mesh would cost 40 bytes a vertex and seconds to build, again for every posed mesh."""
        points = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        kernel = setup_kernel("nearest_vertices", self.n_vertices, compiled)
        if kernel is not None:
            return kernel(self._vertices, self.referenced, points)
        best = np.full(points.shape[0], np.inf)
        found = np.full(points.shape[0], -1, dtype=np.int64)
        for s in range(0, self.n_vertices, NEAREST_CHUNK):  # the same sums, in vertex order
            idx = s + np.flatnonzero(self.referenced[s:s + NEAREST_CHUNK])
            if not idx.size:
                continue
            x = self._vertices[idx]
            d0 = x[:, None, 0] - points[None, :, 0]
            d1 = x[:, None, 1] - points[None, :, 1]
            d2 = x[:, None, 2] - points[None, :, 2]
            d = d0 * d0 + d1 * d1 + d2 * d2
            first = np.argmin(d, axis=0)  # the lowest index among equals, within the chunk
            near = d[first, np.arange(points.shape[0])]
            better = near < best  # and across chunks: an earlier chunk keeps a tie
            best[better], found[better] = near[better], idx[first[better]]
        return found

    @cached_property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Center (3,) and radius of a sphere holding every referenced vertex.

        The center is the bounding box center; the radius the largest
        distance from it. Not minimal, but stable and cheap.
        """
        kernel = setup_kernel("bounding_sphere", self.n_vertices)
        if kernel is not None:  # one pass, no copies: a posed figure is a new mesh (the same bits)
            center, radius = kernel(self._vertices, self.referenced)
            radius = float(radius)
        else:
            center, radius = bounding_sphere_numpy(self._vertices[self.referenced])
        center.flags.writeable = False
        return center, radius

    @property
    def radius(self) -> float:
        """Bounding radius R, the unit in which tolerances are expressed."""
        return self.bounding_sphere[1]

    @cached_property
    def face_normals(self) -> np.ndarray:
        """(m, 3) unit face normals at rest (zero for degenerate faces)."""
        return face_normals(self._vertices, self._faces)

    @cached_property
    def vertex_normals(self) -> np.ndarray:
        """(n, 3) area-weighted unit vertex normals at rest."""
        return vertex_normals(self._vertices, self._faces, self.vertex_faces)

    #: Cached properties that depend only on the faces: a mesh with new positions shares them.
    _TOPOLOGY = ("edges", "vertex_adjacency", "adjacency_columns", "adjacency_ones", "degrees", "vertex_faces",
                 "face_adjacency", "components", "n_components", "referenced")

    def with_attributes(self, attributes) -> "Mesh":
        """This mesh with other attributes (checked), sharing positions, faces and derived topology."""
        if attributes is not None:
            attributes.check(self.n_vertices, self.name)
        mesh = self.with_vertices(self._vertices)
        mesh._attributes = attributes
        return mesh

    def with_vertices(self, vertices) -> "Mesh":
        """A mesh with these positions, the same faces and attributes (sharing the topology already derived).

        With as many vertices as this mesh, only the new positions are checked (the faces were);
        otherwise it is a new mesh, checked in full.
        """
        v = np.asarray(vertices)
        if v.shape != self._vertices.shape:
            return Mesh(vertices, self._faces, name=self.name)
        v = np.array(v, dtype=np.float64, copy=True)
        if not np.isfinite(v).all():
            return Mesh(v, self._faces, name=self.name)  # refused, with the message naming the vertex
        v.flags.writeable = False
        mesh = Mesh.__new__(Mesh)
        mesh.name, mesh._vertices, mesh._faces, mesh._attributes = self.name, v, self._faces, self._attributes
        for name in self._TOPOLOGY:
            if name in self.__dict__:
                mesh.__dict__[name] = self.__dict__[name]
        return mesh


def bounding_sphere_numpy(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """(center, radius) of :attr:`Mesh.bounding_sphere` for these (referenced) vertices: the reference
    of the compiled pass (sdeform/_setup_jit.py)."""
    center = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    return center, float(np.sqrt(((vertices - center) ** 2).sum(axis=1).max()))


def differing_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) int64 indices of the rows where two (n, 3) arrays differ (by value: -0.0 equals 0.0), by
    columns: ``np.flatnonzero((a != b).any(axis=1))`` without its (n, 3) temporary and slow reduction."""
    differ = a[:, 0] != b[:, 0]
    differ |= a[:, 1] != b[:, 1]
    differ |= a[:, 2] != b[:, 2]
    return np.flatnonzero(differ)


def unique_ints(values) -> np.ndarray:
    """Sorted unique values of a 1-D integer array.

    A sort and a comparison: numpy 2.4's ``np.unique`` took 1.6 s on a
    million int64 here, this takes 20 ms.
    """
    y = np.sort(np.asarray(values).ravel())
    if y.size == 0:
        return y
    keep = np.empty(y.size, dtype=bool)
    keep[0] = True
    np.not_equal(y[1:], y[:-1], out=keep[1:])
    return y[keep]


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) unit normals of the triangles, zero where a face has no area."""
    a = vertices[faces[:, 0]]
    n = np.cross(vertices[faces[:, 1]] - a, vertices[faces[:, 2]] - a)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def vertex_face_incidence(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(n, m) CSR matrix with a 1 where vertex i is a corner of face j (int8)."""
    f = np.asarray(faces)
    m = len(f)
    return sp.csr_matrix((np.ones(3 * m, dtype=np.int8), (f.ravel(), np.repeat(np.arange(m), 3))),
                         shape=(n_vertices, m))


def normalised(vectors: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows stay zero."""
    length = np.sqrt(np.einsum("ij,ij->i", vectors, vectors))
    # 1 / max(length, tiny) keeps zero rows at zero; much cheaper than a masked divide.
    inverse = 1.0 / np.maximum(length, np.finfo(vectors.dtype).tiny if vectors.dtype.kind == "f" else 1e-300)
    return vectors * inverse[:, None]


def vertex_areas(vertices: np.ndarray, faces: np.ndarray, compiled: bool | None = None,
                 near: np.ndarray | None = None) -> np.ndarray:
    """(n,) float64 a third of the area of each vertex's triangles (zero for vertices no face uses).

    Compiled when numba is there (one pass over the faces, no (m, 3) temporaries), else numpy:
    the same sums in the same order, the same bits (``compiled`` forces one or the other). With
    ``near`` ((n,) bool), only the faces with a corner in it are summed: the same values at its
    vertices (every face of theirs, in face order), partial sums next to them, zero elsewhere.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if near is not None:
        near = np.asarray(near, dtype=bool)
        kernel = setup_kernel("vertex_areas_near", len(v), compiled)
        if kernel is not None:
            return kernel(v, f, near)
        f = f[near[f[:, 0]] | near[f[:, 1]] | near[f[:, 2]]]
    else:
        kernel = setup_kernel("vertex_areas", len(v), compiled)
        if kernel is not None:
            return kernel(v, f, len(v))
    a = v[f[:, 0]]
    face_area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - a, v[f[:, 2]] - a), axis=1)
    return np.bincount(f.ravel(), weights=np.repeat(face_area / 3.0, 3), minlength=len(v))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, incidence: sp.csr_matrix | None = None) -> np.ndarray:
    """(n, 3) float64 area-weighted unit vertex normals; zero for vertices no face uses.

    ``incidence`` is the (n, m) matrix of :func:`vertex_face_incidence`
    (``Mesh.vertex_faces``); pass it to reuse it across calls.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if incidence is None:
        incidence = vertex_face_incidence(f, len(v))
    a = v[f[:, 0]]
    return normalised(incidence @ np.cross(v[f[:, 1]] - a, v[f[:, 2]] - a))


def fitted_rotations(adjacency: sp.csr_matrix, rest: np.ndarray, posed: np.ndarray, indices) -> np.ndarray:
    """(m, 3, 3) the rotation that best maps each vertex's rest 1-ring onto its posed 1-ring.

    For vertex i with neighbours j, the rotation R minimising
    sum_j |R (x_j - x_i) - (y_j - y_i)|^2 (Kabsch: from the SVD of the ring's
    cross-covariance, with the sign fixed so det R = +1). The identity where a
    vertex has no neighbours or its ring is degenerate. Vectorised over the
    ring edges: one product per edge, one reduction per vertex, one batched SVD.
    """
    indices = np.asarray(indices, dtype=np.int64)
    m = indices.size
    out = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()
    if m == 0:
        return out
    rows = adjacency[indices]
    counts = np.diff(rows.indptr)
    owner = np.repeat(np.arange(m), counts)
    nbr = rows.indices
    x = rest[nbr] - rest[indices[owner]]
    y = posed[nbr] - posed[indices[owner]]
    cov = np.zeros((m, 3, 3))
    np.add.at(cov, owner, x[:, :, None] * y[:, None, :])
    u, s, vt = np.linalg.svd(cov)
    fix = np.ones((m, 3))
    fix[:, 2] = np.sign(np.linalg.det(np.einsum("mji,mkj->mik", vt, u)))  # det(V U^T)
    fix[fix[:, 2] == 0, 2] = 1.0
    R = np.einsum("mji,mj,mkj->mik", vt, fix, u)  # V diag(fix) U^T
    ok = (counts >= 2) & (s[:, 1] > 1e-12 * np.maximum(s[:, 0], 1e-300))
    out[ok] = R[ok]
    return out
