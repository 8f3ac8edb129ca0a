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

import collections
import hashlib
import time

import numpy as np
import open3d.visualization.gui as gui

from .dialogs import Dialogs
from .files import FileActions
from .gizmo import SCALE_AXES
from .interaction import KEYMAP, Changes, Chord, Controller, action_for
from .jobs import Jobs
from .latency import FLUSH_FRAMES, MARKER_CODES, LatencyMeter, marker_code
from .menus import Menus
from .navigation import MOUSE_BINDINGS, NavigationInput, drag_navigation, up_axis_from_name
from .panel import Panel
from .pointer import PointerQuery
from .render import LiveMesh
from .shading import CarriedNormals, prepared_normals
from .state import EditorState, OpenDocument
from .status import FrameClock, StatusLine
from .trace import Trace
from .viewport import Viewport

#: Ticks during which a long hidden-in-plain-sight text is drawn at start-up (see EditorWindow).
WARM_UP_TICKS = 8
#: Seconds between status line refreshes while idle (frame and update times move).
STATUS_PERIOD = 0.5
#: A turn of Open3D's loop longer than this (seconds) is written to the trace.
SLOW_TICK = 0.15
#: Seconds between refreshes of the status line's progress text while a job runs.
PROGRESS_PERIOD = 0.2
#: A window close request this close (seconds, either side) to an Escape key press is
#: dropped: Open3D 0.20 asks to close the window on Escape, *before* the key reaches the
#: editor's key callback (measured: the close request, then the key, in one turn of the
#: loop); Escape only ever abandons a gesture.
ESCAPE_GUARD = 1.0
#: A frame asked for is asked for again when its marker is not on screen after twice the recent
#: median time from an ask to the screen, within these bounds (seconds): Filament drops frames
#: asked for while the (software) GPU is behind, and a dropped last frame would leave the
#: screen stale until the next input.
PRESENT_RETRY = 1.0
#: Seconds between the window frames that push a handed frame out to the screen.
FLUSH_GAP = 0.1
#: Asks for one frame after which the editor stops waiting for its marker (a menu or dialog over the
#: view's corner).
PRESENT_GIVE_UP = 10
#: Asks for the first frames without the marker ever seen, after which the screen is taken as
#: unreadable (another window system, a remote display) and frames are counted instead (latency.py).
PRESENT_UNREADABLE = 15
#: Open3D's wheel_dy for one step of the wheel turned forward (away from the user).
WHEEL_FORWARD_DY = 1.0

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
                 size: tuple[int, int] = (1280, 800), trace: str | None = None, up: str | None = None):
        self.app = gui.Application.instance
        self.window = self.app.create_window("sdeform editor", *size)
        self.state = EditorState(save_as)
        self.clock = FrameClock()
        self.trace = Trace(trace, self.clock.median_ms)
        self.live: LiveMesh | None = None
        self.keys = ChordReader()
        self.up_name = up
        self.nav = NavigationInput()
        self.latency = LatencyMeter()
        self._drew = False
        self._applied = False  # apply() changed the scene since the last frame was handed
        self._serial = 0  # number of the last frame handed to the renderer (its marker codes it)
        self._awaiting: float | None = None  # when that frame was asked for, while it is not yet on screen
        self._asks = 0  # times it was asked for
        self._read_back = True  # the screen can be read (False once the marker was never seen)
        self._marker_seen = False
        self._last_flush = 0.0
        self._flushes = 0  # frames drawn after the last handed one to push it out
        self._widget_frames = 0  # window frames still to draw after a key went to a widget
        self._escape_at = -1e9
        self._closing = False
        self._close_requested_at: float | None = None  # a close request waiting for the next loop step
        self._view_size = None
        self._last_status = 0.0
        self._stroke_dirty = False
        self._pointer_at: tuple[int, int] | None = None  # where the last motion event left the pointer
        self.pointer_query = PointerQuery()

        em = self.window.theme.font_size
        self.viewport = Viewport(self.window)
        self.viewport.widget.set_on_mouse(self._on_mouse)
        self.window.add_child(self.viewport.widget)
        self.panel = Panel(em, self.state, self.apply, self.perform, self.viewport.camera)
        self.window.add_child(self.panel.widget)
        self.status = StatusLine(self.state, self.viewport.view, self.clock, self.latency)
        self.window.add_child(self.status.widget)
        self.dialogs = Dialogs(self.window, self.trace)
        self._soon: collections.deque = collections.deque()
        self.jobs = Jobs(self.call_soon, self.status.show)
        self.files = FileActions(self.state, self.dialogs, self.jobs, self.trace, show_document=self.set_document,
                                 prepare=prepared_normals,
                                 refresh=self.refresh, show_status=self.status.show)
        self.menus = Menus(self.app, self.window, self.state, self.perform)

        self.window.set_on_layout(self._on_layout)
        self.window.set_on_key(self._on_key)
        self.window.set_on_close(self._on_close)

        self.menus.update(force=True)
        # Open3D's ImGui bridge reallocates its vertex buffers when the UI grows, waiting for
        # Filament to go idle; with llvmpipe that wait was seen to hang when it happened in the
        # middle of editing. Drawing a lot of text for the first few frames sizes those buffers
        # once, at start-up, while the renderer has nothing else to do.
        self._warm_up = WARM_UP_TICKS
        self.panel.show_info("\n".join(["." * 160] * 60))
        if document is not None:
            if document.source_path:  # opened from the command line: a recent file too
                self.files.recent.add(document.source_path)
            self.set_document(document)
        else:
            self.refresh()
        # The status line is a top-level widget with an ImGui buffer of its own: a line of
        # glyphs as wide as the window sizes it at start-up too. Its figure changes with every
        # picture now (the latest input-to-picture time), so a longer text than ever would
        # otherwise come early in a session (see docs/editor.md, *Known limits*: a buffer that
        # grows waits for Filament, which was seen to hang with llvmpipe).
        self.status.widget.text = "." * 300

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
                self.viewport.apply_camera()
                self._trace_camera()

    # -- document ----------------------------------------------------------------

    def set_document(self, document: OpenDocument, carried: CarriedNormals | None = None) -> None:
        """Show ``document``: its mesh is uploaded once, its normals prepared for drags.

        ``carried``: its carried normals already prepared (:func:`~.shading.prepared_normals`,
        in the job that opened it), else they are prepared here.
        """
        doc = document.doc
        view = self.viewport.view
        view.set_mesh(doc.mesh, doc.positions)
        controller = Controller(doc, point_radius=0.015 * view.radius, run_job=self.jobs.run,
                                on_changes=self.apply, on_error=self.dialogs.error,
                                after_add=self._prepare_carried)
        self.state.show(document, controller)
        # Carried normals share the Document's deformer, so they are prepared before the
        # document is shown (in the opening job, or here), never in a job racing a drag.
        if carried is None or carried.doc is not doc:
            carried = prepared_normals(doc)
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
        """Frame the whole model, upright (its up axis from ``--up`` or guessed), from its broad side."""
        ctl = self.state.controller
        if ctl is None:
            return
        vertices = ctl.doc.mesh.vertices
        self.viewport.reset_view(vertices, up_axis_from_name(self.up_name, vertices))
        self._camera_moved()

    def _camera_moved(self) -> None:
        """The camera changed: relight, redraw the overlay; the next frame step hands a frame."""
        ctl = self.state.controller
        view = self.viewport.view
        if ctl is not None:
            view.set_view_direction(self.viewport.camera().basis[2])
            self._show_curves()
        self._trace_camera()
        self._applied = True

    def _show_curves(self) -> None:
        """Redraw the x-ray overlay and the selected point's gizmos for the current camera."""
        ctl = self.state.controller
        camera = self.viewport.camera()
        gizmo = ctl.gizmo(camera)
        self.viewport.view.set_curves(ctl.doc, ctl.selection, ctl.link_first, ctl.point_radius, camera,
                                      gizmo=gizmo, active_part=ctl.active_part, contours=ctl.contours)
        if gizmo is not None and self.trace.enabled and not ctl.dragging:
            # Where the gizmo parts are on screen (view pixels): scripts and tests grab them there.
            def px(points):
                return np.round(camera.project(np.reshape(points, (-1, 3)))[0], 2).tolist()
            self.trace("gizmo", selection=[ctl.selection.curve, ctl.selection.point], center=px(gizmo.center)[0],
                       handles={part: px(gizmo.handle(part))[0] for part in SCALE_AXES},
                       twist_ring=px(gizmo.twist_ring(32)), rotate=gizmo.rotate)

    def _trace_camera(self) -> None:
        self.trace("camera", **self.viewport.camera().to_dict(), frame=self.viewport.frame())

    # -- events --------------------------------------------------------------------

    def _on_mouse(self, event):
        """Every view mouse event is consumed here: navigation is recorded, tools go to the controller.

        Nothing is deformed or drawn per event: motion is coalesced and the next
        turn of the editor's loop applies the newest state once (see ``loop_step``).
        """
        consumed = gui.Widget.EventCallbackResult.CONSUMED
        ctl = self.state.controller
        if ctl is None:
            return consumed
        t, now = event.type, time.perf_counter()
        # Open3D gives a button event the pointer's position when the event is handled
        # (GLFW asks the X server), not where the button went down: behind a busy frame that
        # was 20-50 px off. Motion events carry their own position, so a press or release is
        # placed where the last motion before it left the pointer.
        where = None
        if t in (gui.MouseEvent.Type.MOVE, gui.MouseEvent.Type.DRAG):
            self._pointer_at = (event.x, event.y)
        elif t in (gui.MouseEvent.Type.BUTTON_DOWN, gui.MouseEvent.Type.BUTTON_UP) and self._pointer_at is not None:
            where = self._pointer_at
            if where != (event.x, event.y):
                self.trace("button_position", kind=int(t == gui.MouseEvent.Type.BUTTON_DOWN),
                           reported=[event.x, event.y], used=list(where))
        if t == gui.MouseEvent.Type.WHEEL:
            self.nav.scroll(event.wheel_dy / WHEEL_FORWARD_DY, now)
            self.latency.input(now)
            return consumed
        if t == gui.MouseEvent.Type.BUTTON_DOWN and not ctl.dragging and not self.nav.held:
            button = ("middle" if event.is_button_down(gui.MouseButton.MIDDLE) else
                      "right" if event.is_button_down(gui.MouseButton.RIGHT) else
                      "left" if event.is_button_down(gui.MouseButton.LEFT) else None)
            kind = None if button is None else drag_navigation(
                button, event.is_modifier_down(gui.KeyModifier.SHIFT), event.is_modifier_down(gui.KeyModifier.CTRL),
                event.is_modifier_down(gui.KeyModifier.ALT), ctl.mode.value == "camera" or ctl.busy)
            if kind is not None:
                x, y = where or (event.x, event.y)
                self.nav.press(kind, float(x), float(y))
                self.trace("navigate", kind=kind, button=button)
                return consumed
            if button != "left":
                return consumed
        if self.nav.held:
            if t in (gui.MouseEvent.Type.DRAG, gui.MouseEvent.Type.MOVE):
                self.nav.move(float(event.x), float(event.y), now)
                self.latency.input(now)
                # Ask Open3D for a window draw as its own camera control would (a consumed
                # event asks for none): without it, queued motion was seen to wait for new input.
                self.window.post_redraw()
            elif t == gui.MouseEvent.Type.BUTTON_UP:
                x, y = where or (event.x, event.y)
                self.nav.move(float(x), float(y), now)
                self.nav.release()
                self.trace("navigate_end", kind=self.nav.kind, x=x, y=y)
            return consumed
        kind = None
        if t == gui.MouseEvent.Type.BUTTON_DOWN and event.is_button_down(gui.MouseButton.LEFT):
            kind = "press"
        elif t == gui.MouseEvent.Type.DRAG and ctl.dragging:
            kind = "move"
        elif t == gui.MouseEvent.Type.BUTTON_UP and ctl.dragging:
            kind = "release"
        if kind is None:
            return consumed
        pointer = self.viewport.pointer(event, kind, where if kind != "move" else None)
        if kind == "press":
            self.trace("press", x=pointer.x, y=pointer.y, mode=ctl.mode.value, camera=pointer.camera.to_dict())
        self.latency.input(now)
        _, changes = ctl.pointer(pointer)
        if kind == "release":
            self.trace("release", x=pointer.x, y=pointer.y)
        self.apply(changes)
        return consumed

    def _on_key(self, event) -> bool:
        chord = self.keys.read(event)
        if self.dialogs.showing is not None:
            # A dialog has the keyboard (its path field); only Escape, to close it.
            self._widget_frames = FLUSH_FRAMES  # bring the typed text to the screen
            if chord is not None and chord.key == "escape":
                self.dialogs.close()
                return True
            return False
        if chord is not None and chord.key == "escape":
            self._escape_at = time.perf_counter()
        action = None if chord is None else action_for(chord)
        if action is None:
            if chord is not None:
                self.trace("key", key=chord.key, code=int(event.key))
            return False
        self.perform(action)
        return True

    def _pointer_on_panel(self) -> bool:
        """True if the mouse pointer is over the side panel (asked of the X server; False if unknown)."""
        at = self.pointer_query.position()
        if at is None:
            return False
        origin, f = self.window.os_frame, self.panel.widget.frame
        x, y = at[0] - origin.x, at[1] - origin.y
        return f.x <= x < f.x + f.width and f.y <= y < f.y + f.height

    def call_soon(self, fn) -> None:
        """Run ``fn`` on the GUI thread at the next loop step (thread-safe; jobs report back with it)."""
        self._soon.append(fn)

    def loop_step(self, tick_seconds: float = 0.0) -> None:
        """Once per turn of the app loop (main.py drives it with ``run_one_tick``): callbacks, then a frame.

        Open3D 0.20's own tick callback and ``post_to_main_thread`` were seen to stop
        for seconds under Xvfb after a burst of mouse events (the run loop kept
        turning, but neither ran until the next input), so the editor runs job
        results, its coalesced input and its redraw schedule from its own loop. A
        redraw it wants is asked for with ``post_redraw`` (which wakes Open3D's loop):
        relying on the tick callback for the spaced redraws left the last pictures of
        an edit (a new curve, a selection) undrawn until the next input, seconds later.
        """
        if tick_seconds > SLOW_TICK:
            # Open3D's turn (events, layout, drawing) took long: the trace says so.
            self.trace("slow_tick", ms=round(tick_seconds * 1e3, 1))
        while self._soon:
            self._soon.popleft()()
        if self._close_requested_at is not None:
            self._settle_close_request()
        if self._tick(time.perf_counter()) or self._widget_frames > 0:
            # A widget that took a key redraws itself once; Filament presents that frame
            # only after later ones, so a few more are asked for (FLUSH_FRAMES).
            self._widget_frames = max(self._widget_frames - 1, 0)
            self.window.post_redraw()
        ctl = self.state.controller
        if ctl is not None and (self.nav.held or ctl.dragging):
            # Open3D hands mouse motion to the app around a window draw: while a drag
            # is held, ask for (cheap, scene-cached) window draws so its motion and
            # release arrive now rather than with the next input.
            self.window.post_redraw()

    def _tick(self, now: float) -> bool:
        """The editor's per-turn work: warm-up, the redraw schedule, the frame step, the status line."""
        self.clock.tick(now)
        if self._warm_up:
            self._warm_up -= 1
            if not self._warm_up:
                self.panel.show_info("")
                ctl = self.state.controller
                self.status.show(ctl.message or None if ctl is not None else None)
                self.window.set_needs_layout()
            return True
        redraw = self.viewport.tick(now)
        self.viewport.view.tick()
        ctl = self.state.controller
        if ctl is None:
            return redraw
        redraw = self._frame_step() or redraw
        if self.jobs.active and now - self._last_status > PROGRESS_PERIOD:
            self._last_status = now
            redraw = self.status.show(self.jobs.progress_text(now)) or redraw
        elif not self.jobs.active and now - self._last_status > STATUS_PERIOD:
            self._last_status = now
            redraw = self.status.show(ctl.message or None) or redraw
        return redraw

    def _frame_step(self) -> bool:
        """Apply the newest input once and hand one frame to the renderer; True if a frame was asked for.

        Runs once per turn of the app loop. However many events came in since the
        last step, the camera turns once and a drag is deformed once (coalescing).
        A new frame is handed only when the screen shows the last one (its marker,
        :mod:`~.latency`): input arriving meanwhile waits, summed, for the next frame,
        so frames never queue up behind the software renderer and the picture is at
        most one frame behind the input.
        """
        now = time.perf_counter()
        ctl = self.state.controller
        if ctl is None or self._warm_up:
            return False
        if self._drew:  # the frame asked for in the last step has been drawn since
            self._drew = False
            if not self._read_back:
                for ms in self.latency.drawn(now):
                    self.trace("latency", ms=round(ms, 1), backlog=self.latency.backlog, seen=False)
        self._in_flight(now)
        view = self.viewport.view
        handed, self._applied = self._applied, False  # edits applied by event handlers or job results
        navigated = False
        if self.nav.pending and self.viewport.orbit is not None:
            events, first = self.nav.apply(self.viewport.orbit, self.viewport.frame()[3])
            self.viewport.apply_camera()
            self.trace("camera_step", events=events, wait_ms=round((now - first) * 1e3, 1) if first else None,
                       camera=self.viewport.camera().to_dict())
            self._trace_camera()
            handed = navigated = True
        if self._stroke_dirty:
            self._stroke_dirty = False
            view.set_stroke(ctl.stroke, self.viewport.camera() if ctl.stroke else None)
            handed = True
        if ctl.dragging:
            changes = ctl.flush()
            if changes.any:
                self.apply(changes)
                self._applied = False
                handed = True
        camera = self.viewport.camera()
        # The overlay is slid towards the eye along its rays (x-ray), so it is redrawn whenever the
        # camera moved, not only when the view turned: a zoom or a pan left it where the old eye
        # saw it (zoomed in, behind the new eye: every curve and point vanished).
        if view.set_view_direction(camera.basis[2]) or navigated:
            self._show_curves()
            handed = True
        if handed:
            self._hand_frame(now)
            return True
        if not (self.latency.flushing or ctl.dragging or ctl.busy or self.nav.held):
            self.latency.discard()  # input that changed nothing has no picture to wait for
        if not self._read_back and self.latency.flushing:
            # Without the marker: Filament presents a frame only after later ones are
            # drawn, so a few more frames after a change bring it to the screen.
            self._draw()
            return True
        return False

    def _hand_frame(self, now: float) -> None:
        """Hand the renderer a frame with the newest state, numbered by its marker."""
        self._serial += 1
        self.viewport.mark(self._serial)
        self.latency.handed(self._serial)
        self.trace("frame", serial=self._serial)
        if self._read_back:
            self._awaiting, self._asks, self._flushes = now, 1, 0
        # The spaced redraws too: with the marker they were seen to be needed still (a frame
        # left one behind on the screen while the asks for it were dropped).
        self.viewport.changed(now)
        self._draw()

    def _draw(self) -> None:
        self.viewport.redraw()
        self.window.post_redraw()
        self._drew = True

    def _in_flight(self, now: float) -> bool:
        """True while the last handed frame is not yet on screen (its marker read back from the X server)."""
        if self._awaiting is None:
            return False
        pixels = [self.pointer_query.pixel(*at) for at in self.viewport.marker_pixels(self.window)]
        rgb = None if None in pixels else [list(p) for p in pixels]  # as the trace shows them
        if marker_code(pixels) == self._serial % MARKER_CODES:
            self._marker_seen = True
            self.trace("presented", serial=self._serial, asks=self._asks)
            for ms in self.latency.presented(self._serial, now):
                self.trace("latency", ms=round(ms, 1), backlog=self.latency.backlog, seen=True,
                           asks=self._asks)
            # Filament has read every upload handed before this frame: their memory may go.
            self.viewport.view.uploads_done(self._serial)
            self._awaiting = None
            return False
        if self._flushes < FLUSH_FRAMES and now - self._last_flush >= FLUSH_GAP:
            # The X server shows the image Filament drew a few frames ago (the swapchain's
            # images in flight), and Filament drops frames asked for while the renderer is
            # behind: a few more frames bring the newest one out. Not more: frames drawn back
            # to back under load were seen to stall the renderer for 10-16 s.
            self._last_flush, self._flushes = now, self._flushes + 1
            self._draw()
        if now - self._awaiting < PRESENT_RETRY:
            return True
        if self._asks >= (PRESENT_GIVE_UP if self._marker_seen else PRESENT_UNREADABLE):
            # Covered (a menu, a dialog) or never readable: stop waiting for this frame.
            self.trace("present_unconfirmed", serial=self._serial, rgb=rgb, ever_seen=self._marker_seen)
            self._awaiting = None
            if not self._marker_seen:
                self._read_back = False
            return False
        self._awaiting, self._asks = now, self._asks + 1
        self.trace("present_retry", serial=self._serial, rgb=rgb)
        self._draw()
        return True

    def _on_close(self) -> bool:
        """The window's close button (or Open3D's Escape): decided at the next loop step.

        The Escape key event that made Open3D ask comes after this call, in the same
        turn of the loop, so the request is only noted here (see ESCAPE_GUARD).
        """
        if self._closing:
            return True
        self._close_requested_at = time.perf_counter()
        return False

    def _settle_close_request(self) -> None:
        """A close request from the last turn of the loop: dropped if an Escape made it, else Quit."""
        at, self._close_requested_at = self._close_requested_at, None
        if abs(at - self._escape_at) < ESCAPE_GUARD:
            self.trace("close_refused", reason="escape")
            return
        self.quit()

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
            self._show_curves()
        if changes.overlay:
            self._stroke_dirty = True
            if not ctl.stroke:  # the stroke ended: drop the overlay now
                view.set_stroke([], None)
                self._stroke_dirty = False
        if changes.panel or changes.mesh:
            t0 = time.perf_counter()
            self.refresh()
            self.trace("refresh", ms=round((time.perf_counter() - t0) * 1e3, 2))
        if self.trace.enabled and (changes.panel or changes.curves) and not changes.dragging:
            hist = ctl.doc.history
            self.trace("state", mode=ctl.mode.value, index=hist.index, n_commands=len(hist.commands),
                       undo=hist.undo_label, redo=hist.redo_label, dirty=ctl.doc.is_dirty, busy=ctl.busy,
                       selection=None if sel is None else [sel.curve, sel.point],
                       curves={cid: c.control_points for cid, c in ctl.doc.curves.items()},
                       posed={cid: ctl.doc.posed_control_points(cid) for cid in ctl.doc.curves},
                       positions=hashlib.sha1(np.ascontiguousarray(ctl.doc.positions).tobytes()).hexdigest(),
                       camera=self.viewport.camera().to_dict())
        self._applied = True  # the next frame step hands a frame (when the last one is on screen)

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
                          "quit": self.quit, "reset_view": self._reset_and_draw, "keys": self.show_keys,
                          "frame_selected": self.frame_selected, "frame_all": self.frame_all,
                          "toggle_ortho": self.toggle_ortho,
                          **{f"view_{name}": (lambda n=name: self.set_view(n))
                             for name in ("front", "back", "right", "left", "top", "bottom")}}
        if action in window_actions:
            self.trace("action", name=action)
            window_actions[action]()
            return
        ctl = self.state.controller
        if action == "cancel":
            self.nav.cancel()
        if ctl is None or (ctl.busy and action != "cancel" and not action.startswith("mode_")):
            return
        # input like a mouse event: the status line's "input to picture" is then the undo's, the
        # redo's or the Escape's, not the last drag's (an action that changes nothing is discarded)
        self.latency.input(time.perf_counter())
        changes = ctl.perform(action)
        self.trace("action", name=action, undo=ctl.doc.history.undo_label, index=ctl.doc.history.index)
        self.apply(changes)

    def _reset_and_draw(self) -> None:
        self.reset_view()

    def _navigate(self, change) -> None:
        orbit = self.viewport.orbit
        if orbit is None:
            return
        change(orbit)
        self.viewport.apply_camera()
        self.latency.input(time.perf_counter())
        self._camera_moved()

    def set_view(self, name: str) -> None:
        """Numpad views: front (1), right (3), top (7); Ctrl for the opposite side."""
        self._navigate(lambda orbit: orbit.view(name))

    def toggle_ortho(self) -> None:
        """Numpad 5: orthographic on or off, the size at the target kept."""
        def flip(orbit):
            orbit.ortho = not orbit.ortho
        self._navigate(flip)

    def frame_selected(self) -> None:
        """Numpad . or F: centre the selected control point (or curve; the whole model if none)."""
        ctl = self.state.controller
        if ctl is None:
            return
        sel = ctl.selection
        if sel is None:
            self.frame_all()
            return
        points = ctl.doc.posed_control_points(sel.curve)
        radius = self.viewport.view.radius
        if sel.point is not None:
            center, reach = points[sel.point], 0.15 * radius
        else:
            center = 0.5 * (points.min(axis=0) + points.max(axis=0))
            reach = max(float(np.linalg.norm(points - center, axis=1).max()), 0.05 * radius)
        self._navigate(lambda orbit: orbit.frame(center, reach))

    def frame_all(self) -> None:
        """Home: the whole model in view, the direction kept."""
        view = self.viewport.view
        positions = view.positions
        center = 0.5 * (positions.min(axis=0) + positions.max(axis=0)) if positions is not None else view.center
        self._navigate(lambda orbit: orbit.frame(center, view.radius))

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
        """Help > Keys and mouse: the mouse bindings, then every key."""
        mouse = "\n".join(f"{gesture:<26} {what}" for gesture, what, _ in MOUSE_BINDINGS)
        keys = "\n".join(f"{str(chord):<16} {action.replace('_', ' ')}" for chord, action in KEYMAP.items())
        self.dialogs.message("Mouse and keys", f"Mouse\n{mouse}\n\nKeys\n{keys}")
