"""Per-frame cost of the constraints on the armadillo (43,243 vertices) and its
Loop subdivision (172,966): one drag update (a control point moves, all
vertices bound to one 200-frame curve along the body), with and without
the constraint, and the self-intersection pass on its own.

Poses: ``bent`` folds the top of the curve sideways, so that many of the
200 planes' circles of influence (radius up to half the body's height) meet
and the rotate pass turns them; ``shifted`` translates the curve, so the
planes stay parallel and only the all-pairs test runs.

``test_overhead_interleaved`` times the unconstrained and the constrained
update alternately, frame by frame, in one loop, so that both see the same
machine load (on a shared machine the separate rows drift by more than the
difference between the two mesh sizes); its ``extra_info`` holds the median
CPU time of each and their difference, the constraint's per-frame overhead.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import sdeform
from sdeform_test_support import axis_points
from sdeform_builtins.constraints.self_intersection import SelfIntersection

LEVELS = [pytest.param(0, id="43243"), pytest.param(1, id="172966")]


def poses(pts: np.ndarray, pose: str):
    """Two slightly different control point edits of one kind, alternated per frame."""
    if pose == "bent":
        return [{4: pts[4] + (0.30 + 0.01 * i, 0.0, 0.0)} for i in (0, 1)]
    return [dict(enumerate(pts + (0.01 * i + 0.01, 0.0, 0.0))) for i in (0, 1)]


def drag_update(benchmark, mesh, constraints: dict, pose: str):
    doc, cid, edits = prepared(mesh, constraints, pose)
    step = iter(range(10**9))

    def update():
        doc.move_control_points(cid, edits[next(step) % 2], drag="bench")
        return doc.positions

    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark.extra_info["frames"] = doc.curves[cid].n_frames
    si = doc.components.constraints.get("self-intersection")
    benchmark(update)
    if "self-intersection" in constraints and si.last_pairs is not None:
        benchmark.extra_info["planes_turned"] = si.last_pairs.turned
    return doc, cid


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("pose", ["bent", "shifted"])
def test_update_unconstrained(benchmark, armadillo_mesh, level, pose):
    drag_update(benchmark, armadillo_mesh(level), {}, pose)


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("pose", ["bent", "shifted"])
def test_update_self_intersection(benchmark, armadillo_mesh, level, pose):
    drag_update(benchmark, armadillo_mesh(level), {"self-intersection": {"mode": "rotate"}}, pose)


@pytest.mark.parametrize("level", LEVELS)
def test_update_rigid_segments(benchmark, armadillo_mesh, level):
    drag_update(benchmark, armadillo_mesh(level), {"rigid-segments": {"tangent_scale": 0.1}}, "bent")


@pytest.mark.parametrize("pose", ["bent", "shifted"])
def test_self_intersection_pass_alone(benchmark, armadillo_mesh, pose):
    """adjust_frames by itself on 200 frames: the whole per-frame overhead of the constraint."""
    mesh = armadillo_mesh(0)
    doc = sdeform.Document(mesh)
    pts = axis_points(mesh)
    cid = doc.add_handle("polyline", points=pts)[0]
    doc.move_control_points(cid, poses(pts, pose)[0])
    frames = doc.frame_field(cid)
    rest = doc.deformer._setups[cid].rest
    radii = doc.deformer.radii(doc.curves[cid])
    si = SelfIntersection()
    si.adjust_frames(frames, rest, radii)  # the rest pairs are cached per binding
    benchmark(si.adjust_frames, frames, rest, radii)
    benchmark.extra_info["frames"] = frames.n_frames
    benchmark.extra_info["planes_turned"] = si.last_pairs.turned


def prepared(mesh, constraints: dict, pose: str):
    """A document with one curve along the mesh, the constraints on, warmed on both edits."""
    doc = sdeform.Document(mesh)
    pts = axis_points(mesh)
    cid = doc.add_handle("polyline", points=pts)[0]
    for name, params in constraints.items():
        doc.set_constraint(cid, name, **params)
    edits = poses(pts, pose)
    for edit in edits:
        doc.move_control_points(cid, edit, drag="bench")
        doc.positions
    return doc, cid, edits


@pytest.mark.parametrize("level", LEVELS)
@pytest.mark.parametrize("pose", ["bent", "shifted"])
@pytest.mark.parametrize("mode", ["rotate", "fold"])
def test_overhead_interleaved(benchmark, armadillo_mesh, level, pose, mode):
    """One unconstrained and one self-intersection update per round, each timed on its own."""
    mesh = armadillo_mesh(level)
    docs = [prepared(mesh, {}, pose), prepared(mesh, {"self-intersection": {"mode": mode}}, pose)]
    times: list[list[float]] = [[], []]
    step = iter(range(10**9))

    def both():
        i = next(step)
        for d, (doc, cid, edits) in enumerate(docs):
            t = time.process_time()
            doc.move_control_points(cid, edits[i % 2], drag="bench")
            doc.positions
            times[d].append(time.process_time() - t)

    benchmark.pedantic(both, rounds=300, warmup_rounds=20)
    free, constrained = (float(np.median(t[20:])) * 1e3 for t in times)
    benchmark.extra_info.update(vertices=mesh.n_vertices, unconstrained_ms=round(free, 3),
                                constrained_ms=round(constrained, 3), overhead_ms=round(constrained - free, 3))
