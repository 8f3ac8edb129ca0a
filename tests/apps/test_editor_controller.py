"""The editor's controller without a window: modes, picking maths, gestures to commands."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.shapes import block, cylinder
from sdeform_apps.editor import interaction as ia
from sdeform_apps.editor.interaction import Changes, Chord, Controller, Mode, Pointer, Selection
from sdeform.mesh import normalised, vertex_face_incidence, vertex_normals
from sdeform_apps.editor.shading import CarriedNormals, headlight
from sdeform_test_support import linked_tee, project_point, tube_with_polyline

CAM = sdeform.Camera.look_at((0.3, 0.2, 6.0), (0.0, 0.0, 0.0), up=(0, 1, 0), fov_y=45.0, width=800, height=600)


def _doc_with_curve(n=4):
    return tube_with_polyline(n)


def _px(point, camera=CAM):
    return project_point(camera, point)


def _events(controller, kind_points, camera=CAM, **mods):
    out = []
    for kind, (x, y) in kind_points:
        out.append(controller.pointer(Pointer(kind, float(x), float(y), camera, **mods)))
    return out


# -- camera and picking maths ---------------------------------------------------


def _look_at_view(eye, target, up):
    f = np.subtract(target, eye) / np.linalg.norm(np.subtract(target, eye))
    r = np.cross(f, up) / np.linalg.norm(np.cross(f, up))
    u = np.cross(r, f)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = r, u, -f
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def _perspective(fov_y, aspect, near=0.1, far=100.0):
    t = 1.0 / np.tan(np.radians(fov_y) / 2)
    p = np.zeros((4, 4))
    p[0, 0], p[1, 1] = t / aspect, t
    p[2, 2], p[2, 3], p[3, 2] = (far + near) / (near - far), 2 * far * near / (near - far), -1.0
    return p


def test_camera_from_opengl_matrices_projects_like_the_gl_pipeline():
    eye, target, up = np.array([2.0, 1.5, 5.0]), np.array([0.2, -0.1, 0.3]), np.array([0.0, 1.0, 0.0])
    view, proj = _look_at_view(eye, target, up), _perspective(40.0, 800 / 600)
    cam = ia.camera_from_matrices(view, proj, 800, 600)
    points = np.random.default_rng(0).normal(scale=0.7, size=(20, 3))
    clip = (proj @ view @ np.c_[points, np.ones(len(points))].T).T
    ndc = clip[:, :2] / clip[:, 3:4]
    gl_px = np.stack([(ndc[:, 0] + 1) * 400, (1 - ndc[:, 1]) * 300], 1)
    px, depth = cam.project(points)
    np.testing.assert_allclose(px, gl_px, atol=1e-8)
    assert np.all(depth > 0)
    assert cam.fov_y == pytest.approx(40.0)


def test_pick_sphere_within_tolerance_and_front_most():
    centers = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -2.0], [1.0, 0.0, 0.0]])
    # Sphere 0 hides sphere 1 (same line of sight, farther): the front one wins.
    p0 = _px(centers[0])
    r_px = ia.pixel_radius(CAM, centers[:1], 0.05)[0]
    assert ia.pick_sphere(CAM, centers, 0.05, p0) == 0
    # A few pixels off the drawn sphere still picks it; far off does not.
    assert ia.pick_sphere(CAM, centers, 0.05, p0 + [r_px + 4.0, 0.0]) == 0
    assert ia.pick_sphere(CAM, centers, 0.05, p0 + [r_px + 12.0, 0.0]) is None
    assert ia.pick_sphere(CAM, centers, 0.05, _px(centers[2]) + [0.0, 2.0]) == 2
    assert ia.pick_sphere(CAM, np.zeros((0, 3)), 0.05, p0) is None


def test_pick_ignores_spheres_behind_the_eye():
    behind = np.array([[0.3, 0.2, 8.0]])  # past the eye at z=6, looking at -z
    for pixel in ([400.0, 300.0], [420.0, 310.0]):
        assert ia.pick_sphere(CAM, behind, 0.5, pixel) is None


def test_drag_target_stays_in_the_plane_facing_the_camera_and_under_the_cursor():
    anchor = np.array([0.4, -0.3, 0.5])
    pixel = _px(anchor) + [37.0, -21.0]
    target = ia.drag_target(CAM, anchor, pixel)
    forward = CAM.basis[2]
    assert (target - anchor) @ forward == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(_px(target), pixel, atol=1e-9)
    np.testing.assert_allclose(ia.drag_target(CAM, anchor, _px(anchor)), anchor, atol=1e-12)


def test_clean_stroke_drops_repeats_only():
    stroke = ia.clean_stroke([[1, 1], [1, 1], [2, 1], [2, 1], [1, 1]])
    np.testing.assert_array_equal(stroke, [[1, 1], [2, 1], [1, 1]])


# -- keys -----------------------------------------------------------------------


def test_key_bindings():
    assert ia.action_for(Chord("z", ctrl=True)) == "undo"
    assert ia.action_for(Chord("z", ctrl=True, shift=True)) == "redo"
    assert ia.action_for(Chord("y", ctrl=True)) == "redo"
    assert ia.action_for(Chord("s", ctrl=True)) == "save"
    assert ia.action_for(Chord("3")) == "mode_edit"
    assert ia.action_for(Chord("3", shift=True)) == "mode_edit"
    assert ia.action_for(Chord("z")) is None
    assert ia.shortcut_of("redo") == "Ctrl+Shift+Z"
    assert ia.window_title("/a/horse.sdeform", True) == "horse.sdeform* - sdeform editor"
    assert ia.window_title(None, False) == "untitled - sdeform editor"


# -- modes and gestures ----------------------------------------------------------


def test_camera_mode_and_alt_leave_the_mouse_to_the_camera():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05)
    ctl.set_mode(Mode.CAMERA)
    consumed, _ = ctl.pointer(Pointer("press", 400, 300, CAM))
    assert not consumed
    ctl.set_mode(Mode.EDIT)
    consumed, _ = ctl.pointer(Pointer("press", 400, 300, CAM, alt=True))
    assert not consumed and not ctl.dragging


def test_edit_click_selects_near_point_and_empty_click_deselects():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    p = _px(doc.curves[cid].control_points[2]) + [3.0, -2.0]
    _events(ctl, [("press", p), ("release", p)])
    assert ctl.selection == Selection(cid, 2)
    assert len(doc.history.commands) == 1  # a click is not an edit
    _events(ctl, [("press", (20, 20)), ("release", (20, 20))])
    assert ctl.selection is None


def test_one_shift_drag_is_one_undo_step_and_lands_under_the_cursor():
    """Shift+drag stretches: the point moves freely (the plain drag turns the bone, test_editor_gizmo)."""
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    rest = doc.positions.copy()
    anchor = doc.curves[cid].control_points[3].copy()
    start = _px(anchor) + [2.0, 1.0]  # grabbed a little off centre
    path = [start + [0.0, -8.0 * i] for i in range(1, 8)]
    _events(ctl, [("press", start)], shift=True)
    for p in path:
        ctl.pointer(Pointer("move", *p, CAM))
        ctl.flush()  # one display frame per move
    _events(ctl, [("release", path[-1])])
    assert len(doc.history.commands) == 2
    moved = doc.curves[cid].control_points[3]
    # The grab offset is kept: the point moved by the cursor's motion, not to the cursor.
    np.testing.assert_allclose(_px(moved), _px(anchor) + (path[-1] - start), atol=1e-6)
    assert not np.allclose(doc.positions, rest)
    doc.undo()
    np.testing.assert_array_equal(doc.positions, rest)
    # A second drag is a second step.
    p = _px(doc.curves[cid].control_points[3])
    _events(ctl, [("press", p), ("move", p + [5, 5]), ("release", p + [10, 10])], shift=True)
    assert len(doc.history.commands) == 2 and doc.history.index == 2


def test_a_carried_childs_point_is_picked_where_it_is_posed_and_lands_under_the_cursor():
    doc, trunk, branch = linked_tee()
    t = np.radians(35)
    doc.rotate_joint(trunk, 0, [[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    cam = sdeform.Camera.look_at((0.0, 0.5, 9.0), (0.0, 0.5, 0.0), fov_y=45.0, width=800, height=600)
    posed = doc.posed_control_points(branch)[3]
    assert np.linalg.norm(posed - doc.curves[branch].control_points[3]) > 0.5  # carried away from rest
    ctl = Controller(doc, point_radius=0.08, mode=Mode.EDIT)
    start = _px(posed, cam)
    _events(ctl, [("press", start), ("move", start + [20, -10]), ("release", start + [40, -20])], camera=cam,
            shift=True)
    assert ctl.selection == Selection(branch, 3)
    np.testing.assert_allclose(_px(doc.posed_control_points(branch)[3], cam), start + [40, -20], atol=1e-6)


def test_moves_faster_than_the_display_are_coalesced_into_the_latest():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    start = _px(doc.curves[cid].control_points[1])
    _events(ctl, [("press", start)], shift=True)
    applied = []
    real_move = doc.move_control_points

    def spy(*args, **kwargs):
        applied.append(args)
        return real_move(*args, **kwargs)

    doc.move_control_points = spy
    for i in range(1, 20):
        ctl.pointer(Pointer("move", start[0] + i, start[1], CAM))
    assert applied == []  # nothing is applied until the frame
    changes = ctl.flush()
    assert len(applied) == 1 and changes.mesh and changes.dragging
    np.testing.assert_allclose(_px(doc.curves[cid].control_points[1]), start + [19, 0], atol=1e-6)
    assert ctl.flush() == Changes()


def test_escape_cancels_a_drag_before_anything_is_applied():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    start = _px(doc.curves[cid].control_points[1])
    _events(ctl, [("press", start), ("move", start + [30, 0])])
    ctl.perform("cancel")
    assert not ctl.dragging and ctl.flush() == Changes()
    assert len(doc.history.commands) == 1


def test_escape_after_applied_moves_puts_the_document_back_where_the_drag_started():
    doc, cid = _doc_with_curve()
    before = doc.positions.copy()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    start = _px(doc.curves[cid].control_points[1])
    _events(ctl, [("press", start), ("move", start + [30, 0])])
    ctl.flush()
    _events(ctl, [("move", start + [60, 10])])
    ctl.flush()
    assert not np.allclose(doc.positions, before)
    changes = ctl.perform("cancel")
    assert changes.mesh and not ctl.dragging
    np.testing.assert_array_equal(doc.positions, before)
    assert len(doc.history.commands) == doc.history.index == 1 and not doc.history.redo_label  # no trace left
    # A finished drag is not undone by a later Escape.
    _events(ctl, [("press", start), ("move", start + [30, 0])])
    ctl.flush()
    _events(ctl, [("release", start + [30, 0])])
    moved = doc.positions.copy()
    ctl.perform("cancel")
    np.testing.assert_array_equal(doc.positions, moved)


def test_escape_puts_back_the_redo_steps_and_the_saved_mark_the_drag_had_dropped(tmp_path):
    """As Blender cancels a transform: the history is exactly as before the drag, not one redo step more."""
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    start = _px(doc.curves[cid].control_points[1])
    _events(ctl, [("press", start), ("move", start + [30, 0]), ("release", start + [30, 0])])
    doc.save(tmp_path / "a.sdeform")
    doc.undo()  # the drag is a redo step now, and the saved state is one step ahead
    before, commands = doc.positions.copy(), list(doc.history.commands)
    ctl.select(None)  # no gizmo in the way: the press grabs the point
    _events(ctl, [("press", start), ("move", start + [0, 40])])
    ctl.flush()
    assert doc.history.redo_label == "" and doc.is_dirty  # the drag's first move dropped them
    ctl.perform("cancel")
    np.testing.assert_array_equal(doc.positions, before)
    assert doc.history.commands == commands and doc.history.index == 1
    doc.redo()
    assert not doc.is_dirty  # the saved state is reachable again


def test_a_new_controller_on_a_document_never_merges_into_an_earlier_drag():
    """Drag tokens are saved with sessions: a reopened document's first drag is a step of its own."""
    doc, cid = _doc_with_curve()
    start = _px(doc.curves[cid].control_points[1])
    for _ in range(2):  # two editor runs on one history (a session saved and reopened)
        ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
        _events(ctl, [("press", start), ("move", start + [30, 0]), ("release", start + [30, 0])])
    assert len(doc.history.commands) == 3  # the curve and two drags


