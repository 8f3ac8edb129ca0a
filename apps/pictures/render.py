"""Pictures of meshes, curves and control points seen through an ``sdeform.Camera``: the rendering API.

::

    from sdeform_apps import pictures
    cam = pictures.camera_for(doc.positions, "iso", 800, 600)
    image = pictures.render_meshes([pictures.MeshItem(doc.positions, doc.mesh.faces)], cam, path="pose.png")

Everything is drawn by the numpy z-buffer rasterizer (:mod:`.rasterize`), on
the CPU, so a picture never waits on a GPU driver; docs/pictures.md says why
and what it costs. Lines and markers are solid tubes and balls, hidden by the
meshes in front of them like any surface; with ``xray`` (their default) the
hidden parts are blended on top, faded, so that a curve inside a scan stays
visible, as in the editor.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

import sdeform

from .items import (LineItem, MarkerItem, MeshItem, RenderError, as_item, coordinates, item_radius, line_mesh,
                    marker_mesh, rgb, scene_radius)
from .png import save_png
from .rasterize import Raster, rasterize

#: Opacity of the hidden parts of x-ray lines and markers.
XRAY_OPACITY = 0.55


@dataclass(frozen=True)
class Picture:
    """A rendered picture and the z-buffer of its meshes.

    image : (H, W, 3) uint8 RGB.
    meshes : the :class:`.rasterize.Raster` of the mesh items alone (their
        depth and which item is seen where), what hides lines drawn later.
    """

    image: np.ndarray
    meshes: Raster

    def visible(self, points, tolerance: float) -> np.ndarray:
        """(p,) bool: the points (p, 3) are on screen and no mesh of the picture hides them (see ``Raster.visible``)."""
        return self.meshes.visible(points, tolerance)


def render_picture(items: Iterable, camera: sdeform.Camera, background=(1.0, 1.0, 1.0),
                   xray_opacity: float = XRAY_OPACITY) -> Picture:
    """The :class:`Picture` of meshes, line sets and point markers seen through ``camera``.

    ``items`` and the options are those of :func:`render_meshes`.
    """
    items = [as_item(it) for it in items]
    back = rgb(background, "background")
    if not 0.0 <= float(xray_opacity) <= 1.0:
        raise RenderError(f"xray_opacity must be in [0, 1], got {xray_opacity}")
    radius = scene_radius(items)
    solids, overlays = [], []
    for n, item in enumerate(items):
        if isinstance(item, MeshItem):
            solids.append(_mesh_triangles(item, n))
        else:
            triangles = _overlay_triangles(item, n, radius)
            if triangles is not None:
                overlays.append((triangles, bool(item.xray)))
    meshes = rasterize(solids, camera)
    image = np.where(meshes.covered[..., None], meshes.color, back)
    if overlays:
        over = rasterize([t for t, _ in overlays], camera)
        front = over.covered & (over.depth < meshes.depth)
        image[front] = over.color[front]
        xray = [t for t, seen in overlays if seen]
        if xray and solids:
            # Only x-ray items show through: drawn again on their own when some overlay is not one.
            ghost = over if len(xray) == len(overlays) else rasterize(xray, camera)
            hidden = ghost.covered & (ghost.depth >= meshes.depth) & ~front
            # In the item's flat colour, unshaded: what is seen through the mesh reads as behind it.
            flat = np.array([color for _, _, color in xray])[ghost.mesh[hidden]]
            image[hidden] = (1.0 - xray_opacity) * image[hidden] + xray_opacity * flat
    return Picture(np.round(np.clip(image, 0.0, 1.0) * 255).astype(np.uint8), meshes)


def render_meshes(items: Iterable, camera: sdeform.Camera, path=None, width: int | None = None,
                  height: int | None = None, background=(1.0, 1.0, 1.0),
                  xray_opacity: float = XRAY_OPACITY) -> np.ndarray:
    """Render meshes, line sets and point markers seen through ``camera``; (H, W, 3) uint8 RGB.

    Parameters
    ----------
    items : MeshItem / LineItem / MarkerItem objects, or dicts with their fields
        (a dict with ``faces`` is a mesh, with ``segments`` lines, with ``points`` markers).
    camera : the view; its width and height are the image size unless ``width``/``height`` are given
        (the camera is then resized keeping its vertical field of view).
    path : if given, the image is also written there as PNG.
    background : RGB floats in [0, 1].
    xray_opacity : opacity of the parts of ``xray`` lines and markers hidden behind meshes.
    """
    if width is not None or height is not None:
        camera = sdeform.Camera(camera.eye, camera.target, camera.up, camera.fov_y,
                                int(width or camera.width), int(height or camera.height))
    image = render_picture(items, camera, background, xray_opacity).image
    if path is not None:
        save_png(path, image)
    return image


def _mesh_triangles(item: MeshItem, n: int):
    """(vertices, faces, colours) of a mesh item, checked."""
    v = coordinates(item.vertices, f"render item {n} vertices", (3,))
    f = np.asarray(item.faces)
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= len(v))):
        raise RenderError(f"render item {n} faces must be (m, 3) indices into its {len(v)} vertices")
    if item.colors is None:
        return v, f, rgb(item.color, f"render item {n} color")
    colors = np.clip(coordinates(item.colors, f"render item {n} colors", (3,)), 0.0, 1.0)
    if len(colors) != len(v):
        raise RenderError(f"render item {n} has {len(colors)} colors for {len(v)} vertices")
    return v, f, colors


def _overlay_triangles(item: LineItem | MarkerItem, n: int, radius_of_scene: float):
    """(vertices, faces, colour) of the tubes of a line item or the balls of a marker item; None if empty."""
    radius = item_radius(item, radius_of_scene)
    if not (np.isfinite(radius) and radius > 0):
        raise RenderError(f"render item {n} radius must be a positive number, got {item.radius!r}")
    if isinstance(item, LineItem):
        v, f = line_mesh(coordinates(item.segments, f"render item {n} segments", (2, 3)), radius)
        color = rgb(item.color, "line color")
    else:
        v, f = marker_mesh(coordinates(item.points, f"render item {n} points", (3,)), radius)
        color = rgb(item.color, "marker color")
    return (v, f, color) if len(f) else None
