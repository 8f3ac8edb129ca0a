"""Keyframes (issue 16, poses as time): the spline over time, the key commands, sessions with keys.

docs/animation.md: a key stores the curves' editable parameters; between keys each
follows a C1 Hermite spline (auto-clamped non-uniform Catmull-Rom tangents), scales
and spreads in log space, angles additively; never the vertices.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sdeform
from sdeform import session
from sdeform.errors import CommandError, KeyframeError, SessionError
from sdeform.keyframes import CURVE_POSE_FIELDS, hermite_offset, track_weights
from sdeform.shapes import block, cylinder
from sdeform_test_support import key_values, snapshot

MESH = block(size=(4.0, 1.0, 1.0), divisions=(24, 6, 6))
AXIS = [[-2.0, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]]


def rot_z(degrees: float) -> np.ndarray:
    a = np.radians(degrees)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def keyed_doc():
    """A block with one curve keyed at 0 (rest), 1 (bent, twisted, scaled) and 2.5 (bent the other way)."""
    doc = sdeform.Document(MESH)
    cid = doc.add_handle("polyline", points=AXIS)[0]
    doc.set_key(0)
    doc.move_control_points(cid, {3: (1, 0.4, 0), 4: (2, 1, 0)})
    doc.set_twist(cid, 4, 1.2, spread=2)
    doc.set_scale(cid, 2, 1.5, axis="v")
    doc.set_key(1.0)
    doc.move_control_points(cid, {4: (2, -1, 0.3)})
    doc.set_scale(cid, 2, 0.6, axis="w")
    doc.set_key(2.5)
    return doc, cid


def evaluate(times, values, t):
    i, offset = hermite_offset(np.asarray(times, float), np.asarray(values, float), t)
    return np.asarray(values, float)[i] + (0 if offset is None else offset)


# --------------------------------------------------------------------------- the spline


key_sets = st.integers(2, 6).flatmap(lambda n: st.tuples(
    st.lists(st.floats(0.05, 3.0), min_size=n - 1, max_size=n - 1),
    st.lists(st.floats(-5, 5), min_size=n, max_size=n)))


@settings(max_examples=200, deadline=None)
@given(key_sets, st.floats(0, 1))
def test_the_spline_passes_through_every_key_exactly_and_holds_outside(keys, _):
    gaps, values = keys
    times = np.concatenate([[0.3], 0.3 + np.cumsum(gaps)])
    for t, v in zip(times, values):
        assert evaluate(times, values, t) == v
    assert evaluate(times, values, 0.0) == values[0]
    assert evaluate(times, values, times[-1] + 7) == values[-1]


@settings(max_examples=200, deadline=None)
@given(key_sets, st.floats(-1e3, 1e3), st.floats(0, 1))
def test_equal_keys_give_that_value_exactly_at_every_time(keys, value, u):
    gaps, _ = keys
    times = np.concatenate([[0.0], np.cumsum(gaps)])
    assert evaluate(times, [value] * len(times), u * times[-1]) == value


def one_sided_slopes(times, values, t, h=1e-6):
    return ((evaluate(times, values, t) - evaluate(times, values, t - h)) / h,
            (evaluate(times, values, t + h) - evaluate(times, values, t)) / h)


@settings(max_examples=200, deadline=None)
@given(key_sets)
def test_the_spline_is_c1_at_every_interior_key(keys):
    gaps, values = keys
    times = np.concatenate([[0.0], np.cumsum(gaps)])
    # the largest second derivative a cubic through these keys can have bounds the slopes' gap
    bound = 2e-6 * 6 * (np.ptp(values) + 1) / min(gaps) ** 2 + 1e-6
    for t in times[1:-1]:
        left, right = one_sided_slopes(times, values, t)
        assert abs(left - right) <= bound, (t, left, right)


def test_the_c1_check_fails_for_a_piecewise_linear_blend():
    """The check above can fail: linear interpolation has a corner at a key where the slope changes."""
    times, values = np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 3.0])
    left, right = one_sided_slopes(times, values, 1.0)
    assert abs(left - right) < 1e-3  # ours
    h = 1e-6
    lin_left = (np.interp(1.0, times, values) - np.interp(1.0 - h, times, values)) / h
    lin_right = (np.interp(1.0 + h, times, values) - np.interp(1.0, times, values)) / h
    assert abs(lin_left - lin_right) > 0.5


def test_tangents_are_catmull_rom_inside_and_clamped_at_ends_turns_and_holds():
    times = np.array([0.0, 1.0, 3.0, 4.0, 5.0])
    values = np.array([0.0, 1.0, 3.0, 3.0, 2.0])
    h = 1e-7
    slope = lambda t: (evaluate(times, values, t + h) - evaluate(times, values, t - h)) / (2 * h)  # noqa: E731
    # at t=1: slopes 1 (over 1 s) and 1 (over 2 s): the weighted mean is 1
    assert slope(1.0) == pytest.approx(1.0, abs=1e-5)
    # unevenly spaced keys on a parabola: the tangent at the middle one is the parabola's slope there
    q_times, q = np.array([0.0, 0.5, 2.0]), lambda t: 1 + 2 * t + 3 * t * t  # noqa: E731
    assert (evaluate(q_times, q(q_times), 0.5 + h) - evaluate(q_times, q(q_times), 0.5 - h)) / (2 * h) == \
        pytest.approx(2 + 6 * 0.5, rel=1e-6)
    assert slope(3.0) == pytest.approx(0.0, abs=1e-5)  # holds: 3 then 3
    assert abs((evaluate(times, values, h) - values[0]) / h) < 1e-5  # eases out of the first key
    between = [evaluate(times, values, t) for t in np.linspace(3, 4, 11)]
    assert between == [3.0] * 11  # a pose keyed twice holds still
    assert max(evaluate(times, values, t) for t in np.linspace(0, 5, 501)) <= 3.0  # no overshoot past a turn


@settings(max_examples=100, deadline=None)
@given(key_sets, st.floats(0, 1))
def test_track_weights_sum_to_one_and_are_one_hot_at_keys(keys, u):
    gaps, _ = keys
    times = np.concatenate([[0.0], np.cumsum(gaps)])
    w = track_weights(times, u * times[-1])
    assert w.sum() == pytest.approx(1.0, abs=1e-12) and (w >= -1e-12).all()
    for i, t in enumerate(times):
        assert np.array_equal(track_weights(times, t), np.eye(len(times))[i])


def test_control_points_are_c1_in_time_and_keys_that_agree_give_their_points_exactly():
    doc, cid = keyed_doc()
    points = lambda t: doc.pose_at(t)[cid].control_points  # noqa: E731
    h = 1e-6
    left = (points(1.0) - points(1.0 - h)) / h
    right = (points(1.0 + h) - points(1.0)) / h
    assert np.abs(left - right).max() < 1e-4 and np.abs(left).max() > 0.1  # moving, without a corner
    still = sdeform.Document(MESH)
    other = still.add_handle("polyline", points=AXIS)[0]
    still.move_control_points(other, {4: (2.0, 0.7, 0.1), 2: (0.1, 0.2, 0.0)})
    keyed = still.curves[other].control_points
    for t in (0.0, 1.0, 3.0):
        still.set_key(t)
        still.set_twist(other, 1, t)  # only the twist changes between keys
    for t in np.linspace(0, 3, 31):
        assert still.pose_at(t)[other].control_points.tobytes() == keyed.tobytes()


def test_scale_is_interpolated_in_log_space_and_twist_additively():
    doc = sdeform.Document(MESH)
    cid = doc.add_handle("polyline", points=AXIS)[0]
    doc.set_key(0)
    doc.set_scale(cid, 2, 4.0)
    doc.set_twist(cid, 1, 2 * np.pi * 0.9)  # almost a whole turn: stays a turn, not -0.1 turn
    doc.set_key(2)
    mid = doc.pose_at(1.0)[cid]  # half-way in time, half-way in the ease
    np.testing.assert_allclose(mid.scale[2], [2.0, 2.0, 1.0], rtol=1e-12)  # sqrt(1 * 4), not 2.5
    assert mid.twist[1] == pytest.approx(np.pi * 0.9, rel=1e-12)


# --------------------------------------------------------------------------- keys in the document


def test_at_a_key_time_the_pose_and_the_positions_are_the_keyed_ones_bit_for_bit():
    doc = sdeform.Document(MESH)
    cid = doc.add_handle("polyline", points=AXIS)[0]
    recorded = {}
    for t, (point, twist, scale) in {0.0: ((2, 0, 0), 0.0, 1.0), 0.75: ((2, 0.8, 0.1), 0.7, 1.3),
                                     2.0: ((1.8, -0.5, 0), -0.4, 0.8)}.items():
        doc.move_control_points(cid, {4: point})
        doc.set_twist(cid, 3, twist)
        doc.set_scale(cid, 4, scale)
        doc.set_key(t)
        recorded[t] = (doc.curves[cid], doc.positions.copy())
    doc.move_control_points(cid, {2: (0, 0.5, 0)})  # the current pose is not a key
    for t, (curve, positions) in recorded.items():
        pose = doc.pose_at(t)[cid]
        for name in CURVE_POSE_FIELDS:
            assert np.asarray(getattr(pose, name)).tobytes() == np.asarray(getattr(curve, name)).tobytes()
        assert doc.positions_at(t).tobytes() == positions.tobytes()


def test_in_betweens_move_the_mesh_smoothly_and_leave_the_document_as_it_was():
    doc, cid = keyed_doc()
    before = snapshot(doc)
    frames = np.array([doc.positions_at(t) for t in np.linspace(0, 2.5, 26)])
    assert snapshot(doc) == before
    steps = np.abs(np.diff(frames, axis=0)).max(axis=(1, 2))
    assert steps.max() < 0.35 and (steps > 0).sum() >= 20  # it moves, in small steps


def test_each_key_command_undoes_and_redoes_bit_for_bit():
    doc, cid = keyed_doc()
    edits = [lambda: doc.set_key(0.5),  # a new key
             lambda: (doc.move_control_points(cid, {1: (-1, 0.3, 0)}), doc.set_key(1.0)),  # a replaced key
             lambda: doc.delete_key(2.5), lambda: doc.move_key(1.0, 1.75), lambda: doc.apply_pose(0.25)]
    for edit in edits:
        before, index = snapshot(doc), doc.history.index
        edit()
        after = snapshot(doc)
        assert after[7] != before[7] or after[0] != before[0]  # keys or curves changed
        steps = doc.history.index - index
        for _ in range(steps):
            doc.undo()
        assert snapshot(doc)[:4] + snapshot(doc)[7:8] == before[:4] + before[7:8]  # state, positions, keys
        for _ in range(steps):
            doc.redo()
        assert snapshot(doc)[:-1] == after[:-1]


def test_one_key_command_is_one_undo_step():
    doc, cid = keyed_doc()
    for edit in (lambda: doc.set_key(0.5), lambda: doc.delete_key(0.5), lambda: doc.move_key(1.0, 1.5),
                 lambda: doc.apply_pose(2.0)):
        n = doc.history.index
        edit()
        assert doc.history.index == n + 1


def test_moving_a_key_with_a_drag_token_merges_into_one_step():
    doc, cid = keyed_doc()
    n = doc.history.index
    for t in (1.1, 1.2, 1.3, 1.4):
        doc.move_key(t - 0.1, t, drag="timeline")
    assert doc.history.index == n + 1 and list(doc.keys) == [0.0, 1.4, 2.5]
    doc.undo()
    assert list(doc.keys) == [0.0, 1.0, 2.5]


def test_setting_a_key_at_a_keyed_time_replaces_it_and_keying_the_same_pose_changes_nothing():
    doc, cid = keyed_doc()
    doc.apply_pose(1.0)
    n = doc.history.index
    assert doc.set_key(1.0 + 1e-8) is False  # the same pose at (within 1e-6 s of) the same time
    assert doc.history.index == n and list(doc.keys) == [0.0, 1.0, 2.5]
    doc.set_twist(cid, 0, 0.3)
    assert doc.set_key(1.0) is True and list(doc.keys) == [0.0, 1.0, 2.5]
    assert doc.history.undo_label == "Replace key at 1 s"


@pytest.mark.parametrize("call, message", [
    (lambda d: d.set_key(float("nan")), "finite"), (lambda d: d.set_key(-1), r"\[0, 1e\+06\]"),
    (lambda d: d.set_key("1"), "number of seconds"), (lambda d: d.set_key(True), "number of seconds"),
    (lambda d: d.set_key(2e6), "finite number"), (lambda d: d.delete_key(0.7), r"no key at 0.7 s \(keys at: 0, 1, 2.5\)"),
    (lambda d: d.move_key(0.7, 1), "no key at 0.7"), (lambda d: d.move_key(0, 1.0000001), "already a key at 1 s"),
    (lambda d: d.move_key(0, float("inf")), "new key time"),     (lambda d: d.pose_at(None), "number of seconds"), (lambda d: d.positions_at(-0.5), "key time"),
    (lambda d: d.apply_pose([1]), "number of seconds"),
])
def test_bad_key_calls_raise_keyframe_errors_and_change_nothing(call, message):
    doc, _ = keyed_doc()
    before = snapshot(doc)
    with pytest.raises(KeyframeError, match=message) as info:
        call(doc)
    assert isinstance(info.value, CommandError)
    assert snapshot(doc) == before


def test_a_document_without_curves_has_nothing_to_key():
    doc = sdeform.Document(MESH)
    with pytest.raises(KeyframeError, match="no curves"):
        doc.set_key(0)
    assert not doc.keys and doc.history.index == 0


def test_keys_with_out_of_range_values_are_refused_by_the_state_check():
    doc, cid = keyed_doc()
    pose = doc.keys[1.0]
    bad = sdeform.Pose({cid: sdeform.CurvePose(**{**pose[cid].fields(), "scale": np.zeros((5, 3))})})
    from sdeform.commands import SetKey
    before = snapshot(doc)
    with pytest.raises(KeyframeError, match="scale must lie in"):
        doc.push(SetKey(4.0, None, bad))
    short = sdeform.Pose({cid: sdeform.CurvePose(**{k: (v[:3] if k != "roll" else v)
                                                    for k, v in pose[cid].fields().items()})})
    with pytest.raises(KeyframeError, match="3 control points, the curve has 5"):
        doc.push(SetKey(4.0, None, short))
    with pytest.raises(KeyframeError, match="closer than"):
        doc.push(SetKey(1.0 + 1e-9, None, pose))
    assert snapshot(doc) == before


def test_a_curve_added_after_the_keys_is_not_animated_until_it_is_keyed():
    doc, cid = keyed_doc()
    other = doc.add_handle("polyline", points=[[-1.5, 0, 0.2], [-1.0, 0, 0.2], [-0.5, 0, 0.2]])[0]
    doc.move_control_points(other, {2: (-0.5, 0.2, 0.4)})
    current = doc.curves[other]
    for t in (0.0, 0.6, 3.0):
        assert doc.pose_at(t)[other].control_points.tobytes() == current.control_points.tobytes()
    doc.set_key(3.0)  # now keyed once: its track is that one key, held at every time
    doc.move_control_points(other, {2: (-0.5, 0.0, 0.2)})
    assert doc.pose_at(0.0)[other].control_points.tobytes() == current.control_points.tobytes()


def test_a_deleted_curve_keeps_its_keys_so_undoing_the_delete_brings_its_animation_back():
    doc, cid = keyed_doc()
    animated = doc.positions_at(0.6)
    doc.delete_curve(cid)
    assert all(cid in pose for pose in doc.keys.values())  # kept, ignored while the curve is absent
    assert np.array_equal(doc.positions_at(0.6), MESH.vertices)
    doc.undo()
    assert doc.positions_at(0.6).tobytes() == animated.tobytes()


def test_apply_pose_sets_the_curves_to_an_in_between_in_one_step():
    doc, cid = keyed_doc()
    doc.apply_pose(0.4)
    assert doc.positions.tobytes() == doc.positions_at(0.4).tobytes()
    assert doc.history.undo_label == "Go to the pose at 0.4 s"


def test_an_in_between_of_a_bent_limb_is_a_bend_not_a_vertex_blend():
    """Issue 16: the limb's cross-section keeps its size (within 2%) half-way through a 90 degree
    bend, where a blend of the two keys' vertices flattens it (to cos 45 = 0.71 of its width)."""
    radius = 0.5
    mesh = cylinder(radius=radius, length=4.0, segments=32, rings=64, caps=False)
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=AXIS)[0]
    doc.set_key(0)
    doc.rotate_joint(cid, 2, rot_z(90))
    doc.set_key(1)
    rings = np.round(mesh.vertices[:, 0] * 16).astype(int)  # 64 rings of 32 vertices
    distal = [r for r in np.unique(rings) if 1.1 * 16 <= r <= 1.7 * 16]

    def principal_radii(points):
        centred = points - points.mean(axis=0)
        return np.sqrt(2 * np.linalg.svd(centred, compute_uv=False)[:2] ** 2 / len(points))

    bones = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1)  # noqa: E731
    np.testing.assert_allclose(bones(doc.pose_at(0.5)[cid].control_points), 1.0, rtol=1e-12)  # it swings, at length
    ours = doc.positions_at(0.5)
    blend = 0.5 * (doc.positions_at(0.0) + doc.positions_at(1.0))
    for r in distal:
        ring = rings == r
        np.testing.assert_allclose(principal_radii(ours[ring]), radius, rtol=0.02)
        assert principal_radii(blend[ring]).min() < 0.9 * radius  # the check can fail


