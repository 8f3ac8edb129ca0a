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
    labels = _component_labels(mesh, inside)
    hit = np.zeros(labels.max() + 1, dtype=bool)
    hit[labels[seeds]] = True
    return hit[labels] & inside


def _restricted_graph(mesh: Mesh, mask: np.ndarray) -> sp.csr_matrix:
    """(n, n) adjacency keeping only edges with both ends in ``mask`` (no re-indexing).

    Filters the cached CSR arrays directly: no COO build, no sort.
    """
    adj = mesh.vertex_adjacency
    n = mesh.n_vertices
    rows = np.repeat(mask, np.diff(adj.indptr))
    keep = rows & mask[adj.indices]
    indptr = np.zeros(n + 1, dtype=adj.indptr.dtype)
    np.cumsum(np.bincount(np.repeat(np.arange(n), np.diff(adj.indptr))[keep], minlength=n), out=indptr[1:])
    return sp.csr_matrix((adj.data[keep], adj.indices[keep], indptr), shape=(n, n))


def _component_labels(mesh: Mesh, mask: np.ndarray) -> np.ndarray:
    """(n,) component label of every vertex in the graph restricted to ``mask``."""
    _, labels = csgraph.connected_components(_restricted_graph(mesh, mask), directed=False)
    return labels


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
    # Components of the outside first: most touch one side only and take its
    # label at once; the flood (one BFS from all seeds, each vertex taking its
    # nearest seed's side) runs only on components that touch both sides.
    graph = _restricted_graph(mesh, outside)
    _, comp = csgraph.connected_components(graph, directed=False)
    n_comp = comp.max() + 1
    has_start = np.bincount(comp[seed_start], minlength=n_comp) > 0
    has_end = np.bincount(comp[seed_end], minlength=n_comp) > 0
    label = np.where(has_start[comp[idx]], START, END).astype(np.int8)
    mixed = (has_start & has_end)[comp] & outside
    if mixed.any():
        seeds = np.flatnonzero(border & mixed)
        _, _, source = csgraph.dijkstra(_restricted_graph(mesh, mixed), directed=False, indices=seeds,
                                        unweighted=True, min_only=True, return_predecessors=True)
        m = mixed[idx]
        label[m] = np.where(seed_start[source[idx[m]]], START, END)
    unreached = ~(has_start | has_end)[comp[idx]]
    if unreached.any():
        comps = mesh.components[idx[unreached]]
        behind = (start_value - end_value)[idx[unreached]]
        uniq, inv = np.unique(comps, return_inverse=True)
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


def vertex_rings(mesh: Mesh, seeds: np.ndarray, allowed: np.ndarray, max_rings: int) -> np.ndarray:
    """(n,) int64 breadth-first ring index from ``seeds`` through ``allowed`` vertices; -1 beyond.

    Ring 0 is the seeds; ring k the allowed vertices first reached from ring
    k-1 over an edge. Vertices not allowed are never entered, so a ring
    cannot bridge through them. One sparse product per ring.
    """
    seeds = np.asarray(seeds, dtype=bool) & np.asarray(allowed, dtype=bool)
    dist = np.full(mesh.n_vertices, -1, dtype=np.int64)
    dist[seeds] = 0
    frontier = seeds.astype(np.int8)
    adj = mesh.vertex_adjacency
    for ring in range(1, int(max_rings) + 1):
        new = (np.asarray(adj @ frontier).ravel() > 0) & (dist < 0) & allowed
        if not new.any():
            break
        dist[new] = ring
        frontier = new.astype(np.int8)
    return dist
