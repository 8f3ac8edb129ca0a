"""The status line under the view (mesh size, update and frame times, the mode's hint) and the frame clock."""

from __future__ import annotations

import os

import numpy as np
import open3d.visualization.gui as gui

from .latency import LatencyMeter
from .render import SceneView
from .state import EditorState


class FrameClock:
    """Intervals between GUI ticks, the last 60 kept (the status line and the trace show their median)."""

    def __init__(self):
        self._times: list[float] = []
        self._last: float | None = None

    def tick(self, now: float) -> None:
        """Record a tick at ``now`` (seconds, ``time.perf_counter``)."""
        if self._last is not None:
            self._times.append((now - self._last) * 1e3)
            del self._times[:-60]
        self._last = now

    def median_ms(self) -> float | None:
        """Median tick interval in ms (None before the second tick)."""
        return float(np.median(self._times)) if self._times else None


class StatusLine:
    """One line of text: what is open and how fast it updates, then a message or the mode's hint.

    Parameters
    ----------
    state : the editor state (document and controller).
    view : the scene view (time of the last mesh update).
    clock : the GUI's frame clock.
    """

    def __init__(self, state: EditorState, view: SceneView, clock: FrameClock, latency: LatencyMeter | None = None):
        self.state = state
        self.latency = latency
        self.view = view
        self.clock = clock
        self.widget = gui.Label("")

    def show(self, message: str | None = None) -> bool:
        """Show ``message`` after the mesh and timings (None: the current mode's hint); True if the text changed.

        The window draws a frame only for a changed text: with software rendering under
        load a frame costs 0.1-0.9 s of the GUI thread, so an unchanged status line
        redrawn twice a second kept the editor busy and input waiting.
        """
        text = self.text(message)
        if text == self.widget.text:
            return False
        self.widget.text = text
        return True

    def text(self, message: str | None = None) -> str:
        """The status line for ``message`` (None: the current mode's hint)."""
        ctl = self.state.controller
        if ctl is None:
            return message or "Open a mesh or a session (Ctrl+O)"
        mesh = ctl.doc.mesh
        # The latest picture's figure, not a median: a median of the last 60 moved so little that
        # the line kept showing "81 ms" while pictures took a second (issue 15).
        shown = self.latency.latest_ms() if self.latency is not None else None
        # "picture" once the frame marker was read back from the screen (latency.py): the time
        # to what the user sees; else the time to the frames that should bring it out.
        what = "input to picture" if self.latency is not None and self.latency.measured else "input to frame"
        frame = f"{what} {shown:.0f} ms" if shown is not None else f"{what} -"
        return (f"{os.path.basename(mesh.name)}: {mesh.n_vertices:,} vertices, {mesh.n_faces:,} faces  |  "
                f"update {self.view.last_update_ms:.1f} ms  |  {frame}  |  {message or ctl.hint()}")
