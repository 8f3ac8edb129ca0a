"""The viewport gizmos without a window: their maths, picking, and drags turned into Document commands."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform_test_support import project_point, tube_with_polyline
from sdeform_apps.editor import gizmo as gz
from sdeform_apps.editor.interaction import Controller, Mode, Pointer, Selection

SIDE = sdeform.Camera.look_at((0.3, 0.2, 6.0), (0.0, 0.0, 0.0), up=(0, 1, 0), fov_y=45.0, width=800, height=600)
#: Looking along the curve (the x axis) from the side it starts: the twist ring is seen face-on.
ALONG = sdeform.Camera.look_at((-7.0, 0.4, 0.3), (0.0, 0.0, 0.0), up=(0, 1, 0), fov_y=45.0, width=800, height=600)


def _doc():
    return tube_with_polyline(4)


def _px(point, camera=SIDE):
    return project_point(camera, point)


def _drag(ctl, path, camera=SIDE, **mods):
    """press, moves (one display frame each), release."""
    ctl.pointer(Pointer("press", *path[0], camera, **mods))
    for p in path[1:]:
        ctl.pointer(Pointer("move", *p, camera, **mods))
        ctl.flush()
    ctl.pointer(Pointer("release", *path[-1], camera, **mods))


def _lengths(points):
    return np.linalg.norm(np.diff(points, axis=0), axis=1)


# -- maths ------------------------------------------------------------------------


@pytest.mark.parametrize("a, b", [((1, 0, 0), (0, 1, 0)), ((1, 2, 3), (-2, 0.5, 1)), ((0, 0, 1), (0, 0, -1)),
                                  ((1, 1, 0), (2, 2, 0))])
def test_rotation_between_turns_a_onto_b_and_is_a_rotation(a, b):
    R = gz.rotation_between(a, b)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ (np.asarray(a) / np.linalg.norm(a)), np.asarray(b) / np.linalg.norm(b),
                               atol=1e-12)


def test_view_rotation_turns_the_screen_the_way_screen_angles_count():
    center = np.zeros(3)
    point = np.array([1.0, 0.3, 0.0])
    turned = gz.view_rotation(SIDE, np.radians(30)) @ point
    before = gz.screen_angle(SIDE, center, _px(point))
    after = gz.screen_angle(SIDE, center, _px(turned))
    assert np.degrees(gz.unwrap(after, before) - before) == pytest.approx(30.0, abs=1e-6)


def test_unwrap_keeps_a_drag_turning_past_half_a_turn():
    assert gz.unwrap(-np.pi + 0.1, np.pi - 0.1) == pytest.approx(np.pi + 0.1)


def test_gizmo_sits_on_the_posed_point_with_the_frame_axes_and_a_fixed_screen_size():
    doc, cid = _doc()
    g = gz.gizmo_for(doc, cid, 1, SIDE)
    np.testing.assert_allclose(g.center, doc.posed_control_points(cid)[1])
    np.testing.assert_allclose(abs(g.u @ [1, 0, 0]), 1.0, atol=1e-6)  # along the curve
    np.testing.assert_allclose([g.u @ g.v, g.u @ g.w, g.v @ g.w], 0.0, atol=1e-9)
    ring = SIDE.project(g.rotate_ring())[0]
    radius = np.linalg.norm(ring - _px(g.center), axis=1)
    np.testing.assert_allclose(radius, gz.RING_PX, rtol=0.02)
    assert not gz.gizmo_for(doc, cid, 3, SIDE).rotate  # nothing beyond the last point to turn


def test_picking_finds_each_part_and_nothing_away_from_them():
    doc, cid = _doc()
    g = gz.gizmo_for(doc, cid, 1, ALONG)
    c = _px(g.center, ALONG)
    for part in ("scale_v", "scale_w", "scale_both"):
        assert gz.pick_gizmo(g, ALONG, _px(g.handle(part), ALONG) + [2, -1]) == part
    side = gz.gizmo_for(doc, cid, 1, SIDE)
    assert gz.pick_gizmo(side, SIDE, _px(side.handle("scale_u"), SIDE) + [2, -1]) == "scale_u"
    assert gz.pick_gizmo(g, ALONG, _px(g.twist_ring()[40], ALONG)) == "twist"
    assert gz.pick_gizmo(g, ALONG, _px(g.rotate_ring()[10], ALONG) + [1, 1]) == "rotate"
    assert gz.pick_gizmo(g, ALONG, c + [0.3 * gz.RING_PX, 0.1 * gz.RING_PX]) is None
    assert gz.pick_gizmo(g, ALONG, c + [3 * gz.RING_PX, 0]) is None


# -- drags through the controller ----------------------------------------------------


def test_dragging_a_bones_end_turns_it_about_its_joint_keeping_every_length():
    doc, cid = _doc()
    rest_lengths = _lengths(doc.posed_control_points(cid))
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    start = _px(doc.posed_control_points(cid)[2])
    path = [start + [0, -10.0 * i] for i in range(8)]
    _drag(ctl, path)
    posed = doc.posed_control_points(cid)
    np.testing.assert_allclose(_lengths(posed), rest_lengths, atol=1e-6)
    np.testing.assert_allclose(posed[:2], np.stack([[-1.5, 0, 0], [-0.5, 0, 0]]), atol=1e-12)  # joint stays
    # The bone points at where the cursor is (on screen).
    direction = _px(posed[2]) - _px(posed[1])
    wanted = path[-1] - _px(posed[1])
    cos = direction @ wanted / (np.linalg.norm(direction) * np.linalg.norm(wanted))
    assert cos > 0.9999
    assert len(doc.history.commands) == 2 and doc.history.undo_label.startswith("Turn curve")
    doc.undo()
    np.testing.assert_allclose(doc.posed_control_points(cid)[2], [0.5, 0, 0], atol=1e-12)


def test_the_first_point_has_no_joint_and_moves():
    doc, cid = _doc()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    start = _px(doc.posed_control_points(cid)[0])
    _drag(ctl, [start, start + [0, -20], start + [0, -40]])
    np.testing.assert_allclose(_px(doc.posed_control_points(cid)[0]), start + [0, -40], atol=1e-6)


def test_rotate_ring_turns_the_part_beyond_the_point_about_it_in_the_view_plane():
    doc, cid = _doc()
    before = doc.posed_control_points(cid)
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 1))
    g = ctl.gizmo(SIDE)
    c = _px(g.center)
    ring = SIDE.project(g.rotate_ring())[0]
    grab = ring[int(np.argmin(np.linalg.norm(ring - (c + [0, -gz.RING_PX]), axis=1)))]  # top of the ring
    a0 = np.arctan2(*(grab - c)[::-1])
    path = [c + gz.RING_PX * np.array([np.cos(a0 + t), np.sin(a0 + t)]) for t in np.radians(np.linspace(0, 50, 6))]
    _drag(ctl, path)
    after = doc.posed_control_points(cid)
    np.testing.assert_allclose(_lengths(after), _lengths(before), atol=1e-9)
    np.testing.assert_allclose(after[:2], before[:2], atol=1e-12)
    # 50 degrees swept on screen round the point is 50 degrees about the view axis through it.
    R = gz.axis_angle(SIDE.basis[2], np.radians(50))
    np.testing.assert_allclose(after[2:], (before[2:] - before[1]) @ R.T + before[1], atol=1e-9)
    assert len(doc.history.commands) == 2  # one undo step


def test_twist_ring_twists_by_the_angle_swept_in_its_plane():
    doc, cid = _doc()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 1))
    g = ctl.gizmo(ALONG)
    ring = g.twist_ring(72)  # 5 degrees apart
    path = [_px(ring[i], ALONG) for i in range(0, 13)]  # 0 -> 60 degrees from v towards w
    _drag(ctl, path, camera=ALONG)
    assert np.degrees(doc.curves[cid].twist[1]) == pytest.approx(60.0, abs=1e-6)
    assert len(doc.history.commands) == 2 and doc.history.undo_label.startswith("Twist")


def test_twist_ring_seen_edge_on_still_twists_along_its_tangent():
    doc, cid = _doc()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 1))
    g = ctl.gizmo(SIDE)
    grab = _px(g.twist_ring()[48], SIDE)  # -w side, seen edge-on from the side (away from the handles)
    assert gz.pick_gizmo(g, SIDE, grab) == "twist"
    _drag(ctl, [grab, grab + [0, 15], grab + [0, 30]])
    assert abs(doc.curves[cid].twist[1]) > np.radians(5)


@pytest.mark.parametrize("part, expected", [("scale_v", (2.0, 1.0, 1.0)), ("scale_w", (1.0, 2.0, 1.0)),
                                            ("scale_both", (2.0, 2.0, 1.0)), ("scale_u", (1.0, 1.0, 2.0))])
def test_scale_handles_scale_their_axes(part, expected):
    doc, cid = _doc()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 1))
    camera = SIDE if part == "scale_u" else ALONG  # the u handle points along the curve: seen from the side
    g = ctl.gizmo(camera)
    c, h = _px(g.center, camera), _px(g.handle(part), camera)
    _drag(ctl, [h, c + 1.5 * (h - c), c + 2.0 * (h - c)], camera=camera)
    np.testing.assert_allclose(doc.curves[cid].scale[1], expected, atol=1e-9)
    assert len(doc.history.commands) == 2


def test_both_handle_keeps_unequal_axes_in_proportion_in_one_step():
    doc, cid = _doc()
    doc.set_scale(cid, 1, 1.5, axis="v")
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 1))
    g = ctl.gizmo(ALONG)
    c, h = _px(g.center, ALONG), _px(g.handle("scale_both"), ALONG)
    _drag(ctl, [h, c + 2.0 * (h - c)], camera=ALONG)
    np.testing.assert_allclose(doc.curves[cid].scale[1], (3.0, 2.0, 1.0), atol=1e-9)
    assert len(doc.history.commands) == 3


def test_escape_mid_gizmo_drag_leaves_the_document_as_it_was():
    doc, cid = _doc()
    before = doc.positions.copy()
    ctl = Controller(doc, point_radius=0.05, mode=Mode.EDIT)
    ctl.select(Selection(cid, 1))
    g = ctl.gizmo(ALONG)
    c, h = _px(g.center, ALONG), _px(g.handle("scale_v"), ALONG)
    ctl.pointer(Pointer("press", *h, ALONG))
    ctl.pointer(Pointer("move", *(c + 2 * (h - c)), ALONG))
    ctl.flush()
    assert not np.array_equal(doc.positions, before)
    ctl.perform("cancel")
    np.testing.assert_array_equal(doc.positions, before)
    assert not ctl.dragging and ctl.active_part is None
