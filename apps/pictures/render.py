"""Offscreen pictures of meshes, curves and control points, seen through an ``sdeform.Camera``.

A helper module for apps and plugins (not a plugin itself)::

    from sdeform_apps.pictures.render import MeshItem, camera_for, render_meshes, save_png
    cam = camera_for(doc.positions, "iso", 800, 600)
    image = render_meshes([MeshItem(doc.positions, doc.mesh.faces)], cam, path="pose.png")

Rendering uses Open3D's Filament ``OffscreenRenderer`` (on machines without a
GPU, Mesa's software Vulkan; about 1-2 s to start). One renderer is created
per process and reused (replaced by a larger one when a larger image is asked
for), because Open3D can hang or abort when several renderers exist. Open3D is
imported only inside the functions that need it, so importing this module is
cheap.

The Open3D camera is set from the pinhole model of :class:`sdeform.Camera`
(focal ``camera.focal`` pixels, principal point at the image centre, pixel
origin top-left), so a point that ``camera.project`` puts at pixel (x, y) is
drawn at column ``floor(x)``, row ``floor(y)`` of the image.
"""

from __future__ import annotations

import gc
import os
import struct
import zlib
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

import sdeform
from sdeform.errors import SdeformError

#: Default mesh colour: a light clay grey-blue.
MESH_COLOR = (0.72, 0.74, 0.80)
#: Default curve colour (orange) and control point colour (red).
CURVE_COLOR = (1.0, 0.45, 0.05)
POINT_COLOR = (0.85, 0.08, 0.12)


class RenderError(SdeformError):
    """Offscreen rendering failed or was given unusable geometry."""


# -- items ---------------------------------------------------------------------


@dataclass
class MeshItem:
    """A triangle mesh to draw, lit, with smooth vertex normals.

    vertices : (n, 3) float; faces : (m, 3) int; colors : optional (n, 3)
    floats in [0, 1], one per vertex (otherwise ``color`` for all).
    """

    vertices: Any
    faces: Any
    colors: Any = None
    color: Sequence[float] = MESH_COLOR


@dataclass
class LineItem:
    """Line segments (s, 2, 3), drawn as tubes of ``radius`` (default: 1% of the scene radius).

    With ``xray`` the parts hidden behind meshes are still drawn, faded, so a
    curve inside a mesh stays visible.
    """

    segments: Any
    color: Sequence[float] = CURVE_COLOR
    radius: float | None = None
    xray: bool = True


@dataclass
class MarkerItem:
    """Points (p, 3) drawn as spheres of ``radius`` (default: 2.5% of the scene radius)."""

    points: Any
    color: Sequence[float] = POINT_COLOR
    radius: float | None = None
    xray: bool = True


