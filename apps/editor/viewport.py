"""The 3D view: Open3D's SceneWidget with the editor's scene, its camera, and when it is redrawn."""

from __future__ import annotations

import numpy as np
import open3d.visualization.gui as gui
import open3d.visualization.rendering as rendering

import sdeform

from .interaction import Pointer
from .navigation import OrbitView, opening_view
from .latency import MARKER_SQUARES
from .render import MARKER_PX, SceneView

#: Seconds after a change at which the scene is drawn again, and the idle refresh period.
#: Filament skips frames while the (software) GPU is behind and keeps images in flight, so
#: the last frame of an edit is only on screen once some later frames have been drawn;
#: a few spaced redraws do that without queueing a frame on every tick. Few: under load a
#: software-rendered frame holds the GUI thread 0.1-0.9 s (measured, load average 6),
#: input waiting behind it (the earlier 7 redraws over 4.5 s and one a second when idle
#: kept the GUI thread drawing most of the time).
REDRAW_AFTER_CHANGE = (0.3, 1.0, 2.5)
IDLE_REDRAW_PERIOD = 5.0


class Viewport:
    """The SceneWidget showing a :class:`~.render.SceneView`, unlit, with the camera in sdeform terms.

    Parameters
    ----------
    window : the Open3D window whose renderer draws the scene.
    """

    def __init__(self, window: gui.Window):
        self.widget = gui.SceneWidget()
        self.widget.scene = rendering.Open3DScene(window.renderer)
        scene = self.widget.scene
        scene.set_background([0.16, 0.17, 0.19, 1.0])
        # Everything is unlit (the shading is in the vertex colours), so lights, shadows and
        # post-processing would only cost frame time (a lot of it in a software renderer).
        scene.set_lighting(rendering.Open3DScene.LightingProfile.NO_SHADOWS, (0.0, 0.0, -1.0))
        scene.scene.enable_sun_light(False)
        scene.scene.enable_indirect_light(False)
        view = scene.view
        view.set_post_processing(False)
        view.set_shadowing(False, rendering.View.ShadowType.PCF)
        view.set_ambient_occlusion(False)
        view.set_antialiasing(False)
        # The editor navigates itself (navigation.py): every mouse event is consumed before
        # the widget's own controls see it, and the camera moves once per frame.
        self.widget.set_view_controls(gui.SceneWidget.Controls.ROTATE_CAMERA)
        self.view = SceneView(scene)
        self.orbit: OrbitView | None = None
        self._redraw_at: list[float] = []
        self._last_redraw = 0.0

    # -- camera ------------------------------------------------------------------

    def camera(self) -> sdeform.Camera:
        """The view's camera in sdeform terms (pixels relative to the 3D view): the one drawn with."""
        f = self.widget.frame
        if self.orbit is None:
            return sdeform.Camera.look_at((0, 0, 3), (0, 0, 0), width=max(f.width, 1), height=max(f.height, 1))
        return self.orbit.camera(f.width, f.height)

    def frame(self) -> list[int]:
        """[x, y, width, height] of the view in window pixels."""
        f = self.widget.frame
        return [f.x, f.y, f.width, f.height]

    def reset_view(self, vertices: np.ndarray | None, up: np.ndarray | None = None) -> None:
        """Frame the whole model upright (``up``: its up axis) from its broad side."""
        if vertices is None:
            return
        self.orbit = opening_view(vertices, np.array([0.0, 1.0, 0.0]) if up is None else up)
        self.apply_camera()

    def apply_camera(self) -> None:
        """Hand the orbit camera to the renderer (view and projection)."""
        if self.orbit is None:
            return
        f = self.widget.frame
        cam = self.camera()
        near, far = self.orbit.near_far()
        o3d_cam = self.widget.scene.camera
        o3d_cam.set_projection(cam.fov_y, max(f.width, 1) / max(f.height, 1), near, far,
                               rendering.Camera.FovType.Vertical)
        o3d_cam.look_at(np.asarray(cam.target, dtype=np.float32), np.asarray(cam.eye, dtype=np.float32),
                        np.asarray(cam.basis[1], dtype=np.float32))

    def pointer(self, event: gui.MouseEvent, kind: str, where: tuple[int, int] | None = None) -> Pointer:
        """An Open3D mouse event as a controller :class:`~.interaction.Pointer` in view pixels
        (at ``where``, window pixels, instead of the event's position if given)."""
        f = self.widget.frame
        x, y = where or (event.x, event.y)
        return Pointer(kind, float(x - f.x), float(y - f.y), self.camera(),
                       shift=event.is_modifier_down(gui.KeyModifier.SHIFT),
                       ctrl=event.is_modifier_down(gui.KeyModifier.CTRL),
                       alt=event.is_modifier_down(gui.KeyModifier.ALT))

    # -- redrawing ---------------------------------------------------------------

    def changed(self, now: float) -> None:
        """The scene changed at ``now``: draw it now and a few times after (see REDRAW_AFTER_CHANGE).

        For when the screen cannot be read back; otherwise the window asks for frames
        until the frame marker shows the newest one (:mod:`~.latency`)."""
        self._redraw_at = [now + delay for delay in REDRAW_AFTER_CHANGE]
        self.widget.force_redraw()

    def mark(self, serial: int) -> None:
        """Give the next frame the marker of frame ``serial`` (in the view's top-left corner, in front)."""
        if self.orbit is None:
            return
        near, _ = self.orbit.near_far()
        self.view.set_marker(self.camera(), serial, 1.02 * near)

    def marker_pixels(self, window: gui.Window) -> list[tuple[int, int]]:
        """Where on the screen the frame marker's squares' centres are (X root window pixels), first first."""
        origin, f = window.os_frame, self.widget.frame
        return [(origin.x + f.x + i * MARKER_PX + MARKER_PX // 2, origin.y + f.y + MARKER_PX // 2)
                for i in range(MARKER_SQUARES)]

    def redraw(self) -> None:
        """Draw the scene on the next frame."""
        self.widget.force_redraw()

    def tick(self, now: float, idle_redraw: bool = True) -> bool:
        """Once per GUI tick: redraw if one is due (or the idle period passed and ``idle_redraw``); True if it did."""
        due = any(t <= now for t in self._redraw_at)
        self._redraw_at = [t for t in self._redraw_at if t > now]
        if not (due or idle_redraw and now - self._last_redraw > IDLE_REDRAW_PERIOD):
            return False
        # Re-render the scene too, not only the widgets, so the swapchain flushes.
        self._last_redraw = now
        self.widget.force_redraw()
        return True
