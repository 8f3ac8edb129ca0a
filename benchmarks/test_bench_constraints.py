"""Per-frame cost of the constraints on the armadillo (43,243 vertices) and its
Loop subdivision (172,966): one drag update (a control point moves, all
vertices bound to one 200-frame curve along the body), with and without
the constraint, and the self-intersection pass on its own.

Poses: ``bent`` folds the top of the curve sideways, so that many of the
200 planes' circles of influence (radius up to half the body's height) meet
and the rotate pass turns them; ``shifted`` translates the curve, so the
planes stay parallel and only the all-pairs test runs.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from conftest import axis_points
from sdeform_builtins.constraint_self_intersection import SelfIntersection

LEVELS = [pytest.param(0, id="43243"), pytest.param(1, id="172966")]


def poses(pts: np.ndarray, pose: str):
    """Two slightly different control point edits of one kind, alternated per frame."""
    if pose == "bent":
        return [{4: pts[4] + (0.30 + 0.01 * i, 0.0, 0.0)} for i in (0, 1)]
    return [dict(enumerate(pts + (0.01 * i + 0.01, 0.0, 0.0))) for i in (0, 1)]


def drag_update(benchmark, mesh, constraints: dict, pose: str):
    doc = sdeform.Document(mesh)
    pts = axis_points(mesh)
    cid = doc.add_handle("polyline", points=pts)[0]
    for name, params in constraints.items():
        doc.set_constraint(cid, name, **params)
    edits = poses(pts, pose)
    for edit in edits:  # warm the binding and caches
        doc.move_control_points(cid, edit, drag="bench")
        doc.positions
    step = iter(range(10**9))

    def update():
        doc.move_control_points(cid, edits[next(step) % 2], drag="bench")
        return doc.positions

    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark.extra_info["frames"] = doc.curves[cid].n_frames
    si = doc.components.constraints.get("self-intersection")
    benchmark(update)
    if "self-intersection" in constraints and si.last_pass is not None:
        benchmark.extra_info["planes_turned"] = si.last_pass.turned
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
    benchmark.extra_info["planes_turned"] = si.last_pass.turned
