"""Handle source ``polyline``: a curve through 3D points, for scripts (docs/sketching.md, For scripts and plugins).

The points become the control points. The cutting planes pass through the
first and last points with the curve's end tangents as normals (facing the
curve); the ROI is grown over the topology, between the planes, from the
vertices nearest to points sampled along the curve; the other vertices are
labelled start or end by flooding.
"""

from __future__ import annotations

import numpy as np
import sdeform
from sdeform.curves import catmull_rom, resample_polyline
from sdeform.errors import CurveError, HandleError
from sdeform.protocols import HandleSpec, Parameter
from sdeform.regions import segment_between_planes

VERSION = "1.0"


class PolylineSource:
    """A handle from (k, 3) points, k >= 2."""

    name = "polyline"
    version = VERSION
    #: The scalar settings (besides the points).
    parameters = (Parameter("n_points", int, None, minimum=2,
                            help="control points, resampled at equal arc length (default: the points given)"),
                  Parameter("kind", str, "surface", choices=("surface", "skeleton"), help="the curve's kind"))

    def create(self, mesh, points=None, n_points: int | None = None, kind: str = "surface", **extra):
        if extra:
            raise HandleError(f"polyline handle: unknown parameters {sorted(extra)}")
        if points is None:
            raise HandleError("polyline handle needs points=(k, 3) array of 3D points")
        try:
            pts = sdeform.curves.check_control_points(points, "polyline points")
        except CurveError as exc:
            raise HandleError(str(exc)) from None
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 0])
        pts = pts[keep]
        if len(pts) < 2:
            raise HandleError("polyline points all coincide: a curve needs two distinct points")
        if n_points is not None:
            if int(n_points) < 2:
                raise HandleError(f"n_points must be at least 2, got {n_points}")
            pts = resample_polyline(pts, int(n_points))
        if kind not in ("surface", "skeleton"):
            raise HandleError(f"polyline kind must be 'surface' or 'skeleton', got {kind!r}")
        t = np.linspace(0.0, 1.0, 64)
        samples, derivs = catmull_rom(pts, t)
        region = segment_between_planes(
            mesh, pts[0], derivs[0], pts[-1], -derivs[-1], np.unique(mesh.nearest_vertices(samples))
        )
        if not (region == sdeform.ROI).any():
            raise HandleError("polyline handle: no mesh vertex lies between its end planes near the curve")
        return [HandleSpec(pts, region, kind)]


@sdeform.hookimpl
def sdeform_handle_sources():
    return [PolylineSource()]
