"""Handle source ``suggestive-contours``: the lines that convey a shape from a view become curves (thesis ch. 6).

``doc.add_handle("suggestive-contours", camera=cam)`` finds the contours and
suggestive contours of the mesh seen from the camera (:mod:`.lines`, DeCarlo
et al. 2003), chains them into polylines (algorithm 7), keeps the ones the
user can see that are at least ``min_length`` long (default a quarter of the
bounding radius R), drops the ones listed in ``exclude`` and makes one
surface curve per remaining line, all in one undo step:

* control points: at equal arc length along the 3D polyline, as many as the
  curve through them needs to follow the line (thesis 6.1: curves *fitted*
  to the lines): the fewest of ``FIT_COUNTS`` (6 to 48) whose Catmull-Rom curve stays within ``FIT_TOLERANCE`` bounding radii of
  the line both ways (:func:`fitted_points`), or exactly ``n_points`` if given;
* region: the ring-geodesic neighbourhood of the triangles the line
  crosses (:mod:`.rings`), at most ``max_rings`` rings, never entering
  another kept line's triangles. With ``region="rings"`` (the default)
  those vertices are the ROI; with ``region="planes"`` (the thesis, 6.3)
  the line is segmented as a sketch (section 3.1: cutting planes at its
  ends) and the rings keep their START / ROI / END labels. Every vertex
  past the rings is ``FIXED``: the curve never moves it;
* influence: with ``falloff="thesis"`` (the default) the thesis'
  exp(-d^2 / 2 sigma^2) with sigma = sqrt(d), d the ring index (6.4), that
  is exp(-d/2), stopping with a step of exp(-K/2) after the last ring K;
  with ``falloff="gaussian"`` (the default when ``sigma`` is given) a
  Gaussian of width ``sigma`` shifted to reach 0 just past the last ring.
  docs/math.md (chapter 6) has the measured difference.

:func:`suggestive_lines` returns the lines this source would use, in the
same order (longest first), so a UI can show them numbered and pass the
numbers of unwanted ones as ``exclude``.
"""

from __future__ import annotations

from numbers import Integral, Real

import numpy as np

import sdeform
from sdeform.camera import Camera
from sdeform.curves import catmull_rom, resample_polyline
from sdeform.errors import HandleError
from sdeform.protocols import FIXED, ROI, HandleSpec, Parameter

from sdeform.lines import DEFAULT_THRESHOLD, KINDS, Polyline, chain_lines, extract_lines
from sdeform.rings import ring_distance, ring_weights, thesis_ring_weights
from sdeform.regions import segment_between_planes

from .._open3d_raycast import visible_points
from .stroke import check_camera

VERSION = "1.0"
NAME = "suggestive-contours"

#: Defaults: control points per curve, rings of influence, minimum line length as a fraction of R.
DEFAULT_POINTS = 6
#: A fitted curve strays at most this many bounding radii from its line ...
FIT_TOLERANCE = 0.02
#: ... with the first of these point counts that does (the last if none does).
FIT_COUNTS = (DEFAULT_POINTS, 8, 10, 12, 16, 20, 24, 32, 40, 48)
DEFAULT_RINGS = 10
DEFAULT_MIN_LENGTH = 0.25
#: How a line's region and influence are made, the defaults first (docs/math.md, chapter 6).
REGIONS = ("rings", "planes")
FALLOFFS = ("thesis", "gaussian")
#: A line counts as seen when at least this fraction of its length is unoccluded and on screen.
VISIBLE_FRACTION = 0.5


# -- checks ------------------------------------------------------------------------


def _check_camera(camera) -> Camera:
    return check_camera(camera, NAME, why="the lines depend on the view")


def _number(value, name: str, minimum: float, integer: bool = False, strict: bool = False):
    ok = isinstance(value, (Integral, Real)) and not isinstance(value, bool) and np.isfinite(value)
    if ok and integer:
        ok = int(value) == value
    if ok:
        ok = value > minimum if strict else value >= minimum
    if not ok:
        kind = "a whole number" if integer else "a number"
        rel = ">" if strict else ">="
        raise HandleError(f"{NAME}: {name} must be {kind} {rel} {minimum}, got {value!r}")
    return int(value) if integer else float(value)


def winding_number(mesh, point) -> float:
    """Generalised winding number of ``mesh`` around ``point`` (1 inside a closed outward mesh, 0 outside).

    The sum of the signed solid angles of the triangles seen from the point
    (Van Oosterom and Strackee), divided by 4 pi; vectorised over faces.
    """
    p = np.asarray(point, dtype=np.float64)
    total = 0.0
    f = mesh.faces
    for s in range(0, len(f), 65536):
        fc = f[s:s + 65536]
        a, b, c = (mesh.vertices[fc[:, j]] - p for j in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb
               + np.einsum("ij,ij->i", b, c) * la)
        total += float(np.sum(2.0 * np.arctan2(det, den)))
    return total / (4.0 * np.pi)


