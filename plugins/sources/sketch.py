"""Handle source ``sketch``: a stroke drawn over the rendered mesh becomes a surface curve.

The stroke is filtered, cut by two planes at its ends, and the region
between them grown over the mesh topology from the triangles under the
stroke; the control points are samples of the stroke cast onto the mesh
(thesis 3.1 and 4.1; the steps are in :mod:`.stroke`).
"""

from __future__ import annotations

import sdeform
from sdeform.protocols import HandleSpec

from .stroke import StrokeSource


class SketchSource(StrokeSource):
    """A surface curve from a stroke over the mesh (docs/sketching.md)."""

    name = "sketch"

    def handles(self, mesh, selection, n_points):
        return [HandleSpec(selection.control_points, selection.region, "surface")]


@sdeform.hookimpl
def sdeform_handle_sources():
    return [SketchSource()]