def test_skeleton_strokes_take_the_panels_control_point_count():
    doc = sdeform.Document(block())
    if "skeleton" not in ia.capabilities(doc):
        pytest.skip("the skeleton handle source is not installed")
    ctl = Controller(doc, point_radius=0.05, mode=Mode.SKETCH, n_points=4, skeleton=True)
    xs = np.linspace(-1.6, 1.6, 30)
    stroke = [_px((x, 0.0, 0.5)) for x in xs]
    _events(ctl, [("press", stroke[0])] + [("move", p) for p in stroke[1:-1]] + [("release", stroke[-1])])
    (curve,) = doc.curves.values()
    assert curve.source == "skeleton" and curve.n_points == 4


def test_sketch_stroke_becomes_a_curve_through_the_handle_source():
    doc = sdeform.Document(block())
    if "sketch" not in ia.capabilities(doc):
        pytest.skip("the sketch handle source is not installed")
    ctl = Controller(doc, point_radius=0.05, mode=Mode.SKETCH, n_points=5)
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0, 0, 0), fov_y=45.0, width=800, height=600)
    xs = np.linspace(-1.5, 1.5, 30)
    pixels = cam.project(np.stack([xs, np.zeros_like(xs), np.full_like(xs, 0.5)], 1))[0]
    _events(ctl, [("press", pixels[0])] + [("move", p) for p in pixels[1:-1]] + [("release", pixels[-1])],
            camera=cam)
    assert len(doc.curves) == 1 and ctl.stroke == []
    curve = next(iter(doc.curves.values()))
    assert curve.kind == "surface" and curve.n_points == 5
    assert ctl.selection == Selection(curve.id, None)
    np.testing.assert_allclose(curve.control_points[:, 2], 0.5, atol=1e-6)
    np.testing.assert_allclose(curve.control_points[[0, -1], 0], [-1.5, 1.5], atol=0.05)