def check_view(mesh, camera: Camera) -> None:
    """Refuse a camera inside the mesh or one that sees none of it, with what to do."""
    eye = np.asarray(camera.eye)
    if abs(winding_number(mesh, eye)) > 0.5:
        raise HandleError(f"{NAME}: the camera eye {np.round(eye, 6).tolist()} is inside the mesh; contours "
                          "are seen from outside: move the camera out of the model")
    pixels, depth = camera.project(mesh.vertices[mesh.referenced])
    on_screen = (depth > 0) & (pixels[:, 0] >= 0) & (pixels[:, 0] <= camera.width) \
        & (pixels[:, 1] >= 0) & (pixels[:, 1] <= camera.height)
    if not on_screen.any():
        raise HandleError(f"{NAME}: the camera at {np.round(eye, 6).tolist()} looking at "
                          f"{np.round(camera.target, 6).tolist()} sees no part of the mesh: turn it towards the model")


# -- lines the user can see ------------------------------------------------------------


def _visible_fraction(mesh, camera: Camera, line: Polyline) -> float:
    """Fraction of the line's length on screen and not hidden behind the mesh (a ray to each segment)."""
    seg = np.linalg.norm(np.diff(line.points, axis=0), axis=1)
    if seg.sum() <= 0:
        return 0.0
    seen = visible_points(mesh, camera, 0.5 * (line.points[1:] + line.points[:-1]), mesh.face_normals[line.faces])
    return float(seg[seen].sum() / seg.sum())


def suggestive_lines(mesh, camera, min_length: float | None = None, threshold: float = DEFAULT_THRESHOLD,
                     kinds=KINDS, visible_only: bool = True) -> list[Polyline]:
    """The chained contour / suggestive-contour lines seen from ``camera``, longest first.

    Parameters
    ----------
    min_length : shortest line kept (default a quarter of the bounding radius).
    threshold : suggestive-contour threshold (see :func:`.lines.extract_lines`).
    kinds : which kinds of line, a subset of ``("contour", "suggestive")``.
    visible_only : keep only lines at least half on screen and unoccluded.
    """
    camera = _check_camera(camera)
    kinds = tuple(kinds)
    unknown = [k for k in kinds if k not in KINDS]
    if unknown or not kinds:
        raise HandleError(f"{NAME}: kinds must be a non-empty subset of {list(KINDS)}, got {list(kinds)}")
    if min_length is None:
        min_length = DEFAULT_MIN_LENGTH * mesh.radius
    min_length = _number(min_length, "min_length", 0.0)
    threshold = _number(threshold, "threshold", 0.0)
    lines = extract_lines(mesh, camera, threshold, contours="contour" in kinds, suggestive="suggestive" in kinds)
    found = chain_lines(lines, min_length)
    if visible_only:
        found = [line for line in found if _visible_fraction(mesh, camera, line) >= VISIBLE_FRACTION]
    return found


def control_points(line: Polyline, n_points: int) -> np.ndarray:
    """(n_points, 3) points at equal arc length along the line (a loop is opened at its start)."""
    if line.closed:
        return resample_polyline(line.points, n_points + 1)[:-1]
    return resample_polyline(line.points, n_points)


