"""Thesis Table 7.1 on the shared models: set-up time and deformation rate of one curve binding
every vertex (docs/thesis-results.md, Table 7.1).

The thesis' table lists horse (19,851 vertices), dino, bunny (76,000), armadillo (172,974), dragon
(437,645) and buddha (543,652). The shared models are horse.ply (48,485), stanford-bunny.obj
(35,947) and armadillo.obj (43,243); the thesis' armadillo size is ours Loop-subdivided once
(172,966), and the dragon and buddha sizes stand in as it subdivided twice (691,858).

Each model gets a 5-point polyline along its longest axis, just past both ends, so every vertex
is bound (``axis_points``), with the default (adaptive) frame count. Set-up is the thesis'
"Setup": the handle made and bound (``add_handle``, then the first edit's binding), the mesh's
topology caches built beforehand (per mesh, not per handle). Deformation is one update (a
control point moved, then ``doc.positions``), timed beside a same-size numpy copy of the
positions ((n, 3) float64) in the same loop; its rate is what the thesis' "Deform. (fps)"
column reports.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import sdeform
from sdeform_test_support import armadillo, axis_points, model_path

MODELS = [pytest.param("horse.ply", id="horse"), pytest.param("stanford-bunny.obj", id="bunny"),
          pytest.param("armadillo.obj", id="armadillo"), pytest.param(1, id="armadillo-x1"),
          pytest.param(2, id="armadillo-x2")]


def load(which) -> sdeform.Mesh:
    mesh = armadillo(which) if isinstance(which, int) else sdeform.load_mesh(model_path(which))
    mesh.vertex_adjacency, mesh.referenced, mesh.radius, mesh.edges  # per-mesh caches
    return mesh


def bound(mesh):
    doc = sdeform.Document(mesh)
    points = axis_points(mesh)
    cid = doc.add_handle("polyline", points=points)[0]
    doc.move_control_points(cid, {2: points[2] + (0.0, 0.01 * mesh.radius, 0.0)})
    doc.positions  # the first edit binds
    return doc, cid, points


@pytest.mark.parametrize("which", MODELS)
def test_setup(benchmark, which):
    mesh = load(which)
    doc = benchmark.pedantic(lambda: bound(mesh)[0], rounds=3, iterations=1, warmup_rounds=1)
    cid = next(iter(doc.curves))
    benchmark.extra_info.update(vertices=mesh.n_vertices, faces=len(mesh.faces), n_frames=doc.curves[cid].n_frames,
                                bound=int((doc.curves[cid].region == sdeform.ROI).sum()))


@pytest.mark.parametrize("which", MODELS)
def test_deform(benchmark, which):
    mesh = load(which)
    doc, cid, points = bound(mesh)
    src = np.array(doc.positions)
    dst = np.empty_like(src)
    times: list[list[float]] = [[], [], []]
    step = iter(range(10**9))

    def update():
        i = next(step)
        t, c = time.perf_counter(), time.thread_time()
        doc.move_control_points(cid, {2: points[2] + (0.0, 0.001 * (i % 50 + 1) * mesh.radius, 0.0)}, drag="bench")
        doc.positions
        t1, c1 = time.perf_counter(), time.thread_time()
        np.copyto(dst, src)
        times[0].append(t1 - t)
        times[1].append(time.perf_counter() - t1)
        times[2].append(c1 - c)

    benchmark.pedantic(update, rounds=100, warmup_rounds=5)
    wall, copy, cpu = (float(np.median(t[5:])) for t in times)
    benchmark.extra_info.update(vertices=mesh.n_vertices, n_frames=doc.curves[cid].n_frames,
                                update_ms=round(1e3 * wall, 3), update_cpu_ms=round(1e3 * cpu, 3),
                                fps_wall=round(1 / wall, 1), fps_cpu=round(1 / cpu, 1),
                                copy_ms=round(1e3 * copy, 3), update_over_copy=round(wall / copy, 1))
