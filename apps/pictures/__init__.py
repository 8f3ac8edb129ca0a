"""Pictures: offscreen images of meshes, curves and lines, drawn on the CPU (never hangs).

The one rendering API outside the editor (docs/pictures.md)::

    from sdeform_apps import pictures
    cam = pictures.camera_for(doc.positions, "iso", 800, 600)
    image = pictures.render_meshes([pictures.MeshItem(doc.positions, doc.mesh.faces),
                                    pictures.MarkerItem(curve.control_points)], cam, path="pose.png")

Modules, one topic each: ``items`` (what can be drawn), ``cameras`` (framing),
``rasterize`` (the numpy z-buffer), ``render`` (items to a picture, with the
x-ray overlay), ``ink`` (2D lines over a picture), ``png``, ``layout``
(captions and side-by-side), and the figures built on them: ``figures``
(segmentation, thesis figure 3.2) and ``weights`` (blend weights).
"""

from .cameras import VIEWS, camera_for
from .items import (CURVE_COLOR, MESH_COLOR, POINT_COLOR, LineItem, MarkerItem, MeshItem, RenderError,
                    polyline_segments)
from .layout import draw_text, side_by_side
from .png import read_png, save_png
from .render import Picture, render_meshes, render_picture

__all__ = ["VIEWS", "camera_for", "CURVE_COLOR", "MESH_COLOR", "POINT_COLOR", "LineItem", "MarkerItem", "MeshItem",
           "RenderError", "polyline_segments", "draw_text", "side_by_side", "read_png", "save_png", "Picture",
           "render_meshes", "render_picture"]
