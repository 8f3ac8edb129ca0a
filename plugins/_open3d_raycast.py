"""Ray casting against a mesh with Open3D's ``RaycastingScene`` (Embree), cached per mesh.

A :class:`sdeform.Mesh` never changes, so its scene is built once, on the
first cast, and kept while the mesh lives (a ``WeakKeyDictionary`` keyed by
the mesh object): a new mesh, e.g. a deformed copy, gets a new scene, and a
dropped mesh frees its scene. The scene holds the vertices in float32
relative to the mesh's bounding centre, so precision does not depend on
where the mesh sits in the world; hit points are returned in float64.

Building a scene costs far more than a stroke's few hundred rays (280 ms
for the armadillo at 345,928 faces), and a stroke on a posed figure meets a
mesh seen once. So :func:`cast_pixels` casts through the screen grid of
:mod:`._screen_raycast` (the same hits, no scene) when the mesh has no
scene yet and the rays are few (``SCREEN_GRID_FACES_PER_RAY`` faces or more
a ray); a mesh whose scene is built keeps using it (docs/sketching.md,
"Ray casting").
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass

import numpy as np

from ._screen_raycast import first_hits_from_eye

_SCENES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
_LOCK = threading.Lock()

#: Camera rays go through the screen grid on a mesh without a scene while there are at least this
#: many faces per ray: the grid costs about 0.1 us a face and 7 us a ray, the scene's build about
#: 0.8 us a face (docs/benchmarks.md, "Ray casting without a scene").
SCREEN_GRID_FACES_PER_RAY = 8


@dataclass(frozen=True)
class RayHits:
    """First hits of n rays.

    Attributes
    ----------
    hit : (n,) bool, True where the ray meets the mesh.
    distance : (n,) float64 ray parameter of the hit (inf for a miss); rays
        have unit directions, so this is the distance from the origin.
    triangle : (n,) int64 index of the hit face (-1 for a miss).
    points : (n, 3) float64 hit points (NaN for a miss).
    """

    hit: np.ndarray
    distance: np.ndarray
    triangle: np.ndarray
    points: np.ndarray

    def __getitem__(self, index) -> "RayHits":
        """The hits of the rays ``index`` (a slice, indices or a mask) selects."""
        return RayHits(self.hit[index], self.distance[index], self.triangle[index], self.points[index])


class _Scene:
    def __init__(self, mesh):
        import open3d as o3d

        self.center = np.asarray(mesh.bounding_sphere[0], dtype=np.float64)
        self.scene = o3d.t.geometry.RaycastingScene()
        vertices = o3d.core.Tensor(np.ascontiguousarray(mesh.vertices - self.center, dtype=np.float32))
        faces = o3d.core.Tensor(np.ascontiguousarray(mesh.faces, dtype=np.uint32))
        self.scene.add_triangles(vertices, faces)
        self._o3d = o3d


def scene_for(mesh) -> _Scene:
    """The cached ray-casting scene of ``mesh`` (built on first use)."""
    with _LOCK:
        scene = _SCENES.get(mesh)
        if scene is None:
            scene = _Scene(mesh)
            _SCENES[mesh] = scene
        return scene


def has_scene(mesh) -> bool:
    """True if ``mesh`` has a ray-casting scene (made by :func:`scene_for`; Open3D builds its BVH on the first cast)."""
    with _LOCK:
        return mesh in _SCENES


def cast_rays(mesh, origins, directions) -> RayHits:
    """First hits of the rays ``origins`` (n, 3) + t ``directions`` (n, 3, unit), t > 0."""
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    n = len(origins)
    if n == 0:
        return RayHits(np.zeros(0, bool), np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)))
    s = scene_for(mesh)
    rays = np.empty((n, 6), dtype=np.float32)
    rays[:, :3] = origins - s.center
    rays[:, 3:] = directions
    answer = s.scene.cast_rays(s._o3d.core.Tensor(rays))
    t = answer["t_hit"].numpy().astype(np.float64)
    hit = np.isfinite(t)
    triangle = np.where(hit, answer["primitive_ids"].numpy().astype(np.int64), -1)
    with np.errstate(invalid="ignore"):
        points = np.where(hit[:, None], origins + t[:, None] * directions, np.nan)
    return RayHits(hit, np.where(hit, t, np.inf), triangle, points)


def in_view(camera, pixels) -> np.ndarray:
    """(n,) bool: the pixels (n, 2) lie inside the camera's image."""
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    return (np.isfinite(px).all(axis=1) & (px[:, 0] >= 0) & (px[:, 0] <= camera.width)
            & (px[:, 1] >= 0) & (px[:, 1] <= camera.height))


