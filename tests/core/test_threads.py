"""Pieces of a pass shared out between threads: every piece run once, results in order, errors
handed back, and the same bits whatever the thread count."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from sdeform import threads


@pytest.fixture
def two_threads():
    before = threads.count()
    threads.set_count(2)
    yield
    threads.set_count(before)


def test_bounds_cover_the_rows_once():
    before = threads.count()
    try:
        for n_threads in (1, 2, 3):
            threads.set_count(n_threads)
            for size in (0, 1, threads.MIN_PIECE - 1, 5 * threads.MIN_PIECE + 7, 10**6):
                cuts = threads.bounds(size)
                assert cuts[0][0] == 0 and cuts[-1][1] == size
                assert all(a[1] == b[0] for a, b in zip(cuts[:-1], cuts[1:]))
                assert len(cuts) <= max(1, 2 * n_threads)
                if n_threads == 1 or size < 2 * threads.MIN_PIECE:
                    assert len(cuts) == 1
    finally:
        threads.set_count(before)


def test_every_piece_runs_once_and_results_keep_their_order(two_threads):
    seen, lock = [], threading.Lock()

    def kernel(i, out):
        with lock:
            seen.append((i, threading.get_ident()))
        out[i] = i * i
        return i + 100

    for _ in range(50):
        seen.clear()
        out = np.zeros(7, dtype=np.int64)
        results = threads.run_pieces(kernel, [(i, out) for i in range(7)])
        assert results == [i + 100 for i in range(7)]
        assert sorted(i for i, _ in seen) == list(range(7))
        assert out.tolist() == [i * i for i in range(7)]


def test_a_pieces_error_reaches_the_caller(two_threads):
    def kernel(i):
        if i == 3:
            raise ValueError("piece three")
        return i

    for _ in range(20):
        with pytest.raises(ValueError, match="piece three"):
            threads.run_pieces(kernel, [(i,) for i in range(6)])


def test_the_count_is_checked():
    with pytest.raises(ValueError, match="at least 1"):
        threads.set_count(0)


def test_a_pass_does_not_wait_for_a_helper_that_cannot_start(two_threads):
    """With the helper held by another pass's long piece, a pass runs every piece on its own thread
    and returns, the held piece still running."""
    release = threading.Event()
    other = threading.Thread(target=threads.run_pieces, args=(lambda: release.wait(10), [(), ()]))
    other.start()  # its two pieces block: one on its own thread, one in the helper if it took it
    done = []
    mine = threading.Thread(target=lambda: done.append(threads.run_pieces(lambda i: 2 * i, [(i,) for i in range(4)])))
    mine.start()
    mine.join(5)
    finished = not mine.is_alive()
    release.set()
    other.join(10)
    assert finished and done == [[0, 2, 4, 6]]
