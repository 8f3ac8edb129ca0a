"""One deformation update (a control point moves; all vertices bound to one
200-frame curve) on the Loop-subdivided armadillo, against the time numpy
takes to copy the bytes that update must read and write; and binding time."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform_test_support import axis_points


def bound_document(mesh):
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=axis_points(mesh))[0]
    doc.positions
    return doc, cid


LEVELS = [pytest.param(1, id="172966"), pytest.param(2, id="691858")]


@pytest.mark.parametrize("level", LEVELS)
def test_update(benchmark, armadillo_mesh, level):
    mesh = armadillo_mesh(level)
    doc, cid = bound_document(mesh)
    assert doc.curves[cid].roi.size == mesh.n_vertices
    base = np.array(doc.curves[cid].control_points[2])
    step = iter(range(10**9))

    def update():
        i = next(step)
        doc.move_control_points(cid, {2: base + (0.001 * (i % 50 + 1), 0.0, 0.0)}, drag="bench")  # never a no-op
        return doc.positions

    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark(update)


#: Bytes of memory traffic per vertex in one update: features read (7 f32),
#: sorted displacement written (3 f32), gather (3 f32 read + 8-byte index +
#: 3 f32 written), rest read (3 f64) + displacement read (3 f32) + positions
#: written (3 f64).
TRAFFIC_PER_VERTEX = 28 + 12 + (12 + 8 + 12) + (24 + 12 + 24)


@pytest.mark.parametrize("level", LEVELS)
def test_copy_baseline(benchmark, armadillo_mesh, level):
    """np.copyto of a buffer whose read + write traffic equals one update's."""
    n = armadillo_mesh(level).n_vertices
    src = np.ones(n * TRAFFIC_PER_VERTEX // 2, dtype=np.uint8)
    dst = np.empty_like(src)
    benchmark.extra_info["bytes_copied"] = int(src.nbytes)
    benchmark(np.copyto, dst, src)


@pytest.mark.parametrize("level", [pytest.param(1, id="172966")])
def test_binding(benchmark, armadillo_mesh, level):
    """Setup of a polyline handle over the whole mesh: segmentation + binding
    (mesh topology caches built beforehand: they are per mesh, not per handle)."""
    mesh = armadillo_mesh(level)
    mesh.vertex_adjacency, mesh.referenced, mesh.radius
    pts = axis_points(mesh)

    def setup():
        doc = sdeform.Document(mesh)
        doc.add_handle("polyline", points=pts)
        return doc

    benchmark.pedantic(setup, rounds=5, iterations=1)


@pytest.mark.parametrize("level", [pytest.param(1, id="172966")])
def test_bind_vertices_only(benchmark, armadillo_mesh, level):
    """The binding step alone (frames -> sorted features), without segmentation."""
    from sdeform.binding import bind_vertices
    from sdeform.curves import catmull_rom_tangents
    from sdeform.frames import rest_frames

    mesh = armadillo_mesh(level)
    pts = axis_points(mesh)
    frames = rest_frames(pts, catmull_rom_tangents(pts), 200)
    all_vertices = np.arange(mesh.n_vertices)
    empty = np.zeros(0, dtype=np.int64)
    benchmark(bind_vertices, mesh.vertices, frames, all_vertices, empty, empty)


@pytest.mark.parametrize("threads", [pytest.param(1, id="1thread"), pytest.param(2, id="2threads")])
@pytest.mark.parametrize("level", LEVELS + [pytest.param(3, id="2767426")])
def test_drag_beside_copy(benchmark, armadillo_mesh, level, threads):
    """Issue 17's figure: one drag event through the Document (a whole-mesh curve's control point
    moved, ``doc.positions`` read) on one thread or shared with a helper (``sdeform.threads``), each
    round also timing a numpy copy of 9 float32 a vertex; the medians and their ratio in
    ``extra_info``."""
    import time

    from sdeform import threads as work

    mesh = armadillo_mesh(level)
    doc, cid = bound_document(mesh)
    base = np.array(doc.curves[cid].control_points[2])
    src = np.ones(mesh.n_vertices * 9, dtype=np.float32)
    dst = np.empty_like(src)
    times: list[list[float]] = [[], []]
    step = iter(range(10**9))

    def event():
        i = next(step)
        t = time.perf_counter()
        doc.move_control_points(cid, {2: base + (0.001 * (i % 50 + 1), 0.0, 0.0)}, drag="bench")
        doc.positions
        t1 = time.perf_counter()
        np.copyto(dst, src)
        times[0].append(t1 - t)
        times[1].append(time.perf_counter() - t1)

    before = work.count()
    work.set_count(threads)
    try:
        warmup = 10
        benchmark.pedantic(event, rounds={1: 300, 2: 150, 3: 60}[level], warmup_rounds=warmup)
    finally:
        work.set_count(before)
    update, copy = (float(np.median(t[warmup:])) * 1e3 for t in times)
    benchmark.extra_info.update(vertices=mesh.n_vertices, threads=threads, update_ms=round(update, 3),
                                copy_ms=round(copy, 3), update_over_copy=round(update / copy, 2))
