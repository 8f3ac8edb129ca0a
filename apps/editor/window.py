"""The editor window: the Open3D window, its parts, and the wiring of its events.

One app object owns the window and its callbacks (the Open3D examples'
pattern) and composes small parts, each built with what it needs: the
:class:`~.viewport.Viewport` (3D view and camera), the :class:`~.panel.Panel`,
the :class:`~.status.StatusLine`, the :class:`~.menus.Menus`, the
:class:`~.files.FileActions` and the :class:`~.render.LiveMesh`. They share
one :class:`~.state.EditorState` by reference. All editing goes through
:class:`~.interaction.Controller`, which speaks only the Document's public
API; this module turns Open3D events into controller calls and the
controller's :class:`~.interaction.Changes` into scene updates (the flow is
drawn in docs/editor.md).
"""

from __future__ import annotations

import time

import open3d.visualization.gui as gui

from .dialogs import Dialogs
from .files import FileActions
from .interaction import KEYMAP, Changes, Chord, Controller, action_for
from .jobs import Jobs
from .menus import Menus
from .panel import Panel
from .render import LiveMesh
from .shading import CarriedNormals
from .state import EditorState, OpenDocument
from .status import FrameClock, StatusLine
from .trace import Trace
from .viewport import Viewport

#: Ticks during which a long hidden-in-plain-sight text is drawn at start-up (see EditorWindow).
WARM_UP_TICKS = 8
#: Seconds between status line refreshes while idle (frame and update times move).
STATUS_PERIOD = 0.5

_KEY_NAMES = {getattr(gui.KeyName, n): n.lower() for n in dir(gui.KeyName)
              if not n.startswith("_") and isinstance(getattr(gui.KeyName, n), gui.KeyName)}
_DIGITS = {"zero": "0", "one": "1", "two": "2", "three": "3", "four": "4", "five": "5", "six": "6",
           "seven": "7", "eight": "8", "nine": "9"}
_MODIFIERS = {"left_control": "ctrl", "right_control": "ctrl", "left_shift": "shift", "right_shift": "shift",
              "alt": "alt", "meta": "ctrl"}


class ChordReader:
    """Turns Open3D key events into :class:`~.keys.Chord` s, keeping track of the modifier keys.

    Open3D's key events carry no modifier state, so the reader remembers which
    modifiers are down from their own press and release events.
    """

    def __init__(self):
        self.modifiers = {"ctrl": False, "shift": False, "alt": False}

    def read(self, event: gui.KeyEvent) -> Chord | None:
        """The chord a key press makes; None for releases and modifier keys."""
        name = _KEY_NAMES.get(event.key, "")
        name = _DIGITS.get(name, name)
        if name in _MODIFIERS:
            self.modifiers[_MODIFIERS[name]] = event.type == gui.KeyEvent.Type.DOWN
            return None
        if event.type != gui.KeyEvent.Type.DOWN:
            return None
        return Chord(name, **self.modifiers)