# --------------------------------------------------------------------------- sessions


def test_a_saved_session_with_keys_reopens_identically(tmp_path):
    doc, cid = keyed_doc()
    doc.delete_key(2.5)
    doc.undo()  # a redo tail of key commands
    doc.move_key(1.0, 1.25)
    path = tmp_path / "keys.sdeform"
    doc.save(path)
    again = sdeform.open_session(path)
    assert key_values(again) == key_values(doc)
    for t in (0.0, 0.3, 1.25, 2.0, 2.5, 9.0):
        assert again.positions_at(t).tobytes() == doc.positions_at(t).tobytes()
    while doc.can_undo:
        assert key_values(again) == key_values(doc)
        doc.undo()
        again.undo()
    assert key_values(again) == [] and again.positions.tobytes() == MESH.vertices.tobytes()
    assert session.dumps_session(sdeform.open_session(path)) == path.read_bytes()


def containers(data: bytes):
    import msgpack

    outer = msgpack.unpackb(data, raw=False)
    return outer, session._unpack_payload(outer["payload"])


def resign(outer: dict, payload: dict) -> bytes:
    import hashlib

    import msgpack

    packed = msgpack.packb([]) + msgpack.packb(payload, use_bin_type=True)
    return msgpack.packb(dict(outer, sha256=hashlib.sha256(packed).digest(), payload=packed), use_bin_type=True)


