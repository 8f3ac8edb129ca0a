"""Scale along the curve (thesis 5.3; docs/math.md, Scale): the limb gets longer about the curve's
start (or the joint it hangs from by its end), undoable, saved, and old sessions migrate."""

from __future__ import annotations

import hashlib

import msgpack
import numpy as np
import pytest

import sdeform
from sdeform import session
from sdeform.errors import CommandError
from sdeform.blending import frame_index
from sdeform.frames import stretch_polygon, unstretch_polygon
from sdeform.shapes import cylinder
from sdeform_test_support import snapshot

TUBE = cylinder(radius=0.5, length=4.0, segments=24, rings=64, caps=False)
RADIUS = 0.5


def _tube(points=None, n_frames=None):
    doc = sdeform.Document(TUBE)
    if points is None:  # the axis, beyond both ends of the tube: every vertex in the ROI
        points = np.stack([np.linspace(-2.5, 2.5, 5), np.zeros(5), np.zeros(5)], 1)
    (cid,) = doc.add_handle("polyline", points=points, n_frames=n_frames)
    return doc, cid


def _scale_all(doc, cid, factor, axis):
    for i in range(doc.curves[cid].n_points):  # spread 1 hats sum to 1: the factor everywhere
        doc.set_scale(cid, i, factor, axis=axis)


def _bent(doc, cid):
    doc.move_control_points(cid, {3: (1.0, 0.6, 0.1), 4: (1.6, 1.4, 0.3)})
    doc.set_twist(cid, 3, 0.7, spread=2)
    doc.set_scale(cid, 2, 1.3, axis="v")


def test_factors_of_one_along_change_no_bit():
    doc, cid = _tube()
    _bent(doc, cid)
    before = doc.positions.copy()
    points = doc.curves[cid].control_points
    assert stretch_polygon(points, np.ones(4)).tobytes() == points.tobytes()
    doc.set_scale(cid, 3, 1.7, axis="u", spread=2)
    assert not np.array_equal(doc.positions, before)
    doc.set_scale(cid, 3, 1.0, axis="u", spread=3)  # back to 1 by a new edit (not undo), another spread
    assert doc.positions.tobytes() == before.tobytes()


def test_a_straight_tube_scaled_along_its_axis_gets_longer_with_its_cross_section_unchanged():
    doc, cid = _tube()
    rest = TUBE.vertices
    for s in (1.5, 0.6):
        _scale_all(doc, cid, s, "u")
        p = doc.positions
        assert np.ptp(p[:, 0]) == pytest.approx(s * np.ptp(rest[:, 0]), rel=1e-6)
        np.testing.assert_allclose(np.hypot(p[:, 1], p[:, 2]), RADIUS, atol=1e-6)  # every ring keeps its radius
        np.testing.assert_allclose(p[:, 1:], rest[:, 1:], atol=1e-6)  # not turned either
        np.testing.assert_allclose(p[:, 0], -2.5 + s * (rest[:, 0] + 2.5), atol=1e-5)  # about the curve's start


def test_a_tube_longer_than_its_curve_grows_beyond_it_and_carries_its_far_end():
    points = np.stack([np.linspace(-1.5, 1.5, 4), np.zeros(4), np.zeros(4)], 1)
    doc, cid = _tube(points)
    rest = TUBE.vertices
    end = doc.curves[cid].end_side
    assert end.size  # the tube beyond the last cutting plane moves rigidly with the last frame
    _scale_all(doc, cid, 2.0, "u")
    p = doc.positions
    np.testing.assert_allclose(p[:, 0], -1.5 + 2.0 * (rest[:, 0] + 1.5), atol=1e-5)
    np.testing.assert_allclose(p[:, 1:], rest[:, 1:], atol=1e-6)


def test_a_middle_section_scaled_along_moves_nothing_before_it_and_shifts_what_is_after():
    doc, cid = _tube()
    rest = TUBE.vertices
    doc.set_scale(cid, 2, 2.0, axis="u")  # spread 1: the factor falls to 1 at points 1 and 3
    p = doc.positions
    slab = 5.0 / 199  # the frames' spacing: the slab that reaches into the section stretches a little
    before, after = rest[:, 0] < -1.25 - slab, rest[:, 0] > 1.25 + 1e-9
    assert p[before].tobytes() == rest[before].tobytes()  # exactly still before the section
    # the section [-1.25, 1.25] grows by the mean factor over it: the factor is 2^h for a hat h from 0
    # to 1 and back (interpolated in log space), whose mean is 1 / ln 2; what lies after it shifts by
    # that growth, unscaled (factor 1 there)
    np.testing.assert_allclose(p[after, 0] - rest[after, 0], 2.5 * (1 / np.log(2) - 1), atol=1e-5)
    np.testing.assert_allclose(p[:, 1:], rest[:, 1:], atol=1e-6)
    assert np.all(np.diff(p[np.argsort(rest[:, 0]), 0]) >= -1e-6)  # still in order along the axis: no fold


