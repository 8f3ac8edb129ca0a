"""The editor window: Open3D gui widgets, menus, dialogs and event wiring.

One app class owns the window and its callbacks (the Open3D examples'
pattern). All editing goes through :class:`~.interaction.Controller`, which
speaks only the Document's public API; this module translates Open3D events
into controller calls and controller changes into scene updates. Slow work
(opening, saving, creating a handle) runs on a worker thread and comes back
with ``gui.Application.instance.post_to_main_thread``.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import open3d.visualization.gui as gui
import open3d.visualization.rendering as rendering

import sdeform

from .interaction import Chord, Changes, Controller, Mode, Pointer, action_for, camera_from_matrices, shortcut_of
from .files import MESH_FILTER, SESSION_SUFFIX, FilesMixin, OpenDocument, load_document  # noqa: F401
from .panel import PanelMixin
from .render import LiveMesh, SceneView
from .shading import CarriedNormals

#: Seconds after a change at which the scene is drawn again, and the idle refresh period.
#: Filament skips frames while the (software) GPU is behind and keeps images in flight, so
#: the last frame of an edit is only on screen once some later frames have been drawn;
#: a few spaced redraws do that without queueing a frame on every tick.
REDRAW_AFTER_CHANGE = (0.1, 0.3, 0.7, 1.2, 2.0, 3.0, 4.5)
IDLE_REDRAW_PERIOD = 1.0
#: Ticks during which a long hidden-in-plain-sight text is drawn at start-up (see _warm_up).
WARM_UP_TICKS = 8

_KEY_NAMES = {getattr(gui.KeyName, n): n.lower() for n in dir(gui.KeyName)
              if not n.startswith("_") and isinstance(getattr(gui.KeyName, n), gui.KeyName)}
_DIGITS = {"zero": "0", "one": "1", "two": "2", "three": "3", "four": "4", "five": "5", "six": "6",
           "seven": "7", "eight": "8", "nine": "9"}
_MODIFIERS = {"left_control": "ctrl", "right_control": "ctrl", "left_shift": "shift", "right_shift": "shift",
              "alt": "alt", "meta": "ctrl"}

class EditorWindow(PanelMixin, FilesMixin):
    """The sdeform editor: a 3D view, a side panel, a status line and menus.

    Parameters
    ----------
    document : the Document to edit first (None: an empty window).
    save_as : where Save writes a document that has no session file yet
        (instead of asking), e.g. for scripted sessions.
    size : window size in pixels.
    trace : a path to append JSON lines of timings and cameras to (or None).
    """

    MENU_OPEN, MENU_SAVE, MENU_SAVE_AS, MENU_EXPORT, MENU_QUIT = 1, 2, 3, 4, 5
    MENU_UNDO, MENU_REDO, MENU_DELETE = 11, 12, 13
    MENU_MODES = {21: Mode.CAMERA, 22: Mode.SKETCH, 23: Mode.EDIT, 24: Mode.LINK}
    MENU_ROI, MENU_RESET_VIEW, MENU_KEYS = 31, 32, 41

    def __init__(self, document: OpenDocument | None = None, save_as: str | None = None,
                 size: tuple[int, int] = (1280, 800), trace: str | None = None):
        self.app = gui.Application.instance
        self.window = self.app.create_window("sdeform editor", *size)
        self.save_as_default = save_as
        self.trace_path = trace
        self.document: OpenDocument | None = None
        self.controller: Controller | None = None
        self.live: LiveMesh | None = None
        self._modifiers = {"ctrl": False, "shift": False, "alt": False}
        self._frame_times: list[float] = []
        self._last_tick = None
        self._last_slider = 0.0
        self._closing = False
        self._updating_panel = False
        self._menu_state = None
        self._view_size = None
        self._last_status = 0.0
        self._redraw_at: list[float] = []
        self._last_redraw = 0.0
        self._stroke_dirty = False

        self.widget = gui.SceneWidget()
        self.widget.scene = rendering.Open3DScene(self.window.renderer)
        self.widget.scene.set_background([0.16, 0.17, 0.19, 1.0])
        # Everything is unlit (the shading is in the vertex colours), so lights, shadows and
        # post-processing would only cost frame time (a lot of it in a software renderer).
        self.widget.scene.set_lighting(rendering.Open3DScene.LightingProfile.NO_SHADOWS, (0.0, 0.0, -1.0))
        self.widget.scene.scene.enable_sun_light(False)
        self.widget.scene.scene.enable_indirect_light(False)
        view = self.widget.scene.view
        view.set_post_processing(False)
        view.set_shadowing(False, rendering.View.ShadowType.PCF)
        view.set_ambient_occlusion(False)
        view.set_antialiasing(False)
        self.widget.set_view_controls(gui.SceneWidget.Controls.ROTATE_CAMERA)
        self.view = SceneView(self.widget.scene)
        self.widget.set_on_mouse(self._on_mouse)
        self.window.add_child(self.widget)

        self._build_panel()
        self.status = gui.Label("")
        self.window.add_child(self.status)
        self.window.set_on_layout(self._on_layout)
        self.window.set_on_key(self._on_key)
        self.window.set_on_close(self._on_close)
        self.window.set_on_tick_event(self._on_tick)
        self._build_menus(force=True)
        self._warm_up = WARM_UP_TICKS
        # Open3D's ImGui bridge reallocates its vertex buffers when the UI grows, waiting for
        # Filament to go idle; with llvmpipe that wait was seen to hang when it happened in the
        # middle of editing. Drawing a lot of text for the first few frames sizes those buffers
        # once, at start-up, while the renderer has nothing else to do.
        self.info_label.text = "\n".join(["." * 120] * 40)
        if document is not None:
            self.set_document(document)
        else:
            self._refresh_panel()

    # -- layout ------------------------------------------------------------------

    def _on_layout(self, context) -> None:
        r = self.window.content_rect
        em = self.window.theme.font_size
        status_h = int(1.8 * em)
        self.widget.frame = gui.Rect(r.x, r.y, r.width - self.panel_width, r.height - status_h)
        self.panel.frame = gui.Rect(r.get_right() - self.panel_width, r.y, self.panel_width, r.height - status_h)
        self.status.frame = gui.Rect(r.x + int(0.5 * em), r.get_bottom() - status_h, r.width - em, status_h)
        size = (self.widget.frame.width, self.widget.frame.height)
        if self.controller is not None and size != self._view_size:
            first = self._view_size is None
            self._view_size = size
            if first:
                self.reset_view()
            else:
                self._trace("camera", **self.camera().to_dict(), frame=self._frame())

    # -- menus -------------------------------------------------------------------

    def _build_menus(self, force: bool = False) -> None:
        """Rebuild the menubar when the undo/redo labels or mode changed (Open3D menus have fixed texts)."""
        ctl = self.controller
        hist = ctl.doc.history if ctl else None
        state = (hist.undo_label if hist else "", hist.redo_label if hist else "", ctl.mode if ctl else None,
                 ctl.show_roi if ctl else False, self.document is not None,
                 frozenset(ctl.features) if ctl else frozenset())
        if not force and state == self._menu_state:
            return
        self._menu_state = state
        features = ctl.features if ctl else frozenset()

        def label(text, action):
            keys = shortcut_of(action)
            return f"{text}    {keys}" if keys else text

        file_menu = gui.Menu()
        file_menu.add_item(label("Open...", "open"), self.MENU_OPEN)
        file_menu.add_item(label("Save", "save"), self.MENU_SAVE)
        file_menu.add_item(label("Save As...", "save_as"), self.MENU_SAVE_AS)
        file_menu.add_item(label("Export posed mesh...", "export"), self.MENU_EXPORT)
        file_menu.add_separator()
        file_menu.add_item(label("Quit", "quit"), self.MENU_QUIT)
        edit_menu = gui.Menu()
        undo = f"Undo {state[0]}" if state[0] else "Undo"
        redo = f"Redo {state[1]}" if state[1] else "Redo"
        edit_menu.add_item(label(undo, "undo"), self.MENU_UNDO)
        edit_menu.add_item(label(redo, "redo"), self.MENU_REDO)
        edit_menu.add_separator()
        edit_menu.add_item(label("Delete curve", "delete_curve"), self.MENU_DELETE)
        mode_menu = gui.Menu()
        for item, mode in self.MENU_MODES.items():
            if mode is Mode.LINK and "link" not in features:
                continue
            mode_menu.add_item(label(mode.value.capitalize(), f"mode_{mode.value}"), item)
            mode_menu.set_checked(item, ctl is not None and ctl.mode is mode)
        view_menu = gui.Menu()
        view_menu.add_item(label("Show regions of interest", "toggle_roi"), self.MENU_ROI)
        view_menu.set_checked(self.MENU_ROI, bool(state[3]))
        view_menu.add_item("Reset view", self.MENU_RESET_VIEW)
        help_menu = gui.Menu()
        help_menu.add_item("Keys", self.MENU_KEYS)
        menu = gui.Menu()
        menu.add_menu("File", file_menu)
        menu.add_menu("Edit", edit_menu)
        menu.add_menu("Mode", mode_menu)
        menu.add_menu("View", view_menu)
        menu.add_menu("Help", help_menu)
        has_doc = ctl is not None
        for item in (self.MENU_SAVE, self.MENU_SAVE_AS):
            file_menu.set_enabled(item, has_doc and "save" in features)
        file_menu.set_enabled(self.MENU_EXPORT, has_doc)
        edit_menu.set_enabled(self.MENU_UNDO, bool(state[0]))
        edit_menu.set_enabled(self.MENU_REDO, bool(state[1]))
        edit_menu.set_enabled(self.MENU_DELETE, has_doc and ctl.selection is not None)
        self.app.menubar = menu
        actions = {self.MENU_OPEN: "open", self.MENU_SAVE: "save", self.MENU_SAVE_AS: "save_as",
                   self.MENU_EXPORT: "export", self.MENU_QUIT: "quit", self.MENU_UNDO: "undo",
                   self.MENU_REDO: "redo", self.MENU_DELETE: "delete_curve", self.MENU_ROI: "toggle_roi",
                   self.MENU_RESET_VIEW: "reset_view", self.MENU_KEYS: "keys"}
        actions.update({item: f"mode_{mode.value}" for item, mode in self.MENU_MODES.items()})
        for item, action in actions.items():
            self.window.set_on_menu_item_activated(item, lambda a=action: self._action(a))

    # -- document ----------------------------------------------------------------

    def set_document(self, document: OpenDocument) -> None:
        """Show ``document``: its mesh is uploaded once, its normals prepared for drags."""
        doc = document.doc
        self.document = document
        old = self.controller
        rest_normals = None
        self.view.set_mesh(doc.mesh, doc.positions)
        rest_normals = self.view.exact_normals(doc.mesh.vertices)
        radius = self.view.radius
        self.controller = Controller(doc, point_radius=0.015 * radius, run_job=self.run_job,
                                     on_changes=self._post_changes,
                                     on_error=lambda title, exc: self.show_error(title, exc),
                                     after_add=self._prepare_carried)
        if old is not None:
            for name in ("mode", "skeleton", "n_points", "n_frames", "spread", "show_roi"):
                setattr(self.controller, name, getattr(old, name))
        # Carried normals share the Document's deformer, so they are prepared
        # here on the GUI thread (the curves were just bound by doc.positions
        # above; this adds one pass per curve), never in a job racing a drag.
        carried = CarriedNormals(doc, rest_normals)
        carried.prepare()
        self.live = LiveMesh(self.view, doc, carried)
        if self._view_size is not None:
            self.reset_view()
        self._apply(Changes(mesh=True, curves=True, panel=True))

    def _prepare_carried(self, doc) -> None:
        """Build new curves' normal features now, off the GUI thread, not on the first drag."""
        carried = self.live.carried if self.live is not None else None
        if carried is not None and carried.doc is doc:
            carried.prepare()

    def reset_view(self) -> None:
        """Frame the whole model from its broad side."""
        c, r = self.view.center, self.view.radius
        bbox = self.widget.scene.bounding_box
        self.widget.setup_camera(45.0, bbox, c.astype(np.float32))
        # Look across the model's thinnest horizontal extent (a horse from its side, a
        # block at its long face), y up, a little from the right and above.
        extent = np.ptp(self.controller.doc.mesh.vertices, axis=0) if self.controller else np.ones(3)
        side = np.array([0.0, 0.0, 1.0]) if extent[2] <= extent[0] else np.array([1.0, 0.0, 0.0])
        across = np.array([side[2], 0.0, -side[0]])
        direction = side + 0.3 * across + np.array([0.0, 0.25, 0.0])
        direction /= np.linalg.norm(direction)
        self.widget.look_at(c.astype(np.float32), (c + 2.6 * r * direction).astype(np.float32),
                            np.array([0.0, 1.0, 0.0], dtype=np.float32))
        self._trace("camera", **self.camera().to_dict(), frame=self._frame())

    def camera(self) -> sdeform.Camera:
        """The view's camera in sdeform terms (pixels relative to the 3D view)."""
        cam = self.widget.scene.camera
        f = self.widget.frame
        return camera_from_matrices(cam.get_view_matrix(), cam.get_projection_matrix(), f.width, f.height)

    def _frame(self) -> list[int]:
        f = self.widget.frame
        return [f.x, f.y, f.width, f.height]

    # -- jobs ----------------------------------------------------------------------

    def run_job(self, job, done, busy: bool = True) -> None:
        """Run ``job`` on a worker thread, then ``done(result, error)`` on the GUI thread."""
        if busy:
            self._set_status("Working...")

        def work():
            try:
                result, error = job(), None
            except BaseException as exc:  # reported in the GUI thread
                result, error = None, exc
            self.app.post_to_main_thread(self.window, lambda: done(result, error))

        threading.Thread(target=work, daemon=True).start()

    def _post_changes(self, changes: Changes) -> None:
        self._apply(changes)

    # -- events --------------------------------------------------------------------

    def _pointer(self, event, kind: str) -> Pointer:
        f = self.widget.frame
        return Pointer(kind, float(event.x - f.x), float(event.y - f.y), self.camera(),
                       shift=event.is_modifier_down(gui.KeyModifier.SHIFT),
                       ctrl=event.is_modifier_down(gui.KeyModifier.CTRL),
                       alt=event.is_modifier_down(gui.KeyModifier.ALT))

    def _on_mouse(self, event):
        ctl = self.controller
        if ctl is None:
            return gui.Widget.EventCallbackResult.IGNORED
        t = event.type
        kind = None
        if t == gui.MouseEvent.Type.BUTTON_DOWN and event.is_button_down(gui.MouseButton.LEFT):
            kind = "press"
        elif t == gui.MouseEvent.Type.DRAG and ctl.dragging:
            kind = "move"
        elif t == gui.MouseEvent.Type.BUTTON_UP and ctl.dragging:
            kind = "release"
        if kind is None:
            return gui.Widget.EventCallbackResult.IGNORED
        pointer = self._pointer(event, kind)
        if kind == "press":
            self._trace("press", x=pointer.x, y=pointer.y, mode=ctl.mode.value, camera=pointer.camera.to_dict())
        consumed, changes = ctl.pointer(pointer)
        if kind == "release" and consumed:
            self._trace("release", x=pointer.x, y=pointer.y)
        self._apply(changes)
        return gui.Widget.EventCallbackResult.CONSUMED if consumed else gui.Widget.EventCallbackResult.IGNORED

    def _on_key(self, event) -> bool:
        name = _KEY_NAMES.get(event.key, "")
        name = _DIGITS.get(name, name)
        if name in _MODIFIERS:
            self._modifiers[_MODIFIERS[name]] = event.type == gui.KeyEvent.Type.DOWN
            return False
        if event.type != gui.KeyEvent.Type.DOWN:
            return False
        chord = Chord(name, ctrl=self._modifiers["ctrl"], shift=self._modifiers["shift"],
                      alt=self._modifiers["alt"])
        action = action_for(chord)
        if action is None:
            return False
        self._action(action)
        return True

    def _on_tick(self) -> bool:
        now = time.perf_counter()
        if self._last_tick is not None:
            self._frame_times.append((now - self._last_tick) * 1e3)
            del self._frame_times[:-60]
        self._last_tick = now
        if self._warm_up:
            self._warm_up -= 1
            if not self._warm_up:
                self.info_label.text = ""
                self.window.set_needs_layout()
            return True
        ctl = self.controller
        due = [t for t in self._redraw_at if t <= now]
        self._redraw_at = [t for t in self._redraw_at if t > now]
        redraw = bool(due) or now - self._last_redraw > IDLE_REDRAW_PERIOD
        if redraw:  # re-render the scene too, not only the widgets, so the swapchain flushes
            self._last_redraw = now
            self.widget.force_redraw()
        self.view.tick()
        if ctl is not None and self._stroke_dirty:
            self._stroke_dirty = False
            self.view.set_stroke(ctl.stroke, self.camera() if ctl.stroke else None)
            redraw = True
        if ctl is not None:
            if ctl.dragging:
                changes = ctl.flush()
                if changes.any:
                    self._apply(changes)
                    redraw = True
            forward = self.camera().basis[2]
            if self.view.set_view_direction(forward):
                self.view.set_curves(ctl.doc, ctl.selection, ctl.link_first, ctl.point_radius, self.camera())
                redraw = True
            if now - self._last_status > 0.5:
                self._last_status = now
                self._set_status(ctl.message or None)
                redraw = True
        return redraw

    def _on_close(self) -> bool:
        if self._closing or self.document is None or not self.document.doc.is_dirty:
            return True
        self._ask_unsaved(lambda: self._close_now())
        return False

    def _close_now(self) -> None:
        self._closing = True
        self._trace("quit")
        self.window.close()
        self.app.quit()

    # -- applying changes ------------------------------------------------------------

    def _apply(self, changes: Changes) -> None:
        ctl = self.controller
        if ctl is None or not changes.any:
            return
        sel = ctl.selection
        if changes.mesh:
            ms = self.live.refresh(changes.dragging, ctl.show_roi, sel.curve if sel else None)
            self._trace("update", ms=round(ms, 3), dragging=changes.dragging)
        if changes.curves:
            self.view.set_curves(ctl.doc, sel, ctl.link_first, ctl.point_radius, self.camera())
        if changes.overlay:
            self._stroke_dirty = True
            if not ctl.stroke:  # the stroke ended: drop the overlay now
                self.view.set_stroke([], None)
                self._stroke_dirty = False
        if changes.panel or changes.mesh:
            self._refresh_panel()
        if self.trace_path and (changes.panel or changes.curves) and not changes.dragging:
            hist = ctl.doc.history
            self._trace("state", mode=ctl.mode.value, index=hist.index, n_commands=len(hist.commands),
                        undo=hist.undo_label, redo=hist.redo_label, dirty=ctl.doc.is_dirty, busy=ctl.busy,
                        selection=None if sel is None else [sel.curve, sel.point],
                        curves={cid: c.control_points for cid, c in ctl.doc.curves.items()},
                        camera=self.camera().to_dict())
        now = time.perf_counter()
        self._redraw_at = [now + delay for delay in REDRAW_AFTER_CHANGE]
        self.widget.force_redraw()
        self.window.post_redraw()

    # -- panel callbacks ---------------------------------------------------------------

    # -- actions -------------------------------------------------------------------------

    def _action(self, action: str) -> None:
        ctl = self.controller
        window_actions = {"open": self.open_dialog, "save": self.save, "save_as": self.save_as_dialog,
                          "export": self.export_dialog, "quit": self.quit, "reset_view": self._reset_and_draw,
                          "keys": self.show_keys}
        if action in window_actions:
            self._trace("action", name=action)
            window_actions[action]()
            return
        if ctl is None or (ctl.busy and action not in ("cancel",) and not action.startswith("mode_")):
            return
        changes = ctl.perform(action)
        self._trace("action", name=action, undo=ctl.doc.history.undo_label, index=ctl.doc.history.index)
        self._do(changes)

    def _reset_and_draw(self) -> None:
        self.reset_view()
        self.widget.force_redraw()

    def quit(self) -> None:
        if self.document is not None and self.document.doc.is_dirty:
            self._ask_unsaved(self._close_now)
            return
        self._close_now()

    def show_keys(self) -> None:
        from .interaction import KEYMAP

        rows = "\n".join(f"{str(chord):<16} {action.replace('_', ' ')}" for chord, action in KEYMAP.items())
        self.window.show_message_box("Keys", rows)

    # -- files ---------------------------------------------------------------------------

    # -- dialogs ----------------------------------------------------------------------

    # -- tracing -----------------------------------------------------------------------

    def _trace(self, event: str, **data) -> None:
        if not self.trace_path:
            return
        data = {"event": event, "t": time.time(), **data}
        if event == "update":
            data["frame_ms"] = round(float(np.median(self._frame_times)), 2) if self._frame_times else None
        with open(self.trace_path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(data, default=_jsonable) + "\n")

def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)