def polyline_segments(points) -> np.ndarray:
    """(s, 2, 3) segments joining consecutive points of a (k, 3) polyline."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return np.stack([p[:-1], p[1:]], axis=1)


def as_item(obj) -> MeshItem | LineItem | MarkerItem:
    """An item from a dataclass item or a dict with keys faces / segments / points."""
    if isinstance(obj, (MeshItem, LineItem, MarkerItem)):
        return obj
    if isinstance(obj, dict):
        if "faces" in obj:
            kind = MeshItem
        elif "segments" in obj:
            kind = LineItem
        elif "points" in obj:
            kind = MarkerItem
        else:
            raise RenderError(f"render item needs 'faces', 'segments' or 'points', got keys {sorted(obj)}")
        try:
            return kind(**obj)
        except TypeError as exc:
            raise RenderError(f"render item {sorted(obj)}: {exc}") from None
    raise RenderError(f"cannot render a {type(obj).__name__}; use MeshItem, LineItem, MarkerItem or a dict")


def _color(value, what: str) -> np.ndarray:
    c = np.asarray(value, dtype=np.float64).reshape(-1)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise RenderError(f"{what} must be 3 floats in [0, 1], got {value!r}")
    return np.clip(c, 0.0, 1.0)


def _points(value, what: str, last: tuple) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != len(last) + 1 or a.shape[1:] != last:
        raise RenderError(f"{what} must have shape (n, {', '.join(map(str, last))}), got {a.shape}")
    if not np.isfinite(a).all():
        raise RenderError(f"{what} contain non-finite coordinates")
    return a


# -- cameras -------------------------------------------------------------------

_VIEWS = {
    # view: (direction from the target to the eye, up)
    "front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "side": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "top": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
    "iso": ((0.55, 0.45, 1.0), (0.0, 1.0, 0.0)),
}


def camera_for(vertices, view: str = "front", width: int = 800, height: int = 600, fov_y: float = 30.0,
               margin: float = 1.08, direction=None, up=None) -> sdeform.Camera:
    """A camera that frames the bounding sphere of ``vertices`` (n, 3) from a named view.

    ``view`` is ``"front"`` (looking down -z), ``"side"`` (down -x), ``"top"``
    (down -y) or ``"iso"`` (from the front, right and above). ``direction``
    (from the mesh towards the eye) and ``up``, if given, replace the named
    view's. The sphere, enlarged by ``margin``, fits both the vertical and
    horizontal field of view.
    """
    if view not in _VIEWS:
        raise RenderError(f"unknown view {view!r}; choose one of {', '.join(_VIEWS)}")
    v = _points(vertices, "camera_for vertices", (3,))
    if len(v) == 0:
        raise RenderError("camera_for needs at least one vertex")
    lo, hi = v.min(axis=0), v.max(axis=0)
    center = 0.5 * (lo + hi)
    radius = float(np.sqrt(((v - center) ** 2).sum(axis=1).max())) or 1.0
    half_v = np.radians(fov_y) / 2
    half_h = np.arctan(np.tan(half_v) * width / height)
    distance = margin * radius / np.sin(min(half_v, half_h))
    direction = np.asarray(_VIEWS[view][0] if direction is None else direction, dtype=np.float64)
    up = np.asarray(_VIEWS[view][1] if up is None else up, dtype=np.float64)
    if direction.shape != (3,) or not np.linalg.norm(direction) > 0:
        raise RenderError(f"camera direction must be a non-zero 3-vector, got {direction.tolist()}")
    eye = center + distance * direction / np.linalg.norm(direction)
    return sdeform.Camera.look_at(eye, center, up, fov_y=fov_y, width=width, height=height)


def camera_matrices(camera: sdeform.Camera) -> tuple[np.ndarray, np.ndarray]:
    """The (3, 3) pinhole intrinsics and (4, 4) world-to-camera extrinsics of ``camera``.

    Camera axes follow the computer-vision convention Open3D expects: x right,
    y down, z forward; these reproduce ``camera.project`` exactly.
    """
    right, up, forward = camera.basis
    f = camera.focal
    intrinsic = np.array([[f, 0.0, 0.5 * camera.width], [0.0, f, 0.5 * camera.height], [0.0, 0.0, 1.0]])
    rotation = np.stack([right, -up, forward])
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rotation
    extrinsic[:3, 3] = -rotation @ np.asarray(camera.eye)
    return intrinsic, extrinsic


# -- Open3D geometry -------------------------------------------------------------

class _RendererCache:
    """The process' one Open3D renderer, replaced by a larger one only when a bigger image is asked for.

    Open3D hangs or aborts at exit when several offscreen renderers live at
    once, so there is only ever one; a smaller image is the top-left corner of
    a larger canvas (the principal point stays at the small image's centre).
    """

    renderer: Any = None
    size: tuple[int, int] = (0, 0)

    @classmethod
    def get(cls, width: int, height: int):
        if cls.renderer is None or width > cls.size[0] or height > cls.size[1]:
            try:
                from open3d.visualization import rendering
            except ImportError as exc:  # pragma: no cover - open3d is a dependency
                raise RenderError(f"offscreen rendering needs open3d ({exc})") from None
            # Round up so that a run of slightly different sizes does not re-create it each time.
            size = (max(width, cls.size[0], 64), max(height, cls.size[1], 64))
            size = tuple(int(-(-x // 64) * 64) for x in size)
            if cls.renderer is not None:
                cls.renderer.scene.clear_geometry()
                cls.renderer = None
                gc.collect()
            try:
                cls.renderer = rendering.OffscreenRenderer(*size)
            except Exception as exc:  # pragma: no cover - depends on the machine's drivers
                raise RenderError(f"could not start Open3D's offscreen renderer at {size[0]}x{size[1]}: {exc}") from None
            cls.size = size
            view = cls.renderer.scene.view
            # Lit colours pass through unchanged only without Filament's tone mapping and bloom; shadow maps,
            # SSAO and anti-aliasing cost most of a software-rendered frame and make llvmpipe stalls likelier.
            view.set_post_processing(False)
            view.set_shadowing(False, rendering.View.ShadowType.PCF)
            view.set_ambient_occlusion(False)
            view.set_antialiasing(False)
        return cls.renderer


def _o3d_mesh(vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None):
    import open3d as o3d

    # Open3D's vector wrappers refuse read-only arrays (a Mesh's are), hence the copies.
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(vertices, np.float64)),
                                     o3d.utility.Vector3iVector(np.array(faces, np.int32)))
    if colors is not None:
        mesh.vertex_colors = o3d.utility.Vector3dVector(np.array(colors, np.float64))
    mesh.compute_vertex_normals()
    return mesh


def tube_mesh(segments, radius: float, sides: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of open tubes of ``radius`` around (s, 2, 3) segments."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    axis = seg[:, 1] - seg[:, 0]
    length = np.linalg.norm(axis, axis=1)
    seg, axis, length = seg[length > 0], axis[length > 0], length[length > 0]
    if len(seg) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    axis = axis / length[:, None]
    # Any vector not parallel to the axis gives the tube's cross-section basis.
    helper = np.where(np.abs(axis[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    a = np.cross(axis, helper)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(axis, a)
    theta = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = np.cos(theta)[None, :, None] * a[:, None] + np.sin(theta)[None, :, None] * b[:, None]  # (s, sides, 3)
    verts = seg[:, :, None, :] + radius * ring[:, None, :, :]  # (s, 2, sides, 3)
    i = np.arange(sides)
    j = (i + 1) % sides
    quad = np.concatenate([np.stack([i, j, sides + j], 1), np.stack([i, sides + j, sides + i], 1)])
    faces = quad[None] + (2 * sides * np.arange(len(seg)))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3)


def _sphere_template(resolution: int = 12):
    import open3d as o3d

    unit = o3d.geometry.TriangleMesh.create_sphere(1.0, resolution)
    return np.asarray(unit.vertices), np.asarray(unit.triangles)


def marker_mesh(points, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of spheres of ``radius`` centred at (p, 3) points."""
    unit_v, unit_f = _sphere_template()
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    verts = p[:, None, :] + radius * unit_v[None]
    faces = unit_f[None] + (len(unit_v) * np.arange(len(p)))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3)


