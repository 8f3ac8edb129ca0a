"""Blend scheme ``rings``: a Gaussian of the ring-geodesic distance (thesis 6.4.1, docs/skeletons.md).

Rings grow from the curve's ROI border into the linked end's side, through
vertices that may take weight only: they stop at ``max_rings`` and where
other curves' ROIs begin, so two parts close in space but far along the
surface do not influence each other (unlike ``gaussian``). The weight is a
Gaussian of the ring distance, shifted so it reaches exactly 0 one ring past
``max_rings`` (no step where rings stop).

The ring distance is continuous: the shortest path over the allowed part of
the mesh's edges, in units of the median length of the edges leaving the ROI's
border (a ring is about one edge deep). The breadth-first ring index of the thesis is an integer, so its
weights were constant per ring and stepped by up to 0.13 between
neighbouring vertices, which a 30 degree head turn on the armadillo made a
3.4x stretch; the path length grows along every edge, so the weights do too.
"""

from __future__ import annotations

import numpy as np

import sdeform
from sdeform.protocols import Parameter, check_parameters
from sdeform.rings import default_sigma, ring_falloff


def ring_distance(mesh, seeds: np.ndarray, allowed: np.ndarray, max_rings: int) -> np.ndarray:
    """(n,) float64 path distance from ``seeds`` over edges between ``allowed`` vertices, in units of
    the median length of the edges leaving the seeds; -1 where it exceeds ``max_rings + 1`` rings
    or is never reached."""
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    seeds = np.asarray(seeds, dtype=bool) & np.asarray(allowed, dtype=bool)
    allowed = np.asarray(allowed, dtype=bool)
    out = np.full(mesh.n_vertices, -1.0)
    if not seeds.any():
        return out
    V, E = mesh.vertices, mesh.edges
    a, b = E[:, 0], E[:, 1]  # (elementwise on the two columns: reductions over an axis of 2 are slow)
    both = allowed[a] & allowed[b]
    leaving = E[both & (seeds[a] | seeds[b])]
    if not len(leaving):
        out[seeds] = 0.0
        return out
    unit = float(np.median(np.linalg.norm(V[leaving[:, 0]] - V[leaving[:, 1]], axis=1)))
    limit = max_rings + 1.0
    # A path no longer than the limit stays within limit x unit of a seed in space: the graph is
    # built on the allowed vertices in the seeds' box grown by that much (often a small part of a
    # side that is most of the mesh), which changes no distance below the limit.
    grown = limit * unit * (1.0 + 1e-9)
    low, high = V[seeds].min(axis=0) - grown, V[seeds].max(axis=0) + grown
    box = allowed.copy()
    for i in range(3):
        box &= (V[:, i] >= low[i]) & (V[:, i] <= high[i])
    keep = np.flatnonzero(box)
    index = np.full(mesh.n_vertices, -1, dtype=np.int64)
    index[keep] = np.arange(len(keep))
    edges = E[both & box[a] & box[b]]  # each edge once
    length = np.linalg.norm(V[edges[:, 0]] - V[edges[:, 1]], axis=1)
    # zero-length edges would vanish from the sparse graph: a tiny floor keeps them
    graph = sp.csr_matrix((np.maximum(length / unit, 1e-12), (index[edges[:, 0]], index[edges[:, 1]])),
                          shape=(len(keep), len(keep)))
    dist = csgraph.dijkstra(graph, directed=False, indices=np.flatnonzero(seeds[keep]), min_only=True,
                            limit=limit)
    reached = np.isfinite(dist)
    out[keep[reached]] = dist[reached]
    return out


class RingsBlend:
    name = "rings"
    version = "1.1"

    parameters = (Parameter("max_rings", int, 8, minimum=1, maximum=100000,
                            help="rings of triangles the blend reaches into the linked side"),
                  Parameter("sigma", float, None, minimum=0.0, maximum=1e6, above_minimum=True,
                            help="width of the Gaussian in rings (default (max_rings + 1) / 2)"))

    def validate(self, **params) -> dict:
        checked = check_parameters(f"blend scheme {self.name!r}", self.parameters, params)
        if checked["sigma"] is None:
            checked["sigma"] = default_sigma(checked["max_rings"])
        return checked

    def precompute(self, context, max_rings: int = 8, sigma: float | None = None) -> np.ndarray:
        sigma = default_sigma(max_rings) if sigma is None else sigma
        rings = ring_distance(context.mesh, context.seeds, context.allowed, max_rings)
        return ring_falloff(rings, max_rings, sigma)


@sdeform.hookimpl
def sdeform_blend_schemes():
    return [RingsBlend()]
