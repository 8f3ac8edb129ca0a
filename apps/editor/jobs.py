"""Slow work off the GUI thread: a worker thread per job, the result posted back to the GUI thread."""

from __future__ import annotations

import threading
from typing import Callable


class Jobs:
    """Runs jobs on worker threads and their ``done`` callbacks on the GUI thread.

    Open3D widgets and the scene may only be touched on the GUI thread, so a
    job's result comes back through ``call_soon``, which the window's own loop
    step drains (``post_to_main_thread`` was seen to hold results for seconds,
    see ``EditorWindow.loop_step``).

    Parameters
    ----------
    call_soon : ``call_soon(fn)`` runs ``fn`` on the GUI thread soon; callable from any thread.
    on_busy : called with a message when a job that makes the user wait starts.
    """

    def __init__(self, call_soon: Callable[[Callable[[], None]], None], on_busy: Callable[[str], None]):
        self.call_soon = call_soon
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
            self.call_soon(lambda: done(result, error))

        threading.Thread(target=work, daemon=True).start()
