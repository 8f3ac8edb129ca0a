"""Issue 13's speed: a ten-curve linked skeleton on the armadillo Loop-subdivided once
(172,966 vertices), posed as the thesis' figure 1.1 (tests/scenes/armadillo_pose.py); and
issue 17's, the same figure's drags on the armadillo subdivided twice (691,858 vertices).

The ten curves are that scene's seven, with the viewer's left arm cut at the
elbow into an upper arm and a forearm (the chain body -> upper arm ->
forearm), and a foot on each leg (body -> leg -> foot). The same strokes fit
the subdivided mesh: it has the shape of ``armadillo.obj``.

Per-frame updates (one drag event: ``rotate_joint(..., drag=token)`` then
``doc.positions``) of a leaf (the left forearm, about its elbow) and of the
root (the body, which carries all nine others), each round also timing a
numpy copy of 9 float32 a vertex (issue 17's measure), so that
the ratio is measured under the same load: the median of each (the update's
also in CPU time) and their ratio are in ``extra_info``. Then the link-time cost on the posed figure: a
link (``doc.link`` then ``doc.positions``) and a new curve
(``doc.add_handle`` then ``doc.positions``), each on a fresh Document holding
the posed state (its curves bound before timing).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sdeform

pytest.importorskip("open3d")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "scenes"))

from armadillo_pose import JOINT, LINKS, STROKES, TURNS, cameras  # noqa: E402
from scene_kit import Stroke, Turn, build, polyline, rotation  # noqa: E402

X = (1.0, 0.0, 0.0)
FIGURE = dict(STROKES)
FIGURE["left_arm"] = Stroke("skeleton", "top", polyline((150, 250), (120, 285), (106, 296)), 3)
FIGURE["left_forearm"] = Stroke("skeleton", "top", polyline((106, 296), (100, 300), (92, 345)), 3)
#: the left foot from the figure's left side (camera "left", looking down +x), the right one from its right
FIGURE["left_foot"] = Stroke("skeleton", "left", polyline((240, 405), (255, 428), (266, 440)), 3)
FIGURE["right_foot"] = Stroke("skeleton", "side", polyline((292, 430), (262, 435), (240, 424)), 3)
FIGURE_LINKS = LINKS + [(("left_forearm", 0), ("left_arm", 2)), (("left_foot", 0), ("left_leg", 4)),
                        (("right_foot", 0), ("right_leg", 4))]
#: the scene's turns, the left elbow's now the forearm's turn about its first point
FIGURE_TURNS = [Turn("left_forearm", 0, -20, X) if t == Turn("left_arm", JOINT, -20, X) else t for t in TURNS]
#: the curve the link and new-curve benchmarks add last (the right leg is not turned in the pose)
LAST = "right_foot"


def figure_cameras(mesh):
    from sdeform_apps.pictures import camera_for

    found = cameras(mesh)
    found["left"] = camera_for(mesh.vertices, "side", 500, 500, direction=(-1, 0, 0))
    return found


@pytest.fixture(scope="module")
def figure(armadillo_mesh):
    """The figure on the armadillo Loop-subdivided once (172,966 vertices): see :func:`posed_figure`."""
    return posed_figure(armadillo_mesh(1))


@pytest.fixture(scope="module")
def figure_691858(armadillo_mesh):
    """The figure on the armadillo Loop-subdivided twice (691,858 vertices; issue 17)."""
    return posed_figure(armadillo_mesh(2))


def posed_figure(mesh):
    """(mesh, cameras, ids, posed state with all ten curves, the same without the last link,
    the same without the last curve)."""
    mesh.vertex_adjacency, mesh.referenced, mesh.radius  # per-mesh caches, built once per session
    cams = figure_cameras(mesh)
    strokes = {k: s for k, s in FIGURE.items() if k != LAST}
    links = [link for link in FIGURE_LINKS if link[0][0] != LAST]
    scene = build(mesh, cams, strokes, links, turns=FIGURE_TURNS)
    doc, ids = scene.doc, dict(scene.ids)
    without_curve = doc.state
    s = FIGURE[LAST]
    ids[LAST] = doc.add_handle(s.source, stroke=s.pixels, camera=cams[s.view], n_points=s.n_points)[0]
    doc.positions
    without_link = doc.state
    (child, ci), (parent, pi) = next(link for link in FIGURE_LINKS if link[0][0] == LAST)
    doc.link((ids[child], ci), (ids[parent], pi))
    doc.positions
    return mesh, cams, ids, doc.state, without_link, without_curve


def posed_document(mesh, state) -> sdeform.Document:
    doc = sdeform.Document(mesh)
    doc.restore(state)
    doc.positions  # binds every curve and computes the blends: set-up, not timed
    return doc


def drag_beside_copy(benchmark, figure, curve: str, index: int, rounds: int = 200):
    """Drag events turning ``curve`` about control point ``index`` by +-1 degree, each timed beside a
    numpy copy of 9 float32 a vertex (issue 17's measure: about what an update has to move)."""
    mesh, _, ids, posed, _, _ = figure
    doc = posed_document(mesh, posed)
    cid = ids[curve]
    turns = [rotation(1.0, (1.0, 0.3, 0.0)), rotation(-1.0, (1.0, 0.3, 0.0))]
    src = np.ones(mesh.n_vertices * 9, dtype=np.float32)
    dst = np.empty_like(src)
    times: list[list[float]] = [[], [], []]
    step = iter(range(10**9))

    def event():
        i = next(step)
        t, c = time.perf_counter(), time.thread_time()
        doc.rotate_joint(cid, index, turns[(i // 4) % 2], drag="bench")  # to and fro, never a no-op
        doc.positions
        t1, c1 = time.perf_counter(), time.thread_time()
        np.copyto(dst, src)
        t2 = time.perf_counter()
        times[0].append(t1 - t)
        times[1].append(t2 - t1)
        times[2].append(c1 - c)  # CPU time of this thread: what the other jobs of a loaded machine steal less of

    warmup = 10
    benchmark.pedantic(event, rounds=rounds, warmup_rounds=warmup)
    update, copy, update_cpu = (float(np.median(t[warmup:])) * 1e3 for t in times)
    moved = sum(doc.curves[c].roi.size for c in doc.curves)
    benchmark.extra_info.update(vertices=mesh.n_vertices, curves=len(doc.curves), roi_vertices=moved,
                                update_ms=round(update, 3), update_cpu_ms=round(update_cpu, 3),
                                copy_ms=round(copy, 3), update_over_copy=round(update / copy, 2))


def test_figure_drag_leaf_172966(benchmark, figure):
    """The left forearm turned about its elbow: one curve of ten changes."""
    drag_beside_copy(benchmark, figure, "left_forearm", 0)


def test_figure_drag_root_172966(benchmark, figure):
    """The body turned about its pelvis: every curve moves (the nine others hang from it)."""
    drag_beside_copy(benchmark, figure, "body", 0)


def test_figure_drag_leaf_691858(benchmark, figure_691858):
    """The left forearm turned about its elbow, on the twice-subdivided armadillo."""
    drag_beside_copy(benchmark, figure_691858, "left_forearm", 0, rounds=150)


def test_figure_drag_root_691858(benchmark, figure_691858):
    """The body turned about its pelvis, on the twice-subdivided armadillo (issue 17: at most 3x the
    copy)."""
    drag_beside_copy(benchmark, figure_691858, "body", 0, rounds=150)


def test_figure_link_172966(benchmark, figure):
    """The right foot linked to the right leg's ankle on the posed figure, then the positions."""
    mesh, _, ids, _, without_link, _ = figure
    (child, ci), (parent, pi) = next(link for link in FIGURE_LINKS if link[0][0] == LAST)

    def link(doc):
        doc.link((ids[child], ci), (ids[parent], pi))
        return doc.positions

    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark.pedantic(link, setup=lambda: ((posed_document(mesh, without_link),), {}), rounds=5, iterations=1)


def test_figure_new_curve_172966(benchmark, figure):
    """The right foot sketched on the posed nine-curve figure, then the positions."""
    mesh, cams, _, _, _, without_curve = figure
    s = FIGURE[LAST]

    def add(doc):
        doc.add_handle(s.source, stroke=s.pixels, camera=cams[s.view], n_points=s.n_points)
        return doc.positions

    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark.pedantic(add, setup=lambda: ((posed_document(mesh, without_curve),), {}), rounds=5, iterations=1)