def _scene_radius(items) -> float:
    pts = [np.asarray(it.vertices, np.float64).reshape(-1, 3) for it in items if isinstance(it, MeshItem)]
    pts += [np.asarray(it.segments, np.float64).reshape(-1, 3) for it in items if isinstance(it, LineItem)]
    pts += [np.asarray(it.points, np.float64).reshape(-1, 3) for it in items if isinstance(it, MarkerItem)]
    pts = [p for p in pts if len(p)]
    if not pts:
        return 1.0
    allp = np.concatenate(pts)
    center = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
    return float(np.sqrt(((allp - center) ** 2).sum(axis=1).max())) or 1.0


def _radius(item, scene_radius: float) -> float:
    """The tube or sphere radius of a line or marker item (its own, or a share of the scene's size)."""
    if item.radius is not None:
        return float(item.radius)
    return (0.01 if isinstance(item, LineItem) else 0.025) * scene_radius


def _geometries(items, scene_radius: float):
    """(name, open3d mesh, colour, is_overlay) for every item."""
    out = []
    for n, item in enumerate(items):
        if isinstance(item, MeshItem):
            v = _points(item.vertices, f"render item {n} vertices", (3,))
            f = np.asarray(item.faces)
            if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= len(v))):
                raise RenderError(f"render item {n} faces must be (m, 3) indices into its {len(v)} vertices")
            colors = None
            if item.colors is not None:
                colors = np.clip(_points(item.colors, f"render item {n} colors", (3,)), 0.0, 1.0)
                if len(colors) != len(v):
                    raise RenderError(f"render item {n} has {len(colors)} colors for {len(v)} vertices")
            # Open3D's lit shader doubles vertex colours against the same base colour; a 0.5 base evens that out.
            color = (0.5, 0.5, 0.5) if colors is not None else _color(item.color, f"render item {n} color")
            out.append((f"mesh{n}", _o3d_mesh(v, f, colors), color, False))
        elif isinstance(item, LineItem):
            seg = _points(item.segments, f"render item {n} segments", (2, 3))
            radius = _radius(item, scene_radius)
            v, f = tube_mesh(seg, radius)
            # Small balls at the joints close the gaps between the tubes of a polyline.
            jv, jf = marker_mesh(seg.reshape(-1, 3), radius)
            if len(v):
                f = np.concatenate([f, jf + len(v)])
                v = np.concatenate([v, jv])
                out.append((f"lines{n}", _o3d_mesh(v, f, None), _color(item.color, "line color"), item.xray))
        elif isinstance(item, MarkerItem):
            p = _points(item.points, f"render item {n} points", (3,))
            radius = _radius(item, scene_radius)
            if len(p):
                v, f = marker_mesh(p, radius)
                out.append((f"points{n}", _o3d_mesh(v, f, None), _color(item.color, "marker color"), item.xray))
    return out


