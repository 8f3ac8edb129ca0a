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