@pytest.mark.parametrize("s", [1.6, 0.7])
def test_uniform_scale_along_and_across_is_a_similarity_about_the_posed_start(s):
    doc, cid = _tube()
    _bent(doc, cid)
    posed = doc.positions.copy()
    origin = doc.posed_control_points(cid)[0]
    v_scale = doc.curves[cid].scale[:, 0].copy()
    for i in range(5):
        doc.set_scale(cid, i, s * v_scale[i], axis="v")
        doc.set_scale(cid, i, s, axis="w")
        doc.set_scale(cid, i, s, axis="u")
    R = np.ptp(TUBE.vertices, axis=0).max()
    np.testing.assert_allclose(doc.positions, origin + s * (posed - origin), atol=2e-6 * R)
    composed = doc.positions.copy()
    doc2, cid2 = _tube()
    _bent(doc2, cid2)
    for i in range(5):
        doc2.set_scale(cid2, i, s, axis="all")  # one axis name for the three
        doc2.set_scale(cid2, i, s * v_scale[i], axis="v")
    assert doc2.positions.tobytes() == composed.tobytes()


def test_a_child_hanging_by_its_end_scales_about_that_joint_and_a_parent_carries_its_children():
    doc = sdeform.Document(TUBE)
    x = np.linspace(-2.5, 0.0, 4)
    (parent,) = doc.add_handle("polyline", points=np.stack([x, 0 * x, 0 * x], 1))
    (child,) = doc.add_handle("polyline", points=np.stack([np.linspace(2.5, 0.0, 4), 0 * x, 0 * x], 1))
    doc.link((child, 3), (parent, 3))  # the child's end on the parent's end
    joint = doc.posed_control_points(child)[3].copy()
    near = np.flatnonzero(np.abs(TUBE.vertices[:, 0]) < 0.02)  # the ring at the joint
    at_joint = doc.positions[near].copy()
    for i in range(4):
        doc.set_scale(child, i, 1.5, axis="u")
    np.testing.assert_allclose(doc.posed_control_points(child)[3], joint, atol=1e-12)
    np.testing.assert_allclose(doc.positions[near], at_joint, atol=1e-4)  # the joint stays put
    tip = np.argmax(TUBE.vertices[:, 0])
    assert doc.positions[tip, 0] > TUBE.vertices[tip, 0] + 0.5  # the child grew away from it
    for i in range(4):
        doc.set_scale(child, i, 1.0, axis="u")
        doc.set_scale(parent, i, 1.5, axis="u")
    # the parent grows away from its start: its end, and the child hanging there, move 1.25 along x
    np.testing.assert_allclose(doc.posed_control_points(parent)[3], joint + [1.25, 0, 0], atol=1e-9)
    np.testing.assert_allclose(doc.posed_control_points(child)[3], joint + [1.25, 0, 0], atol=1e-9)
    assert doc.positions[tip, 0] > TUBE.vertices[tip, 0] + 1.0


def test_the_stretch_of_the_control_polygon_inverts():
    rng = np.random.default_rng(5)
    points, factors = rng.normal(size=(6, 3)), rng.uniform(0.3, 3.0, size=5)
    for at_end in (False, True):
        stretched = stretch_polygon(points, factors, at_end)
        np.testing.assert_allclose(np.diff(stretched, axis=0), factors[:, None] * np.diff(points, axis=0), atol=1e-12)
        fixed = -1 if at_end else 0
        assert stretched[fixed].tobytes() == points[fixed].tobytes()
        np.testing.assert_allclose(unstretch_polygon(stretched, factors, at_end), points, atol=1e-12)


def test_control_points_are_seen_on_the_stretched_curve_and_drags_land_under_the_cursor():
    doc, cid = _tube(n_frames=201)  # a frame on every control point
    _bent(doc, cid)
    doc.set_scale(cid, 2, 1.8, axis="u", spread=2)
    curve = doc.curves[cid]
    posed = doc.posed_control_points(cid)
    frames = doc.frame_field(cid)
    on_curve = frames.positions[[frame_index(curve, i) for i in range(curve.n_points)]]
    np.testing.assert_allclose(posed, on_curve, atol=1e-12)  # drawn and picked where the curve passes
    assert posed[:1].tobytes() == curve.control_points[:1].tobytes()  # the start is the fixed point
    target = posed[3] + [0.1, -0.2, 0.05]
    doc.move_control_points(cid, {3: target})
    after = doc.posed_control_points(cid)
    np.testing.assert_allclose(after[3], target, atol=1e-12)
    np.testing.assert_allclose(np.delete(after, 3, axis=0), np.delete(posed, 3, axis=0), atol=1e-12)
    assert doc.curves[cid].control_points[:3].tobytes() == curve.control_points[:3].tobytes()
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    before = doc.posed_control_points(cid)
    doc.rotate_joint(cid, 1, R)  # bone lengths, as seen, are kept
    turned = doc.posed_control_points(cid)
    np.testing.assert_allclose(np.linalg.norm(np.diff(turned, axis=0), axis=1),
                               np.linalg.norm(np.diff(before, axis=0), axis=1), rtol=1e-12)
    np.testing.assert_allclose(turned[2:] - turned[1], (before[2:] - before[1]) @ R.T, atol=1e-12)