def _material(color):
    from open3d.visualization import rendering

    mat = rendering.MaterialRecord()
    mat.shader = "defaultLit"
    mat.base_color = [float(color[0]), float(color[1]), float(color[2]), 1.0]
    mat.base_roughness = 0.6
    mat.base_reflectance = 0.3
    return mat


def _draw(renderer, geometries, camera: sdeform.Camera, background) -> np.ndarray:
    scene = renderer.scene
    scene.clear_geometry()
    for name, mesh, color, _ in geometries:
        scene.add_geometry(name, mesh, _material(color))
    intrinsic, extrinsic = camera_matrices(camera)
    # Open3D derives the near and far planes from the scene bounds, so the camera comes after the geometry.
    renderer.setup_camera(intrinsic, extrinsic, *_RendererCache.size)
    right, up, forward = camera.basis
    # A key light from above-left of the viewer, so shading follows the view, not the world.
    sun = forward - 0.6 * up + 0.35 * right
    scene.scene.set_sun_light(list(sun / np.linalg.norm(sun)), [1.0, 1.0, 1.0], 90000)
    scene.scene.enable_sun_light(True)
    scene.scene.set_indirect_light_intensity(45000)
    scene.set_background([float(background[0]), float(background[1]), float(background[2]), 1.0])
    image = np.asarray(renderer.render_to_image())[:camera.height, :camera.width, :3]
    return np.ascontiguousarray(image, dtype=np.uint8)


def render_meshes(items: Iterable, camera: sdeform.Camera, path=None, width: int | None = None,
                  height: int | None = None, background=(1.0, 1.0, 1.0), xray_opacity: float = 0.55) -> np.ndarray:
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
    items = [as_item(it) for it in items]
    if width is not None or height is not None:
        camera = sdeform.Camera(camera.eye, camera.target, camera.up, camera.fov_y,
                                int(width or camera.width), int(height or camera.height))
    return _render_prepared(_prepare(items, camera), camera, path, background, xray_opacity)


def _prepare(items, camera: sdeform.Camera):
    """Everything a picture needs from Open3D's CPU side: its geometries and the hidden overlay pixels.

    Done before any rendering: Open3D CPU work (building meshes, ray casting)
    between renders in one process is what most often stalls Filament on
    software Vulkan, so :func:`render_batch` prepares every picture first.
    """
    radius = _scene_radius(items)
    geometries = _geometries(items, radius)
    meshes = [it for it in items if isinstance(it, MeshItem)]
    hidden = []
    for item in items:
        if isinstance(item, (LineItem, MarkerItem)) and item.xray and meshes:
            pixels = _hidden_pixels(item, _radius(item, radius), meshes, camera)
            if len(pixels):
                hidden.append((pixels, np.round(_color(item.color, "overlay color") * 255)))
    return geometries, hidden


def _render_prepared(prepared, camera: sdeform.Camera, path, background, xray_opacity: float) -> np.ndarray:
    geometries, hidden = prepared
    renderer = _RendererCache.get(camera.width, camera.height)
    image = _draw(renderer, geometries, camera, _color(background, "background"))
    for pixels, color in hidden:  # the x-ray view: hidden parts of lines and markers, faded
        rows, cols = pixels[:, 1], pixels[:, 0]
        image[rows, cols] = np.round((1 - xray_opacity) * image[rows, cols] + xray_opacity * color).astype(np.uint8)
    if path is not None:
        save_png(path, image)
    return image


