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
from editor_window_kit import (Editor, camera_of, carried_stroke, display, positions_digest,  # noqa: F401
                               require_window_tools, ring_sweep, set_view)  # (display: a fixture)
from sdeform_test_support import model_path

require_window_tools()
from sdeform_apps.editor import gizmo as gz  # noqa: E402  (after the Open3D check)
from sdeform_apps.editor.picking import pick_sphere  # noqa: E402

sys.path.insert(0, str(Path(__file__).parents[1] / "scenes"))
import horse_walk as hw  # noqa: E402  (the API scene's strokes, views and walk)

pytestmark = [pytest.mark.gui, pytest.mark.models]

@pytest.fixture(scope="module")
def horse():
    return sdeform.load_mesh(model_path(hw.MODEL))


def _view_radius(mesh) -> float:
    """The radius the editor sizes its spheres and frames by: the farthest vertex from the mean."""
    return float(np.linalg.norm(mesh.vertices - mesh.vertices.mean(axis=0), axis=1).max())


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
            camera, view = set_view(editor, name), name
        px = _picks(camera, state, radius, target)
        if px is not None:
            editor.click(px, press_event="press", release_event=None)
            return camera, view
    raise AssertionError(f"control point {target} is behind another in every view")


def test_the_walking_horse_by_gestures_saved_reopened_and_undone_to_rest(display, tmp_path, horse):
    session = tmp_path / "walk.sdeform"
    editor = Editor(display, tmp_path, str(model_path(hw.MODEL)), "--save-as", str(session))
    scene_cameras = hw.cameras(horse)
    radius = 0.015 * _view_radius(horse)  # the editor's control-point spheres
    names, turns, steps = {}, [], 0
    try:
        editor.wait_ready()
        rest = editor.opened
        editor.action("k", "toggle_skeleton")  # skeleton curves from now on

        # Seven strokes, each in the API scene's view; the tail a surface curve (Shift: the other kind).
        view, camera = None, None
        for name, stroke in hw.STROKES.items():
            if stroke.view != view:
                camera, view = set_view(editor, stroke.view), stroke.view
            pixels = carried_stroke(horse, stroke.pixels, scene_cameras[stroke.view], camera)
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
                camera, view = set_view(editor, ring_view), ring_view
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
            # rotate_joint at the first point turns the whole curve: the core labels that a transform
            assert state["undo"] == (f"Turn curve {cid} at point {index}" if index else f"Transform curve {cid}"), state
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
        for _ in range(steps):  # as fast as xdotool types them: no key may be lost
            again.key("ctrl+z")
        state = again.state("undone to step 0", index=0)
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


def _camera_now(editor: Editor) -> sdeform.Camera:
    """The camera as last drawn (after the navigation's last step)."""
    editor.quiet("camera_step")
    return camera_of([e for e in editor.events() if e["event"] in ("camera", "camera_step")][-1])


def _navigate(editor: Editor, start, delta, button: int, modifiers=()) -> tuple[sdeform.Camera, np.ndarray]:
    """A navigation drag of ``delta`` view pixels from ``start``; the camera after it and the pixels moved."""
    points = np.round(np.asarray(start, dtype=float) + np.linspace(0, 1, 12)[:, None] * np.asarray(delta, dtype=float))
    editor.drag(points, button=button, modifiers=modifiers, press_event="navigate", release_event="navigate_end")
    return _camera_now(editor), points[-1] - points[0]


def _turned_about(axis, degrees, point, centre):
    R = gz.axis_angle(axis, np.radians(degrees))
    return (np.asarray(point) - centre) @ R.T + centre


