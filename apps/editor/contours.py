"""Suggestive-contour lines shown before they become curves: find them, drop the unwanted, make curves.

The ``suggestive-contours`` source makes one curve per line it finds from a
view (thesis chapter 6), longest first; its ``exclude`` takes the numbers of
the lines to leave out, and :func:`suggestive_lines` returns the same lines
in the same order. So the editor finds the lines of the posed model from
the current view, draws them (yellow; dropped ones grey), lets a click on a
line drop it or bring it back, and then makes the curves with that view's
camera and the dropped numbers. The camera is the one the lines were found
from, whatever the view is when the curves are made: a line's number only
means something for its view.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import sdeform

#: A click within this many pixels of a drawn line picks it.
PICK_PIXELS = 8.0


@dataclass
class ContourPreview:
    """The lines found from ``camera`` (each an (k, 3) polyline, ``closed`` or not), and which are dropped."""

    camera: sdeform.Camera
    lines: list
    closed: list
    dropped: set = field(default_factory=set)

    @property
    def kept(self) -> list[int]:
        return [i for i in range(len(self.lines)) if i not in self.dropped]

    def toggle(self, index: int) -> None:
        """Drop line ``index``, or bring it back."""
        self.dropped ^= {int(index)}

    def line_at(self, camera: sdeform.Camera, pixel, tolerance: float = PICK_PIXELS) -> int | None:
        """The line drawn nearest to ``pixel`` (x, y) in ``camera`` within ``tolerance`` pixels, or None."""
        best, found = float(tolerance), None
        p = np.asarray(pixel, dtype=np.float64)
        for i, (points, closed) in enumerate(zip(self.lines, self.closed)):
            px, depth = camera.project(points)
            if closed:
                px, depth = np.vstack([px, px[:1]]), np.append(depth, depth[0])
            a, b = px[:-1], px[1:]
            ok = (depth[:-1] > 0) & (depth[1:] > 0)
            if not ok.any():
                continue
            a, b = a[ok], b[ok]
            d = b - a
            t = np.clip(((p - a) * d).sum(axis=1) / np.maximum((d * d).sum(axis=1), 1e-12), 0.0, 1.0)
            gap = float(np.linalg.norm(a + t[:, None] * d - p, axis=1).min())
            if gap <= best:
                best, found = gap, i
        return found


def find_lines(doc: sdeform.Document, camera: sdeform.Camera) -> ContourPreview:
    """The lines the ``suggestive-contours`` source would make curves from in ``camera``, on the model as
    posed now (the mesh the Document gives the source), numbered as the source numbers them."""
    from sdeform_builtins.sources.suggestive_contours import suggestive_lines

    positions = doc.positions
    posed = doc.mesh if np.array_equal(positions, doc.mesh.vertices) else doc.mesh.with_vertices(positions)
    found = suggestive_lines(posed, camera)
    if not found:
        raise sdeform.HandleError("no suggestive contour or contour line long enough is seen from this view: "
                                  "turn the model to show its folds")
    return ContourPreview(camera, [np.asarray(line.points, dtype=np.float64) for line in found],
                          [bool(line.closed) for line in found])
