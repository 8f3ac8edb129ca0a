"""Ring-geodesic distance: breadth-first rings over the mesh from a set of triangles (thesis 6.4.1).

The vertices of the seed triangles are at ring 0; the triangles touching
ring k - 1 bring their other vertices in at ring k (the same as
breadth-first search over the vertex graph from the seed vertices). A
ring stops at a barrier (e.g. another line's triangles): barrier vertices
are never entered, so growth does not pass through them. The ring index is
a rough geodesic distance in units of the local edge length; it costs one
sparse product per ring.

Reusable by any plugin: :func:`ring_distance` for the ring index of every
vertex, :func:`ring_weights` for a Gaussian falloff of it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ring_distance", "ring_weights"]


def ring_distance(mesh, seed_faces, max_rings: int, barrier_faces=None) -> np.ndarray:
    """(n,) int64 ring index of every vertex from the triangles ``seed_faces``; -1 beyond ``max_rings``.

    Parameters
    ----------
    mesh : sdeform.Mesh.
    seed_faces : (k,) int face indices at distance 0.
    max_rings : last ring to reach (0 = only the seed triangles' vertices).
    barrier_faces : optional (b,) int faces whose vertices the rings may not
        enter (the seed triangles' own vertices are exempt).
    """
    n = mesh.n_vertices
    dist = np.full(n, -1, dtype=np.int64)
    seeds = np.unique(mesh.faces[np.asarray(seed_faces, dtype=np.int64)].ravel())
    if seeds.size == 0:
        return dist
    blocked = np.zeros(n, dtype=bool)
    if barrier_faces is not None and len(barrier_faces):
        blocked[mesh.faces[np.asarray(barrier_faces, dtype=np.int64)].ravel()] = True
    blocked[seeds] = False
    dist[seeds] = 0
    adj = mesh.vertex_adjacency
    frontier = np.zeros(n, dtype=np.int8)
    frontier[seeds] = 1
    for ring in range(1, int(max_rings) + 1):  # one sparse product per ring
        reached = np.asarray(adj @ frontier).ravel() > 0
        new = reached & (dist < 0) & ~blocked
        if not new.any():
            break
        dist[new] = ring
        frontier = new.view(np.int8)
    return dist


def ring_weights(dist: np.ndarray, max_rings: int, sigma: float | None = None) -> np.ndarray:
    """(n,) weights in [0, 1]: a Gaussian of the ring index, 1 on ring 0, reaching 0 just past ``max_rings``.

    ``w(k) = (g(k) - g(K + 1)) / (1 - g(K + 1))`` with ``g(k) = exp(-k^2 / (2 sigma^2))``
    and K = ``max_rings``, so the falloff has no step where the rings
    stop; ``sigma`` defaults to (K + 1) / 2 rings. Vertices at -1 get 0.
    """
    K = int(max_rings)
    s = float(sigma) if sigma is not None else 0.5 * (K + 1)
    if not s > 0:
        raise ValueError(f"sigma must be positive, got {sigma}")
    g_end = np.exp(-((K + 1) ** 2) / (2.0 * s * s))
    k = np.asarray(dist, dtype=np.float64)
    g = np.exp(-(k * k) / (2.0 * s * s))
    w = (g - g_end) / (1.0 - g_end)
    return np.where(np.asarray(dist) >= 0, np.clip(w, 0.0, 1.0), 0.0)
