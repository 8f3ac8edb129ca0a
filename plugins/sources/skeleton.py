"""Handle source ``skeleton``: a stroke over the mesh becomes a curve inside it (thesis 4.2).

The stroke selects exactly what the ``sketch`` source selects (same
filtering, ray casting, cutting planes, ROI and start/end labels) and gives
the same surface curve C with k control points. The skeleton curve S then
takes, for each control point of C, the centroid of the ROI vertices in its
*slab*: the space between the planes normal to C halfway to the
neighbouring control points (the first and last slabs are half as long, and
open towards the cutting planes). Centroids are area-weighted (each vertex
counts with a third of the area of its triangles), so unevenly sampled scans
do not pull the points towards their dense parts. Only ROI vertices count,
so a part hidden behind the stroke (the far leg) never pulls the curve.

A vertex belongs to slab j when it lies in front of the first j halfway
planes: for planes that do not cross inside the ROI this is exactly
"between planes j-1 and j"; where a bent curve's planes cross, every vertex
still gets one slab. A slab without any ROI vertex gives no control point.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

import sdeform
from sdeform.compiled import setup_kernel
from sdeform.curves import catmull_rom
from sdeform.errors import HandleError
from sdeform.protocols import HandleSpec

from .stroke import StrokeSource

VERSION = "1.0"

def roi_areas(mesh, roi: np.ndarray) -> np.ndarray:
    """(a,) a third of the area of the triangles of each ``roi`` vertex: from the faces around the ROI
    only (a posed figure is a new mesh for each new curve, and the ROI a small part of it), or the
    mesh's own areas, kept with it, for a ROI over most of it (the same sums: every face of a
    vertex, in face order)."""
    if 2 * len(roi) > mesh.n_vertices:
        return np.take(mesh.vertex_areas, roi)
    near = np.zeros(mesh.n_vertices, dtype=bool)
    near[roi] = True
    return sdeform.mesh.vertex_areas(mesh.vertices, mesh.faces, near=near)[roi]


def slab_planes(control_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origins (k-1, 3) and unit normals (k-1, 3) of the planes normal to the curve halfway
    between consecutive control points (thesis 4.2, step 1)."""
    k = len(control_points)
    t = (np.arange(k - 1) + 0.5) / (k - 1)
    pos, der = catmull_rom(control_points, t)
    length = np.linalg.norm(der, axis=1, keepdims=True)
    chord = np.diff(control_points, axis=0)
    der = np.where(length > 0, der, chord)
    return pos, der / np.linalg.norm(der, axis=1, keepdims=True)


def slab_of(points: np.ndarray, control_points: np.ndarray) -> np.ndarray:
    """(a,) slab 0 .. k-1 of each point: how many halfway planes it lies in front of.

    Between planes j-1 and j this is j, the thesis' two dot products. Where
    a bent curve's planes cross inside the mesh, a point in front of one and
    behind an earlier one still gets one slab, between the two. Each dot product is summed
    ``(x0 n0 + x1 n1) + x2 n2``, as the compiled :func:`slab_sums` sums it.
    """
    origins, normals = slab_planes(control_points)
    points = np.asarray(points, dtype=np.float64)
    offsets = (origins[:, 0] * normals[:, 0] + origins[:, 1] * normals[:, 1]) + origins[:, 2] * normals[:, 2]
    count = np.zeros(len(points), dtype=np.int64)
    for n, offset in zip(normals, offsets):  # (a,) a plane at a time: no (k, a) temporaries
        count += ((points[:, 0] * n[0] + points[:, 1] * n[1]) + points[:, 2] * n[2]) >= offset
    return count


def skeleton_control_points(mesh, roi: np.ndarray, surface_points: np.ndarray,
                            compiled: bool | None = None) -> np.ndarray:
    """(k', 3) area-weighted centroids of the ROI in the slabs of the surface curve (k' <= k).

    Parameters
    ----------
    mesh : the mesh.
    roi : (a,) int vertex indices of the region of interest.
    surface_points : (k, 3) control points of the surface curve C.
    compiled : the compiled slab sums (None: when numba is there; False: numpy's, the reference).
    """
    weight, sums = slab_sums(mesh, roi, surface_points, compiled)
    full = weight > 0
    return sums[full] / weight[full, None]


def slab_sums(mesh, roi: np.ndarray, surface_points: np.ndarray, compiled: bool | None = None):
    """((k,) the area of the ROI in each slab, (k, 3) the area-weighted sum of its vertices there):
    compiled when numba is there (one pass: :func:`slab_of`'s test and the sums; 4.0 -> 1.7 ms for a
    whole-body stroke's 119,518 vertices at 172,966, their gather and areas included), or with
    numpy (``compiled=False``), the same sums in the same order."""
    k = len(surface_points)
    x = np.take(mesh.vertices, roi, axis=0)  # numpy's take: several times faster than indexing
    w = roi_areas(mesh, roi)
    if not (w > 0).any():
        w = np.ones(len(roi))
    kernel = setup_kernel("slab_sums", len(roi), compiled)
    if kernel is not None:
        origins, normals = slab_planes(surface_points)
        return kernel(x, np.ascontiguousarray(origins), np.ascontiguousarray(normals),
                      np.ascontiguousarray(w, dtype=np.float64), k)
    slab = slab_of(x, surface_points)
    weight = np.bincount(slab, weights=w, minlength=k)
    # the weighted sums per slab as one sparse (k, a) x (a, 3) product: column i holds w_i at row slab_i
    sums = sp.csc_matrix((w, slab, np.arange(len(slab) + 1)), shape=(k, len(slab))) @ x
    return weight, sums


class SkeletonSource(StrokeSource):
    """A skeleton curve inside the part of the mesh under a stroke (thesis 4.2)."""

    name = "skeleton"
    version = VERSION

    def handles(self, mesh, sel, n_points):
        points = skeleton_control_points(mesh, sel.roi, sel.control_points)
        if len(points) < 2 or (np.linalg.norm(np.diff(points, axis=0), axis=1) == 0).any():
            raise HandleError(f"skeleton stroke selects too little of the mesh for a curve inside it "
                              f"({len(sel.roi)} vertices, {len(points)} non-empty slabs of {n_points}): "
                              "draw a longer stroke or use fewer points")
        return [HandleSpec(points, sel.region, "skeleton")]


@sdeform.hookimpl
def sdeform_handle_sources():
    return [SkeletonSource()]