def test_a_version_3_session_opens_through_the_migration_and_replays_identically():
    doc = sdeform.Document(MESH)
    cid = doc.add_handle("polyline", points=AXIS)[0]
    doc.move_control_points(cid, {4: (2, 0.5, 0)})
    outer, payload = containers(session.dumps_session(doc))
    assert payload["state"].pop("keys") == []  # what a version-3 writer wrote
    old = resign(dict(outer, format_version=3), payload)
    again = session.loads_session(old)
    assert again.positions.tobytes() == doc.positions.tobytes() and not again.keys
    again.undo()
    assert again.positions.tobytes() == MESH.vertices.tobytes()
    assert session.parse_session(session.dumps_session(again)).format_version == session.FORMAT_VERSION == 5


@pytest.mark.parametrize("damage, message", [
    (lambda p: p["state"]["keys"][0].update(time=1), "float time"),
    (lambda p: p["state"]["keys"].reverse(), "must increase"),
    (lambda p: p["state"]["keys"][1]["curves"][0].pop("twist"), "missing \\['twist'\\]"),
    (lambda p: p["state"]["keys"][1]["curves"][0].update(roll=1), "float roll"),
    (lambda p: p["state"]["keys"].pop(), "replaying the history gives keys"),
    (lambda p: p["history"]["commands"][-2]["data"].update(time=7.0), "expects the deleted key at 7.0 s"),
    (lambda p: p["history"]["commands"][1]["data"].update(time=-1.0), "finite number of seconds"),
])
def test_damaged_keys_in_a_session_are_refused_naming_what_is_wrong(damage, message):
    doc, _ = keyed_doc()
    doc.delete_key(2.5)
    doc.set_key(2.5)
    outer, payload = containers(session.dumps_session(doc))
    damage(payload)
    with pytest.raises(SessionError, match=message):
        session.loads_session(resign(outer, payload))


def test_keys_are_a_state_value_the_state_api_checks():
    state = sdeform.DocumentState(MESH.n_vertices)
    with pytest.raises(CommandError, match="holds a Pose"):
        sdeform.DocumentState(MESH.n_vertices, keys={0.0: "pose"})
    assert state.with_key(1.0, sdeform.Pose()).keys[1.0] == sdeform.Pose()
    assert not state.with_key(1.0, sdeform.Pose()).with_key(1.0, None).keys
