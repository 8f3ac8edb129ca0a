"""Handle source ``sketch``: a stroke drawn over the rendered mesh becomes a surface curve.

The stroke is filtered, cut by two planes at its ends, and the region
between them grown over the mesh topology from the triangles under the
stroke; the control points are samples of the stroke cast onto the mesh
(thesis 3.1 and 4.1; the steps are in :mod:`.stroke`).
"""

from __future__ import annotations

import sdeform
from sdeform.errors import HandleError
from sdeform.protocols import HandleSpec

from .stroke import DEFAULT_DELTA, DEFAULT_POINTS, VERSION, select_from_stroke


class SketchSource:
    """A surface curve from a stroke over the mesh (DESIGN 2.4)."""

    name = "sketch"
    version = VERSION

    def create(self, mesh, stroke=None, camera=None, n_points: int = DEFAULT_POINTS,
               delta: float = DEFAULT_DELTA, **extra):
        if extra:
            raise HandleError(f"sketch handle: unknown parameters {sorted(extra)} "
                              "(it takes stroke, camera, n_points, delta)")
        sel = select_from_stroke(mesh, stroke, camera, n_points, delta, source="sketch")
        return [HandleSpec(sel.control_points, sel.region, "surface")]


@sdeform.hookimpl
def sdeform_handle_sources():
    return [SketchSource()]