def cast_pixels(mesh, camera, pixels) -> RayHits:
    """First hits of the camera rays through ``pixels`` (n, 2); pixels outside the image miss.

    What the user cannot see cannot be picked: a pixel outside the
    camera's image never hits, even if its ray would meet the mesh. The
    rays go through the screen grid if the mesh has no scene yet and they
    are few, through the scene otherwise: the hits agree to float32
    precision (at an edge shared by two faces, either face may be named).
    """
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    visible = in_view(camera, px)
    n = len(px)
    hits = RayHits(np.zeros(n, bool), np.full(n, np.inf), np.full(n, -1, np.int64), np.full((n, 3), np.nan))
    if visible.any():
        origins, directions = camera.rays(px[visible])
        sub = None
        if not has_scene(mesh) and visible.sum() * SCREEN_GRID_FACES_PER_RAY <= mesh.n_faces:
            sub = cast_through_screen_grid(mesh, camera, directions, px[visible])
        if sub is None:
            sub = cast_rays(mesh, origins, directions)
        for name in ("hit", "distance", "triangle", "points"):
            getattr(hits, name)[visible] = getattr(sub, name)
    return hits


def cast_through_screen_grid(mesh, camera, directions, pixels) -> RayHits | None:
    """First hits of the rays from ``camera.eye`` along ``directions`` (n, 3, unit) through ``pixels`` (n, 2),
    found without a scene (:mod:`._screen_raycast`); None where the grid would take too many candidate
    pairs (``MAX_PAIRS`` there: the camera inside a dense mesh with thousands of rays)."""
    found = first_hits_from_eye(mesh.vertices, mesh.faces, camera, directions, pixels)
    if found is None:
        return None
    distance, triangle = found
    hit = triangle >= 0
    eye = np.asarray(camera.eye, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        points = np.where(hit[:, None], eye + distance[:, None] * directions, np.nan)
    return RayHits(hit, distance, triangle, points)


def distance_to_surface(mesh, points) -> np.ndarray:
    """(n,) unsigned distances of points (n, 3) to the mesh surface."""
    s = scene_for(mesh)
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3) - s.center
    d = s.scene.compute_distance(s._o3d.core.Tensor(q.astype(np.float32)))
    return d.numpy().astype(np.float64)

def visible_points(mesh, camera, points, normals=None, tolerance: float | None = None) -> np.ndarray:
    """(p,) bool: the surface points (p, 3) are on screen and nothing of ``mesh`` hides them from the eye.

    A line point lies on the surface, at a grazing angle for a contour, so
    the ray to it would clip the faceted surface next to it: each point is
    first lifted off the surface along its ``normals`` (p, 3) (e.g. its
    face normal) by ``tolerance`` (default 0.5% of the bounding radius), and
    a first hit up to ``tolerance`` before it still counts as the point.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, dtype=bool)
    tol = 0.005 * mesh.radius if tolerance is None else float(tolerance)
    pixels, depth = camera.project(p)
    on_screen = (depth > 0) & (pixels[:, 0] >= 0) & (pixels[:, 0] <= camera.width) \
        & (pixels[:, 1] >= 0) & (pixels[:, 1] <= camera.height)
    if normals is not None:
        p = p + tol * np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    eye = np.asarray(camera.eye, dtype=np.float64)
    to = p - eye
    dist = np.linalg.norm(to, axis=1)
    hits = cast_rays(mesh, np.broadcast_to(eye, p.shape), to / np.maximum(dist, 1e-300)[:, None])
    return on_screen & (~hits.hit | (hits.distance >= dist - tol))
