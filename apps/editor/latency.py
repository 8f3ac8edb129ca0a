"""Input-to-frame latency: from the oldest input a frame shows to the frames that flush it drawn.

This is what the editor can measure from inside, not the whole way to the eye:
it starts when Open3D hands the event to the editor (a late X event delivery
before that is not seen) and ends when the editor's third frame after the change
was drawn (when Filament actually presents the image is not reported). The status
line calls it "input to frame"; docs/editor.md has the screenshot measurements of
the rest.

Pure Python (no Open3D). The window tells the meter when input arrives, when a
frame with the newest state was handed to the renderer, and when each frame
was drawn; a picture counts as seen once ``FLUSH_FRAMES`` more frames were drawn
after it, because Filament keeps that many images in flight (the swapchain
holds four) and only presents one when later ones are rendered.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Frames drawn after a change before its picture is on screen (see the module docstring).
FLUSH_FRAMES = 3


@dataclass
class LatencyMeter:
    """Latencies of the last 60 shown frames, and whether input is waiting behind a frame."""

    flush_frames: int = FLUSH_FRAMES
    _waiting: float | None = None   # oldest input not yet handed to the renderer
    _shown: list = field(default_factory=list)  # [input time, frames still to draw]
    _latencies: list = field(default_factory=list)

    def input(self, now: float) -> None:
        """Input arrived at ``now`` (only the oldest since the last frame counts)."""
        if self._waiting is None:
            self._waiting = now

    def handed(self, input_time: float | None = None) -> None:
        """A frame with the newest state was handed to the renderer (``input_time``: its oldest input)."""
        t = self._waiting if input_time is None else min(input_time, self._waiting or input_time)
        self._waiting = None
        if t is not None:
            self._shown.append([t, self.flush_frames])

    def discard(self) -> None:
        """Forget input waiting for a picture: it changed nothing (a click on empty space, a hover)."""
        self._waiting = None

    def drawn(self, now: float) -> list[float]:
        """A frame was drawn at ``now``; return the latencies (ms) of inputs whose picture is now on screen."""
        done = []
        for entry in self._shown:
            entry[1] -= 1
            if entry[1] <= 0:
                done.append((now - entry[0]) * 1e3)
        self._shown = [e for e in self._shown if e[1] > 0]
        self._latencies.extend(done)
        del self._latencies[:-60]
        return done

    @property
    def flushing(self) -> bool:
        """True while a handed frame still needs frames drawn after it to reach the screen."""
        return bool(self._shown)

    @property
    def backlog(self) -> int:
        """Frames handed to the renderer whose picture is not yet on screen."""
        return len(self._shown)

    def median_ms(self) -> float | None:
        """Median input-to-frame latency of the recent frames (None before the first)."""
        return float(np.median(self._latencies)) if self._latencies else None
