"""The horse in the real editor window (Xvfb, xdotool): navigation, and issue 13's walk built by gestures only.

The walk is the one tests/scenes/horse_walk.py builds through the API: the same
strokes (its pixels, drawn in its side views, carried over to the editor's own side
views through the points they hit on the horse), skeleton curves from the K toggle,
the tail a surface curve (Shift+drag), the six links clicked in Link mode, and every
hip and knee bent with the rotate ring. The test then saves, reopens the session in a
second editor, undoes every step with Ctrl+Z, and checks the vertex positions are the
rest positions bit for bit. The saved session says what each gesture did.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import sdeform
from editor_window_kit import (Editor, camera_of, display, positions_digest, require_window_tools,  # noqa: F401
                               ring_sweep)  # (display: a fixture)
from sdeform_test_support import model_path

require_window_tools()
from sdeform_apps.editor import gizmo as gz  # noqa: E402  (after the Open3D check)
from sdeform_apps.editor.picking import pick_sphere  # noqa: E402

sys.path.insert(0, str(Path(__file__).parents[1] / "scenes"))
import horse_walk as hw  # noqa: E402  (the API scene's strokes, views and walk)

pytestmark = [pytest.mark.gui, pytest.mark.models]

#: Editor actions that put the camera in the API scene's side views (``horse_walk.VIEWS``),
#: the top view, and their chords.
VIEW_KEYS = {"right": ("alt+3", "view_right"), "left": ("ctrl+alt+3", "view_left"), "top": ("alt+7", "view_top"),
             "front": ("alt+1", "view_front"), "back": ("ctrl+alt+1", "view_back")}


@pytest.fixture(scope="module")
def horse():
    return sdeform.load_mesh(model_path(hw.MODEL))


def _set_view(editor: Editor, view: str) -> sdeform.Camera:
    chord, action = VIEW_KEYS[view]
    editor.action(chord, action)
    return camera_of(editor.wait_for(lambda e: e["event"] == "camera", f"the {view} view"))


def _hits(mesh, camera: sdeform.Camera, pixels) -> np.ndarray:
    """(n, 3) where the camera rays through ``pixels`` first meet the mesh (NaN for a miss)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    origins, directions = camera.rays(np.asarray(pixels, dtype=np.float64))
    rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    return origins + np.where(np.isfinite(t), t, np.nan)[:, None] * directions


def _carried(mesh, stroke_pixels, scene_camera, editor_camera) -> np.ndarray:
    """The API scene's stroke pixels as the editor's camera sees the same points of the horse.

    Both cameras look along the same axis, so a stroke pixel's first hit on the horse
    projects onto the same part in the editor's view; a pixel that misses the horse is
    carried through the plane facing the view at the mean depth of the hits."""
    hits = _hits(mesh, scene_camera, stroke_pixels)
    missed = np.isnan(hits).any(axis=1)
    if missed.any():
        forward = scene_camera.basis[2]
        depth = float(np.nanmean((hits[~missed] - scene_camera.eye) @ forward))
        origins, directions = scene_camera.rays(np.asarray(stroke_pixels, dtype=np.float64)[missed])
        hits[missed] = origins + (depth / (directions @ forward))[:, None] * directions
    return editor_camera.project(hits)[0]


def _picks(camera, state, radius, target) -> np.ndarray | None:
    """The view pixel that picks control point ``target`` = (curve, index) in ``camera``, or None
    (another point's sphere is in front of it there)."""
    labels = [(int(cid), i) for cid, pts in state["posed"].items() for i in range(len(pts))]
    points = np.concatenate([np.asarray(p) for p in state["posed"].values()])
    at, depth = camera.project(points[labels.index(target)][None])
    px = at[0]
    if depth[0] <= 0 or not (20 < px[0] < camera.width - 20 and 20 < px[1] < camera.height - 20):
        return None
    hit = pick_sphere(camera, points, radius, px)
    return px if hit is not None and labels[hit] == target else None


def _click_point(editor, state, radius, target, views, camera, view):
    """Click control point ``target`` where it is drawn, in the current view or the first of
    ``views`` where nothing is in front of it; returns (camera, view)."""
    for name in [view] + [v for v in views if v != view]:
        if name != view:
            camera, view = _set_view(editor, name), name
        px = _picks(camera, state, radius, target)
        if px is not None:
            editor.click(px, press_event="press", release_event=None)
            return camera, view
    raise AssertionError(f"control point {target} is behind another in every view")


