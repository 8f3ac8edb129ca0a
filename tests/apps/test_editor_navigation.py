"""The editor's navigation and input pacing without a window: Blender bindings, turntable maths,
coalesced motion, the up-axis guess and the input-to-picture meter."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.shapes import block
from sdeform_apps.editor.keys import Chord, action_for
from sdeform_apps.editor.latency import LatencyMeter
from sdeform_apps.editor.overlay import depth_buffer, hidden, link_segments, to_front
from sdeform_apps.editor.navigation import (NavigationError, NavigationInput, OrbitView, drag_navigation,
                                            guess_up_axis, model_axes, opening_view, up_axis_from_name)
from sdeform_test_support import model_path


def _rotated(vertices, up):
    """``vertices`` of a y-up model turned so its up is ``up`` (one of +x, +z)."""
    if np.allclose(up, (0, 0, 1)):
        return vertices[:, [0, 2, 1]] * np.array([1, -1, 1])
    return vertices[:, [1, 0, 2]] * np.array([1, -1, 1])


def _standing_table():
    """A four-legged figure, y up: a round body on four thin legs (its base: four feet far apart)."""
    parts = []
    rng = np.random.default_rng(0)
    body = rng.normal(size=(4000, 3))
    body = body / np.linalg.norm(body, axis=1, keepdims=True) * [1.0, 0.35, 0.6] + [0.0, 1.3, 0.0]
    parts.append(body)
    for x in (-0.7, 0.7):
        for z in (-0.5, 0.5):
            leg = rng.uniform([x - 0.03, 0.0, z - 0.03], [x + 0.03, 0.95, z + 0.03], (800, 3))
            parts.append(leg)
    return np.concatenate(parts)


# -- up axis ---------------------------------------------------------------------


def test_a_standing_table_is_guessed_upright_however_it_is_stored():
    table = _standing_table()
    assert np.array_equal(guess_up_axis(table), [0, 1, 0])
    assert np.array_equal(guess_up_axis(_rotated(table, (0, 0, 1))), [0, 0, 1])
    assert np.array_equal(guess_up_axis(_rotated(table, (1, 0, 0))), [1, 0, 0])


def test_a_box_keeps_y_up():
    assert np.array_equal(guess_up_axis(block().vertices), [0, 1, 0])


def test_the_horse_stands_on_z():
    horse = sdeform.load_mesh(model_path("horse.ply"))
    assert np.array_equal(guess_up_axis(horse.vertices), [0, 0, 1])


def test_up_can_be_named_and_a_wrong_name_says_what_is_allowed():
    v = _standing_table()
    assert np.array_equal(up_axis_from_name("-z", v), [0, 0, -1])
    assert np.array_equal(up_axis_from_name("auto", v), [0, 1, 0])
    with pytest.raises(NavigationError, match="--up must be one of"):
        up_axis_from_name("up", v)


@pytest.mark.parametrize("up", [(0, 1, 0), (0, 0, 1), (1, 0, 0), (0, -1, 0), (0, 0, -1)])
def test_model_axes_are_right_handed_with_z_up(up):
    axes = model_axes(np.array(up, dtype=float))
    assert np.allclose(axes @ axes.T, np.eye(3))
    assert np.allclose(np.cross(axes[0], axes[1]), axes[2])
    assert np.allclose(axes[2], up)


# -- the turntable camera ----------------------------------------------------------


def _view(up=(0, 0, 1)):
    return OrbitView(np.zeros(3), 5.0, model_axes(np.array(up, dtype=float)), radius=1.0)


def test_numpad_views_look_along_blenders_axes():
    view = _view()
    view.view("front")  # numpad 1: from -Y
    assert np.allclose(view.eye(), [0, -5, 0])
    assert np.allclose(view.screen_up(), [0, 0, 1])
    view.view("right")  # numpad 3: from +X
    assert np.allclose(view.eye(), [5, 0, 0])
    view.view("top")  # numpad 7: from +Z, +Y up on screen
    assert np.allclose(view.eye(), [0, 0, 5])
    assert np.allclose(view.screen_up(), [0, 1, 0])
    cam = view.camera(800, 600)  # a valid camera looking straight down
    assert np.allclose(cam.basis[2], [0, 0, -1])


def test_a_y_up_model_is_seen_from_plus_z_in_front_view():
    view = _view(up=(0, 1, 0))
    view.view("front")
    assert np.allclose(view.eye(), [0, 0, 5])
    assert np.allclose(view.screen_up(), [0, 1, 0])


def test_orbit_turns_about_the_up_axis_keeping_distance_and_up():
    view = _view()
    view.view("front")
    view.orbit(100, 0)  # drag right: the eye goes round to the model's left (-X)
    eye = view.eye()
    assert np.isclose(np.linalg.norm(eye), 5.0)
    assert np.isclose(eye[2], 0.0) and eye[0] < 0
    assert np.isclose(np.degrees(np.arctan2(-eye[0], -eye[1])), 40.0)
    view.orbit(0, 1000)  # far down: tilts until looking straight down, never over the top
    assert np.isclose(view.pitch, np.pi / 2)


def test_pan_moves_the_target_with_the_cursor():
    view = _view()
    view.view("front")
    cam = view.camera(800, 600)
    before = cam.project(np.zeros((1, 3)))[0][0]
    view.pan(40, -25, 600)
    after = view.camera(800, 600).project(np.zeros((1, 3)))[0][0]
    assert np.allclose(after - before, [40, -25], atol=1e-6)


def test_wheel_forward_zooms_in_and_ctrl_middle_up_zooms_in():
    view = _view()
    view.zoom(1)
    assert view.distance < 5.0
    d = view.distance
    view.zoom_drag(-50)
    assert view.distance < d
    view.zoom(-1)
    view.zoom(-100)  # never beyond a hundred radii
    assert view.distance <= 100.0


def test_ortho_keeps_the_size_at_the_target():
    view = _view()
    p = np.array([[0.5, 0.0, 0.3]])
    cam = view.camera(800, 600)
    view.ortho = True
    ortho = view.camera(800, 600)
    assert np.allclose(ortho.project(np.zeros((1, 3)))[0], cam.project(np.zeros((1, 3)))[0])
    # Nearly parallel: a point's pixel barely depends on its depth.
    near, far = ortho.project(p)[0][0], ortho.project(p + [0, 0.5, 0])[0][0]
    assert np.linalg.norm(near - far) < 0.02 * np.linalg.norm(near - [400, 300])
    n, f = view.near_far()
    assert 0 < n < np.linalg.norm(view.eye()) - 1.0 < f


def test_the_model_opens_upright_framed_and_from_its_side():
    table = _rotated(_standing_table(), (0, 0, 1))  # stored z up, long along x
    view = opening_view(table, guess_up_axis(table))
    cam = view.camera(800, 600)
    assert cam.basis[1][2] > 0.9  # up on screen is the model's up
    assert abs(cam.basis[2][1]) > abs(cam.basis[2][0])  # looking across the thin axis (y)
    pixels, depth = cam.project(table)
    assert (depth > 0).all()
    assert pixels.min() > -1 and pixels[:, 0].max() < 800 and pixels[:, 1].max() < 600


def test_frame_centres_the_point():
    view = _view()
    view.frame([1.0, 2.0, 3.0], 0.1)
    px = view.camera(800, 600).project(np.array([[1.0, 2.0, 3.0]]))[0][0]
    assert np.allclose(px, [400, 300])
    assert view.distance < 1.0


# -- bindings ----------------------------------------------------------------------


@pytest.mark.parametrize("button, shift, ctrl, alt, camera_mode, expected", [
    ("middle", False, False, False, False, "orbit"),
    ("middle", True, False, False, False, "pan"),
    ("middle", False, True, False, False, "zoom"),
    ("left", False, False, True, False, "orbit"),
    ("left", False, False, False, False, None),  # the mode's tool
    ("left", False, False, False, True, "orbit"),
    ("right", False, False, False, False, "pan"),
])
def test_blender_mouse_bindings(button, shift, ctrl, alt, camera_mode, expected):
    assert drag_navigation(button, shift, ctrl, alt, camera_mode) == expected


def test_escape_cancels_and_only_ctrl_q_quits():
    assert action_for(Chord("escape")) == "cancel"
    assert action_for(Chord("q", ctrl=True)) == "quit"
    assert action_for(Chord("q")) is None
    assert action_for(Chord("f")) == "frame_selected"
    assert action_for(Chord("period")) == "frame_selected"


# -- coalescing ----------------------------------------------------------------------


def test_a_hundred_motion_events_turn_the_camera_once_to_where_the_last_put_it():
    one_by_one, coalesced = _view(), _view()
    nav = NavigationInput()
    nav.press("orbit", 100, 100)
    step = NavigationInput()
    step.press("orbit", 100, 100)
    for i in range(1, 101):
        x, y = 100 + 3 * i, 100 + (i % 7)
        nav.move(x, y, now=float(i))
        step.move(x, y, now=float(i))
        step.apply(one_by_one, 600)
    events, first = nav.apply(coalesced, 600)
    assert events == 100 and first == 1.0
    assert np.allclose(coalesced.eye(), one_by_one.eye())
    assert not nav.pending and nav.apply(coalesced, 600) == (0, None)


def test_escape_drops_motion_not_yet_applied():
    view, nav = _view(), NavigationInput()
    nav.press("orbit", 0, 0)
    nav.move(50, 0, now=0.0)
    nav.cancel()
    nav.move(80, 0, now=0.1)  # after Escape the drag is over
    nav.apply(view, 600)
    assert np.allclose(view.eye(), _view().eye())


def test_pending_motion_of_an_orbit_is_not_replayed_as_a_pan():
    view, nav = _view(), NavigationInput()
    nav.press("orbit", 0, 0)
    nav.move(30, 0, now=0.0)
    nav.release()
    nav.press("pan", 30, 0)  # before any frame applied the orbit
    nav.move(30, 10, now=0.1)
    nav.apply(view, 600)
    assert np.isclose(view.yaw, 0.0)


# -- latency ----------------------------------------------------------------------------


def test_latency_counts_from_the_oldest_input_to_the_flushed_frame():
    meter = LatencyMeter(flush_frames=3)
    meter.input(1.00)
    meter.input(1.05)  # coalesced into the same frame: the older one counts
    meter.handed()
    assert meter.flushing and meter.backlog == 1
    assert meter.drawn(1.10) == [] and meter.drawn(1.20) == []
    (ms,) = meter.drawn(1.30)
    assert np.isclose(ms, 300.0)
    assert not meter.flushing and meter.median_ms() == pytest.approx(300.0)
    meter.handed()  # a frame with no new input measures nothing
    assert meter.backlog == 0


# -- x-ray overlay geometry -----------------------------------------------------------


def _wall_camera():
    return sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), up=(0, 1, 0), fov_y=45.0, width=400, height=300)


def _wall(z=0.0):
    g = np.linspace(-1, 1, 120)
    x, y = np.meshgrid(g, g)
    return np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], 1)


def test_points_behind_the_surface_are_hidden_points_on_it_or_in_front_are_not():
    cam = _wall_camera()
    buffer = depth_buffer(cam, _wall())
    points = np.array([[0.2, 0.1, -0.5],   # behind the wall
                       [0.2, 0.1, 0.0],    # on it (a surface curve)
                       [0.2, 0.1, 0.5],    # in front
                       [3.0, 0.0, -0.5]])  # behind, but beside the wall
    assert hidden(cam, buffer, points, slack=0.05).tolist() == [True, False, False, False]


def test_overlay_points_move_in_front_keeping_their_pixels_and_order():
    cam = _wall_camera()
    points = np.array([[0.3, 0.2, -0.8], [0.3, 0.2, 0.4], [-0.5, 0.1, 0.0]])
    moved = to_front(cam, points, front=2.0, shell=0.05, depth_range=(4.0, 6.0))
    before, depth = cam.project(points)
    after, new_depth = cam.project(moved)
    assert np.allclose(before, after)
    assert (new_depth >= 2.0 - 1e-12).all() and (new_depth <= 2.05 + 1e-12).all()
    assert np.array_equal(np.argsort(depth), np.argsort(new_depth))
    assert new_depth.max() < 5.0 - 1.0  # in front of anything within the model's radius


def test_links_are_drawn_between_the_posed_linked_points():
    from sdeform.shapes import cylinder

    doc = sdeform.Document(cylinder(radius=0.5, length=4.0, segments=16, rings=32))
    a = np.stack([np.linspace(-1.5, 0.0, 3), np.zeros(3), np.zeros(3)], 1)
    b = np.stack([np.linspace(0.0, 1.5, 3), np.zeros(3), np.zeros(3)], 1)
    (ca,) = doc.add_handle("polyline", points=a)
    (cb,) = doc.add_handle("polyline", points=b)
    assert link_segments(doc).shape == (0, 2, 3)
    doc.link((ca, 2), (cb, 0))
    (segment,) = link_segments(doc)
    assert np.allclose(segment[0], doc.posed_control_points(ca)[2])
    assert np.allclose(segment[1], doc.posed_control_points(cb)[0])


def test_input_that_changes_nothing_is_not_counted_against_a_later_change():
    meter = LatencyMeter(flush_frames=1)
    meter.input(0.0)      # a click on empty space: no picture follows
    meter.discard()
    meter.input(100.0)    # much later, an edit
    meter.handed()
    assert meter.drawn(100.05) == [pytest.approx(50.0)]
