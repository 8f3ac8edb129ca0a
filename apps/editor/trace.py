"""``--trace PATH``: JSON lines of cameras, edits and timings, appended as the editor runs.

The end-to-end test reads them to know where the view and the control points
are; docs/editor.md lists the events.
"""

from __future__ import annotations

import json
import time
from typing import Callable

import numpy as np


class Trace:
    """Appends one JSON object per event to ``path`` (does nothing when ``path`` is None).

    Parameters
    ----------
    path : the file to append to, or None.
    frame_ms : returns the current median frame interval (added to "update" events).
    """

    def __init__(self, path: str | None, frame_ms: Callable[[], float | None] = lambda: None):
        self.path = path
        self.frame_ms = frame_ms

    @property
    def enabled(self) -> bool:
        """True if events are written (callers skip building costly ones otherwise)."""
        return bool(self.path)

    def __call__(self, event: str, **data) -> None:
        """Append ``{"event": event, "t": <unix time>, **data}``."""
        if not self.path:
            return
        data = {"event": event, "t": time.time(), **data}
        if event == "update":
            frame = self.frame_ms()
            data["frame_ms"] = None if frame is None else round(frame, 2)
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(data, default=_jsonable) + "\n")


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)
