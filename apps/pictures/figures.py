"""Figures of a handle's segmentation (thesis figure 3.2): region colours, slabs, the stroke."""

from __future__ import annotations

import numpy as np

from sdeform.curves import catmull_rom
from sdeform.protocols import END, FIXED, ROI, START

from .ink import paint_polyline
from .items import LineItem, MarkerItem, MeshItem, polyline_segments
from .png import save_png
from .render import render_meshes

#: Colours of figure 3.2: the start side red, the end side blue, vertices no curve moves grey.
START_COLOR = (0.85, 0.15, 0.12)
END_COLOR = (0.15, 0.3, 0.85)
FIXED_COLOR = (0.6, 0.6, 0.6)


def slab_index(mesh, curve) -> np.ndarray:
    """(n,) slab of every vertex along the curve's rest frames (0 .. K-2; -1 outside the ROI)."""
    from sdeform.binding import assign_slabs
    from sdeform.curves import catmull_rom_tangents
    from sdeform.frames import rest_frames

    pts = curve.rest_control_points
    frames = rest_frames(pts, catmull_rom_tangents(pts), curve.n_frames)
    slab = np.full(mesh.n_vertices, -1, dtype=np.int64)
    roi = np.flatnonzero(curve.region == ROI)
    slab[roi] = np.clip(assign_slabs(mesh.vertices[roi], frames) - 1, 0, curve.n_frames - 2)
    return slab


def region_colors(mesh, curve, bands: int = 10) -> np.ndarray:
    """(n, 3) float64 RGB in [0, 1]: a handle's segmentation as in the thesis' figure 3.2.

    Start side red, end side blue, FIXED grey; the ROI in a green scale
    from yellow-green at the start to blue-green at the end, by slab index,
    in ``bands`` alternating light and dark stripes so slabs can be told apart.
    """
    n_slabs = curve.n_frames - 1
    slab = slab_index(mesh, curve)
    colors = np.empty((mesh.n_vertices, 3))
    colors[curve.region == START] = START_COLOR
    colors[curve.region == END] = END_COLOR
    colors[curve.region == FIXED] = FIXED_COLOR
    roi = slab >= 0
    t = slab[roi] / max(n_slabs - 1, 1)
    stripe = (np.floor(t * bands).astype(np.int64) % 2) * 0.2
    green = np.stack([0.6 - 0.55 * t, 0.92 - stripe, 0.15 + 0.5 * t], axis=1)
    colors[roi] = np.clip(green, 0.0, 1.0)
    return colors


def draw_stroke(image: np.ndarray, stroke, color=(0.1, 0.1, 0.1), width: float = 3.0) -> np.ndarray:
    """Paint a pixel polyline (s, 2) into ``image`` (H, W, 3) uint8 in place, ``width`` pixels wide."""
    return paint_polyline(image, stroke, color, width)


def render_segmentation(mesh, curve, camera, path=None, stroke=None, positions=None,
                        show_curve: bool = True, control_points=None) -> np.ndarray:
    """(H, W, 3) uint8 picture of a handle's segmentation seen through ``camera``.

    The mesh (at ``positions``, default the rest vertices) is coloured by
    :func:`region_colors`; the curve is drawn in orange with its control
    points as red balls, visible through the mesh, at ``control_points``
    (default the curve's own: pass ``doc.posed_control_points(id)`` with
    posed ``positions``, or a linked child is drawn where its parent does not
    carry it); ``stroke`` pixels, if given, are drawn over the picture.
    Written to ``path`` as PNG if given.
    """
    vertices = mesh.vertices if positions is None else np.asarray(positions)
    points = curve.control_points if control_points is None else np.asarray(control_points, dtype=np.float64)
    items = [MeshItem(vertices, mesh.faces, colors=region_colors(mesh, curve))]
    if show_curve:
        samples, _ = catmull_rom(points, np.linspace(0.0, 1.0, 200))
        radius = 0.006 * mesh.radius
        items.append(LineItem(polyline_segments(samples), radius=radius))
        items.append(MarkerItem(points, radius=2.5 * radius))
    image = render_meshes(items, camera)
    if stroke is not None:
        draw_stroke(image, stroke)
    if path is not None:
        save_png(path, image)
    return image
