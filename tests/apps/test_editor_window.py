"""End to end: the real editor under Xvfb, driven with xdotool, checked through its saved session.

The test starts its own X server, runs ``sdeform-editor`` on the procedural
block written to a .ply file, sketches a stroke, switches to Edit mode, drags the curve's last
control point (its bone turns about its joint), drags the rotate ring, the twist ring and a
scale handle of another point, undoes and redoes, saves with Ctrl+S and quits. The editor's
``--trace`` file tells the test where the view and the control points are;
the saved session tells it what the editor really did.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from editor_window_kit import (Editor, camera_of, display, positions_digest, require_window_tools,  # noqa: F401
                               ring_sweep, twist_ring_grab)  # (display: a fixture)

require_window_tools()
from sdeform_apps.editor import gizmo as gz  # noqa: E402  (after the Open3D check)

pytestmark = pytest.mark.gui


def test_sketch_drag_undo_redo_save_quit(display, tmp_path):
    from sdeform.shapes import block

    mesh_path = tmp_path / "block.ply"
    sdeform.Document(block()).export_mesh(mesh_path)  # the editor opens it like any mesh file
    session = tmp_path / "pose.sdeform"
    editor = Editor(display, tmp_path, str(mesh_path), "--save-as", str(session))
    try:
        camera = camera_of(editor.wait_ready())

        # Sketch mode is the default: a stroke along the middle of the block's front face.
        xs = np.linspace(-1.6, 1.6, 40)
        stroke_world = np.stack([xs, np.zeros_like(xs), np.full_like(xs, 0.5)], axis=1)
        stroke_px, _ = camera.project(stroke_world)
        editor.drag(stroke_px)
        state = editor.state("the sketched curve", n_commands=1)
        assert state["undo"].startswith("Add sketch"), state
        (curve_id, points), = state["curves"].items()
        points = np.asarray(points)
        assert points.shape == (6, 3)
        # The curve lies on the front face, under the stroke.
        assert np.allclose(points[:, 2], 0.5, atol=1e-6)
        assert np.abs(points[:, 1]).max() < 0.05
        before = editor.screenshot(tmp_path / "after-stroke.png")
        assert editor.title() == "block.ply* - sdeform editor"  # unsaved-changes mark

        editor.key("3")
        editor.state("Edit mode", mode="edit")
        anchor = points[-1]
        anchor_px = camera.project(anchor[None])[0][0]
        lift = np.array([0.0, -90.0])
        _, bend = editor.drag(anchor_px + np.linspace(0.0, 1.0, 15)[:, None] * lift)  # the release: where it ended
        state = editor.state("the drag's undo step", n_commands=2, index=2)
        assert state["undo"] == "Turn curve 1 at point 4", state  # a bone's end turns about its joint
        # The drag changed the mesh's pixels inside the 3D view (not only the panel).
        view = editor.view_slice()

        def changed_pixels(image):
            return int((np.abs(image[view] - before[view]).max(axis=2) > 40).sum())

        after = editor.screenshot(tmp_path / "after-drag.png", until=lambda image: changed_pixels(image) > 2000)
        assert changed_pixels(after) > 2000, f"only {changed_pixels(after)} view pixels changed after the drag"

        # The gizmos of point 2: click it (a click selects, no command), then drag the rotate ring.
        editor.click(camera.project(np.asarray(state["posed"][curve_id])[2][None])[0][0])
        gizmo = editor.wait_for(lambda e: e["event"] == "gizmo" and e["selection"] == [int(curve_id), 2],
                                "the gizmo of point 2")
        avoid = np.concatenate([list(gizmo["handles"].values()), gizmo["twist_ring"]])
        press, turn_release = editor.drag(ring_sweep(gizmo["center"], gz.RING_PX, avoid, 40.0))
        editor.state("the rotate ring's undo step", n_commands=3)
        assert editor.last("state")["undo"].startswith("Turn")

        # The twist ring (the gizmo as drawn now): grab it where it is farthest from the handles.
        editor.drag(twist_ring_grab(editor.last("gizmo")))
        state = editor.state("the twist ring's step", n_commands=4)
        assert state["undo"] == "Twist curve 1", state

        # The v scale handle: drag it out to about twice its distance.
        gizmo = editor.last("gizmo")
        center, handle = np.asarray(gizmo["center"]), np.asarray(gizmo["handles"]["scale_v"])
        scale_press, scale_release = editor.drag(handle + np.linspace(0, 1, 8)[:, None] * (handle - center))
        state = editor.state("the scale handle's step", n_commands=5)
        assert state["undo"] == "Scale curve 1", state
        # The w handle out to 1.5 times its distance, then the white (both) handle in to 0.7 times.
        drags = {}
        for n, (part, reach) in enumerate((("scale_w", 1.5), ("scale_both", 0.7)), start=6):
            gizmo = editor.last("gizmo")
            center, handle = np.asarray(gizmo["center"]), np.asarray(gizmo["handles"][part])
            drags[part] = editor.drag(handle + np.linspace(0, reach - 1, 8)[:, None] * (handle - center))
            state = editor.state(f"the {part} handle's step", n_commands=n)
            assert state["undo"] == "Scale curve 1", state

        editor.key("ctrl+z")
        editor.state("undo", index=6)
        editor.key("ctrl+shift+z")
        editor.state("redo", index=7)
        editor.key("ctrl+s")
        editor.wait_for(lambda e: e["event"] == "saved", "the save")
        editor.wait_title("pose.sdeform - sdeform editor")
        assert editor.quit() == 0
    finally:
        editor.close()

    doc = sdeform.open_session(session)
    assert len(doc.curves) == 1 and len(doc.history.commands) == 7 and doc.history.index == 7
    assert not doc.is_dirty
    cid = next(iter(doc.curves))
    rest = doc.curves[cid].rest_control_points

    def points_at(step):
        """The posed points, the curve and its point 2's gizmo (as it was pressed) after ``step`` commands."""
        while doc.history.index > step:
            doc.undo()
        return doc.posed_control_points(cid), doc.curves[cid], gz.gizmo_for(doc, cid, 2, camera)

    def ratio(gizmo, part, press, release):
        return gz.scale_ratio(gizmo, part, camera, [release["x"], release["y"]], [press["x"], press["y"]])

    final, curve, _ = points_at(7)
    _, w_curve, g6 = points_at(6)
    _, v_curve, g5 = points_at(5)
    twisted, twisted_curve, g4 = points_at(4)
    turned, _, _ = points_at(3)
    bent, _, _ = points_at(2)
    lengths = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    # The bone turn: the joints before the end stay, the last bone keeps its length and points at the cursor.
    np.testing.assert_array_equal(bent[:5], rest[:5])
    np.testing.assert_allclose(np.linalg.norm(np.diff(bent, axis=0), axis=1), lengths, atol=1e-6)
    direction = camera.project(bent[5][None])[0][0] - camera.project(bent[4][None])[0][0]
    wanted = np.array([bend["x"], bend["y"]]) - camera.project(bent[4][None])[0][0]
    assert direction @ wanted / (np.linalg.norm(direction) * np.linalg.norm(wanted)) > 0.999
    # The rotate ring: points beyond 2 turned about it by the angle swept on screen, lengths kept (1e-6).
    swept = gz.unwrap(gz.screen_angle(camera, bent[2], [turn_release["x"], turn_release["y"]]),
                      gz.screen_angle(camera, bent[2], [press["x"], press["y"]]))
    swept -= gz.screen_angle(camera, bent[2], [press["x"], press["y"]])
    assert np.degrees(swept) == pytest.approx(40.0, abs=3.0)
    R = gz.axis_angle(camera.basis[2], swept)
    np.testing.assert_allclose(turned[3:], (bent[3:] - bent[2]) @ R.T + bent[2], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(np.diff(turned, axis=0), axis=1), lengths, atol=1e-6)
    # The twist ring twisted at point 2; each scale handle scaled its axes by the ratio its drag made
    # (the gizmo rebuilt from the reopened session as it was when the handle was pressed).
    assert abs(twisted_curve.twist[2]) > np.radians(5)
    v = ratio(g4, "scale_v", scale_press, scale_release)
    w = ratio(g5, "scale_w", *drags["scale_w"])
    both = ratio(g6, "scale_both", *drags["scale_both"])
    assert (v, w, both) == (pytest.approx(2.0, abs=0.15), pytest.approx(1.5, abs=0.15), pytest.approx(0.7, abs=0.1))
    v0, w0, u0 = twisted_curve.scale[2]  # (across v, across w, along u): these handles leave u alone
    np.testing.assert_allclose(v_curve.scale[2], [v0 * v, w0, u0], rtol=1e-9)
    np.testing.assert_allclose(w_curve.scale[2], [v0 * v, w0 * w, u0], rtol=1e-9)
    np.testing.assert_allclose(curve.scale[2], [v0 * v * both, w0 * w * both, u0], rtol=1e-9)
    np.testing.assert_array_equal(final, twisted)  # scaling moves no control point


