"""Segmentation over the mesh topology: growing a ROI between two planes and
labelling the rest by the side it is reached from (thesis algorithms 2, 3)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from .mesh import Mesh
from .protocols import END, ROI, START


def plane_values(points: np.ndarray, origin, normal) -> np.ndarray:
    """(n,) signed distances of points to the plane through ``origin`` with unit ``normal``."""
    normal = np.asarray(normal, dtype=np.float64)
    normal = normal / np.linalg.norm(normal)
    return (np.asarray(points) - np.asarray(origin, dtype=np.float64)) @ normal


def grow_region(mesh: Mesh, inside: np.ndarray, seeds) -> np.ndarray:
    """(n,) bool: the vertices ``inside`` connected to a seed through inside vertices.

    This is algorithm 2 done at once: the connected components of the vertex
    graph restricted to inside vertices, keeping those that hold a seed.
    Growing over topology is what keeps out parts of the mesh that lie
    between the planes but are not reached from the stroke (the far horse leg).
    """
    inside = np.asarray(inside, dtype=bool)
    seeds = np.asarray(seeds, dtype=np.int64)
    seeds = seeds[inside[seeds]]
    result = np.zeros(mesh.n_vertices, dtype=bool)
    if seeds.size == 0:
        return result
    idx = np.flatnonzero(inside)
    sub = mesh.vertex_adjacency[idx][:, idx]
    _, labels = csgraph.connected_components(sub, directed=False)
    local = np.full(mesh.n_vertices, -1, dtype=np.int64)
    local[idx] = np.arange(idx.size)
    keep = np.unique(labels[local[seeds]])
    result[idx[np.isin(labels, keep)]] = True
    return result


def label_sides(mesh: Mesh, roi: np.ndarray, start_value: np.ndarray, end_value: np.ndarray) -> np.ndarray:
    """(n,) int8 region labels: ROI, or START / END by which side each vertex is reached from.

    Vertices outside the ROI are flooded over the topology from the ROI's
    border (algorithm 3): a border vertex behind the first plane
    (``start_value < end_value``) seeds START, else END; every other vertex
    takes the label of the nearest seed in rings. Components the flood
    never reaches are labelled per component by which plane they lie
    farther behind on average.
    """
    n = mesh.n_vertices
    roi = np.asarray(roi, dtype=bool)
    region = np.full(n, END, dtype=np.int8)
    region[roi] = ROI
    outside = ~roi
    if not outside.any():
        return region
    adj = mesh.vertex_adjacency
    near_roi = np.asarray(adj @ roi.astype(np.int8)).ravel() > 0
    border = outside & near_roi
    seed_start = border & (start_value < end_value)
    seed_end = border & ~seed_start
    idx = np.flatnonzero(outside)
    local = np.full(n, -1, dtype=np.int64)
    local[idx] = np.arange(idx.size)
    sub = adj[idx][:, idx]
    m = idx.size
    # Two super-nodes joined to their seeds; the flood is a BFS from each.
    dist = []
    for seeds in (seed_start, seed_end):
        s = local[np.flatnonzero(seeds)]
        if s.size == 0:
            dist.append(np.full(m, np.inf))
            continue
        extra = sp.csr_matrix((np.ones(s.size), (np.full(s.size, m), s)), shape=(m + 1, m + 1))
        graph = sp.bmat([[sp.csr_matrix(sub, dtype=np.float64), None], [None, sp.csr_matrix((1, 1))]]).tocsr() + extra
        d = csgraph.shortest_path(graph, directed=True, unweighted=True, indices=m)
        dist.append(d[:m])
    d_start, d_end = dist
    label = np.where(d_start <= d_end, START, END).astype(np.int8)
    unreached = ~np.isfinite(d_start) & ~np.isfinite(d_end)
    if unreached.any():
        comp = mesh.components[idx[unreached]]
        behind = (start_value - end_value)[idx[unreached]]
        uniq, inv = np.unique(comp, return_inverse=True)
        mean = np.bincount(inv, weights=behind) / np.bincount(inv)
        label[unreached] = np.where(mean[inv] < 0, START, END)
    region[idx] = label
    return region


def segment_between_planes(mesh: Mesh, origin0, normal0, origin1, normal1, seeds,
                           tolerance: float = 1e-9) -> np.ndarray:
    """(n,) int8 START / ROI / END labels for a handle between two cutting planes.

    Both normals face the ROI. The ROI is grown from ``seeds`` over vertices
    on the positive side of both planes (within ``tolerance`` times the
    bounding radius), the rest labelled by flooding.
    """
    v = mesh.vertices
    s0 = plane_values(v, origin0, normal0)
    s1 = plane_values(v, origin1, normal1)
    tol = tolerance * mesh.radius
    inside = (s0 >= -tol) & (s1 >= -tol) & mesh.referenced
    roi = grow_region(mesh, inside, seeds)
    return label_sides(mesh, roi, s0, s1)
