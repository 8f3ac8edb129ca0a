"""What the editor puts in the Open3D scene, and how it keeps it current cheaply.

The model is one tensor TriangleMesh added once per document. Its vertex
positions and colours are then rewritten in place with
``Scene.update_geometry(name, point_cloud, POINTS | COLORS)``: 0.4 to 0.8 ms
at 173k vertices against 100 to 300 ms for removing and re-adding it
(measured in docs/editor.md). Normals cannot be updated in place in Open3D
0.20, so the mesh is unlit and its colours carry the shading
(:mod:`shading`). The x-ray overlay is two geometries: one line set (curves,
links, contour lines, gizmo rings), re-added when it changes, and one mesh of
balls (control points, gizmo handles), rewritten in place like the model while
their number stays the same. The stroke is re-added as it grows.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import open3d as o3d
import open3d.visualization.rendering as rendering

import sdeform
from sdeform.mesh import normalised

from .latency import MARKER_SQUARES, marker_colours
from .gizmo import HANDLE_PX, RING_PX, SCALE_AXES, Gizmo
from .overlay import depth_buffer, hidden, link_segments, to_front
from .shading import BASE_COLOUR, CarriedNormals, headlight, region_albedo, shade_for_upload

MESH = "model"
STROKE = "stroke"
#: The x-ray overlay's two geometries: every line, and every ball (control points, gizmo handles).
OVERLAY_LINES = "overlay-lines"
OVERLAY_BALLS = "overlay-balls"
MARKER = "frame-marker"
#: The largest radius, in pixels, a control point's ball is drawn with (zoomed in, the model's
#: scale would make them cover the gizmo; zoomed out they keep the model's scale and shrink).
POINT_MAX_PX = 9.0
#: The frame marker's squares, view pixels [i MARKER_PX, (i + 1) MARKER_PX) in x and [0, MARKER_PX)
#: in y from the top-left corner for square i.
MARKER_PX = 4
CURVE_COLOUR = (0.10, 0.45, 0.90)
SKELETON_COLOUR = (0.55, 0.20, 0.85)
POINT_COLOUR = np.array([0.12, 0.50, 0.95])
SELECTED_COLOUR = np.array([1.00, 0.55, 0.05])
LINK_COLOUR = np.array([0.10, 0.80, 0.30])
#: Suggestive-contour lines shown before they are curves: kept, and dropped by a click.
CONTOUR_COLOUR = np.array([1.00, 0.85, 0.10])
CONTOUR_DROPPED_COLOUR = np.array([0.55, 0.55, 0.55])
STROKE_COLOUR = (0.95, 0.20, 0.20)
BACKGROUND = np.array([0.16, 0.17, 0.19])
#: Gizmo colours, Blender's: the view ring white, the twist ring yellow, v red, w green, both white.
GIZMO_COLOURS = {"rotate": np.array([0.92, 0.92, 0.92]), "twist": np.array([1.00, 0.80, 0.10]),
                 "scale_v": np.array([0.95, 0.25, 0.25]), "scale_w": np.array([0.35, 0.85, 0.30]),
                 "scale_both": np.array([0.92, 0.92, 0.92]), "scale_u": np.array([0.30, 0.45, 0.95])}
#: The part being dragged.
ACTIVE_GIZMO_COLOUR = np.array([1.00, 0.55, 0.05])
#: How much of its colour a hidden overlay item keeps (the rest is the background's).
HIDDEN_KEEP = 0.45


def dimmed(colours):
    """Colours of overlay items the model hides: faded towards the background."""
    return HIDDEN_KEEP * np.asarray(colours) + (1 - HIDDEN_KEEP) * BACKGROUND


#: Uploads kept alive whatever the screen shows (Filament reads an upload's memory later, on its
#: render thread, without copying it), and the seconds after which older ones go where no frame is
#: ever confirmed on screen (the marker cannot be read).
KEEP_UPLOADS = 16
UPLOAD_SECONDS = 3.0
#: Released uploads' arrays kept to write the next uploads into (one is taken an event).
FREE_UPLOADS = 4

#: Seconds a replaced geometry stays in the scene (hidden) before it is removed (the render
#: thread may still draw it for a frame or two; a frame is up to ~1 s under load).
RETIRE_SECONDS = 1.5


def _material(shader: str, **settings) -> rendering.MaterialRecord:
    mat = rendering.MaterialRecord()
    mat.shader = shader
    for key, value in settings.items():
        setattr(mat, key, value)
    return mat


class SceneView:
    """The editor's scene: model, curves, control points, stroke overlay.

    Parameters
    ----------
    scene : the ``rendering.Open3DScene`` of a SceneWidget (or an offscreen renderer).
    """

    def __init__(self, scene: rendering.Open3DScene):
        self.scene = scene
        self.mesh_material = _material("defaultUnlit")
        self.line_material = _material("unlitLine", line_width=3.0)
        self.stroke_material = _material("unlitLine", line_width=2.0)
        self.point_material = _material("defaultLit")
        self._uploads: list = []  # (frame that first draws it, time, cloud, its arrays): memory Filament may still read
        self._free: list = []  # (positions, colours) arrays of released uploads, to write the next ones into
        self._marked = 0  # number of the last frame marker set
        self._shown: dict[str, str] = {}  # key -> scene name of the geometry shown for it
        self._retired: list[tuple[str, int]] = []  # (scene name, tick after which to remove it)
        self._serial = itertools.count(1)
        self._digests: dict[str, bytes] = {}  # key -> fingerprint of the geometry shown for it
        self._ball_count = 0  # balls in the overlay's ball mesh shown
        self._tmesh = None
        self._normals_mesh = None
        self.positions = None
        self.normals = None
        self.albedo = None
        self.view_direction = np.array([0.0, 0.0, -1.0])
        self.last_update_ms = 0.0
        self.radius = 1.0
        self.center = np.zeros(3)

    # -- the model -------------------------------------------------------------

    def set_mesh(self, mesh: sdeform.Mesh, positions: np.ndarray, normals: np.ndarray | None = None) -> None:
        """Show a new model (once per document): the one full upload."""
        if self.scene.has_geometry(MESH):
            self.scene.remove_geometry(MESH)
        v = np.array(positions, dtype=np.float32)
        self.center = mesh.vertices.mean(axis=0)
        self.radius = float(np.linalg.norm(mesh.vertices - self.center, axis=1).max())
        tmesh = o3d.t.geometry.TriangleMesh()
        tmesh.vertex.positions = o3d.core.Tensor(v)
        tmesh.triangle.indices = o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.int32))
        self._normals_mesh = tmesh.clone()
        self.positions = v
        self.normals = self.exact_normals(v) if normals is None else np.asarray(normals, dtype=np.float32)
        self.albedo = BASE_COLOUR  # one colour for all (3,), or (n, 3) with regions tinted
        tmesh.vertex.normals = o3d.core.Tensor(self.normals)
        tmesh.vertex.colors = o3d.core.Tensor(headlight(self.normals, self.view_direction, self.albedo))
        self._tmesh = tmesh
        self.scene.add_geometry(MESH, tmesh, self.mesh_material)

    def exact_normals(self, positions: np.ndarray) -> np.ndarray:
        """(n, 3) float32 area-weighted normals of the model at ``positions`` (Open3D, ~5 ms at 173k)."""
        self._normals_mesh.vertex.positions = o3d.core.Tensor(np.asarray(positions, dtype=np.float32))
        self._normals_mesh.compute_vertex_normals(normalized=True)
        return normalised(self._normals_mesh.vertex.normals.numpy())

    def update_mesh(self, positions: np.ndarray, normals: np.ndarray | None = None,
                    albedo: np.ndarray | None = None) -> float:
        """Rewrite the model's positions and colours in place; return the time taken in ms.

        ``normals`` None means exact normals from the triangles; pass carried
        normals during a drag.
        """
        t0 = time.perf_counter()
        self.normals = self.exact_normals(positions) if normals is None else np.asarray(normals, dtype=np.float32)
        if albedo is not None:
            self.albedo = albedo
        staged = self._staged(len(positions))
        shade_for_upload(positions, self.normals, self.view_direction, self.albedo, *staged)
        self.positions = staged[0]
        self._send(staged, points=True)
        self.last_update_ms = (time.perf_counter() - t0) * 1e3
        return self.last_update_ms

    def set_view_direction(self, forward) -> bool:
        """Relight for a new camera direction; True if the colours changed."""
        forward = np.asarray(forward, dtype=np.float64)
        if self._tmesh is None or np.allclose(forward, self.view_direction, atol=1e-4):
            return False
        self.view_direction = forward
        staged = self._staged(len(self.positions))
        np.copyto(staged[0], self.positions)
        headlight(self.normals, self.view_direction, self.albedo, out=staged[1])
        self.positions = staged[0]
        self._send(staged, points=False)
        return True

    def _staged(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(positions, colours) (n, 3) float32 arrays to write an upload into that no upload in flight
        reads: a released pair, or a new one. Open3D shares them (no copy), so an event makes no
        new pages: the copies' fresh pages were 2 x 512 page faults, 1 to 2 ms an event at
        172,966 vertices on this machine."""
        while self._free:
            pair = self._free.pop()
            if pair[0].shape[0] == n:
                return pair
        return np.empty((n, 3), dtype=np.float32), np.empty((n, 3), dtype=np.float32)

    def _send(self, staged: tuple[np.ndarray, np.ndarray], points: bool) -> None:
        """Hand Open3D the model's positions (if ``points``) and colours."""
        positions, colours = staged
        # Shared, not copied: Filament reads them on its render thread later, so the pair is not
        # written again until a frame handed after it is on screen (_keep, uploads_done).
        cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor.from_numpy(positions))
        cloud.point.colors = o3d.core.Tensor.from_numpy(colours)
        flags = rendering.Scene.UPDATE_COLORS_FLAG | (rendering.Scene.UPDATE_POINTS_FLAG if points else 0)
        self.scene.scene.update_geometry(MESH, cloud, flags)
        self._keep(cloud, self._marked + 1, staged)

    # -- the frame marker --------------------------------------------------------

    def set_marker(self, camera: sdeform.Camera, serial: int, depth: float) -> None:
        """Colour the frame marker for frame ``serial`` and keep it in the view's corner (see :mod:`~.latency`).

        ``MARKER_SQUARES`` squares of MARKER_PX pixels side by side at ``depth`` (just beyond the
        near plane, in front of everything), added once and then rewritten in place like the model.
        """
        corners = np.array([[0.0, 0.0], [MARKER_PX, 0.0], [MARKER_PX, MARKER_PX], [0.0, MARKER_PX]])
        # A little beyond each square's pixels, so its sampled centre is covered whatever the
        # rounding (and not by its neighbour: they overlap by a pixel at the edge only).
        squares = [camera.unproject((corners - MARKER_PX / 2) * 1.25 + [(i + 0.5) * MARKER_PX, MARKER_PX / 2] - 0.5,
                                    depth) for i in range(MARKER_SQUARES)]
        # Filament culls by the bounding box of the geometry as it was added (an in-place update
        # keeps it): two far points, drawn by no triangle, make a box that holds any view.
        reach = 100.0 * self.radius
        self._marked = serial
        points = np.vstack([*squares, self.center - reach, self.center + reach]).astype(np.float32)
        colours = np.vstack([np.repeat(marker_colours(serial), 4, axis=0), np.zeros((2, 3))]).astype(np.float32)
        if not self.scene.has_geometry(MARKER):
            marker = o3d.t.geometry.TriangleMesh()
            marker.vertex.positions = o3d.core.Tensor(points)
            marker.vertex.colors = o3d.core.Tensor(colours)
            marker.vertex.normals = o3d.core.Tensor(np.tile(np.float32([0, 0, 1]), (len(points), 1)))
            # Both windings (a square is seen from either side); the far points only in a
            # zero-area triangle, which draws nothing.
            far = 4 * MARKER_SQUARES
            faces = [4 * i + np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]]) for i in range(MARKER_SQUARES)]
            marker.triangle.indices = o3d.core.Tensor(np.vstack([*faces, [[far, far + 1, far]]]).astype(np.int32))
            self.scene.add_geometry(MARKER, marker, self.mesh_material)
            return
        cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
        cloud.point.colors = o3d.core.Tensor(colours)
        self.scene.scene.update_geometry(MARKER, cloud, rendering.Scene.UPDATE_POINTS_FLAG
                                         | rendering.Scene.UPDATE_COLORS_FLAG)
        self._keep(cloud, serial)

    # -- memory Filament reads later ---------------------------------------------------

    def _keep(self, cloud, frame: int, arrays: tuple | None = None) -> None:
        """Keep an uploaded cloud alive until frame ``frame`` (the next frame marked) is on screen.

        Filament uploads from the cloud's memory later, on its render thread, without
        copying it. The last 16 clouds were kept before, but under a software GPU a drag
        pushes an upload every turn of the loop while Filament is behind (0.1-0.5 s a
        frame, dropped frames between), so more than 16 could be waiting: a freed one was
        read as garbage (a nearly black, tinted frame of a bone drag, issue 15). The
        ``arrays`` the cloud shares are written again by a later upload once it is let go.
        """
        now = time.perf_counter()
        self._uploads.append((frame, now, cloud, arrays))
        self._release(lambda u: now - u[1] < UPLOAD_SECONDS)

    def uploads_done(self, shown: int) -> None:
        """Frame ``shown`` is on the screen: every upload made before it was handed has been read."""
        self._release(lambda u: u[0] > shown)

    def _release(self, still_read) -> None:
        """Let go of the uploads older than the last ``KEEP_UPLOADS`` that ``still_read`` says are not read."""
        if len(self._uploads) <= KEEP_UPLOADS:
            return
        old, recent = self._uploads[:-KEEP_UPLOADS], self._uploads[-KEEP_UPLOADS:]
        self._free += [u[3] for u in old if u[3] is not None and not still_read(u)]
        del self._free[:-FREE_UPLOADS]  # a stall's worth let go at once is not kept (66 MB a pair at 2.77M)
        self._uploads = [u for u in old if still_read(u)] + recent

    # -- curves and control points ---------------------------------------------

    def set_curves(self, doc: sdeform.Document, selection=None, link_first=None, point_radius: float = 0.01,
                   camera: sdeform.Camera | None = None, gizmo: Gizmo | None = None,
                   active_part: str | None = None, contours=None) -> None:
        """Redraw the x-ray overlay: every curve (its K frame origins), control point and link.

        Everything is drawn on top of the model (slid along its rays into a shell in
        front of it, :func:`~.overlay.to_front`), at the posed positions, dimmed where
        the model hides it; the selected control point is never dimmed.
        """
        xray = None
        in_front = None
        if camera is not None and self.positions is not None:
            buffer = depth_buffer(camera, self.positions)
            dist = float(np.linalg.norm(np.asarray(camera.eye) - self.center))
            r = self.radius
            front, shell = max(dist - 1.3 * r, 0.05 * dist), 0.02 * r
            # Zoomed in close, the model's nearest surface can be nearer than that: the whole
            # overlay (the gizmos just in front of the rest) stays within three quarters of its depth.
            seen = buffer[np.isfinite(buffer)]
            if seen.size:
                nearest = float(seen.min())
                front, shell = min(front, 0.5 * nearest), min(shell, 0.25 * nearest)
            span = (max(dist - r, 1e-6), dist + r)

            def xray(points):
                """(hidden mask, points in front, their scale factor) for (k, 3) points."""
                points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
                moved = to_front(camera, points, front, shell, span)
                eye = np.asarray(camera.eye)
                scale = np.linalg.norm(moved - eye, axis=1) / np.maximum(np.linalg.norm(points - eye, axis=1), 1e-12)
                return hidden(camera, buffer, points, 0.02 * r), moved, scale

            def in_front(points):
                """Gizmo points slid in front of the whole overlay (pixels kept), and their scale."""
                points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
                moved = to_front(camera, points, front - 0.6 * shell, 0.5 * shell, span)
                eye = np.asarray(camera.eye)
                scale = np.linalg.norm(moved - eye, axis=1) / np.maximum(np.linalg.norm(points - eye, axis=1), 1e-12)
                return moved, scale
        # Everything goes into two geometries: one line set (curves, links, contour lines, the
        # gizmo's rings and stems) and one mesh of balls (control points, the gizmo's handles).
        # An orbit or a drag redraws the overlay every turn of the loop, and each geometry added
        # costs Filament handles that are freed only when it is removed, 1.5 s later: with two
        # per curve, a seven-curve horse added about 17 a turn and filled Filament's handle
        # arena. The balls are rewritten in place while their number stays the same.
        lines = _Parts()
        balls = _Parts()
        for cid, curve in doc.curves.items():
            path = np.asarray(doc.frame_field(cid).positions)
            colour = np.array(SKELETON_COLOUR if curve.kind == "skeleton" else CURVE_COLOUR)
            seg_colours = np.tile(colour, (len(path) - 1, 1))
            if xray is not None:
                hide, path, _ = xray(path)
                seg_colours[hide[:-1] & hide[1:]] = dimmed(colour)
            lines.add_path(path, seg_colours)
            k = curve.n_points
            centres = doc.posed_control_points(cid)
            radii = np.full(k, point_radius)
            if camera is not None:  # zoomed in, a ball's radius is at most POINT_MAX_PX pixels
                radii = np.minimum(radii, POINT_MAX_PX * _pixel_size(camera, centres))
            colours = np.tile(POINT_COLOUR, (k, 1))
            selected = None
            if selection is not None and selection.curve == cid:
                colours[:] = 0.5 * (POINT_COLOUR + SELECTED_COLOUR)
                if selection.point is not None:
                    selected = selection.point
                    colours[selected] = SELECTED_COLOUR
                    radii[selected] *= 1.35
            if link_first is not None and link_first[0] == cid:
                colours[link_first[1]] = LINK_COLOUR
            if xray is not None:
                hide, centres, scale = xray(centres)
                if selected is not None:
                    hide[selected] = False
                colours[hide] = dimmed(colours[hide])
                radii = radii * scale
            balls.add_balls(centres, radii, colours)
        segments = link_segments(doc)
        if len(segments):
            ends = segments.reshape(-1, 3)
            seg_colours = np.tile(LINK_COLOUR, (len(segments), 1))
            if xray is not None:
                hide, ends, _ = xray(ends)
                hide = hide.reshape(-1, 2).all(axis=1)
                seg_colours[hide] = dimmed(seg_colours[hide])
            lines.add_segments(ends.reshape(-1, 2, 3), seg_colours)
        if contours is not None and contours.lines:
            # the suggestive-contour lines not yet curves (contours.py): kept yellow, dropped grey
            for i, (points, closed) in enumerate(zip(contours.lines, contours.closed)):
                path = np.vstack([points, points[:1]]) if closed else points
                colour = CONTOUR_DROPPED_COLOUR if i in contours.dropped else CONTOUR_COLOUR
                seg_colours = np.tile(colour, (len(path) - 1, 1))
                if xray is not None:
                    hide, path, _ = xray(path)
                    seg_colours[hide[:-1] & hide[1:]] = dimmed(colour)
                lines.add_path(path, seg_colours)
        if gizmo is not None and in_front is not None:
            self._add_gizmo(gizmo, active_part, in_front, lines, balls)
        if lines.n:
            self._replace(OVERLAY_LINES, lines.line_set(), self.line_material)
        else:
            self._drop(OVERLAY_LINES)
        self._set_balls(balls)

    def _add_gizmo(self, gizmo: Gizmo, active_part: str | None, in_front, lines: "_Parts", balls: "_Parts") -> None:
        """The selected point's gizmos, drawn on top of everything: rings and stems into ``lines``,
        the scale handles into ``balls``."""
        def colour(part):
            return ACTIVE_GIZMO_COLOUR if part == active_part else GIZMO_COLOURS[part]

        loops = [("twist", gizmo.twist_ring())] + ([("rotate", gizmo.rotate_ring())] if gizmo.rotate else [])
        for part, loop in loops:
            path, _ = in_front(np.vstack([loop, loop[:1]]))
            lines.add_path(path, np.tile(colour(part), (len(loop), 1)))
        handles = list(SCALE_AXES)
        stems = np.stack([np.stack([gizmo.center, gizmo.handle(part)]) for part in handles])  # a line to each handle
        stems, _ = in_front(stems.reshape(-1, 3))
        lines.add_segments(stems.reshape(-1, 2, 3), np.stack([colour(part) for part in handles]))
        centres, scale = in_front(np.stack([gizmo.handle(part) for part in handles]))
        balls.add_balls(centres, gizmo.size * HANDLE_PX / RING_PX * scale, np.stack([colour(part) for part in handles]))

    def _set_balls(self, balls: "_Parts") -> None:
        """Show the overlay's balls: rewritten in place while their number is the one shown (no new
        Filament handles), else added anew (the old mesh retired like any replaced geometry)."""
        if not balls.n:
            self._drop(OVERLAY_BALLS)
            return
        points, colours, triangles = balls.ball_mesh(self.view_direction, self.center, 100.0 * self.radius)
        name = self._shown.get(OVERLAY_BALLS)
        if name is not None and self._ball_count == balls.n:
            cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
            cloud.point.colors = o3d.core.Tensor(colours)
            self.scene.scene.update_geometry(name, cloud, rendering.Scene.UPDATE_POINTS_FLAG
                                             | rendering.Scene.UPDATE_COLORS_FLAG)
            self._keep(cloud, self._marked + 1)
            return
        mesh = o3d.t.geometry.TriangleMesh()
        mesh.vertex.positions = o3d.core.Tensor(points)
        mesh.vertex.colors = o3d.core.Tensor(colours)
        mesh.vertex.normals = o3d.core.Tensor(np.tile(np.float32([0, 0, 1]), (len(points), 1)))
        mesh.triangle.indices = o3d.core.Tensor(triangles)
        self._replace(OVERLAY_BALLS, mesh, self.mesh_material, check=False)
        self._ball_count = balls.n

    # -- stroke overlay --------------------------------------------------------

    def set_stroke(self, stroke, camera: sdeform.Camera | None) -> None:
        """Draw the stroke being sketched just in front of the near plane (an overlay)."""
        if camera is None or len(stroke) < 2:
            self._drop(STROKE)
            return
        eye = np.asarray(camera.eye)
        depth = max(float(np.linalg.norm(eye - self.center)) - 1.05 * self.radius, 1e-3 * self.radius)
        points = camera.unproject(np.asarray(stroke, dtype=np.float64), depth)
        n = len(points)
        lines = o3d.geometry.LineSet(o3d.utility.Vector3dVector(points),
                                     o3d.utility.Vector2iVector(np.stack([np.arange(n - 1), np.arange(1, n)], 1)))
        lines.paint_uniform_color(STROKE_COLOUR)
        self._replace(STROKE, lines, self.stroke_material)

    # -- replacing small geometries safely ---------------------------------------

    def _replace(self, key: str, geometry, material, check: bool = True) -> None:
        """Show ``geometry`` for ``key`` under a fresh name; the old one is hidden now, removed later.

        Removing a geometry and adding one under the same name at event rate
        crashes Open3D 0.20 (a buffer freed while the render thread still
        draws it), so names are never reused and removals wait a while. A
        geometry identical to the one shown is not re-added: every add costs
        Filament handles, and re-adding the whole overlay on every change (the
        gizmos made it more) was seen to fill Filament's handle arena ("HandleAllocator
        arena is full"), after which the 3D view stopped being redrawn.
        The fingerprint is of a legacy geometry's arrays; ``check=False`` (a tensor geometry)
        adds it whatever is shown.
        """
        digest = _digest(geometry) if check else None
        if digest is not None and key in self._shown and self._digests.get(key) == digest:
            return
        name = f"{key}#{next(self._serial)}"
        self.scene.add_geometry(name, geometry, material)
        self._drop(key)
        self._shown[key] = name
        self._digests[key] = digest

    def _drop(self, key: str) -> None:
        old = self._shown.pop(key, None)
        self._digests.pop(key, None)
        if old is not None:
            self.scene.show_geometry(old, False)
            self._retired.append((old, time.perf_counter() + RETIRE_SECONDS))

    def tick(self) -> None:
        """Once per turn of the editor's loop: remove geometries retired long enough ago."""
        now = time.perf_counter()
        due = [name for name, when in self._retired if when <= now]
        self._retired = [(name, when) for name, when in self._retired if when > now]
        for name in due:
            self.scene.remove_geometry(name)


