"""Shading for the editor's view: normals that follow the curves, and a headlight.

Open3D 0.20 updates a mesh's vertex positions and colours in place
(``Scene.update_geometry`` with the points and colours flags) but refuses
normals (``_Map_base::at``, see docs/editor.md). So the editor shades on the
CPU: an unlit mesh whose vertex colours are a headlight term of its normals,
recomputed when the mesh moves or the camera turns.

During a drag the normals are not recomputed from the triangles: they are
carried through the curves' frames like the positions are. Each rest normal
n becomes ``J n``, the derivative of the deformation along n, computed by the
Document's deformer from per-vertex derivative features and the same group
matrices as the positions (one more product per group, no second mesh and no
second frame field). That costs less than the positions, against 5-7 ms for
Open3D's vertex normals at 173k vertices. No Open3D import here.
"""

from __future__ import annotations

import numpy as np

import sdeform

#: Base colour of the model and the tints of region-of-interest colouring (linear RGB).
BASE_COLOUR = np.array([0.78, 0.74, 0.68], dtype=np.float32)
ROI_COLOURS = np.array([[0.95, 0.55, 0.25], [0.35, 0.65, 0.95], [0.45, 0.85, 0.45], [0.85, 0.45, 0.85],
                        [0.95, 0.85, 0.35], [0.40, 0.85, 0.85]], dtype=np.float32)


class CarriedNormals:
    """Deformed shading normals carried through the curves' frames.

    The Document maps each rest normal n to ``J n``, the derivative of the
    deformation along n, with the same per-group products as the positions
    (``Document.carried_directions``): no face normals, no second mesh. The
    result is not renormalised (the headlight divides by the length).

    Parameters
    ----------
    doc : the Document shown.
    rest_normals : (n, 3) unit rest normals.
    """

    def __init__(self, doc: sdeform.Document, rest_normals: np.ndarray):
        self.doc = doc
        self.rest_normals = np.asarray(rest_normals, dtype=np.float32)

    def prepare(self) -> None:
        """Build the derivative features of every curve now (a pass per new curve), not on a drag."""
        self.doc.prepare_directions(self.rest_normals)

    def __call__(self) -> np.ndarray:
        """(n, 3) float32 normals of the mesh as the Document deforms it now (not unit length)."""
        if not self.doc.curves:
            return self.rest_normals
        return self.doc.carried_directions(self.rest_normals)


def prepared_normals(doc: sdeform.Document) -> CarriedNormals:
    """The Document's curves bound and their normal features built: work to do off the GUI thread
    when a document is opened (a session's curves bind on first use)."""
    doc.positions
    carried = CarriedNormals(doc, doc.mesh.vertex_normals)
    carried.prepare()
    return carried


def headlight(normals: np.ndarray, view_direction, albedo: np.ndarray) -> np.ndarray:
    """(n, 3) float32 vertex colours lit by a light at the eye, two-sided.

    ``view_direction`` is the camera's forward vector; ``albedo`` is (3,) or
    (n, 3). A soft ambient term keeps silhouettes readable, and a small
    specular lobe shows curvature while dragging.
    """
    n = np.asarray(normals, dtype=np.float32)
    d = -np.asarray(view_direction, dtype=np.float32)
    d /= np.linalg.norm(d)
    # Two-sided (scans have open and flipped patches); no BLAS call for a (n, 3) @ (3,) product.
    # Normals need not be unit: the cosine divides by their length (zero ones shade as ambient).
    lambert = np.abs(n[:, 0] * d[0] + n[:, 1] * d[1] + n[:, 2] * d[2])
    length2 = np.einsum("ij,ij->i", n, n)
    np.maximum(length2, np.float32(1e-30), out=length2)
    lambert /= np.sqrt(length2, out=length2)
    np.minimum(lambert, np.float32(1.0), out=lambert)
    p8 = lambert * lambert
    p8 *= p8
    p8 *= p8
    specular = p8 * p8 * p8  # lambert ** 24 without a pow per vertex
    shade = 0.22 + 0.78 * lambert
    colours = np.asarray(albedo, dtype=np.float32) * shade[:, None]
    colours += (0.18 * specular)[:, None]
    return np.clip(colours, 0.0, 1.0, out=colours)


def region_albedo(n_vertices: int, curves, selected: int | None = None) -> np.ndarray:
    """(n, 3) float32 base colours with each curve's ROI tinted (the selected curve strongest)."""
    albedo = np.broadcast_to(BASE_COLOUR, (n_vertices, 3)).copy()
    for i, curve in enumerate(curves):
        roi = curve.region == sdeform.ROI
        strength = 0.75 if curve.id == selected else 0.4
        tint = ROI_COLOURS[i % len(ROI_COLOURS)]
        albedo[roi] = (1 - strength) * BASE_COLOUR + strength * tint
    return albedo