def _render_child(folder: str) -> None:
    """Child process: render the jobs pickled in ``folder``, writing each image (or error) as it finishes."""
    import pickle

    with open(os.path.join(folder, "jobs.pkl"), "rb") as fh:
        first, jobs, kwargs = pickle.load(fh)
    background = kwargs.get("background", (1.0, 1.0, 1.0))
    opacity = kwargs.get("xray_opacity", 0.55)
    try:
        prepared = [_prepare(items, camera) for items, camera in jobs]
    except BaseException as exc:
        with open(os.path.join(folder, f"error{first}.txt"), "w") as fh:
            fh.write(f"{type(exc).__name__}: {exc}")
        os._exit(0)
    for index, ((items, camera), ready) in enumerate(zip(jobs, prepared), start=first):
        try:
            image = _render_prepared(ready, camera, None, background, opacity)
            np.save(os.path.join(folder, f"tmp{index}.npy"), image)
            os.replace(os.path.join(folder, f"tmp{index}.npy"), os.path.join(folder, f"image{index}.npy"))
        except BaseException as exc:  # reported to the parent, which raises it
            with open(os.path.join(folder, f"error{index}.txt"), "w") as fh:
                fh.write(f"{type(exc).__name__}: {exc}")
            break
    os._exit(0)  # skip Open3D's teardown, which can abort at interpreter exit


def render_batch(jobs, timeout: float = 90.0, attempts: int = 3, per_child: int = 2, log=None,
                 **kwargs) -> list[np.ndarray]:
    """Render several (items, camera) jobs in child processes; the (H, W, 3) uint8 images in order.

    Filament on software Vulkan sometimes stalls forever inside a render on a
    loaded machine (here, most often on the third picture of a process), and a
    stalled render cannot be interrupted, but a child process can be killed.
    So each child renders at most ``per_child`` pictures, and when one picture
    takes longer than ``timeout`` seconds (the first of a child, which starts
    the renderer) or a third of it (the others), it is rendered again in a
    fresh child, at most ``attempts`` times. ``kwargs`` (``background``,
    ``xray_opacity``) go to :func:`render_meshes`; ``log`` (a callable taking
    a message) hears about retries.
    """
    import pickle
    import subprocess
    import sys
    import tempfile
    import time

    unknown = set(kwargs) - {"background", "xray_opacity"}
    if unknown:
        raise RenderError(f"render_batch got unknown options {sorted(unknown)}")
    jobs = [([as_item(it) for it in items], camera) for items, camera in jobs]
    images: list[np.ndarray | None] = [None] * len(jobs)
    stalls = 0
    with tempfile.TemporaryDirectory(prefix="sdeform-render-") as folder:
        while any(im is None for im in images):
            first = next(i for i, im in enumerate(images) if im is None)
            last = min(first + max(1, int(per_child)), len(jobs))
            with open(os.path.join(folder, "jobs.pkl"), "wb") as fh:
                pickle.dump((first, jobs[first:last], kwargs), fh, protocol=pickle.HIGHEST_PROTOCOL)
            code = f"from sdeform_apps.pictures.render import _render_child; _render_child({folder!r})"
            with open(os.path.join(folder, "stderr.txt"), "wb") as err:
                child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=err)
            index, deadline = first, time.monotonic() + timeout
            try:
                while index < last:
                    done = os.path.join(folder, f"image{index}.npy")
                    if os.path.exists(done):
                        images[index] = np.load(done)
                        index, deadline = index + 1, time.monotonic() + timeout / 3
                        continue
                    failed = os.path.join(folder, f"error{index}.txt")
                    if os.path.exists(failed):
                        with open(failed) as fh:
                            raise RenderError(f"rendering picture {index + 1} of {len(jobs)} failed: {fh.read()}")
                    if child.poll() is not None and not os.path.exists(done):
                        with open(os.path.join(folder, "stderr.txt"), errors="replace") as fh:
                            tail = fh.read()[-800:]
                        raise RenderError(f"the rendering process died (exit code {child.returncode}): {tail}")
                    if time.monotonic() > deadline:
                        break
                    time.sleep(0.05)
            finally:
                if child.poll() is None:
                    child.kill()
                child.wait()
            if index < last:
                stalls += 1
                if stalls >= attempts:
                    raise RenderError(f"Open3D's offscreen renderer stalled {stalls} times; try again on a less "
                                      "loaded machine")
                if log is not None:
                    log(f"the renderer stalled on picture {index + 1}; retrying in a fresh process "
                        f"({stalls}/{attempts - 1})")
    return images