class EditorWindow:
    """The sdeform editor: a 3D view, a side panel, a status line and menus.

    Parameters
    ----------
    document : the Document to edit first (None: an empty window).
    save_as : where Save writes a document that has no session file yet
        (instead of asking), e.g. for scripted sessions.
    size : window size in pixels.
    trace : a path to append JSON lines of timings and cameras to (or None).
    """

    def __init__(self, document: OpenDocument | None = None, save_as: str | None = None,
                 size: tuple[int, int] = (1280, 800), trace: str | None = None):
        self.app = gui.Application.instance
        self.window = self.app.create_window("sdeform editor", *size)
        self.state = EditorState(save_as)
        self.clock = FrameClock()
        self.trace = Trace(trace, self.clock.median_ms)
        self.live: LiveMesh | None = None
        self.keys = ChordReader()
        self._closing = False
        self._view_size = None
        self._last_status = 0.0
        self._stroke_dirty = False

        em = self.window.theme.font_size
        self.viewport = Viewport(self.window)
        self.viewport.widget.set_on_mouse(self._on_mouse)
        self.window.add_child(self.viewport.widget)
        self.panel = Panel(em, self.state, self.apply, self.perform, self.viewport.camera)
        self.window.add_child(self.panel.widget)
        self.status = StatusLine(self.state, self.viewport.view, self.clock)
        self.window.add_child(self.status.widget)
        self.dialogs = Dialogs(self.window, self.trace)
        self.jobs = Jobs(self.app, self.window, self.status.show)
        self.files = FileActions(self.state, self.dialogs, self.jobs, self.trace, show_document=self.set_document,
                                 refresh=self.refresh, show_status=self.status.show)
        self.menus = Menus(self.app, self.window, self.state, self.perform)

        self.window.set_on_layout(self._on_layout)
        self.window.set_on_key(self._on_key)
        self.window.set_on_close(self._on_close)
        self.window.set_on_tick_event(self._on_tick)
        self.menus.update(force=True)
        # Open3D's ImGui bridge reallocates its vertex buffers when the UI grows, waiting for
        # Filament to go idle; with llvmpipe that wait was seen to hang when it happened in the
        # middle of editing. Drawing a lot of text for the first few frames sizes those buffers
        # once, at start-up, while the renderer has nothing else to do.
        self._warm_up = WARM_UP_TICKS
        self.panel.show_info("\n".join(["." * 120] * 40))
        if document is not None:
            self.set_document(document)
        else:
            self.refresh()

    @property
    def ready(self) -> bool:
        """True once a document is shown in a laid-out view (scripts wait for this)."""
        return self.live is not None and self._view_size is not None

    # -- layout ------------------------------------------------------------------

    def _on_layout(self, context) -> None:
        r = self.window.content_rect
        em = self.window.theme.font_size
        status_h = int(1.8 * em)
        width = self.panel.width
        self.viewport.widget.frame = gui.Rect(r.x, r.y, r.width - width, r.height - status_h)
        self.panel.widget.frame = gui.Rect(r.get_right() - width, r.y, width, r.height - status_h)
        self.status.widget.frame = gui.Rect(r.x + int(0.5 * em), r.get_bottom() - status_h, r.width - em, status_h)
        frame = self.viewport.widget.frame
        size = (frame.width, frame.height)
        if self.state.controller is not None and size != self._view_size:
            first = self._view_size is None
            self._view_size = size
            if first:
                self.reset_view()
            else:
                self._trace_camera()

    # -- document ----------------------------------------------------------------

    def set_document(self, document: OpenDocument) -> None:
        """Show ``document``: its mesh is uploaded once, its normals prepared for drags."""
        doc = document.doc
        view = self.viewport.view
        view.set_mesh(doc.mesh, doc.positions)
        rest_normals = view.exact_normals(doc.mesh.vertices)
        controller = Controller(doc, point_radius=0.015 * view.radius, run_job=self.jobs.run,
                                on_changes=self.apply, on_error=self.dialogs.error,
                                after_add=self._prepare_carried)
        self.state.show(document, controller)
        # Carried normals share the Document's deformer, so they are prepared
        # here on the GUI thread (the curves were just bound by doc.positions
        # above; this adds one pass per curve), never in a job racing a drag.
        carried = CarriedNormals(doc, rest_normals)
        carried.prepare()
        self.live = LiveMesh(view, doc, carried)
        if self._view_size is not None:
            self.reset_view()
        self.apply(Changes(mesh=True, curves=True, panel=True))

    def _prepare_carried(self, doc) -> None:
        """Build new curves' normal features now, off the GUI thread, not on the first drag."""
        carried = self.live.carried if self.live is not None else None
        if carried is not None and carried.doc is doc:
            carried.prepare()

    def reset_view(self) -> None:
        """Frame the whole model from its broad side."""
        ctl = self.state.controller
        self.viewport.reset_view(ctl.doc.mesh.vertices if ctl is not None else None)
        self._trace_camera()

    def _trace_camera(self) -> None:
        self.trace("camera", **self.viewport.camera().to_dict(), frame=self.viewport.frame())

    # -- events --------------------------------------------------------------------

    def _on_mouse(self, event):
        ctl = self.state.controller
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
        pointer = self.viewport.pointer(event, kind)
        if kind == "press":
            self.trace("press", x=pointer.x, y=pointer.y, mode=ctl.mode.value, camera=pointer.camera.to_dict())
        consumed, changes = ctl.pointer(pointer)
        if kind == "release" and consumed:
            self.trace("release", x=pointer.x, y=pointer.y)
        self.apply(changes)
        return gui.Widget.EventCallbackResult.CONSUMED if consumed else gui.Widget.EventCallbackResult.IGNORED

    def _on_key(self, event) -> bool:
        chord = self.keys.read(event)
        action = None if chord is None else action_for(chord)
        if action is None:
            return False
        self.perform(action)
        return True

    def _on_tick(self) -> bool:
        now = time.perf_counter()
        self.clock.tick(now)
        if self._warm_up:
            self._warm_up -= 1
            if not self._warm_up:
                self.panel.show_info("")
                self.window.set_needs_layout()
            return True
        view = self.viewport.view
        redraw = self.viewport.tick(now)
        view.tick()
        ctl = self.state.controller
        if ctl is None:
            return redraw
        if self._stroke_dirty:
            self._stroke_dirty = False
            view.set_stroke(ctl.stroke, self.viewport.camera() if ctl.stroke else None)
            redraw = True
        if ctl.dragging:
            changes = ctl.flush()
            if changes.any:
                self.apply(changes)
                redraw = True
        camera = self.viewport.camera()
        if view.set_view_direction(camera.basis[2]):
            view.set_curves(ctl.doc, ctl.selection, ctl.link_first, ctl.point_radius, camera)
            redraw = True
        if now - self._last_status > STATUS_PERIOD:
            self._last_status = now
            self.status.show(ctl.message or None)
            redraw = True
        return redraw

    def _on_close(self) -> bool:
        if self._closing or not self.state.dirty:
            return True
        self.files.ask_unsaved(self.close_now)
        return False

    # -- applying changes ------------------------------------------------------------

    def apply(self, changes: Changes | None) -> None:
        """Bring the scene, the panel and the trace up to date with what an edit changed."""
        ctl = self.state.controller
        if changes is None or ctl is None or not changes.any:
            return
        sel = ctl.selection
        view = self.viewport.view
        if changes.mesh:
            ms = self.live.refresh(changes.dragging, ctl.show_roi, sel.curve if sel else None)
            self.trace("update", ms=round(ms, 3), dragging=changes.dragging)
        if changes.curves:
            view.set_curves(ctl.doc, sel, ctl.link_first, ctl.point_radius, self.viewport.camera())
        if changes.overlay:
            self._stroke_dirty = True
            if not ctl.stroke:  # the stroke ended: drop the overlay now
                view.set_stroke([], None)
                self._stroke_dirty = False
        if changes.panel or changes.mesh:
            self.refresh()
        if self.trace.enabled and (changes.panel or changes.curves) and not changes.dragging:
            hist = ctl.doc.history
            self.trace("state", mode=ctl.mode.value, index=hist.index, n_commands=len(hist.commands),
                       undo=hist.undo_label, redo=hist.redo_label, dirty=ctl.doc.is_dirty, busy=ctl.busy,
                       selection=None if sel is None else [sel.curve, sel.point],
                       curves={cid: c.control_points for cid, c in ctl.doc.curves.items()},
                       camera=self.viewport.camera().to_dict())
        self.viewport.changed(time.perf_counter())
        self.window.post_redraw()

    def refresh(self) -> None:
        """Redraw the panel, the title, the menus and the status line from the state."""
        ctl = self.state.controller
        self.panel.refresh()
        self.window.title = self.state.title
        self.menus.update()
        self.status.show(ctl.message if ctl and ctl.message else None)
        self.window.set_needs_layout()

    # -- actions -------------------------------------------------------------------------

    def perform(self, action: str) -> None:
        """Run a named action from a key, a menu item or a panel button."""
        window_actions = {"open": self.files.open_dialog, "save": self.files.save,
                          "save_as": self.files.save_as_dialog, "export": self.files.export_dialog,
                          "quit": self.quit, "reset_view": self._reset_and_draw, "keys": self.show_keys}
        if action in window_actions:
            self.trace("action", name=action)
            window_actions[action]()
            return
        ctl = self.state.controller
        if ctl is None or (ctl.busy and action != "cancel" and not action.startswith("mode_")):
            return
        changes = ctl.perform(action)
        self.trace("action", name=action, undo=ctl.doc.history.undo_label, index=ctl.doc.history.index)
        self.apply(changes)

    def _reset_and_draw(self) -> None:
        self.reset_view()
        self.viewport.redraw()

    def quit(self) -> None:
        """Close the window and end the app (after Save / Discard if there are unsaved changes)."""
        self.files.unless_unsaved(self.close_now)

    def close_now(self) -> None:
        """Close the window and end the app without asking."""
        self._closing = True
        self.trace("quit")
        self.window.close()
        self.app.quit()

    def show_keys(self) -> None:
        rows = "\n".join(f"{str(chord):<16} {action.replace('_', ' ')}" for chord, action in KEYMAP.items())
        self.dialogs.message("Keys", rows)