def _block_editor(display, tmp_path, *args):
    from sdeform.shapes import block

    mesh_path = tmp_path / "block.ply"
    sdeform.Document(block()).export_mesh(mesh_path)
    session = tmp_path / "block.sdeform"
    editor = Editor(display, tmp_path, str(mesh_path), "--save-as", str(session), *args)
    return editor, session


def _front_stroke(camera, x0, x1, n=40):
    """View pixels of a stroke along the middle of the block's front face from x0 to x1."""
    xs = np.linspace(x0, x1, n)
    return camera.project(np.stack([xs, np.zeros_like(xs), np.full_like(xs, 0.5)], axis=1))[0]


def _escape_now(editor):
    """Escape with the button still down; the editor runs its cancel action."""
    editor.key("Escape", clear=False)
    editor.wait_for(lambda e: e["event"] == "action" and e["name"] == "cancel", "the cancel action")


def test_escape_mid_stroke_mid_drag_mid_gizmo_and_mid_orbit_changes_nothing(display, tmp_path):
    """Escape abandons the gesture in hand and nothing else: the document's positions stay
    bit-identical, its history as it was, and the editor keeps running (it used to quit)."""
    editor, session = _block_editor(display, tmp_path)
    try:
        camera = camera_of(editor.wait_ready())
        rest = editor.opened
        _escape_now(editor)  # with nothing in hand: Open3D asks to close the window, the editor stays

        # Mid-stroke: the stroke is dropped, no curve is made.
        editor.drag(_front_stroke(camera, -1.6, 1.6), release_event=None, before_release=lambda: _escape_now(editor))
        editor.key("3")
        state = editor.state("Edit mode", mode="edit")
        assert state["n_commands"] == 0 and state["curves"] == {} and state["positions"] == rest["positions"]
        assert editor.proc.poll() is None

        editor.key("2")
        editor.state("Sketch mode", mode="sketch")
        editor.drag(_front_stroke(camera, -1.6, 1.6))
        made = editor.state("the sketched curve", n_commands=1)
        (cid, posed), = made["posed"].items()
        editor.key("3")
        made = editor.state("Edit mode", mode="edit")

        def unchanged(state, what):
            for key in ("positions", "index", "n_commands", "undo", "redo", "dirty", "posed"):
                assert state[key] == made[key], (what, key, state[key], made[key])

        # Mid-drag of the curve's last point, after a move of it has been applied to the document.
        end = camera.project(np.asarray(posed[-1])[None])[0][0]

        def escape_after_a_move():
            editor.wait_for(lambda e: e["event"] == "update" and e["dragging"], "an applied move")
            _escape_now(editor)

        editor.drag(end + np.linspace(0, 1, 12)[:, None] * [0.0, -80.0], release_event=None,
                    before_release=escape_after_a_move)
        unchanged(editor.state("the drag undone"), "point drag")

        # Mid-drag of the rotate ring of point 2.
        editor.click(camera.project(np.asarray(posed[2])[None])[0][0])
        gizmo = editor.wait_for(lambda e: e["event"] == "gizmo" and e["selection"] == [int(cid), 2], "the gizmo")
        avoid = np.concatenate([list(gizmo["handles"].values()), gizmo["twist_ring"]])
        editor.drag(ring_sweep(gizmo["center"], gz.RING_PX, avoid, 50.0), release_event=None,
                    before_release=escape_after_a_move)
        unchanged(editor.state("the ring drag undone"), "rotate ring")

        # Mid-orbit (middle button): the camera stops where it is; the rest of the drag does nothing.
        editor.quiet("camera_step")
        centre = np.array(editor.layout["frame"][2:]) / 2
        counts = {}

        def escape_mid_orbit():
            editor.wait_for(lambda e: e["event"] == "camera_step", "the orbit")
            _escape_now(editor)
            editor.quiet("camera_step")
            counts["at_escape"] = len([e for e in editor.events() if e["event"] == "camera_step"])
            for p in centre + np.linspace(0, 1, 10)[:, None] * [150.0, 60.0]:
                editor.move_to(p)

        editor.drag(centre + np.linspace(0, 1, 10)[:, None] * [-120.0, 0.0], button=2, press_event="navigate",
                    release_event=None, before_release=escape_mid_orbit)
        editor.quiet("camera_step", seconds=2.0)
        assert len([e for e in editor.events() if e["event"] == "camera_step"]) == counts["at_escape"]

        # Still running, still editing: save and quit.
        assert editor.proc.poll() is None
        editor.key("ctrl+s")
        editor.wait_for(lambda e: e["event"] == "saved", "the save")
        editor.wait_title("block.sdeform - sdeform editor")
        assert editor.quit() == 0
    finally:
        editor.close()
    doc = sdeform.open_session(session)
    assert len(doc.history.commands) == doc.history.index == 1
    assert positions_digest(doc.positions) == made["positions"]