def test_new_curves_take_the_frames_field_or_the_librarys_adaptive_count():
    """Frames K 0 (the default) leaves the count to the library (one frame per edge along the curve,
    at least 200); any other value is the count."""
    mesh = cylinder(radius=0.1, length=40.0, segments=6, rings=800)  # 800 rings of edge 0.05 along 40
    doc = sdeform.Document(mesh)
    ctl = Controller(doc, point_radius=0.05)
    assert ctl.n_frames == 0
    points = [[-20.1, 0, 0], [0, 0, 0], [20.1, 0, 0]]
    ctl.add_handle("polyline", points=points)
    ctl.n_frames = 150
    ctl.add_handle("polyline", points=points)
    counts = [c.n_frames for c in doc.curves.values()]
    assert counts[0] > 400 and counts[1] == 150


def test_shift_stroke_makes_a_skeleton_curve():
    doc = sdeform.Document(cylinder(radius=0.5, length=4.0, segments=32, rings=64))
    if "skeleton" not in ia.capabilities(doc):
        pytest.skip("the skeleton handle source is not installed")
    ctl = Controller(doc, point_radius=0.05, mode=Mode.SKETCH)
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0, 0, 0), fov_y=45.0, width=800, height=600)
    xs = np.linspace(-1.5, 1.5, 30)
    pixels = cam.project(np.stack([xs, np.zeros_like(xs), np.full_like(xs, 0.5)], 1))[0]
    _events(ctl, [("press", pixels[0])] + [("move", p) for p in pixels[1:]] + [("release", pixels[-1])],
            camera=cam, shift=True)
    curve = next(iter(doc.curves.values()))
    assert curve.kind == "skeleton"
    # Skeleton control points sit on the tube's axis, inside the surface.
    assert np.abs(curve.control_points[:, 1:]).max() < 0.1