def fitted_points(line: Polyline, tolerance: float) -> np.ndarray:
    """(n, 3) the fewest control points of ``FIT_COUNTS`` (:func:`control_points`) whose Catmull-Rom
    curve and the line are within ``tolerance`` of each other, both ways, between dense samples of
    both (a loop's closing stretch, which the opened curve does not cover, left out); the most if
    none is."""
    from scipy.spatial import cKDTree

    dense = max(8 * len(line.points), 200)
    along = resample_polyline(line.points, dense)  # the line, between its vertices too
    line_tree = cKDTree(along)
    t = np.linspace(0.0, 1.0, dense)
    for n in FIT_COUNTS:
        points = control_points(line, n)
        samples, _ = catmull_rom(points, t)
        if line_tree.query(samples)[0].max() <= tolerance and cKDTree(samples).query(
                along[:dense - dense // (n + 1)] if line.closed else along)[0].max() <= tolerance:
            return points
    return points


def line_region(mesh, line: Polyline, others, max_rings: int, sigma: float | None = None, region: str = "rings",
                falloff: str = "thesis", points: np.ndarray | None = None):
    """(region (n,) int8, influence (n,) float64) of a curve on ``line``, the other lines' triangles as barriers.

    ``region="planes"`` labels the rings by the thesis' segmentation of the
    curve through ``points`` (its control points; default: the line's).
    """
    barrier = np.concatenate([o.faces for o in others]) if others else None
    dist = ring_distance(mesh, line.faces, max_rings, barrier)
    reached = dist >= 0
    if region == "planes":
        pts = control_points(line, DEFAULT_POINTS) if points is None else points
        _, tangents = catmull_rom(pts, np.array([0.0, 1.0]))
        seeds = np.unique(mesh.faces[line.faces].ravel())
        sides = segment_between_planes(mesh, pts[0], tangents[0], pts[-1], -tangents[-1], seeds)
        labels = np.where(reached, sides, FIXED).astype(np.int8)
    else:
        labels = np.where(reached, ROI, FIXED).astype(np.int8)
    weights = thesis_ring_weights(dist) if falloff == "thesis" else ring_weights(dist, max_rings, sigma)
    return labels, weights


class SuggestiveContourSource:
    """Curves on the contours and suggestive contours seen from a camera."""

    name = NAME
    version = VERSION
    #: The scalar settings (besides the camera, the lines to exclude and the kinds of line).
    parameters = (
        Parameter("min_length", float, None, minimum=0.0,
                  help=f"shortest line kept, in mesh units (default {DEFAULT_MIN_LENGTH:g} bounding radii)"),
        Parameter("max_rings", int, DEFAULT_RINGS, minimum=0, help="rings of triangles each line's region reaches"),
        Parameter("threshold", float, DEFAULT_THRESHOLD, minimum=0.0,
                  help="suggestive-contour threshold, scaled by the feature size (docs/suggestive-contours.md)"),
        Parameter("n_points", int, None, minimum=2,
                  help=f"control points of each curve (default: the fewest, from {DEFAULT_POINTS}, whose curve "
                       f"follows its line within {FIT_TOLERANCE:g} bounding radii)"),
        Parameter("sigma", float, None, minimum=0.0, above_minimum=True,
                  help="width of the 'gaussian' falloff in rings (default (max_rings + 1) / 2)"),
        Parameter("visible_only", bool, True, help="keep only the lines seen from the camera"),
        Parameter("region", str, REGIONS[0], choices=REGIONS,
                  help="'rings': the rings are the ROI; 'planes': the thesis' cutting planes label them (6.3)"),
        Parameter("falloff", str, None, choices=FALLOFFS,
                  help="'thesis': exp(-d/2), sigma = sqrt(d) (6.4); 'gaussian': width sigma, 0 past the last ring "
                       "(default 'thesis', or 'gaussian' when sigma is given)"),
    )

    def create(self, mesh, camera=None, min_length: float | None = None, max_rings: int = DEFAULT_RINGS,
               threshold: float = DEFAULT_THRESHOLD, n_points: int | None = None, exclude=(),
               kinds=KINDS, sigma: float | None = None, visible_only: bool = True, region: str = REGIONS[0],
               falloff: str | None = None, **extra):
        if extra:
            raise HandleError(f"{NAME} handle: unknown parameters {sorted(extra)} (known: camera, min_length, "
                              "max_rings, threshold, n_points, exclude, kinds, sigma, visible_only, region, falloff)")
        if region not in REGIONS:
            raise HandleError(f"{NAME}: region must be one of {list(REGIONS)}, got {region!r}")
        if falloff is None:
            falloff = "gaussian" if sigma is not None else "thesis"
        if falloff not in FALLOFFS:
            raise HandleError(f"{NAME}: falloff must be one of {list(FALLOFFS)}, got {falloff!r}")
        if sigma is not None and falloff == "thesis":
            raise HandleError(f"{NAME}: sigma sets the 'gaussian' falloff's width; the thesis falloff has "
                              "sigma = sqrt(ring distance): leave sigma out or use falloff='gaussian'")
        camera = _check_camera(camera)
        max_rings = _number(max_rings, "max_rings", 0, integer=True)
        if n_points is not None:
            n_points = _number(n_points, "n_points", 2, integer=True)
        if sigma is not None:
            sigma = _number(sigma, "sigma (rings)", 0.0, strict=True)
        check_view(mesh, camera)
        found = suggestive_lines(mesh, camera, min_length, threshold, kinds, visible_only)
        if not found:
            length = DEFAULT_MIN_LENGTH * mesh.radius if min_length is None else min_length
            raise HandleError(f"{NAME}: no {' or '.join(kinds)} line of length >= {length:.4g} is seen from this "
                              "view: move the camera, or lower min_length or threshold")
        try:
            excluded = {int(i) for i in exclude}
        except (TypeError, ValueError):
            raise HandleError(f"{NAME}: exclude must be a list of line numbers, got {exclude!r}") from None
        bad = sorted(i for i in excluded if not 0 <= i < len(found))
        if bad:
            raise HandleError(f"{NAME}: exclude names lines {bad}, but this view has lines 0..{len(found) - 1}")
        kept = [line for i, line in enumerate(found) if i not in excluded]
        if not kept:
            raise HandleError(f"{NAME}: every line of this view is excluded; nothing to make a curve from")
        specs = []
        for i, line in enumerate(kept):  # one curve per line
            points = fitted_points(line, FIT_TOLERANCE * mesh.radius) if n_points is None else \
                control_points(line, n_points)
            labels, influence = line_region(mesh, line, kept[:i] + kept[i + 1:], max_rings, sigma, region, falloff,
                                            points)
            if not (labels == ROI).any():
                raise HandleError(f"{NAME}: line {found.index(line)} has no vertex between its end planes within "
                                  f"{max_rings} rings; use region='rings' or exclude it")
            specs.append(HandleSpec(points, labels, "surface", {}, influence))
        return specs


@sdeform.hookimpl
def sdeform_handle_sources():
    return [SuggestiveContourSource()]
