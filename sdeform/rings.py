"""Ring-geodesic distance from the triangles a line crosses (thesis 6.4.1), and its Gaussian falloff.

The vertices of the seed triangles are at ring 0; the triangles touching
ring k - 1 bring their other vertices in at ring k (which is breadth-first
search over the vertex graph from the seed vertices, done by the core's
:func:`sdeform.regions.vertex_rings`, one sparse product per ring). Rings
stop at a barrier (another line's triangles): barrier vertices are never
entered, so growth does not pass through them. The ring index is a rough
geodesic distance in units of the local edge length.

The ``rings`` blend scheme and the suggestive-contour source both use
:func:`ring_falloff`, so a line's region and a rings-blended link fade the
same way. :func:`thesis_ring_weights` is the thesis' own falloff (6.4), the
suggestive-contour source's default (docs/math.md, chapter 6, compares them).
"""

from __future__ import annotations

import numpy as np

from .regions import vertex_rings

__all__ = ["default_sigma", "ring_distance", "ring_falloff", "ring_weights", "thesis_ring_weights"]


def default_sigma(max_rings: int) -> float:
    """The falloff's width when none is given: (K + 1) / 2 rings for K = ``max_rings``."""
    return 0.5 * (int(max_rings) + 1)


def ring_falloff(rings: np.ndarray, max_rings: int, sigma: float) -> np.ndarray:
    """(n,) weights: 1 on ring 0, a Gaussian in the ring index, 0 from ring max_rings+1 on and at -1."""
    g_end = np.exp(-((max_rings + 1) ** 2) / (2.0 * sigma * sigma))
    k = rings.astype(np.float64)
    w = (np.exp(-(k * k) / (2.0 * sigma * sigma)) - g_end) / (1.0 - g_end)
    return np.where(rings >= 0, np.clip(w, 0.0, 1.0), 0.0)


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
    seeds = np.zeros(n, dtype=bool)
    seeds[mesh.faces[np.asarray(seed_faces, dtype=np.int64)].ravel()] = True
    allowed = np.ones(n, dtype=bool)
    if barrier_faces is not None and len(barrier_faces):
        allowed[mesh.faces[np.asarray(barrier_faces, dtype=np.int64)].ravel()] = False
    allowed |= seeds
    return vertex_rings(mesh, seeds, allowed, int(max_rings))


def ring_weights(dist: np.ndarray, max_rings: int, sigma: float | None = None) -> np.ndarray:
    """(n,) weights in [0, 1]: a Gaussian of the ring index, 1 on ring 0, reaching 0 just past ``max_rings``.

    ``w(k) = (g(k) - g(K + 1)) / (1 - g(K + 1))`` with ``g(k) = exp(-k^2 / (2 sigma^2))``
    and K = ``max_rings``, so the falloff has no step where the rings
    stop; ``sigma`` defaults to (K + 1) / 2 rings. Vertices at -1 get 0.
    """
    K = int(max_rings)
    s = float(sigma) if sigma is not None else default_sigma(K)
    if not s > 0:
        raise ValueError(f"sigma must be positive, got {sigma}")
    return ring_falloff(np.asarray(dist, dtype=np.int64), K, s)


def thesis_ring_weights(dist: np.ndarray) -> np.ndarray:
    """(n,) the thesis' weights (6.4): ``exp(-d^2 / (2 sigma^2))`` with ``sigma = sqrt(d)``, d the ring index.

    That is ``exp(-d / 2)``: 1 on the line (d = 0, where sigma = 0 and the
    Gaussian's limit is taken), 0.61 one ring out, and exp(-K/2) on the last
    ring K, past which the weight drops to 0 (vertices at -1).
    """
    d = np.asarray(dist, dtype=np.int64)
    return np.where(d >= 0, np.exp(-0.5 * np.maximum(d, 0).astype(np.float64)), 0.0)