def test_a_stroke_over_nothing_reports_the_error_and_changes_nothing():
    doc = sdeform.Document(block())
    if "sketch" not in ia.capabilities(doc):
        pytest.skip("the sketch handle source is not installed")
    errors = []
    ctl = Controller(doc, point_radius=0.05, mode=Mode.SKETCH, on_error=lambda title, exc: errors.append(exc))
    _events(ctl, [("press", (5, 5)), ("move", (40, 8)), ("release", (90, 10))])
    assert len(doc.curves) == 0 and len(doc.history.commands) == 0
    assert len(errors) == 1 and isinstance(errors[0], sdeform.SdeformError)
    assert ctl.message


def test_a_click_in_sketch_mode_is_too_short_for_a_curve():
    doc = sdeform.Document(block())
    ctl = Controller(doc, point_radius=0.05, mode=Mode.SKETCH)
    _events(ctl, [("press", (400, 300)), ("release", (400, 300))])
    assert len(doc.history.commands) == 0 and "short" in ctl.message


def test_numeric_entry_sets_the_documents_values_one_step_each_and_needs_a_point():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    assert ctl.set_twist(30.0) == Changes(panel=True)  # nothing selected
    assert ctl.selected_values() is None and len(doc.history.commands) == 1
    ctl.select(Selection(cid, 3))
    ctl.set_twist(45.0)
    ctl.spread = 2.0
    ctl.set_scale(1.5, axis="v")
    ctl.set_scale(0.5, axis="w")
    ctl.set_position(1, 0.25)
    assert len(doc.history.commands) == 5  # one step per value typed
    curve = doc.curves[cid]
    assert curve.twist[3] == pytest.approx(np.radians(45.0))
    assert curve.scale[3].tolist() == [1.5, 0.5, 1.0] and curve.scale_spread[3] == 2.0
    values = ctl.selected_values()
    assert values["twist"] == pytest.approx(45.0) and (values["scale_v"], values["scale_w"]) == (1.5, 0.5)
    np.testing.assert_allclose(values["position"], [1.5, 0.25, 0.0], atol=1e-12)
    np.testing.assert_allclose(doc.posed_control_points(cid)[3], values["position"])
    # Shown values are the document's after undo, too.
    doc.undo()
    np.testing.assert_allclose(ctl.selected_values()["position"], [1.5, 0.0, 0.0], atol=1e-12)
    # A refused value leaves everything as it was and says why.
    before = doc.positions.copy()
    changes = ctl.set_scale(-1.0)
    assert changes.panel and "scale factor" in ctl.message
    np.testing.assert_array_equal(doc.positions, before)


