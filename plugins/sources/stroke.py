"""From a stroke drawn over the rendered mesh to a curve's control points and region (sketch and skeleton sources).

From pixels to a bound curve (thesis 3.1 and 4.1, docs/sketching.md):

1. The stroke is filtered (algorithm 1): a point is kept once the running
   mean of the points since the last kept one is ``delta`` pixels away.
2. Rays through the first and last filtered points give the hits i_0, i_1
   (:func:`.._open3d_raycast.cast_pixels`: a screen grid on a mesh seen for
   the first time, e.g. a posed one, else Open3D's scene cached per mesh). A
   stroke whose ends miss the mesh is refused.
3. Cutting planes through i_0 and i_1, normals the first and (reversed) last
   stroke segments unprojected at the depth of their hit, so both face the ROI.
4. The ROI is grown over the mesh topology, between both planes, from the
   triangles hit by rays through the stroke, sampled every pixel along it.
   Growing over the topology is what keeps out a part that lies between the
   planes and under the stroke but is hidden behind the part the user drew
   on (the far leg of the horse). Every connected component hit by those
   rays is grown, so a stroke over a mesh in several pieces binds all the
   pieces it crosses and none it does not. The region is then cut along the
   stroke (:func:`sdeform.regions.cut_along_path`, bands across it on the
   screen): a part joined to the drawn one only at an end of the stroke,
   through the space between the planes (the far fore leg through the chest
   when the view tilts the planes), is left out and goes with that end.
5. The rest of the mesh is labelled start or end by flooding from the ROI's
   border (algorithm 3), unreached components by plane side.
6. Control points: ``n_points`` samples at equal arc length along the
   filtered stroke (algorithms 4, 5), ray cast onto the mesh. Where a sample
   misses the mesh (over a gap between two pieces, a hole), the point is
   bridged: it is placed under its pixel at the view depth interpolated,
   along the stroke, between the nearest control points on either side
   that hit (the ends always do), so the curve spans the gap smoothly.

:func:`select_from_stroke` does steps 1 to 6 for the ``sketch`` and
``skeleton`` sources.
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

from sdeform.camera import Camera, CameraError
from sdeform.curves import arc_length
from sdeform.errors import HandleError
from sdeform.protocols import END, FIXED, ROI, START, HandleSpec, Parameter
from sdeform.regions import segment_between_planes

from .._open3d_raycast import cast_pixels, in_view

VERSION = "1.0"

#: Control points of a new curve, and the filter's minimum segment (pixels).
DEFAULT_POINTS = 6
DEFAULT_DELTA = 5.0
#: Seed rays are cast along the filtered stroke at most this many pixels apart ...
SEED_SPACING = 1.0
#: ... and at most this many of them (a stroke longer than that is sampled more sparsely).
MAX_SEED_RAYS = 8192


# -- checking the request -------------------------------------------------------


def check_stroke(stroke, source: str = "sketch") -> np.ndarray:
    """The stroke as (s, 2) float64 pixels with repeated consecutive points removed."""
    if stroke is None:
        raise HandleError(f"{source} handle needs stroke=(s, 2) array of pixels (x right, y down)")
    try:
        px = np.asarray(stroke, dtype=np.float64)
    except (TypeError, ValueError):
        raise HandleError(f"{source} stroke must be (s, 2) pixel coordinates, got {stroke!r:.80}") from None
    if px.size == 0:
        raise HandleError(f"{source} stroke is empty: draw at least two points over the mesh")
    if px.ndim != 2 or px.shape[1] != 2:
        raise HandleError(f"{source} stroke must be an (s, 2) array of pixels, got shape {px.shape}")
    bad = ~np.isfinite(px).all(axis=1)
    if bad.any():
        raise HandleError(f"{source} stroke has {int(bad.sum())} non-finite pixels "
                          f"(first at index {int(np.flatnonzero(bad)[0])})")
    keep = np.concatenate([[True], (np.diff(px, axis=0) != 0).any(axis=1)])
    px = px[keep]
    if len(px) < 2:
        raise HandleError(f"{source} stroke has a single point {px[0].tolist()}: a curve needs a stroke "
                          "of at least two distinct points")
    return px


def check_camera(camera, source: str = "sketch", why: str = "the view the stroke was drawn in") -> Camera:
    """The camera (a :class:`sdeform.Camera` or its ``to_dict()``); HandleError naming ``source`` otherwise."""
    if isinstance(camera, Camera):
        return camera
    if isinstance(camera, dict):
        try:
            return Camera.from_dict(camera)
        except (KeyError, TypeError, ValueError, CameraError) as exc:
            raise HandleError(f"{source} camera dict is not a camera: {exc}") from None
    if camera is None:
        raise HandleError(f"{source} handle needs camera=sdeform.Camera(...), {why}")
    raise HandleError(f"{source} camera must be a sdeform.Camera, got {type(camera).__name__}")


def check_options(n_points, delta, source: str = "sketch") -> tuple[int, float]:
    """``n_points`` as an int >= 2 and ``delta`` as a finite float >= 0."""
    if isinstance(n_points, bool) or not isinstance(n_points, (Integral, Real)) \
            or not np.isfinite(n_points) or int(n_points) != n_points:
        raise HandleError(f"{source} n_points must be a whole number of control points, got {n_points!r}")
    if int(n_points) < 2:
        raise HandleError(f"{source} n_points must be at least 2 (a curve needs two control points), got {n_points}")
    if isinstance(delta, bool) or not isinstance(delta, Real) or not np.isfinite(delta) or delta < 0:
        raise HandleError(f"{source} delta (minimum stroke segment, pixels) must be a number >= 0, got {delta!r}")
    return int(n_points), float(delta)


# -- the stroke in 2D --------------------------------------------------------------


def filter_stroke(points, delta: float = DEFAULT_DELTA) -> np.ndarray:
    """(m, 2) stroke points kept by the minimum-segment filter (thesis algorithm 1).

    From the last kept point p0, the following points are averaged one by
    one; the point at which their running mean is ``delta`` or more away
    from p0 is kept and becomes the new p0. The last point of the stroke is
    always the last point of the result: it replaces the last kept point if
    the tail after it is shorter than ``delta / 2`` (so no end segment is a
    jittery sliver), else it is appended.
    """
    p = np.asarray(points, dtype=np.float64)
    if delta <= 0 or len(p) < 3:
        return p.copy()
    kept = [0]
    i = 1
    while i < len(p):
        tail = p[i:]
        means = np.cumsum(tail, axis=0) / np.arange(1, len(tail) + 1)[:, None]
        far = np.flatnonzero(np.linalg.norm(means - p[kept[-1]], axis=1) >= delta)
        if far.size == 0:
            break
        j = i + int(far[0])
        kept.append(j)
        i = j + 1
    last = len(p) - 1
    if kept[-1] != last:
        if len(kept) > 1 and np.linalg.norm(p[last] - p[kept[-1]]) < 0.5 * delta:
            kept[-1] = last
        else:
            kept.append(last)
    return p[kept]


# -- from the stroke to the mesh ---------------------------------------------------------


@dataclass(frozen=True)
class StrokeSelection:
    """What a stroke selects on a mesh (shared by the sketch and skeleton sources).

    Attributes
    ----------
    filtered : (m, 2) float64 filtered stroke pixels.
    planes : ((3,), (3,), (3,), (3,)) origin and unit normal of the first and
        the last cutting plane; both normals face the ROI.
    region : (n,) int8 START / ROI / END label of every vertex.
    control_points : (k, 3) float64 surface-curve control points.
    bridged : (k,) bool, True for control points placed over a miss.
    seeds : (j,) int64 vertices the ROI was grown from.
    """

    filtered: np.ndarray
    planes: tuple
    region: np.ndarray
    control_points: np.ndarray
    bridged: np.ndarray
    seeds: np.ndarray

    @property
    def roi(self) -> np.ndarray:
        return np.flatnonzero(self.region == ROI)


def _describe(px) -> str:
    return f"({px[0]:.1f}, {px[1]:.1f})"


def _plane_normal(camera: Camera, a, b, depth: float) -> np.ndarray:
    """Unit 3D direction from pixel a to pixel b, unprojected at view depth ``depth``."""
    pa, pb = camera.unproject(np.stack([a, b]), depth)
    d = pb - pa
    return d / np.linalg.norm(d)


def _bridge(camera: Camera, pixels, at, hit_at, hit_depth) -> np.ndarray:
    """Points under ``pixels`` at the depth interpolated along the stroke between the hits at ``hit_at``."""
    depth = np.interp(at, hit_at, hit_depth)
    return camera.unproject(pixels, depth)


def select_from_stroke(mesh, stroke, camera, n_points: int = DEFAULT_POINTS, delta: float = DEFAULT_DELTA,
                       source: str = "sketch") -> StrokeSelection:
    """Filter, ray cast and segment: what ``stroke`` drawn in ``camera`` selects on ``mesh``.

    Parameters
    ----------
    mesh : sdeform.Mesh.
    stroke : (s, 2) pixels, x right, y down, origin top-left (the camera's convention).
    camera : sdeform.Camera the stroke was drawn in.
    n_points : control points of the surface curve (>= 2).
    delta : minimum stroke segment of the filter, pixels (0 keeps every point).

    Raises HandleError for an empty, single-point or non-finite stroke, one
    outside the view, one whose first or last point misses the mesh, and
    one that selects no vertex.
    """
    px = check_stroke(stroke, source)
    camera = check_camera(camera, source)
    n_points, delta = check_options(n_points, delta, source)
    visible = in_view(camera, px)
    if not visible.any():
        raise HandleError(f"{source} stroke lies entirely outside the camera's {camera.width}x{camera.height} "
                          f"image (first point {_describe(px[0])})")
    filtered = filter_stroke(px, delta)
    along = arc_length(filtered)
    total = along[-1]
    extent = np.linalg.norm(px - px[0], axis=1).max()
    if extent < delta:
        raise HandleError(f"{source} stroke spans {extent:.1f} pixels, less than delta={delta:g}: too short "
                          "to tell its direction (draw a longer stroke or lower delta)")

    # Seed rays every pixel along the filtered stroke; they include its ends.
    n_seed = int(np.clip(np.ceil(total / SEED_SPACING) + 1, 2, MAX_SEED_RAYS))
    seed_at = np.linspace(0.0, total, n_seed)
    seed_px = np.stack([np.interp(seed_at, along, filtered[:, i]) for i in range(2)], axis=1)
    # Control points at equal arc length (algorithms 4, 5); the ends are i_0, i_1. Their rays are
    # cast with the seeds' in one call: on a mesh seen once, each call projects the whole mesh.
    cp_at = np.linspace(0.0, total, n_points)
    cp_px = np.stack([np.interp(cp_at, along, filtered[:, i]) for i in range(2)], axis=1)
    all_hits = cast_pixels(mesh, camera, np.concatenate([seed_px, cp_px[1:-1]]))
    hits, cp_hits = all_hits[:n_seed], all_hits[n_seed:]
    for end, name in ((0, "starts"), (-1, "ends")):
        if not hits.hit[end]:
            where = "outside the image" if not in_view(camera, seed_px[end:][:1])[0] else "off the mesh"
            raise HandleError(f"{source} stroke {name} at pixel {_describe(seed_px[end])}, {where}: "
                              "both ends of a stroke must lie on the mesh")
    i0, i1 = hits.points[0], hits.points[-1]
    _, depth = camera.project(hits.points[hits.hit])
    d0, d1 = depth[0], depth[-1]
    n0 = _plane_normal(camera, filtered[0], filtered[1], d0)
    n1 = _plane_normal(camera, filtered[-1], filtered[-2], d1)

    tri = hits.triangle[hits.hit]
    seeds = np.unique(mesh.faces[tri].ravel())
    region = segment_between_planes(mesh, i0, n0, i1, n1, seeds, path=seed_px[hits.hit], camera=camera)
    if not (region == ROI).any():
        raise HandleError(f"{source} stroke selects no vertex between its cutting planes (from "
                          f"{_describe(filtered[0])} to {_describe(filtered[-1])}): draw along the part to bind, "
                          "from one end of it to the other")

    points = np.empty((n_points, 3))
    points[0], points[-1] = i0, i1
    points[1:-1] = cp_hits.points
    bridged = np.zeros(n_points, dtype=bool)
    bridged[1:-1] = ~cp_hits.hit
    if bridged.any():
        _, cp_depth = camera.project(points[~bridged])
        points[bridged] = _bridge(camera, cp_px[bridged], cp_at[bridged], cp_at[~bridged], cp_depth)
    if (np.linalg.norm(np.diff(points, axis=0), axis=1) == 0).any():
        raise HandleError(f"{source} stroke gives coincident control points: draw a longer stroke or "
                          f"use fewer than n_points={n_points}")
    return StrokeSelection(filtered, (i0, n0, i1, n1), region, points, bridged, seeds)


class StrokeSource:
    """What the sources that take a stroke share: their parameters and the selection under the stroke.

    A subclass names itself and turns the selection into handles (``handles``).
    """

    name = ""
    version = VERSION
    #: The scalar settings (besides the stroke and the camera).
    parameters = (Parameter("n_points", int, DEFAULT_POINTS, minimum=2, help="control points of the curve"),
                  Parameter("delta", float, DEFAULT_DELTA, minimum=0.0,
                            help="the stroke filter's minimum segment, pixels (0 keeps every point)"))

    def create(self, mesh, stroke=None, camera=None, n_points: int = DEFAULT_POINTS,
               delta: float = DEFAULT_DELTA, **extra) -> list[HandleSpec]:
        if extra:
            raise HandleError(f"{self.name} handle: unknown parameters {sorted(extra)} "
                              "(it takes stroke, camera, n_points, delta)")
        selection = select_from_stroke(mesh, stroke, camera, n_points, delta, source=self.name)
        return self.handles(mesh, selection, n_points)

    def handles(self, mesh, selection: StrokeSelection, n_points: int) -> list[HandleSpec]:
        raise NotImplementedError
