"""Work shared out between this thread and helper threads, never slower than doing it here.

A per-frame pass over the mesh (:mod:`sdeform.posesum`) is cut into *pieces*, independent calls of
one compiled kernel that releases the GIL (each writes its own rows). :func:`run_pieces` runs them
on the calling thread and on up to ``count() - 1`` helper threads, each thread claiming the next
piece when it is free. A helper only takes a piece it starts before the calling thread has claimed
them all, so where no core is free (a renderer drawing, other processes) the calling thread runs
every piece itself, one after another, as serial code would, and waits only for pieces a helper
has started. numba's own ``parallel=True`` waits for every thread of its team at the end of each
pass: measured on this 2-core machine with one other busy process, a pass that took 0.3 ms serial
took 8 ms a call there.

Pieces write disjoint rows and each computes what it would alone, so the thread count changes no
result (tests/core/test_threads.py). The count is the CPUs this process may run on, or
``SDEFORM_THREADS`` when set; :func:`set_count` changes it.
"""

from __future__ import annotations

import os
import queue
import threading

#: A pass over fewer rows than this is not cut: handing a piece to a helper costs tens of microseconds.
MIN_PIECE = 32_768

_count: list[int] = []
_helpers: list[threading.Thread] = []
_inbox: queue.SimpleQueue = queue.SimpleQueue()


def count() -> int:
    """The threads a pass may run on (this one included)."""
    if not _count:
        env = os.environ.get("SDEFORM_THREADS")
        if env is not None and env.strip():
            n = int(env)
        elif hasattr(os, "sched_getaffinity"):
            n = len(os.sched_getaffinity(0))
        else:
            n = os.cpu_count() or 1
        _count.append(max(1, n))
    return _count[0]


def set_count(n: int) -> None:
    """Run passes on ``n`` threads (1: all on the calling thread)."""
    if int(n) < 1:
        raise ValueError(f"the thread count must be at least 1, not {n}")
    _count[:] = [int(n)]


def bounds(size: int) -> list[tuple[int, int]]:
    """[start, stop) ranges cutting ``size`` rows into pieces: one when the pass runs on one thread or
    is small, else up to two a thread (a late helper leaves the calling thread less to do alone)."""
    threads = count()
    pieces = 1 if threads < 2 else max(1, min(2 * threads, size // MIN_PIECE))
    cuts = [size * i // pieces for i in range(pieces + 1)]
    return [(cuts[i], cuts[i + 1]) for i in range(pieces)]


class _Batch:
    """One pass: its pieces, the next unclaimed one, the results, and how many are being run."""

    __slots__ = ("kernel", "pieces", "results", "next", "running", "error", "done")

    def __init__(self, kernel, pieces: list[tuple]):
        self.kernel, self.pieces = kernel, pieces
        self.results: list = [None] * len(pieces)
        self.next = 0
        self.running = 0
        self.error: BaseException | None = None
        self.done = threading.Condition(threading.Lock())

    def work(self) -> None:
        """Claim and run pieces until none is left."""
        while True:
            with self.done:
                i = self.next
                if i >= len(self.pieces) or self.error is not None:
                    return
                self.next = i + 1
                self.running += 1
            try:
                result = self.kernel(*self.pieces[i])
            except BaseException as exc:  # noqa: BLE001 - handed to the calling thread
                with self.done:
                    self.error = exc
                    self.running -= 1
                    self.done.notify_all()
                return
            with self.done:
                self.results[i] = result
                self.running -= 1
                if self.running == 0:
                    self.done.notify_all()

    def wait(self) -> None:
        """Until no piece is being run (every one claimed: the calling thread's loop has ended)."""
        with self.done:
            while self.running:
                self.done.wait()
        if self.error is not None:
            raise self.error


def _helper_loop() -> None:
    while True:
        _inbox.get().work()


def run_pieces(kernel, pieces: list[tuple]) -> list:
    """``[kernel(*args) for args in pieces]``, the pieces shared with helper threads (``kernel`` must
    release the GIL for that to gain anything: numba's ``nogil=True``)."""
    if len(pieces) < 2 or count() < 2:
        return [kernel(*args) for args in pieces]
    while len(_helpers) < count() - 1:
        helper = threading.Thread(target=_helper_loop, name=f"sdeform-pieces-{len(_helpers) + 1}", daemon=True)
        helper.start()
        _helpers.append(helper)
    batch = _Batch(kernel, pieces)
    for _ in range(min(len(pieces), count()) - 1):
        _inbox.put(batch)
    batch.work()
    batch.wait()
    return batch.results