def test_turn_by_a_typed_angle_turns_the_part_beyond_the_point_keeping_lengths():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 1))
    before = doc.posed_control_points(cid)
    ctl.turn([0, 0, 1], 90.0)
    after = doc.posed_control_points(cid)
    np.testing.assert_allclose(after[:2], before[:2], atol=1e-12)
    np.testing.assert_allclose(after[2], before[1] + [0, 1.0, 0], atol=1e-9)  # +x turned to +y
    assert ctl.turn([0, 0, 1], 0.0) == Changes() and len(doc.history.commands) == 2


def test_history_lists_every_step_numbered_and_jumps_there():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 2))
    rest = doc.positions.copy()
    ctl.set_twist(30.0)
    twisted = doc.positions.copy()
    ctl.set_scale(2.0)
    assert ctl.history_entries() == ["0  Original mesh", "1  Add polyline handle", "2  Twist curve 1",
                                     "3  Scale curve 1"]
    changes = ctl.jump_to(1)
    assert changes.mesh and doc.history.index == 1
    np.testing.assert_array_equal(doc.positions, rest)
    ctl.jump_to(2)
    np.testing.assert_array_equal(doc.positions, twisted)
    ctl.jump_to(0)
    assert not doc.curves and ctl.selection is None
    ctl.jump_to(3)
    assert doc.history.index == 3 and doc.curves[cid].scale[2].tolist() == [2.0, 2.0, 1.0]
    assert ctl.jump_to(7) == Changes() and ctl.jump_to(3) == Changes()
    ctl.undo()
    assert ctl.message == "Undo: Scale curve 1 (now at step 2)"  # the history panel's numbering