def test_undo_and_redo_of_scale_along_are_bit_exact():
    doc, cid = _tube()
    _bent(doc, cid)
    before = doc.positions.copy()
    doc.set_scale(cid, 3, 1.8, axis="u", spread=2)
    after = doc.positions.copy()
    doc.undo()
    assert doc.positions.tobytes() == before.tobytes()
    doc.redo()
    assert doc.positions.tobytes() == after.tobytes()
    while doc.can_undo:
        doc.undo()
    assert doc.positions.tobytes() == TUBE.vertices.tobytes()


@pytest.mark.parametrize("factor", [0, -1.5, float("nan"), float("inf"), "2", None])
def test_bad_factors_are_refused_naming_them_and_change_nothing(factor):
    doc, cid = _tube()
    _bent(doc, cid)
    doc.set_scale(cid, 2, 1.4, axis="u")
    before = snapshot(doc)
    with pytest.raises(sdeform.SdeformError, match="scale factor") as info:
        doc.set_scale(cid, 2, factor, axis="u")
    assert isinstance(info.value, CommandError)
    assert snapshot(doc) == before


def test_a_bad_axis_is_refused_listing_the_axes():
    doc, cid = _tube()
    before = snapshot(doc)
    with pytest.raises(CommandError, match="'both', 'v', 'w', 'u', 'all', got 'x'"):
        doc.set_scale(cid, 2, 1.5, axis="x")
    assert snapshot(doc) == before


def test_scale_along_is_saved_and_reopens_identically(tmp_path):
    doc, cid = _tube()
    _bent(doc, cid)
    doc.set_scale(cid, 3, 1.8, axis="u", spread=2)
    doc.set_key(0.0)
    doc.set_scale(cid, 1, 0.8, axis="u")
    doc.set_key(1.0)
    path = tmp_path / "along.sdeform"
    doc.save(path)
    again = sdeform.open_session(path)
    assert again.positions.tobytes() == doc.positions.tobytes()
    assert again.curves[cid].scale.tobytes() == doc.curves[cid].scale.tobytes()
    np.testing.assert_array_equal(again.pose_at(0.5)[cid].scale, doc.pose_at(0.5)[cid].scale)
    again.undo()
    doc.undo()
    assert again.positions.tobytes() == doc.positions.tobytes()
    assert session.dumps_session(sdeform.open_session(path)) == path.read_bytes()


def _as_version_4(node):
    """What a version-4 writer wrote: every (k, 3) scale array as (k, 2) (its u column was all ones)."""
    if isinstance(node, dict):
        if isinstance(node.get("scale"), dict) and node["scale"].get("shape", [0])[-1:] == [3]:
            k = node["scale"]["shape"][0]
            a = np.frombuffer(node["scale"]["data"], dtype="<f8").reshape(k, 3)
            assert (a[:, 2] == 1).all()
            node["scale"] = {"dtype": "<f8", "shape": [k, 2], "data": np.ascontiguousarray(a[:, :2]).tobytes()}
        for value in node.values():
            _as_version_4(value)
    elif isinstance(node, list):
        for value in node:
            _as_version_4(value)


def test_a_version_4_session_opens_through_the_migration_and_replays_identically():
    doc, cid = _tube()
    with doc.macro("bend and scale"):
        _bent(doc, cid)
    doc.set_key(0.0)
    doc.set_scale(cid, 1, 0.8, axis="both")
    doc.set_key(1.0)
    (other,) = doc.add_handle("polyline", points=[[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    doc.set_scale(other, 1, 1.2)
    doc.delete_curve(other)
    doc.undo()  # a redo tail
    outer = msgpack.unpackb(session.dumps_session(doc), raw=False)
    payload = session._unpack_payload(outer["payload"])
    _as_version_4(payload)
    packed = msgpack.packb([]) + msgpack.packb(payload, use_bin_type=True)
    old = msgpack.packb(dict(outer, format_version=4, sha256=hashlib.sha256(packed).digest(), payload=packed),
                        use_bin_type=True)
    again = session.loads_session(old)
    assert again.positions.tobytes() == doc.positions.tobytes()
    assert all(c.scale.shape == (c.n_points, 3) and (c.scale[:, 2] == 1).all() for c in again.curves.values())
    np.testing.assert_array_equal(again.pose_at(0.5)[cid].scale, doc.pose_at(0.5)[cid].scale)
    again.redo()
    assert other not in again.curves
    while again.can_undo:
        again.undo()
    assert again.positions.tobytes() == TUBE.vertices.tobytes()
    assert session.parse_session(session.dumps_session(again)).format_version == session.FORMAT_VERSION == 5