def _pixel_size(camera: sdeform.Camera, points: np.ndarray) -> np.ndarray:
    """(k,) the world size of one pixel of ``camera`` at the depth of each of (k, 3) ``points``."""
    return np.maximum(camera.project(points)[1], 1e-9) / camera.focal


class _Parts:
    """The overlay's lines or balls, gathered from every curve, link and gizmo into one geometry."""

    def __init__(self):
        self.ends: list[np.ndarray] = []  # (m, 2, 3) segments
        self.colours: list[np.ndarray] = []  # (m, 3) a colour per segment or per ball
        self.centres: list[np.ndarray] = []
        self.radii: list[np.ndarray] = []
        self.n = 0  # segments or balls so far

    def add_segments(self, ends: np.ndarray, colours: np.ndarray) -> None:
        self.ends.append(np.asarray(ends, dtype=np.float64).reshape(-1, 2, 3))
        self.colours.append(np.asarray(colours, dtype=np.float64).reshape(-1, 3))
        self.n += len(self.ends[-1])

    def add_path(self, path: np.ndarray, colours: np.ndarray) -> None:
        """A polyline's segments, ``colours`` one per segment."""
        path = np.asarray(path, dtype=np.float64)
        self.add_segments(np.stack([path[:-1], path[1:]], axis=1), colours)

    def add_balls(self, centres: np.ndarray, radii: np.ndarray, colours: np.ndarray) -> None:
        self.centres.append(np.asarray(centres, dtype=np.float64).reshape(-1, 3))
        self.radii.append(np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(self.centres[-1]),)))
        self.colours.append(np.asarray(colours, dtype=np.float64).reshape(-1, 3))
        self.n += len(self.centres[-1])

    def line_set(self) -> o3d.geometry.LineSet:
        ends = np.concatenate(self.ends).reshape(-1, 3)
        lines = o3d.geometry.LineSet(o3d.utility.Vector3dVector(ends),
                                     o3d.utility.Vector2iVector(np.arange(len(ends)).reshape(-1, 2)))
        lines.colors = o3d.utility.Vector3dVector(np.concatenate(self.colours))
        return lines

    def ball_mesh(self, forward: np.ndarray, center: np.ndarray, reach: float) -> tuple:
        """(points, colours) (m, 3) float32 and triangles (t, 3) int32 of the balls, shaded by the
        headlight from ``forward``; two far points (``center`` -+ ``reach``, drawn by no triangle)
        make the bounding box Filament culls by, fixed when the mesh is added, hold any view."""
        ball_v, ball_f, ball_n = _unit_ball()
        centres, radii = np.concatenate(self.centres), np.concatenate(self.radii)
        k, nv = len(centres), len(ball_v)
        points = (ball_v[None] * radii[:, None, None] + centres[:, None]).reshape(-1, 3)
        shade = headlight(np.tile(ball_n, (k, 1)), forward, np.repeat(np.concatenate(self.colours), nv, axis=0))
        far = np.stack([center - reach, center + reach])
        points = np.vstack([points, far]).astype(np.float32)
        colours = np.vstack([shade, np.zeros((2, 3))]).astype(np.float32)
        triangles = (ball_f[None] + nv * np.arange(k)[:, None, None]).reshape(-1, 3)
        triangles = np.vstack([triangles, [[k * nv, k * nv + 1, k * nv]]]).astype(np.int32)
        return points, colours, triangles


