"""Input-to-picture latency: from the oldest input a picture shows to that picture on the screen.

The window hands the renderer numbered frames. Each frame carries a *frame
marker*: two small squares in the top-left corner of the 3D view whose colours
code the frame's number (:func:`marker_colours`). The window reads their centre pixels
back from the X server (:class:`~.pointer.PointerQuery`) and decodes them
(:func:`marker_code`): once the screen shows the code of the newest frame,
that frame is what the user sees, and its latency is the time from the oldest
input it shows (when Open3D handed the event to the editor) to that moment.
Nothing here guesses when Filament presents.

Where the screen cannot be read (no X server, the corner covered), the meter
falls back to counting frames: a picture counts as shown once
``FLUSH_FRAMES`` more frames were drawn after it, and the status line says
"input to frame" instead of "input to picture".

Pure Python (no Open3D).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Frames drawn after a change before its picture counts as shown, without the marker.
FLUSH_FRAMES = 3

#: The marker's colours, one per frame number modulo their count: each channel fully on
#: or off, so the code survives any transfer curve between the colour and the screen.
MARKER_COLOURS = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 1, 1], [1, 0, 1]], dtype=np.float32)


#: Squares in the marker, each one digit of the frame number in base ``len(MARKER_COLOURS)``: 36
#: codes. With one square (6 codes) a picture six frames old, which the software renderer is often
#: that far behind during a drag, read as the newest: the latency shown was too low (a drag's
#: "presented" came 1 ms after its frame was handed while the screen changed for another second),
#: and the uploads of the frames between were let go while they could still be read.
MARKER_SQUARES = 2
MARKER_CODES = len(MARKER_COLOURS) ** MARKER_SQUARES


def marker_colours(serial: int) -> np.ndarray:
    """(MARKER_SQUARES, 3) float32 colours of the marker of frame ``serial``, its first square first."""
    digits = [(serial // len(MARKER_COLOURS) ** i) % len(MARKER_COLOURS) for i in range(MARKER_SQUARES)]
    return MARKER_COLOURS[digits]


def marker_code(pixels) -> int | None:
    """The frame number modulo ``MARKER_CODES`` the squares' screen pixels (0-255 RGB each, first
    square first) show, or None if one of them shows no code (or was not read)."""
    code = 0
    for i, rgb in enumerate(pixels):
        digit = None if rgb is None else _digit(rgb)
        if digit is None:
            return None
        code += digit * len(MARKER_COLOURS) ** i
    return code


def _digit(rgb) -> int | None:
    """The colour index one square's screen pixel shows, or None."""
    on = tuple(int(c) > 127 for c in np.asarray(rgb).reshape(-1)[:3])
    off = all(int(c) < 64 or int(c) > 127 for c in np.asarray(rgb).reshape(-1)[:3])
    for code, colour in enumerate(MARKER_COLOURS):
        if off and on == tuple(bool(c) for c in colour):
            return code
    return None


@dataclass
class LatencyMeter:
    """Latencies of the last 60 shown pictures, and the frames handed but not yet shown."""

    flush_frames: int = FLUSH_FRAMES
    _waiting: float | None = None   # oldest input not yet handed to the renderer
    _shown: list = field(default_factory=list)  # [input time, frames still to draw, frame number]
    _latencies: list = field(default_factory=list)
    measured: bool = False  # True once a picture was confirmed on screen by its marker
    _latest: float | None = None  # the latest picture's latency, from the oldest input it shows

    def input(self, now: float) -> None:
        """Input arrived at ``now`` (only the oldest since the last frame counts)."""
        if self._waiting is None:
            self._waiting = now

    def handed(self, serial: int | None = None, input_time: float | None = None) -> None:
        """Frame ``serial`` with the newest state was handed to the renderer (``input_time``: its oldest input)."""
        t = self._waiting if input_time is None else min(input_time, self._waiting or input_time)
        self._waiting = None
        if t is not None:
            self._shown.append([t, self.flush_frames, serial])

    def discard(self) -> None:
        """Forget input waiting for a picture: it changed nothing (a click on empty space, a hover)."""
        self._waiting = None

    def presented(self, serial: int, now: float) -> list[float]:
        """The screen shows frame ``serial`` at ``now``: the latencies (ms) of the inputs it (and older frames) showed."""
        self.measured = True
        done = [(now - e[0]) * 1e3 for e in self._shown if e[2] is not None and e[2] <= serial]
        self._shown = [e for e in self._shown if e[2] is None or e[2] > serial]
        return self._record(done)

    def drawn(self, now: float) -> list[float]:
        """A frame was drawn at ``now`` (no marker read back): the latencies (ms) of inputs now counted as shown."""
        done = []
        for entry in self._shown:
            entry[1] -= 1
            if entry[1] <= 0:
                done.append((now - entry[0]) * 1e3)
        self._shown = [e for e in self._shown if e[1] > 0]
        return self._record(done)

    def _record(self, done: list[float]) -> list[float]:
        if done:
            self._latest = max(done)
        self._latencies.extend(done)
        del self._latencies[:-60]
        return done

    @property
    def flushing(self) -> bool:
        """True while a handed frame is not yet shown."""
        return bool(self._shown)

    @property
    def backlog(self) -> int:
        """Frames handed to the renderer whose picture is not yet on screen."""
        return len(self._shown)

    def latest_ms(self) -> float | None:
        """The latest picture's latency (ms): from the oldest input it shows to it on screen (None before the first)."""
        return self._latest

    def median_ms(self) -> float | None:
        """Median latency of the recent pictures (None before the first)."""
        return float(np.median(self._latencies)) if self._latencies else None