def test_undo_redo_and_delete_keep_the_selection_valid():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 1))
    changes = ctl.perform("delete_curve")
    assert changes.mesh and len(doc.curves) == 0 and ctl.selection is None
    ctl.perform("undo")
    assert len(doc.curves) == 1
    ctl.select(Selection(cid, 1))
    ctl.perform("undo")  # removes the curve itself
    assert len(doc.curves) == 0 and ctl.selection is None
    ctl.perform("redo")
    assert len(doc.curves) == 1
    assert ctl.perform("undo").panel and "Undo" in ctl.message
    assert ctl.perform("save") is None  # the window's business


def test_mode_switch_cancels_a_gesture_and_changes_the_hint():
    doc, cid = _doc_with_curve()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.SKETCH)
    _events(ctl, [("press", (100, 100)), ("move", (140, 100))])
    assert ctl.dragging and ctl.stroke
    ctl.perform("mode_edit")
    assert ctl.mode is Mode.EDIT and not ctl.dragging and ctl.stroke == []
    assert ctl.hint().startswith("Edit")
    assert len(doc.history.commands) == 1


def test_link_mode_links_points_of_two_curves():
    mesh = cylinder(radius=0.5, length=4.0, segments=24, rings=48)
    doc = sdeform.Document(mesh)
    if "link" not in ia.capabilities(doc):
        pytest.skip("Document.link is not available")
    (a,) = doc.add_handle("polyline", points=[[-1.8, 0, 0], [-1.0, 0, 0], [-0.2, 0, 0]])
    (b,) = doc.add_handle("polyline", points=[[0.2, 0, 0], [1.0, 0, 0], [1.8, 0, 0]])
    ctl = Controller(doc, point_radius=0.05, mode=Mode.LINK)
    pa, pb = _px(doc.curves[a].control_points[2]), _px(doc.curves[b].control_points[0])
    _events(ctl, [("press", pa), ("release", pa)])
    assert ctl.link_first == (a, 2) and len(doc.history.commands) == 2
    _events(ctl, [("press", pb), ("release", pb)])
    assert ctl.link_first is None
    assert len(doc.history.commands) == 3
    assert doc.links  # the link is in the document
    if "merge_curves" in ia.capabilities(doc):
        changes = ctl.perform("merge_curves")
        assert changes.mesh and len(doc.curves) == 1
        merged = next(iter(doc.curves.values()))
        assert ctl.selection == Selection(merged.id, None)
        assert merged.n_points >= 5  # both curves' points, the shared end once or twice
        doc.undo()
        assert set(doc.curves) == {a, b}


def test_capabilities_follow_the_installed_library():
    doc, _ = _doc_with_curve()
    features = ia.capabilities(doc)
    assert "polyline" in features
    assert ("save" in features) == callable(getattr(doc, "save", None))


# -- shading ----------------------------------------------------------------------


def test_carried_normals_match_exact_normals_after_a_bend():
    mesh = cylinder(radius=0.5, length=4.0, segments=48, rings=96)
    doc = sdeform.Document(mesh)
    (cid,) = doc.add_handle("polyline", points=[[-1.8, 0, 0], [-0.6, 0, 0], [0.6, 0, 0], [1.8, 0, 0]])
    incidence = vertex_face_incidence(mesh.faces, mesh.n_vertices)
    rest_normals = vertex_normals(mesh.vertices, mesh.faces, incidence)
    carried = CarriedNormals(doc, rest_normals)
    carried.prepare()
    doc.move_control_points(cid, {3: (1.2, 1.2, 0.0)})
    positions = doc.positions
    exact = vertex_normals(positions, mesh.faces, incidence)
    got = normalised(carried())
    side = np.abs(mesh.vertices[:, 0]) < 1.9  # the tube wall, away from the caps' rims
    cosine = np.einsum("ij,ij->i", got[side], exact[side])
    assert np.median(cosine) > 0.999 and np.percentile(cosine, 1) > 0.98
    # Without any edit the carried normals are the rest normals.
    doc.undo()
    np.testing.assert_allclose(carried(), rest_normals, atol=1e-6)