_BALL = None


def _unit_ball() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, triangles, normals) of the unit sphere every overlay ball is drawn with (made once)."""
    global _BALL
    if _BALL is None:
        ball = o3d.geometry.TriangleMesh.create_sphere(1.0, resolution=12)
        ball.compute_vertex_normals()
        _BALL = (np.asarray(ball.vertices).copy(), np.asarray(ball.triangles).copy(),
                 np.asarray(ball.vertex_normals).copy())
    return _BALL


def _digest(geometry) -> bytes:
    """A fingerprint of a legacy LineSet's or TriangleMesh's arrays (equal fingerprints: same drawing)."""
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    for name in ("points", "lines", "colors", "vertices", "triangles", "vertex_colors"):
        values = getattr(geometry, name, None)
        if values is not None:
            h.update(name.encode())
            h.update(np.ascontiguousarray(np.asarray(values)).tobytes())
    return h.digest()


class LiveMesh:
    """Hands the renderer the Document's current positions: carried normals while dragging.

    Parameters
    ----------
    view : the SceneView showing the model.
    doc : the Document.
    carried : the CarriedNormals for this document's mesh (may be None: exact normals only).
    """

    def __init__(self, view: SceneView, doc: sdeform.Document, carried: CarriedNormals | None):
        self.view = view
        self.doc = doc
        self.carried = carried
        self._albedo_key = None
        self._albedo = None

    def refresh(self, dragging: bool, show_roi: bool = False, selected: int | None = None) -> float:
        """Push the document's positions to the view; return the time taken in ms."""
        t0 = time.perf_counter()
        doc = self.doc
        positions = doc.positions
        curves = list(doc.curves.values())
        normals = None
        if dragging and self.carried is not None:
            normals = self.carried()
        key = (show_roi, selected, tuple((c.id, id(c.region)) for c in curves) if show_roi else ())
        if key != self._albedo_key:
            self._albedo_key = key
            # One colour for all unless regions are shown: the headlight broadcasts it (a full
            # (n, 3) copy of one colour cost a pass per event, and its column order another).
            self._albedo = region_albedo(doc.mesh.n_vertices, curves, selected) if show_roi else BASE_COLOUR
        self.view.update_mesh(positions, normals, self._albedo)
        ms = (time.perf_counter() - t0) * 1e3
        self.view.last_update_ms = ms
        return ms
