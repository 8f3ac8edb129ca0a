"""Shading for the editor's view: normals that follow the curves, and a headlight.

Open3D 0.20 updates a mesh's vertex positions and colours in place
(``Scene.update_geometry`` with the points and colours flags) but refuses
normals (``_Map_base::at``, see docs/editor.md). So the editor shades on the
CPU: an unlit mesh whose vertex colours are a headlight term of its normals,
recomputed when the mesh moves or the camera turns.

During a drag the normals are not recomputed from the triangles: they are
carried through the curves' frames like the positions are. The library's
deformation is a function of curve state that any mesh with the same vertex
labels can follow, so a copy of the rest mesh pushed out a small distance
``h`` along its rest normals, deformed by a second Deformer fed the very same
Curve objects, gives ``n' ~ (deform(x + h n) - deform(x)) / h``. That costs one
more deformation (the same vectorised kernel) instead of a face-normal scatter.
No Open3D import here.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

import sdeform
from sdeform.deformer import Deformer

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
    """Deformed shading normals from the curves' frames, at the cost of one deformation.

    Parameters
    ----------
    mesh : the Document's rest mesh.
    rest_normals : (n, 3) unit rest normals.
    constraint_lookup : the Document's constraint lookup (``doc.components.constraints.get``),
        so constrained curves bend the offset copy exactly like the mesh.
    offset : distance ``h`` along the normals, as a fraction of the bounding radius.
    """

    def __init__(self, mesh: sdeform.Mesh, rest_normals: np.ndarray, constraint_lookup=None,
                 offset: float = 1e-3):
        v = mesh.vertices
        radius = float(np.linalg.norm(v - v.mean(axis=0), axis=1).max())
        self.h = offset * radius
        self.rest_normals = np.asarray(rest_normals, dtype=np.float64)
        shifted = sdeform.Mesh(v + self.h * self.rest_normals, mesh.faces, name=f"{mesh.name} (normal offset)")
        self._deformer = Deformer(shifted, constraint_lookup)

    def prepare(self, curves) -> None:
        """Bind new curves now (slow, once per curve) so a later drag is fast."""
        self._deformer.positions(list(curves))

    def __call__(self, curves, positions: np.ndarray) -> np.ndarray:
        """(n, 3) float64 unit normals of the mesh deformed to ``positions`` by ``curves``."""
        curves = list(curves)
        if not curves:
            return self.rest_normals
        shifted = self._deformer.positions(curves)
        return normalised(shifted - positions)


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
    lambert = np.abs(n[:, 0] * d[0] + n[:, 1] * d[1] + n[:, 2] * d[2])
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