def test_headlight_is_brightest_facing_the_eye_and_two_sided():
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    colours = headlight(normals, (0.0, 0.0, -1.0), np.array([0.5, 0.5, 0.5]))
    assert colours[0, 0] == pytest.approx(colours[1, 0])
    assert colours[0, 0] > colours[2, 0] > 0


@pytest.mark.parametrize("per_vertex", [False, True])
def test_compiled_headlight_gives_the_numpy_colours(per_vertex):
    """The one-pass compiled headlight (large meshes) and numpy's agree, one albedo or one a vertex,
    unit normals or not, zero normals shading as ambient; both C-ordered float32."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(3)
    normals = rng.normal(size=(500, 3)) * rng.uniform(0.2, 3.0, size=(500, 1))
    normals[:4] = 0.0
    albedo = rng.uniform(size=(500, 3)) if per_vertex else np.array([0.78, 0.74, 0.68])
    compiled = headlight(normals, (0.3, -0.2, -0.9), albedo, compiled=True)
    plain = headlight(normals, (0.3, -0.2, -0.9), albedo, compiled=False)
    assert compiled.dtype == plain.dtype == np.float32
    assert compiled.flags.c_contiguous and plain.flags.c_contiguous
    np.testing.assert_allclose(compiled, plain, atol=2e-6)
    np.testing.assert_allclose(plain[:4], np.clip(0.22 * np.broadcast_to(albedo, (500, 3))[:4], 0, 1), atol=1e-6)
    assert np.ptp(plain[4:, 0]) > 0.3  # the light really varies with the normals


@pytest.mark.parametrize("per_vertex", [False, True])
def test_the_upload_pass_writes_float32_positions_and_the_headlight_colours(per_vertex, monkeypatch):
    """The editor's per-event pass (compiled above ``COMPILED_FROM`` vertices, in pieces shared with a
    helper thread): positions rounded to float32 exactly as numpy rounds them, colours as the
    headlight's, on one and on two threads."""
    pytest.importorskip("numba")
    from sdeform import threads
    from sdeform_apps.editor import shading

    n = shading.COMPILED_FROM + 1001
    rng = np.random.default_rng(5)
    positions = rng.normal(size=(n, 3)) * 1e3
    normals = (rng.normal(size=(n, 3)) * rng.uniform(0.2, 3.0, size=(n, 1))).astype(np.float32)
    albedo = rng.uniform(size=(n, 3)) if per_vertex else np.array([0.78, 0.74, 0.68])
    monkeypatch.setattr(threads, "MIN_PIECE", 1000)
    before = threads.count()
    try:
        for count in (1, 2):
            threads.set_count(count)
            p_out, c_out = np.full((n, 3), np.nan, np.float32), np.full((n, 3), np.nan, np.float32)
            shading.shade_for_upload(positions, normals, (0.3, -0.2, -0.9), albedo, p_out, c_out)
            assert np.array_equal(p_out, positions.astype(np.float32))
            np.testing.assert_allclose(c_out, headlight(normals, (0.3, -0.2, -0.9), albedo, compiled=False),
                                       atol=2e-6)
    finally:
        threads.set_count(before)


# -- suggestive-contour lines shown before they are curves -----------------------------------------


def _bumpy_sphere():
    sphere = sdeform.Mesh(*_icosphere(4))
    v = sphere.vertices
    return sphere.with_vertices(v * (1 + 0.12 * np.sin(6 * v[:, :1]) * np.cos(6 * v[:, 1:2]) * np.sin(6 * v[:, 2:])))


def _icosphere(subdivisions):
    import open3d as o3d

    ico = o3d.geometry.TriangleMesh.create_icosahedron(1.0).subdivide_loop(subdivisions)
    v = np.asarray(ico.vertices)
    return v / np.linalg.norm(v, axis=1, keepdims=True), np.asarray(ico.triangles)


#: The view the bumpy sphere's lines are found from (eight lines, the silhouette loop first).
LINES_VIEW = sdeform.Camera.look_at((0.3, 0.4, 4.0), (0, 0, 0))


