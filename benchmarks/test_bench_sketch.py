"""Setup time from a stroke to a bound curve: filter, rays, segmentation, curve and binding.

On the armadillo Loop-subdivided once (172,966 vertices), twice (691,858) and
three times (2,767,426), seen from the front, with a stroke down one leg (a limb) and a stroke from the
head down the chest and belly to a foot (the whole body). The timed step is
``doc.add_handle("sketch", ...)`` followed by ``doc.positions`` (binding is
lazy), on a fresh Document each round. Per-mesh caches (topology, the
ray-casting scene) are built before timing, as they are once per mesh in an
editor session; ``test_first_stroke_on_a_new_mesh`` measures that cost too.

A curve at rest is bound when it is first edited or linked (its binding waits:
an unedited curve moves nothing); ``test_stroke_then_first_edit`` times the
stroke with that first edit (binding every vertex it moves, then the
positions). Each round also times a numpy copy of 9 float32 per vertex (the
issue 17 baseline), so the ratio is measured under the same load
(``extra_info``).
"""

from __future__ import annotations

import gc
import time

import numpy as np
import pytest

import sdeform
from sdeform.curves import resample_polyline

#: Pixel paths on an 800x600 front view framing the armadillo (render.camera_for(v, "front")).
LIMB = [(488, 335), (490, 400), (492, 470)]
WHOLE_BODY = [(400, 115), (400, 250), (420, 330), (480, 420), (490, 480)]
STROKES = {"limb": (LIMB, 150), "whole-body": (WHOLE_BODY, 400)}

_MESHES: dict[int, sdeform.Mesh] = {}


def front_camera(mesh) -> sdeform.Camera:
    from sdeform_apps.pictures import camera_for

    return camera_for(mesh.vertices, "front", 800, 600)


@pytest.fixture(scope="module")
def warm_mesh(armadillo_mesh):
    """The subdivided armadillo with its per-mesh caches built (kept for the module)."""
    from sdeform_builtins._open3d_raycast import scene_for

    def get(level: int) -> sdeform.Mesh:
        if level not in _MESHES:
            mesh = armadillo_mesh(level)
            mesh.vertex_adjacency, mesh.components, mesh.referenced, mesh.radius
            mesh.adjacency_columns, mesh.degrees, mesh.adjacency_ones
            scene_for(mesh)
            _MESHES[level] = mesh
        return _MESHES[level]

    return get


def stroke(name: str) -> np.ndarray:
    path, n = STROKES[name]
    return resample_polyline(np.asarray(path, dtype=np.float64), n)


LEVELS = [pytest.param(1, id="172966"), pytest.param(2, id="691858"), pytest.param(3, id="2767426")]


def timed_beside_copy(benchmark, mesh, run, rounds: int):
    """Benchmark ``run(doc)`` on a fresh Document per round, each round also timing a copy of 9
    float32 per vertex; the medians and their ratio go in ``extra_info``."""
    src = np.ones((mesh.n_vertices, 9), dtype=np.float32)
    dst = np.empty_like(src)
    times: list[list[float]] = [[], [], []]

    def setup():
        # Any garbage of earlier rounds is collected here, not inside the next timed stroke
        # (a Document itself is freed when let go: it is in no reference cycle).
        gc.collect()
        t = time.perf_counter()
        np.copyto(dst, src)
        times[1].append(time.perf_counter() - t)
        return (sdeform.Document(mesh),), {}

    def timed(doc):
        t, c = time.perf_counter(), time.process_time()
        out = run(doc)
        times[0].append(time.perf_counter() - t)
        times[2].append(time.process_time() - c)
        return out

    benchmark.pedantic(timed, setup=setup, rounds=rounds, iterations=1, warmup_rounds=2)
    wall, copy, cpu = (float(np.median(t[2:])) * 1e3 for t in times)
    benchmark.extra_info.update(vertices=mesh.n_vertices, wall_ms=round(wall, 2), cpu_ms=round(cpu, 2),
                                copy_ms=round(copy, 3), over_copy=round(wall / copy, 1))


@pytest.mark.parametrize("source", ["sketch", "skeleton"])
@pytest.mark.parametrize("name", list(STROKES))
@pytest.mark.parametrize("level", LEVELS)
def test_stroke_to_bound_curve(benchmark, warm_mesh, level, name, source):
    mesh = warm_mesh(level)
    cam = front_camera(mesh)
    pixels = stroke(name)

    def run(doc):
        ids = doc.add_handle(source, stroke=pixels, camera=cam)
        doc.positions
        return ids

    timed_beside_copy(benchmark, mesh, run, rounds=15 if level < 3 else 7)
    doc = sdeform.Document(mesh)
    ids = run(doc)
    benchmark.extra_info["roi_vertices"] = int(doc.curves[ids[0]].roi.size)


@pytest.mark.parametrize("level", LEVELS)
def test_stroke_then_first_edit(benchmark, warm_mesh, level):
    """The whole-body sketch stroke, then its first edit (a control point moved: the curve is bound)
    and the positions."""
    mesh = warm_mesh(level)
    cam = front_camera(mesh)
    pixels = stroke("whole-body")

    def run(doc):
        cid = doc.add_handle("sketch", stroke=pixels, camera=cam)[0]
        doc.positions
        p = np.array(doc.curves[cid].control_points[1])
        doc.move_control_points(cid, {1: p + (0.0, 1e-3 * mesh.radius, 0.0)})
        return doc.positions

    timed_beside_copy(benchmark, mesh, run, rounds=7 if level < 3 else 3)


@pytest.mark.parametrize("level", [pytest.param(1, id="172966")])
def test_first_stroke_on_a_new_mesh(benchmark, armadillo_mesh, level):
    """The same whole-body stroke on a mesh seen for the first time: topology and ray-casting scene included."""
    base = armadillo_mesh(level)
    cam = front_camera(base)
    pixels = stroke("whole-body")

    def setup():
        gc.collect()
        return (sdeform.Document(sdeform.Mesh(base.vertices, base.faces)),), {}

    def run(doc):
        doc.add_handle("sketch", stroke=pixels, camera=cam)
        doc.positions

    benchmark.pedantic(run, setup=setup, rounds=3, iterations=1)
