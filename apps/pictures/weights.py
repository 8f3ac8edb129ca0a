"""Pictures of blend weights: a curve's share of motion on the mesh, blue (1) to red (0),
as the thesis' figure 5.8 (right)."""

from __future__ import annotations

import numpy as np

from .render import render_meshes


def weight_colors(weights) -> np.ndarray:
    """(n, 3) RGB in [0, 1]: 1 -> blue, 0 -> red, through white-ish purple in between."""
    w = np.clip(np.asarray(weights, dtype=np.float64), 0.0, 1.0)[:, None]
    red, blue = np.array([0.85, 0.15, 0.1]), np.array([0.1, 0.3, 0.9])
    return (1 - w) * red + w * blue


def render_blend_weights(doc, curve_id: int, camera, path=None, positions=None) -> np.ndarray:
    """Render ``doc``'s mesh coloured by one curve's blend weights, with the curves drawn."""
    verts = doc.positions if positions is None else positions
    items = [{"vertices": verts, "faces": doc.mesh.faces, "colors": weight_colors(doc.blend_weights(curve_id))}]
    for c in doc.curves.values():
        items.append({"points": c.control_points, "color": (1.0, 0.85, 0.0) if c.id == curve_id else (1, 1, 1),
                      "radius": 0.012 * doc.mesh.radius, "xray": True})
    return render_meshes(items, camera, path=path)
