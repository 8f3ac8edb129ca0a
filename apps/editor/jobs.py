"""Slow work off the GUI thread: a worker thread per job, the result posted back to the GUI thread."""

from __future__ import annotations

import itertools
import threading
import time
from typing import Callable

#: The spinner the status line shows while a job runs (one step per status refresh).
SPINNER = "|/-\\"


class Jobs:
    """Runs jobs on worker threads and their ``done`` callbacks on the GUI thread.

    Open3D widgets and the scene may only be touched on the GUI thread, so a
    job's result comes back through ``call_soon``, which the window's own loop
    step drains (``post_to_main_thread`` was seen to hold results for seconds,
    see ``EditorWindow.loop_step``). While jobs run, :meth:`progress_text` says
    what is being done and for how long (the status line shows it, refreshed by
    the editor's loop, so the window never sits frozen without feedback).

    Parameters
    ----------
    call_soon : ``call_soon(fn)`` runs ``fn`` on the GUI thread soon; callable from any thread.
    on_busy : called with a message when a job that makes the user wait starts.
    clock : the time source (seconds), for tests.
    """

    def __init__(self, call_soon: Callable[[Callable[[], None]], None], on_busy: Callable[[str], None],
                 clock: Callable[[], float] = time.perf_counter):
        self.call_soon = call_soon
        self.on_busy = on_busy
        self.clock = clock
        self.running: dict[int, tuple[str, float]] = {}  # job number -> (what, started)
        self._numbers = itertools.count(1)
        self._spin = itertools.cycle(SPINNER)

    def run(self, job: Callable[[], object], done: Callable[[object, BaseException | None], None],
            busy: bool = True, what: str = "Working") -> None:
        """Run ``job`` on a worker thread, then ``done(result, error)`` on the GUI thread.

        ``what`` names the work in the status line while it runs ("Opening horse.ply").
        """
        number = next(self._numbers)
        if busy:
            self.running[number] = (what, self.clock())
            self.on_busy(self.progress_text())

        def finish(result, error):
            self.running.pop(number, None)
            done(result, error)

        def work():
            try:
                result, error = job(), None
            except BaseException as exc:  # reported in the GUI thread
                result, error = None, exc
            self.call_soon(lambda: finish(result, error))

        threading.Thread(target=work, daemon=True).start()

    @property
    def active(self) -> bool:
        """True while a job that makes the user wait is running."""
        return bool(self.running)

    def progress_text(self, now: float | None = None) -> str | None:
        """"| Opening horse.ply... 1.4 s" for the oldest running job (None if none)."""
        if not self.running:
            return None
        now = self.clock() if now is None else now
        what, started = min(self.running.values(), key=lambda item: item[1])
        more = f" (+{len(self.running) - 1} more)" if len(self.running) > 1 else ""
        return f"{next(self._spin)} {what}... {now - started:.1f} s{more}"
