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
from sdeform.threads import bounds, run_pieces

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


#: From this many vertices on, the headlight runs compiled (:mod:`._shading_jit`) when numba is
#: there; below it (control-point spheres, gizmo handles) numpy is quick and loads nothing.
COMPILED_FROM = 20_000
_KERNEL: list = []


def _compiled_headlight():
    """The compiled passes (headlight_into, shade_and_copy), or None without numba (imported on first use)."""
    if not _KERNEL:
        try:
            from ._shading_jit import headlight_into, shade_and_copy
        except ImportError:  # numba missing: the numpy version gives the same colours, slower
            _KERNEL.append(None)
        else:
            _KERNEL.append((headlight_into, shade_and_copy))
    return _KERNEL[0]


def _light(view_direction) -> np.ndarray:
    d = -np.asarray(view_direction, dtype=np.float32)
    return d / np.linalg.norm(d)


def shade_for_upload(positions: np.ndarray, normals: np.ndarray, view_direction, albedo: np.ndarray,
                     positions_out: np.ndarray, colours_out: np.ndarray) -> None:
    """What the editor uploads each event: ``positions`` (n, 3) as float32 into ``positions_out`` and
    the :func:`headlight` colours into ``colours_out``, compiled in one pass over the vertices (in
    pieces shared with a helper thread) from ``COMPILED_FROM`` vertices on."""
    n = np.ascontiguousarray(normals, dtype=np.float32)
    kernels = _compiled_headlight() if len(n) >= COMPILED_FROM else None
    if kernels is None:
        np.copyto(positions_out, positions)
        headlight(n, view_direction, albedo, compiled=False, out=colours_out)
        return
    p = np.ascontiguousarray(positions, dtype=np.float64)
    d, albedo = _light(view_direction), np.ascontiguousarray(albedo, dtype=np.float32).reshape(-1, 3)
    run_pieces(kernels[1], [(p[lo:hi], n[lo:hi], d, albedo if albedo.shape[0] == 1 else albedo[lo:hi],
                             positions_out[lo:hi], colours_out[lo:hi]) for lo, hi in bounds(len(n))])


def headlight(normals: np.ndarray, view_direction, albedo: np.ndarray, compiled: bool | None = None,
              out: np.ndarray | None = None) -> np.ndarray:
    """(n, 3) float32 C-ordered vertex colours lit by a light at the eye, two-sided.

    ``view_direction`` is the camera's forward vector; ``albedo`` is (3,) or
    (n, 3). A soft ambient term keeps silhouettes readable, and a small
    specular lobe shows curvature while dragging. Normals need not be unit:
    the cosine divides by their length (zero ones shade as ambient).
    ``compiled``: the one-pass numba kernel (None: from ``COMPILED_FROM``
    vertices on, when numba is there; its pieces shared with a helper
    thread, :mod:`sdeform.threads`), else numpy. ``out``: an (n, 3) float32
    C-ordered array to write them into.
    """
    n = np.ascontiguousarray(normals, dtype=np.float32)
    d = _light(view_direction)
    albedo = np.ascontiguousarray(albedo, dtype=np.float32).reshape(-1, 3)
    kernels = _compiled_headlight() if compiled is not False and (compiled or len(n) >= COMPILED_FROM) else None
    if kernels is not None:
        if out is None:
            out = np.empty((len(n), 3), dtype=np.float32)
        run_pieces(kernels[0], [(n[lo:hi], d, albedo if albedo.shape[0] == 1 else albedo[lo:hi], out[lo:hi])
                                for lo, hi in bounds(len(n))])
        return out
    # Two-sided (scans have open and flipped patches); no BLAS call for a (n, 3) @ (3,) product.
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
    colours = albedo * shade[:, None]  # (n, 3) C-ordered whether the albedo is one colour or one a vertex
    colours += (0.18 * specular)[:, None]
    if out is None:
        return np.clip(colours, 0.0, 1.0, out=colours)
    return np.clip(colours, 0.0, 1.0, out=out)


def region_albedo(n_vertices: int, curves, selected: int | None = None) -> np.ndarray:
    """(n, 3) float32 base colours with each curve's ROI tinted (the selected curve strongest)."""
    albedo = np.broadcast_to(BASE_COLOUR, (n_vertices, 3)).copy()
    for i, curve in enumerate(curves):
        roi = curve.region == sdeform.ROI
        strength = 0.75 if curve.id == selected else 0.4
        tint = ROI_COLOURS[i % len(ROI_COLOURS)]
        albedo[roi] = (1 - strength) * BASE_COLOUR + strength * tint
    return albedo
