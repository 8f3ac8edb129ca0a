"""The 3D view: Open3D's SceneWidget with the editor's scene, its camera, and when it is redrawn."""

from __future__ import annotations

import numpy as np
import open3d.visualization.gui as gui
import open3d.visualization.rendering as rendering

import sdeform

from .interaction import Pointer, camera_from_matrices
from .render import SceneView

#: Seconds after a change at which the scene is drawn again, and the idle refresh period.
#: Filament skips frames while the (software) GPU is behind and keeps images in flight, so
#: the last frame of an edit is only on screen once some later frames have been drawn;
#: a few spaced redraws do that without queueing a frame on every tick.
REDRAW_AFTER_CHANGE = (0.1, 0.3, 0.7, 1.2, 2.0, 3.0, 4.5)
IDLE_REDRAW_PERIOD = 1.0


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
        self.widget.set_view_controls(gui.SceneWidget.Controls.ROTATE_CAMERA)
        self.view = SceneView(scene)
        self._redraw_at: list[float] = []
        self._last_redraw = 0.0

    # -- camera ------------------------------------------------------------------

    def camera(self) -> sdeform.Camera:
        """The view's camera in sdeform terms (pixels relative to the 3D view)."""
        cam = self.widget.scene.camera
        f = self.widget.frame
        return camera_from_matrices(cam.get_view_matrix(), cam.get_projection_matrix(), f.width, f.height)

    def frame(self) -> list[int]:
        """[x, y, width, height] of the view in window pixels."""
        f = self.widget.frame
        return [f.x, f.y, f.width, f.height]

    def reset_view(self, vertices: np.ndarray | None) -> None:
        """Frame the whole model from its broad side (``vertices``: the rest mesh's, for its extent)."""
        c, r = self.view.center, self.view.radius
        self.widget.setup_camera(45.0, self.widget.scene.bounding_box, c.astype(np.float32))
        # Look across the model's thinnest horizontal extent (a horse from its side, a
        # block at its long face), y up, a little from the right and above.
        extent = np.ptp(vertices, axis=0) if vertices is not None else np.ones(3)
        side = np.array([0.0, 0.0, 1.0]) if extent[2] <= extent[0] else np.array([1.0, 0.0, 0.0])
        across = np.array([side[2], 0.0, -side[0]])
        direction = side + 0.3 * across + np.array([0.0, 0.25, 0.0])
        direction /= np.linalg.norm(direction)
        self.widget.look_at(c.astype(np.float32), (c + 2.6 * r * direction).astype(np.float32),
                            np.array([0.0, 1.0, 0.0], dtype=np.float32))

    def pointer(self, event: gui.MouseEvent, kind: str) -> Pointer:
        """An Open3D mouse event as a controller :class:`~.interaction.Pointer` in view pixels."""
        f = self.widget.frame
        return Pointer(kind, float(event.x - f.x), float(event.y - f.y), self.camera(),
                       shift=event.is_modifier_down(gui.KeyModifier.SHIFT),
                       ctrl=event.is_modifier_down(gui.KeyModifier.CTRL),
                       alt=event.is_modifier_down(gui.KeyModifier.ALT))

    # -- redrawing ---------------------------------------------------------------

    def changed(self, now: float) -> None:
        """The scene changed at ``now``: draw it now and a few times after (see REDRAW_AFTER_CHANGE)."""
        self._redraw_at = [now + delay for delay in REDRAW_AFTER_CHANGE]
        self.widget.force_redraw()

    def redraw(self) -> None:
        """Draw the scene on the next frame."""
        self.widget.force_redraw()

    def tick(self, now: float) -> bool:
        """Once per GUI tick: redraw if one is due (or the idle period passed); True if it did."""
        due = any(t <= now for t in self._redraw_at)
        self._redraw_at = [t for t in self._redraw_at if t > now]
        if not (due or now - self._last_redraw > IDLE_REDRAW_PERIOD):
            return False
        # Re-render the scene too, not only the widgets, so the swapchain flushes.
        self._last_redraw = now
        self.widget.force_redraw()
        return True