def test_navigation_bindings_move_the_camera_as_documented_and_the_horse_opens_upright(display, tmp_path, horse):
    """Blender's bindings through the real window, each checked against what docs/editor.md says it does."""
    from sdeform_apps.editor import navigation as nav

    editor = Editor(display, tmp_path, str(model_path(hw.MODEL)))
    up = np.array([0.0, 0.0, 1.0])  # horse.ply stands on +z (tests/scenes/test_horse_walk.py)
    centre = 0.5 * (horse.vertices.min(axis=0) + horse.vertices.max(axis=0))
    R = float(np.linalg.norm(horse.vertices - centre, axis=1).max())
    half = np.tan(np.radians(nav.FOV_Y) / 2)
    try:
        cam = camera_of(editor.wait_ready())
        # Upright and framed: screen up is the horse's up tilted 15 degrees, the centre in the middle.
        assert cam.basis[1] @ up == pytest.approx(np.cos(np.radians(15)), abs=1e-9)
        np.testing.assert_allclose(cam.project(centre[None])[0][0], [cam.width / 2, cam.height / 2], atol=1e-6)
        distance = np.linalg.norm(np.subtract(cam.eye, centre))
        assert distance == pytest.approx(R / np.sin(np.radians(nav.FOV_Y) / 2) * 1.1, rel=1e-9)
        middle = np.array([cam.width / 2, cam.height / 2])

        # Middle-drag orbits: a turntable about the up axis through the centre, 0.4 degrees a pixel.
        for button, modifiers in ((2, ()), (1, ("alt",))):  # middle; Alt+left, in Sketch mode
            new, (dx, dy) = _navigate(editor, middle, [-90.0, 0.0], button, modifiers)
            assert dy == 0
            np.testing.assert_allclose(new.eye, _turned_about(up, -nav.ORBIT_DEG_PER_PX * dx, cam.eye, centre),
                                       atol=1e-9 * R)
            np.testing.assert_allclose(new.basis[2], _turned_about(up, -nav.ORBIT_DEG_PER_PX * dx,
                                                                   cam.basis[2], 0.0), atol=1e-9)
            cam = new
        new, (_, dy) = _navigate(editor, middle, [0.0, 50.0], 2)  # down tilts the top towards the eye
        assert np.degrees(np.arcsin(-new.basis[2] @ up) - np.arcsin(-cam.basis[2] @ up)) == \
            pytest.approx(nav.ORBIT_DEG_PER_PX * dy, abs=1e-6)
        assert np.linalg.norm(np.subtract(new.eye, centre)) == pytest.approx(distance, rel=1e-9)
        cam = new
        editor.key("3")  # no stroke was drawn by the Alt+left orbit in Sketch mode
        assert editor.state("Edit mode", mode="edit")["n_commands"] == 0

        # Ctrl+middle-drag zooms, dragging up comes closer; the wheel turned forward comes closer.
        new, (_, dy) = _navigate(editor, middle, [0.0, -60.0], 2, ("ctrl",))
        assert dy < 0
        d = np.linalg.norm(np.subtract(new.eye, centre))
        assert d == pytest.approx(distance * nav.ZOOM_PER_PX ** dy, rel=1e-9) and d < distance
        np.testing.assert_allclose(new.basis[2], cam.basis[2], atol=1e-12)
        distance, cam = d, new
        editor.move_to(middle)
        for _ in range(3):
            editor.xdo("click", 4)  # X button 4: the wheel turned forward (away from the user)
        editor.wait_for(lambda e: e["event"] == "camera_step", "the wheel zoom")
        cam = _camera_now(editor)
        d = np.linalg.norm(np.subtract(cam.eye, centre))
        assert d == pytest.approx(distance * nav.ZOOM_PER_STEP ** 3, rel=1e-9)
        distance = d

        # Shift+middle-drag pans: the point under the cursor follows it.
        new, delta = _navigate(editor, middle, [70.0, 40.0], 2, ("shift",))
        np.testing.assert_allclose(new.project(centre[None])[0][0], middle + delta, atol=1e-6)
        np.testing.assert_allclose(new.basis[2], cam.basis[2], atol=1e-12)
        target = centre + np.subtract(new.eye, cam.eye)  # the point orbited about moved with the eye
        cam = new

        # Numpad 1 / 3 / 7 (Alt+digit: Open3D 0.20 delivers no keypad keys) and Ctrl for the other side.
        for chord, action, forward, screen_up in (("alt+1", "view_front", (0, 1, 0), (0, 0, 1)),
                                                   ("alt+3", "view_right", (-1, 0, 0), (0, 0, 1)),
                                                   ("alt+7", "view_top", (0, 0, -1), (0, 1, 0)),
                                                   ("ctrl+alt+1", "view_back", (0, -1, 0), (0, 0, 1)),
                                                   ("ctrl+alt+3", "view_left", (1, 0, 0), (0, 0, 1)),
                                                   ("ctrl+alt+7", "view_bottom", (0, 0, 1), (0, -1, 0))):
            editor.action(chord, action)
            cam = camera_of(editor.wait_for(lambda e: e["event"] == "camera", action))
            np.testing.assert_allclose(cam.basis[2], forward, atol=1e-12)
            np.testing.assert_allclose(cam.basis[1], screen_up, atol=1e-12)
            np.testing.assert_allclose(cam.project(target[None])[0][0], middle, atol=1e-6)
        # Numpad 5 (Alt+5): orthographic (a perspective 60 times farther), the size at the target kept.
        editor.action("alt+1", "view_front")
        persp = camera_of(editor.wait_for(lambda e: e["event"] == "camera", "front"))
        editor.action("alt+5", "toggle_ortho")
        ortho = camera_of(editor.wait_for(lambda e: e["event"] == "camera", "orthographic"))
        far = np.linalg.norm(np.subtract(ortho.eye, target))
        assert far == pytest.approx(nav.ORTHO_DISTANCE_FACTOR * distance, rel=1e-9) and ortho.fov_y < 1.0
        assert far * np.tan(np.radians(ortho.fov_y) / 2) == pytest.approx(distance * half, rel=1e-9)
        editor.action("alt+5", "toggle_ortho")
        back = camera_of(editor.wait_for(lambda e: e["event"] == "camera", "perspective"))
        np.testing.assert_allclose(back.eye, persp.eye, atol=1e-9 * R)
        assert back.fov_y == nav.FOV_Y

        # Frame selected (F, numpad . as period): a skeleton stroke down the near foreleg, its knee clicked,
        # drawn with the whole horse in view (Home: it is checked below too).
        editor.action("Home", "frame_all")
        cam = set_view(editor, "right")
        editor.key("2")
        editor.state("Sketch mode", mode="sketch")
        stroke = hw.STROKES["fore_right"]
        editor.drag(carried_stroke(horse, stroke.pixels, hw.cameras(horse)["right"], cam), modifiers=("shift",))
        state = editor.state("the foreleg's curve", n_commands=1)
        (cid, points), = state["posed"].items()
        points = np.asarray(points)
        editor.key("3")
        editor.state("Edit mode", mode="edit")
        editor.click(cam.project(points[2][None])[0][0], release_event=None)
        editor.state("point 2 selected", selection=[int(cid), 2])
        for chord, action in (("f", "frame_selected"), ("Home", "frame_all"), ("period", "frame_selected")):
            editor.action(chord, action)
            cam = camera_of(editor.wait_for(lambda e: e["event"] == "camera", action))
            aim, reach = (points[2], 0.15 * _view_radius(horse)) if action == "frame_selected" else \
                (centre, _view_radius(horse))
            # (the editor takes the centre of its float32 positions: a few 1e-9 of the size off)
            np.testing.assert_allclose(cam.project(aim[None])[0][0], middle, atol=1e-3)
            assert np.linalg.norm(np.subtract(cam.eye, aim)) == pytest.approx(reach / np.sin(np.radians(22.5)) * 1.1,
                                                                              rel=1e-6)
        assert editor.proc.poll() is None
    finally:
        editor.close()