def _footprint(item, radius: float, camera: sdeform.Camera) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (p, 2) int covered by a line or marker item's tubes or spheres, and their view depths (p,)."""
    W, H = camera.width, camera.height
    if isinstance(item, MarkerItem):
        centers = np.asarray(item.points, np.float64).reshape(-1, 3)
        starts, ends = centers, centers
    else:
        seg = np.asarray(item.segments, np.float64).reshape(-1, 2, 3)
        starts, ends = seg[:, 0], seg[:, 1]
    a, da = camera.project(starts)
    b, db = camera.project(ends)
    pixels, depths = [], []
    for i in range(len(a)):  # one small box of pixels per segment or marker
        if da[i] <= 0 or db[i] <= 0:
            continue
        r = camera.focal * radius / min(da[i], db[i])
        lo = np.floor(np.minimum(a[i], b[i]) - r).astype(int)
        hi = np.ceil(np.maximum(a[i], b[i]) + r).astype(int)
        lo, hi = np.maximum(lo, 0), np.minimum(hi, (W - 1, H - 1))
        if (hi < lo).any():
            continue
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        px = np.stack([xs.ravel(), ys.ravel()], 1)
        centre = px + 0.5
        d = b[i] - a[i]
        t = np.clip(((centre - a[i]) @ d) / max(d @ d, 1e-12), 0.0, 1.0)
        inside = np.linalg.norm(centre - (a[i] + t[:, None] * d), axis=1) <= r
        pixels.append(px[inside])
        depths.append((da[i] + t[inside] * (db[i] - da[i])) - radius)  # the near side of the tube
    if not pixels:
        return np.zeros((0, 2), int), np.zeros(0)
    return np.concatenate(pixels), np.concatenate(depths)


def _hidden_pixels(item, radius: float, meshes, camera: sdeform.Camera) -> np.ndarray:
    """Pixels (p, 2) of a line or marker item that the meshes hide.

    Visibility comes from casting the pixels' rays at the meshes (Open3D's CPU
    ray caster), not from a second GPU pass: repeated Filament renders in one
    process stall software Vulkan.
    """
    import open3d as o3d

    pixels, depth = _footprint(item, radius, camera)
    if len(pixels) == 0:
        return pixels
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    origins, directions = camera.rays(pixels + 0.5)
    rays = o3d.core.Tensor(np.concatenate([origins, directions], 1).astype(np.float32))
    t_hit = scene.cast_rays(rays)["t_hit"].numpy().astype(np.float64)
    mesh_depth = t_hit * (directions @ camera.basis[2])
    return pixels[mesh_depth < depth]


# -- images ----------------------------------------------------------------------


