"""Slow work off the GUI thread: a worker thread per job, the result posted back to the GUI thread."""

from __future__ import annotations

import threading
from typing import Callable

import open3d.visualization.gui as gui


class Jobs:
    """Runs jobs on worker threads and their ``done`` callbacks on the GUI thread.

    Open3D widgets and the scene may only be touched on the GUI thread, so a
    job's result comes back with ``post_to_main_thread`` (the Open3D examples'
    pattern).

    Parameters
    ----------
    app : the Open3D application.
    window : the window whose GUI thread runs ``done``.
    on_busy : called with a message when a job that makes the user wait starts.
    """

    def __init__(self, app: gui.Application, window: gui.Window, on_busy: Callable[[str], None]):
        self.app = app
        self.window = window
        self.on_busy = on_busy

    def run(self, job: Callable[[], object], done: Callable[[object, BaseException | None], None],
            busy: bool = True) -> None:
        """Run ``job`` on a worker thread, then ``done(result, error)`` on the GUI thread."""
        if busy:
            self.on_busy("Working...")

        def work():
            try:
                result, error = job(), None
            except BaseException as exc:  # reported in the GUI thread
                result, error = None, exc
            self.app.post_to_main_thread(self.window, lambda: done(result, error))

        threading.Thread(target=work, daemon=True).start()