def test_the_walking_horse_by_gestures_saved_reopened_and_undone_to_rest(display, tmp_path, horse):
    session = tmp_path / "walk.sdeform"
    editor = Editor(display, tmp_path, str(model_path(hw.MODEL)), "--save-as", str(session))
    scene_cameras = hw.cameras(horse)
    centre = 0.5 * (horse.vertices.min(axis=0) + horse.vertices.max(axis=0))
    radius = 0.015 * float(np.linalg.norm(horse.vertices - centre, axis=1).max())  # the editor's spheres
    names, turns, steps = {}, [], 0
    try:
        editor.wait_ready()
        rest = editor.opened
        editor.action("k", "toggle_skeleton")  # skeleton curves from now on

        # Seven strokes, each in the API scene's view; the tail a surface curve (Shift: the other kind).
        view, camera = None, None
        for name, stroke in hw.STROKES.items():
            if stroke.view != view:
                camera, view = _set_view(editor, stroke.view), stroke.view
            pixels = _carried(horse, stroke.pixels, scene_cameras[stroke.view], camera)
            editor.drag(pixels, modifiers=("shift",) if stroke.source == "sketch" else ())
            steps += 1
            state = editor.state(f"the {name} curve", n_commands=steps)
            (names[name],) = set(state["posed"]) - set(names.values())
        curves = {name: np.asarray(state["posed"][cid]) for name, cid in names.items()}

        # Link mode: each limb's first point, then the body's point it hangs from.
        editor.key("4")
        state = editor.state("Link mode", mode="link")
        views = ["right", "left", "top", "front", "back"]
        for (child, ci), (parent, pi) in hw.LINKS:
            body = len(curves[parent]) - 1 if pi else 0  # the body's rump end, or its shoulder end
            first, second = (int(names[child]), ci), (int(names[parent]), body)
            camera, view = _click_point(editor, state, radius, first, views, camera, view)
            state = editor.state(f"{child} picked", selection=list(first))
            camera, view = _click_point(editor, state, radius, second, views, camera, view)
            steps += 1
            state = editor.state(f"{child} linked", n_commands=steps)
            assert state["undo"].startswith("Link"), state

        # Edit mode: every hip and knee turned with the rotate ring, in the leg's side view.
        editor.key("3")
        state = editor.state("Edit mode", mode="edit")
        knee_of = {}
        for t in hw.TURNS:
            cid = int(names[t.curve])
            index = t.index
            if t.index == hw.KNEE:  # the interior point nearest the API scene's knee (its curves have 5)
                points = np.asarray(state["posed"][str(cid)])
                index = knee_of.setdefault(t.curve, int(np.clip(round(hw.KNEE / 4 * (len(points) - 1)), 1,
                                                                    len(points) - 2)))
            ring_view = "top" if np.allclose(t.axis, hw.Z) else hw.STROKES[t.curve].view
            if ring_view != view:
                camera, view = _set_view(editor, ring_view), ring_view
            if state["selection"] is not None:  # nothing selected: no gizmo in the way of the click
                editor.click([12.0, 12.0], release_event=None)
                state = editor.state("nothing selected", selection=None)
            camera, view = _click_point(editor, state, radius, (cid, index), [ring_view], camera, view)
            gizmo = editor.wait_for(lambda e: e["event"] == "gizmo" and e["selection"] == [cid, index],
                                    f"the gizmo of {t.curve} point {index}")
            avoid = np.concatenate([list(gizmo["handles"].values()), gizmo["twist_ring"]])
            # The ring turns about the view axis: the screen angle that turns by t.degrees about t.axis.
            degrees = t.degrees * float(camera.basis[2] @ np.asarray(t.axis))
            press, release = editor.drag(ring_sweep(gizmo["center"], gz.RING_PX, avoid, degrees,
                                                    margin=(camera.width, camera.height)))
            steps += 1
            state = editor.state(f"{t.curve} turned at {index}", n_commands=steps)
            assert state["undo"] == f"Turn curve {cid} at point {index}", state
            turns.append((t, cid, index, camera, press, release, steps))

        final = state
        editor.key("ctrl+s")
        editor.wait_for(lambda e: e["event"] == "saved", "the save")
        assert editor.quit() == 0
    finally:
        editor.close()

    # Reopened in the editor: the same document; Ctrl+Z back to the rest pose, bit for bit.
    again = Editor(display, tmp_path, str(session), name="reopened")
    try:
        again.wait_ready()
        opened = again.opened
        assert (opened["n_commands"], opened["index"]) == (steps, steps)
        assert opened["positions"] == final["positions"] and opened["posed"] == final["posed"]
        for index in range(steps - 1, -1, -1):
            again.key("ctrl+z")
            state = again.state(f"undo to step {index}", index=index)
        assert state["positions"] == rest["positions"] and state["posed"] == {}
    finally:
        again.close()

    # What the gestures did, step by step, from the saved session.
    doc = sdeform.open_session(session)
    assert len(doc.history.commands) == doc.history.index == steps
    assert len(doc.curves) == 7 and len(doc.links) == 6
    assert {name: doc.curves[int(cid)].source for name, cid in names.items()} == \
        {name: s.source for name, s in hw.STROKES.items()}
    posed = {}
    for step in range(steps, -1, -1):  # the pose after each step
        while doc.history.index > step:
            doc.undo()
        posed[step] = {cid: doc.posed_control_points(cid) for cid in doc.curves}
    np.testing.assert_array_equal(doc.positions, sdeform.Document(horse).positions)  # rest, bit for bit
    assert positions_digest(doc.positions) == rest["positions"]
    bones = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1)  # noqa: E731
    for t, cid, index, camera, press, release, step in turns:
        before, after = posed[step - 1][cid], posed[step][cid]
        np.testing.assert_allclose(bones(after), bones(before), rtol=1e-6)  # the ring keeps every bone
        scale = np.ptp(horse.vertices, axis=0).max()
        np.testing.assert_allclose(after[:index + 1], before[:index + 1], atol=1e-12 * scale)  # up to the joint
        pivot, camera = before[index], camera_of(press)  # the camera the ring was dragged in
        start = gz.screen_angle(camera, pivot, [press["x"], press["y"]])
        swept = gz.unwrap(gz.screen_angle(camera, pivot, [release["x"], release["y"]]), start) - start
        assert np.degrees(swept) * float(camera.basis[2] @ np.asarray(t.axis)) == pytest.approx(t.degrees, abs=2.0)
        R = gz.axis_angle(camera.basis[2], swept)
        np.testing.assert_allclose(after[index + 1:], (before[index + 1:] - pivot) @ R.T + pivot,
                                   atol=1e-6 * scale)