def save_png(path, image) -> None:
    """Write an (H, W, 3) or (H, W, 4) uint8 image, or (H, W) grey, as a PNG file."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise RenderError(f"save_png needs a uint8 image, got {img.dtype}")
    if img.ndim == 2:
        img = img[..., None]
    if img.ndim != 3 or img.shape[2] not in (1, 3, 4) or img.shape[0] == 0 or img.shape[1] == 0:
        raise RenderError(f"save_png needs an (H, W), (H, W, 3) or (H, W, 4) image, got shape {np.shape(image)}")
    h, w, c = img.shape
    color_type = {1: 0, 3: 2, 4: 6}[c]
    raw = np.concatenate([np.zeros((h, 1), np.uint8), img.reshape(h, w * c)], axis=1).tobytes()

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, color_type, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
        with open(path, "wb") as fh:
            fh.write(png)
    except OSError as exc:
        raise RenderError(f"{path}: cannot write the image ({exc.strerror or exc})") from None


def read_png(path) -> np.ndarray:
    """Read a PNG file into an (H, W, 3) uint8 array (through Open3D)."""
    import open3d as o3d

    path = os.fspath(path)
    if not os.path.exists(path):
        raise RenderError(f"{path}: no such image")
    img = np.asarray(o3d.io.read_image(path))
    if img.size == 0:
        raise RenderError(f"{path}: not a readable image")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return np.ascontiguousarray(img[..., :3])


# A 5x7 bitmap font (rows top to bottom, 5 bits each, high bit left): enough for labels without
# an imaging library. Lower case letters are drawn as capitals.
_FONT = {
    "A": "0E11111F111111", "B": "1E11111E11111E", "C": "0E11101010110E",
    "D": "1C12111111121C", "E": "1F10101E10101F", "F": "1F10101E101010",
    "G": "0E11101711110F", "H": "1111111F111111", "I": "0E04040404040E",
    "J": "0702020202120C", "K": "11121418141211", "L": "1010101010101F",
    "M": "111B1515111111", "N": "11111915131111", "O": "0E11111111110E", "P": "1E11111E101010",
    "Q": "0E11111115120D", "R": "1E11111E141211", "S": "0F10100E01011E", "T": "1F040404040404",
    "U": "1111111111110E", "V": "11111111110A04", "W": "1111111515150A", "X": "11110A040A1111",
    "Y": "11110A04040404", "Z": "1F01020408101F", "0": "0E11131519110E", "1": "040C040404040E",
    "2": "0E11010204081F", "3": "1F02040201110E", "4": "02060A121F0202", "5": "1F101E0101110E",
    "6": "0608101E11110E", "7": "1F010204080808", "8": "0E11110E11110E", "9": "0E11110F01020C",
    " ": "00000000000000", "+": "0004041F040400", "-": "0000001F000000", ".": "00000000000C0C",
    ",": "000000000C0408", ":": "000C0C000C0C00", "/": "00010204081000", "(": "02040808080402",
    ")": "08040202020408", "_": "0000000000001F", "=": "00001F001F0000", "%": "18190204081303",
    "°": "0C12120C000000", "'": "0C0C0400000000",
}


def _glyph(ch: str) -> np.ndarray:
    code = _FONT.get(ch.upper(), _FONT["-"])
    rows = [int(code[i:i + 2], 16) for i in range(0, 14, 2)]
    return np.array([[(r >> (4 - b)) & 1 for b in range(5)] for r in rows], dtype=bool)


def text_mask(text: str, scale: int = 3) -> np.ndarray:
    """(h, w) bool mask of ``text`` in the built-in 5x7 font, each font pixel ``scale`` pixels wide."""
    if not text:
        return np.zeros((7 * scale, 0), bool)
    glyphs = [np.pad(_glyph(ch), ((0, 0), (0, 1))) for ch in text]
    mask = np.concatenate(glyphs, axis=1)[:, :-1]
    return np.kron(mask, np.ones((scale, scale), bool))


def draw_text(image: np.ndarray, text: str, x: int, y: int, color=(0.15, 0.15, 0.18), scale: int = 3) -> None:
    """Draw ``text`` into ``image`` (H, W, 3) uint8 in place, its top-left corner at pixel (x, y)."""
    mask = text_mask(text, scale)
    h, w = mask.shape
    x0, y0 = max(int(x), 0), max(int(y), 0)
    x1, y1 = min(int(x) + w, image.shape[1]), min(int(y) + h, image.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    sub = mask[y0 - int(y):y1 - int(y), x0 - int(x):x1 - int(x)]
    region = image[y0:y1, x0:x1]
    region[sub] = np.round(_color(color, "text color") * 255).astype(np.uint8)


def side_by_side(images: Sequence[np.ndarray], labels: Sequence[str] | None = None, gap: int = 0,
                 label_scale: int | None = None, background=(1.0, 1.0, 1.0)) -> np.ndarray:
    """One (H, sum W, 3) uint8 image of ``images`` in a row, each optionally captioned at its top-left."""
    if len(images) == 0:
        raise RenderError("side_by_side needs at least one image")
    imgs = [np.asarray(im) for im in images]
    for i, im in enumerate(imgs):
        if im.dtype != np.uint8 or im.ndim != 3 or im.shape[2] != 3:
            raise RenderError(f"side_by_side image {i} must be (H, W, 3) uint8, got {im.shape} {im.dtype}")
    if labels is not None and len(labels) != len(imgs):
        raise RenderError(f"side_by_side got {len(labels)} labels for {len(imgs)} images")
    height = max(im.shape[0] for im in imgs)
    fill = np.round(_color(background, "background") * 255).astype(np.uint8)
    panels = []
    for i, im in enumerate(imgs):
        panel = np.empty((height, im.shape[1], 3), np.uint8)
        panel[:] = fill
        panel[:im.shape[0]] = im
        if labels is not None and labels[i]:
            scale = label_scale or max(2, height // 160)
            draw_text(panel, str(labels[i]), 4 * scale, 4 * scale, scale=scale)
        panels.append(panel)
        if gap and i < len(imgs) - 1:
            spacer = np.empty((height, gap, 3), np.uint8)
            spacer[:] = fill
            panels.append(spacer)
    return np.concatenate(panels, axis=1)