@pytest.fixture
def lines_controller():
    """A controller on a bumpy sphere, with the suggestive-contours source (skips without it)."""
    pytest.importorskip("open3d")
    ctl = Controller(sdeform.Document(_bumpy_sphere()))
    if "suggestive-contours" not in ctl.features:
        pytest.skip("the suggestive-contours source is not installed")
    return ctl


def test_contour_lines_are_shown_dropped_by_a_click_and_made_into_curves_from_their_view(lines_controller):
    ctl = lines_controller
    doc = ctl.doc
    found_in = LINES_VIEW
    ctl.find_contours(found_in)
    preview = ctl.contours
    assert preview is not None and len(preview.lines) >= 3 and not doc.curves  # shown, nothing made yet
    assert ctl.hint().startswith("Lines:")
    # a click on line 1 drops it, a second click brings it back, a click on nothing changes nothing
    target = preview.lines[1][len(preview.lines[1]) // 2]
    click = _px(target, found_in)
    assert preview.line_at(found_in, click) == 1
    _events(ctl, [("press", click), ("release", click)], camera=found_in)
    assert preview.dropped == {1} and not doc.curves
    _events(ctl, [("press", click), ("release", click)], camera=found_in)
    assert preview.dropped == set()
    _events(ctl, [("press", (2, 2)), ("release", (2, 2))], camera=found_in)
    assert preview.dropped == set() and doc.history.index == 0
    _events(ctl, [("press", click), ("release", click)], camera=found_in)
    # the view moves on; the curves still come from the view the lines were found in, line 1 left out
    ctl.make_contour_curves()
    assert ctl.contours is None
    made = sorted(doc.curves)
    assert len(made) == len(preview.lines) - 1 and doc.history.undo_label.startswith("Add suggestive")
    reference = sdeform.Document(_bumpy_sphere())
    ids = reference.add_handle("suggestive-contours", camera=found_in, exclude=[1])
    for a, b in zip(made, ids):
        assert np.array_equal(doc.curves[a].control_points, reference.curves[b].control_points)
    doc.undo()
    assert not doc.curves  # one undo step


def test_discarding_the_lines_makes_nothing_and_dropping_every_line_is_refused(lines_controller):
    ctl = lines_controller
    doc = ctl.doc
    ctl.find_contours(LINES_VIEW)
    for i in range(len(ctl.contours.lines)):
        ctl.contours.toggle(i)
    ctl.make_contour_curves()
    assert ctl.contours is not None and not doc.curves and "Every line is dropped" in ctl.message
    ctl.discard_contours()
    assert ctl.contours is None and not doc.curves and doc.history.index == 0


def test_link_mode_says_which_curve_hangs_from_which():
    """Two curves linked end to end: the one made later hangs whatever the click order, and the
    status message says so when the clicks suggested the other way round."""
    mesh = cylinder(radius=0.5, length=4.0, segments=24, rings=48)
    doc = sdeform.Document(mesh)
    (a,) = doc.add_handle("polyline", points=[[-1.8, 0, 0], [-1.0, 0, 0], [-0.2, 0, 0]])
    (b,) = doc.add_handle("polyline", points=[[0.2, 0, 0], [1.0, 0, 0], [1.8, 0, 0]])
    ctl = Controller(doc, point_radius=0.05, mode=Mode.LINK)
    pa, pb = _px(doc.curves[a].control_points[2]), _px(doc.curves[b].control_points[0])
    _events(ctl, [("press", pb), ("release", pb)])  # the later curve first: it hangs, as clicked
    _events(ctl, [("press", pa), ("release", pa)])
    assert ctl.message == f"Linked: curve {b} now hangs from curve {a} at its point 2"
    doc.undo()
    _events(ctl, [("press", pa), ("release", pa)])  # the earlier curve first: it still does not hang
    _events(ctl, [("press", pb), ("release", pb)])
    assert ctl.message.startswith(f"Linked: curve {b} now hangs from curve {a} at its point 2 (")
    assert "sketch the trunk before the limbs" in ctl.message