def test_after_the_parent_turns_a_click_where_the_childs_point_is_drawn_selects_it(display, tmp_path):
    """Two curves along the block's front face, the second linked to the first's end; the first
    turned with its rotate ring carries the second; its points are drawn, and picked, where they are posed."""
    editor, _ = _block_editor(display, tmp_path)
    try:
        camera = camera_of(editor.wait_ready())
        editor.drag(_front_stroke(camera, -1.8, -0.3))
        editor.state("the parent curve", n_commands=1)
        editor.drag(_front_stroke(camera, 0.3, 1.8))
        state = editor.state("the child curve", n_commands=2)
        parent, child = sorted(state["posed"], key=int)
        posed = {cid: np.asarray(p) for cid, p in state["posed"].items()}
        px = lambda point: camera.project(np.asarray(point)[None])[0][0]  # noqa: E731

        editor.key("4")
        editor.state("Link mode", mode="link")
        editor.click(px(posed[child][0]), release_event=None)
        editor.state("the child's first point picked", selection=[int(child), 0])
        editor.click(px(posed[parent][-1]), release_event=None)
        state = editor.state("the link", n_commands=3)

        editor.key("3")
        editor.state("Edit mode", mode="edit")
        editor.click(px(posed[parent][3]), release_event=None)
        gizmo = editor.wait_for(lambda e: e["event"] == "gizmo" and e["selection"] == [int(parent), 3], "the gizmo")
        avoid = np.concatenate([list(gizmo["handles"].values()), gizmo["twist_ring"]])
        editor.drag(ring_sweep(gizmo["center"], gz.RING_PX, avoid, -35.0, margin=(camera.width, camera.height)))
        state = editor.state("the parent turned", n_commands=4)
        assert state["undo"] == f"Turn curve {parent} at point 3", state
        drawn = np.asarray(state["posed"][child])  # where the child's points are drawn now
        own = np.asarray(state["curves"][child])  # its own points, where they were before the turn
        moved = np.linalg.norm(camera.project(drawn)[0] - camera.project(own)[0], axis=1)
        assert moved[3] > 30, moved  # the child went with its parent, far enough to tell the two apart

        editor.click([12.0, 12.0], release_event=None)  # deselect: no gizmo in the way
        editor.state("nothing selected", selection=None)
        editor.click(px(drawn[3]), release_event=None)
        editor.state("the child's point picked where it is drawn", selection=[int(child), 3])
        assert editor.proc.poll() is None
    finally:
        editor.close()
