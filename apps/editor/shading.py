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
import scipy.sparse as sp

import sdeform

#: Base colour of the model and the tints of region-of-interest colouring (linear RGB).
BASE_COLOUR = np.array([0.78, 0.74, 0.68], dtype=np.float32)
ROI_COLOURS = np.array([[0.95, 0.55, 0.25], [0.35, 0.65, 0.95], [0.45, 0.85, 0.45], [0.85, 0.45, 0.85],
                        [0.95, 0.85, 0.35], [0.40, 0.85, 0.85]], dtype=np.float32)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, incidence: sp.csr_matrix | None = None) -> np.ndarray:
    """(n, 3) float64 unit area-weighted vertex normals; zero for unreferenced vertices.

    ``incidence`` is the (n, m) vertex-face matrix from :func:`vertex_face_incidence`
    (built once per mesh; pass it to avoid rebuilding it).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if incidence is None:
        incidence = vertex_face_incidence(f, len(v))
    face_normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return normalised(incidence @ face_normals)


def vertex_face_incidence(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(n, m) sparse matrix with a 1 where vertex i is a corner of face j."""
    f = np.asarray(faces)
    m = len(f)
    return sp.csr_matrix((np.ones(3 * m), (f.ravel(), np.repeat(np.arange(m), 3))), shape=(n_vertices, m))


def normalised(vectors: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows stay zero."""
    length = np.sqrt(np.einsum("ij,ij->i", vectors, vectors))
    # 1 / max(length, tiny) keeps zero rows at zero; much cheaper than a masked divide.
    inverse = 1.0 / np.maximum(length, np.finfo(vectors.dtype).tiny if vectors.dtype.kind == "f" else 1e-300)
    return vectors * inverse[:, None]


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
