"""Issue 14, API and history: each failure found by attacking the API, as a regression test.

What the API accepts reopens; what it refuses the reader refuses with the
same message; a failed command changes nothing; outputs are finite; every
error is an SdeformError naming its input (docs/reliability.md, API and history).
"""

from __future__ import annotations

import hashlib
import re

import msgpack
import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform import session
from sdeform.commands import AddHandle, EditCurve
from sdeform.errors import CommandError, HandleError, MeshError, PluginError, SdeformError, SessionError
from sdeform.validation import MAX_ID
from sdeform_test_support import snapshot


def block_mesh(scale: float = 1.0) -> sdeform.Mesh:
    base = sdeform.shapes.block(divisions=(16, 4, 4))
    return sdeform.Mesh(base.vertices * scale, base.faces, name="block")


POINTS = np.array([[-1.5, 0.0, 0.0], [0.0, 0.0, 0.0], [1.5, 0.0, 0.0]])


def one_curve(plugins=(), scale: float = 1.0):
    doc = sdeform.Document(block_mesh(scale), plugins=plugins, n_frames=20)
    cid = doc.add_handle("polyline", points=POINTS * scale)[0]
    return doc, cid




def edit(doc, cid, **new) -> EditCurve:
    curve = doc.curve(cid)
    return EditCurve(cid, {k: getattr(curve, k) for k in new}, new, "Edit")


def refused_alike(doc, command) -> tuple[str, str]:
    """(API message, reader message): the API refuses ``command``; a file holding it in the redo tail too."""
    before = snapshot(doc)
    with pytest.raises(CommandError) as api:
        doc.push(command)
    assert snapshot(doc) == before
    doc.history.commands.append(command)  # as a file could hold it: never applied
    data = session.dumps_session(doc)
    doc.history.commands.pop()
    with pytest.raises(SessionError) as reader:
        session.loads_session(data)
    assert str(api.value) in str(reader.value)
    return str(api.value), str(reader.value)


def containers(data: bytes) -> tuple[dict, dict]:
    outer = msgpack.unpackb(data, raw=False)
    return outer, session._unpack_payload(outer["payload"])


def resign(outer: dict, payload: dict) -> bytes:
    packed = msgpack.packb([]) + msgpack.packb(payload, use_bin_type=True)
    return msgpack.packb(dict(outer, sha256=hashlib.sha256(packed).digest(), payload=packed), use_bin_type=True)


# --------------------------------------------------------------------------- 1. files we write and then refuse


@pytest.mark.parametrize("new, message", [
    (lambda c: {"scale": np.full((3, 3), 1e7)}, r"scale must lie in \[1e-06, 1e\+06\]"),
    (lambda c: {"twist_spread": np.full(3, 1e-7)}, "twist_spread must lie in"),
    (lambda c: {"scale_spread": np.full(3, 1e7)}, "scale_spread must lie in"),
    (lambda c: {"twist": np.array([0.0, 2e6, 0.0])}, "twist must lie in"),
    (lambda c: {"control_points": c.control_points + [1e7 * 2.2, 0, 0]}, "1e\\+06 mesh radii"),
    (lambda c: {"twist_spread": np.zeros(0)}, "twist_spread has shape"),
    (lambda c: {"roll": float("nan")}, "roll must be a finite number"),
    (lambda c: {"roll": 2e6}, r"roll must lie in \[-1e\+06, 1e\+06\] radians, got 2e\+06\.\.2e\+06"),
    (lambda c: {"roll": -2e6}, "roll must lie in"),
])
def test_values_the_reader_refuses_the_api_refuses_with_the_same_message(new, message):
    doc, cid = one_curve()
    api, reader = refused_alike(doc, edit(doc, cid, **new(doc.curve(cid))))
    assert re.search(message, api)


def test_the_public_edits_refuse_out_of_range_values_and_change_nothing():
    doc, cid = one_curve()
    before = snapshot(doc)
    for call in (lambda: doc.set_scale(cid, 1, 1e7), lambda: doc.set_scale(cid, 1, 2, spread=1e7),
                 lambda: doc.set_twist(cid, 1, 2e6), lambda: doc.set_twist(cid, 1, 1e300),
                 lambda: doc.set_twist(cid, 1, 0.1, spread=1e-7),
                 lambda: doc.move_control_points(cid, {1: (1e7 * doc.mesh.radius * 2, 0, 0)})):
        with pytest.raises(CommandError):
            call()
        assert snapshot(doc) == before


def test_frame_counts_outside_2_to_100000_are_refused_everywhere():
    with pytest.raises(CommandError, match="n_frames"):
        sdeform.Document(block_mesh(), n_frames=1)
    with pytest.raises(CommandError, match="n_frames"):
        sdeform.Document(block_mesh(), n_frames=2.5)
    doc = sdeform.Document(block_mesh())
    with pytest.raises(CommandError, match=r"n_frames must be in \[2, 100000\]"):
        doc.add_handle("polyline", points=POINTS, n_frames=100_001)
    assert not doc.curves and not doc.history.commands


def test_curve_ids_stop_before_2_to_the_53_and_the_file_still_opens():
    doc, cid = one_curve()
    doc.restore(doc.state.with_next_id(MAX_ID))
    last = doc.add_handle("polyline", points=POINTS)[0]
    assert last == MAX_ID
    with pytest.raises(CommandError, match="exhausted"):
        doc.add_handle("polyline", points=POINTS)
    with pytest.raises(CommandError, match="exhausted"):
        doc.merge_curves(cid, last)
    reopened = session.loads_session(session.dumps_session(doc))
    assert reopened.state.next_id == MAX_ID + 1 and list(reopened.curves) == [cid, last]
    with pytest.raises(CommandError, match="exhausted"):
        doc.restore(doc.state.with_next_id(2**63))  # no OverflowError anywhere


# --------------------------------------------------------------------------- 2. half-done edits


class RaisingObserver:
    def __init__(self, after: int = 0):
        self.calls, self.after = 0, after

    @sdeform.hookimpl
    def sdeform_command_applied(self, document, command, direction):
        self.calls += 1
        if self.calls > self.after:
            raise RuntimeError("observer broke")


class UndoingObserver:
    armed = False

    @sdeform.hookimpl
    def sdeform_command_applied(self, document, command, direction):
        if self.armed:
            document.undo()


def test_an_observer_that_raises_leaves_the_document_as_it_was():
    observer = RaisingObserver(after=1)
    doc, cid = one_curve(plugins=[observer])
    before = snapshot(doc)
    with pytest.raises(PluginError, match="failed in sdeform_command_applied: RuntimeError: observer broke"):
        doc.set_twist(cid, 1, 0.5)
    assert snapshot(doc) == before
    reopened = session.loads_session(session.dumps_session(doc))  # the saved file opens
    assert np.array_equal(reopened.positions, doc.positions)


def test_an_observer_failure_inside_a_grouped_edit_rolls_the_whole_group_back():
    observer = RaisingObserver(after=10**9)
    doc, cid = one_curve(plugins=[observer])
    other = doc.add_handle("polyline", points=POINTS + [0, 0.2, 0])[0]
    doc.link((cid, 2), (other, 0))
    before = snapshot(doc)
    observer.after = observer.calls + 1  # the unlink passes, the delete fails
    with pytest.raises(PluginError):
        doc.delete_curve(other)
    assert snapshot(doc)[:-1] == before[:-1]


def test_an_observer_that_calls_undo_is_refused_and_nothing_changes():
    observer = UndoingObserver()
    doc, cid = one_curve(plugins=[observer])
    before = snapshot(doc)
    observer.armed = True
    with pytest.raises(PluginError, match="cannot change the document while a command runs"):
        doc.set_twist(cid, 1, 0.5)
    observer.armed = False
    assert snapshot(doc) == before
    session.loads_session(session.dumps_session(doc))


# --------------------------------------------------------------------------- 3. history checked at every step


@pytest.mark.parametrize("new, message", [
    ({"blend": ("gaussian", (("sigma_scale", "abc"),))}, "sigma_scale must be"),
    ({"blend": ("gaussian", (("sigma_scale", 2),))}, "does not give back"),  # an int where validate gives 2.0
    ({"constraints": (("rigid-segments", (("tangent_scale", float("nan")),)),)}, "must be finite"),
])
def test_plugin_parameters_are_validated_in_the_redo_tail(new, message):
    doc, cid = one_curve()
    api, _ = refused_alike(doc, edit(doc, cid, **new))
    assert re.search(message, api)


def test_an_array_as_a_blend_parameter_is_refused_in_a_file():
    doc, cid = one_curve()
    doc.set_blend(cid, "gaussian", sigma_scale=2.0)
    outer, payload = containers(session.dumps_session(doc))
    entry = payload["history"]["commands"][-1]["data"]["new"]["blend"]
    entry["tuple"][1]["tuple"][0]["tuple"][1] = {"dtype": "<f8", "shape": [2], "data": b"\0" * 16}
    with pytest.raises(SessionError, match="parameter values must be"):
        session.loads_session(resign(outer, payload))


def test_redo_tail_values_are_checked_at_open():
    doc, cid = one_curve()
    doc.set_twist(cid, 1, 0.5)
    doc.undo()
    outer, payload = containers(session.dumps_session(doc))
    payload["history"]["commands"][-1]["data"]["new"]["twist_spread"] = {"dtype": "<f8", "shape": [0], "data": b""}
    with pytest.raises(SessionError, match="history step 2: curve 1: twist_spread has shape"):
        session.loads_session(resign(outer, payload))


# --------------------------------------------------------------------------- 6. finite in, NaN out; units


def test_huge_moves_scales_and_translations_are_refused_not_nan():
    doc, cid = one_curve()
    before = snapshot(doc)
    for call in (lambda: doc.move_control_points(cid, {2: (1e200, 0, 0)}),
                 lambda: doc.set_scale(cid, 1, 1e300),
                 lambda: doc.transform_curve(cid, np.eye(3), (1e308, 0, 0))):
        with pytest.raises(CommandError):
            call()
        assert snapshot(doc) == before
    assert np.isfinite(doc.positions).all()


class NanTangents:
    name, version, parameters = "nan-tangents", "1", ()

    def validate(self, **params):
        return {}

    def tangents(self, control_points, tangents):
        return tangents * np.nan


class NanPlugin:
    @sdeform.hookimpl
    def sdeform_constraints(self):
        return [NanTangents()]


def test_a_constraint_returning_nan_tangents_is_refused():
    doc, cid = one_curve(plugins=[NanPlugin()])
    doc.set_twist(cid, 1, 0.3)
    before = snapshot(doc)
    with pytest.raises(SdeformError):
        doc.set_constraint(cid, "nan-tangents")
    assert snapshot(doc) == before and np.isfinite(doc.positions).all()


class FarFrames:
    """Adds ``offset`` to every frame's origin and v axis: finite in float64; 1e39 overflows the float32
    matrix changes, 3e38 stays finite there and overflows in a vertex's sum of its products
    (``3e38 + beta 3e38`` for beta above 0.14)."""
    name, version = "far-frames", "1"
    parameters = (sdeform.Parameter("offset", float, 1.0),)

    def validate(self, offset: float = 1.0):
        return {"offset": float(offset)}

    def adjust_frames(self, frames, rest_frames, radii, offset: float = 1.0):
        from dataclasses import replace
        return replace(frames, positions=frames.positions + offset, v=frames.v + offset)


class FarPlugin:
    @sdeform.hookimpl
    def sdeform_constraints(self):
        return [FarFrames()]


@pytest.mark.parametrize("offset", [1e39, 3e38])
def test_a_pose_that_overflows_the_float32_sum_is_refused(offset):
    """The document's finiteness check comes from the sum's inputs (no pass over the positions per
    event): an overflow inside the per-vertex products must still be caught."""
    doc, cid = one_curve(plugins=[FarPlugin()])
    doc.set_constraint(cid, "far-frames", offset=1.0)  # a finite pose first: the check passes
    assert np.isfinite(doc.positions).all() and doc.deformer.is_finite(doc.positions)
    before = snapshot(doc)
    with pytest.raises(CommandError, match="non-finite"):
        doc.set_constraint(cid, "far-frames", offset=offset)
    assert snapshot(doc) == before and np.isfinite(doc.positions).all()
    doc.set_constraint(cid, "far-frames", offset=1e30)  # far, and finite: accepted
    assert np.isfinite(doc.positions).all() and np.abs(doc.positions).max() > 1e29


@pytest.mark.parametrize("scale", [1e-12, 2.0**-40, 1e20, 2.0**60])
def test_the_same_edit_on_a_scaled_block_gives_the_scaled_pose(scale):
    def pose(s):
        doc, cid = one_curve(scale=s)
        doc.move_control_points(cid, {2: np.array([1.0, 1.0, 0.0]) * s})
        doc.set_twist(cid, 1, 0.5)
        doc.set_scale(cid, 1, 1.5)
        return doc.positions / s

    unit = pose(1.0)
    scaled = pose(scale)
    if np.log2(scale).is_integer():
        assert np.array_equal(scaled, unit)  # powers of two scale exactly
    else:
        assert np.abs(scaled - unit).max() <= 1e-6 * 4  # float32 kernel rounding, 4-unit block


def test_meshes_too_large_for_the_deformation_are_refused():
    with pytest.raises(MeshError, match="beyond 1e\\+100"):
        sdeform.Document(block_mesh(1e155))


# --------------------------------------------------------------------------- 7. raw exceptions


def test_arguments_of_the_wrong_type_raise_command_errors():
    doc, cid = one_curve()
    before = snapshot(doc)
    for call in (lambda: doc.set_twist(cid, 0, "a"), lambda: doc.set_scale(cid, 0, "f"),
                 lambda: doc.set_scale(cid, 0, 2, axis=3), lambda: doc.transform_curve(cid, "R"),
                 lambda: doc.transform_curve(cid, np.eye(3), "abc"), lambda: doc.move_control_points(cid, 5),
                 lambda: doc.move_control_points(cid, {0: "xyz"}), lambda: doc.link(cid, 3), lambda: doc.link("ab", (cid, 0)),
                 lambda: doc.set_blend(cid, 7), lambda: doc.set_constraint(cid, "rigid-segments", enabled="yes"),
                 lambda: doc.move_control_points(cid, {0: (0, 0, 0)}, drag=object()),
                 lambda: doc.move_control_points(cid, {0: (0, 0, 0)}, drag=True)):
        with pytest.raises(CommandError):
            call()
        assert snapshot(doc) == before


class Broken:
    """A component of every kind whose hooks raise plain Python errors."""

    name, version, parameters = "broken", "1", ()

    def create(self, mesh, **params):
        raise ZeroDivisionError("create broke")

    def validate(self, **params):
        if params.get("fail"):
            raise KeyError("validate broke")
        return dict(params)

    def precompute(self, context, **params):
        raise IndexError("precompute broke")

    def tangents(self, control_points, tangents, **params):
        raise ValueError("tangents broke")


class BrokenCommand(sdeform.Command):
    name = "broken-command"
    label = "Broken"

    def apply(self, state):
        raise RuntimeError("apply broke")


class BrokenPlugin:
    @sdeform.hookimpl
    def sdeform_handle_sources(self):
        return [Broken()]

    @sdeform.hookimpl
    def sdeform_blend_schemes(self):
        return [Broken()]

    @sdeform.hookimpl
    def sdeform_constraints(self):
        return [Broken()]

    @sdeform.hookimpl
    def sdeform_commands(self):
        return [BrokenCommand]


def test_plugin_failures_are_plugin_errors_naming_the_plugin_and_the_hook():
    doc, cid = one_curve(plugins=[BrokenPlugin()])
    other = doc.add_handle("polyline", points=POINTS + [0, 0.3, 0])[0]
    doc.link((cid, 2), (other, 0))
    before = snapshot(doc)
    for call, hook in ((lambda: doc.add_handle("broken"), "create"),
                       (lambda: doc.set_blend(cid, "broken", fail=1), "validate"),
                       (lambda: doc.set_blend(other, "broken"), "precompute"),
                       (lambda: doc.set_constraint(cid, "broken"), "tangents"),
                       (lambda: doc.push(BrokenCommand()), "apply")):
        with pytest.raises(PluginError, match=f"failed in {hook}") as err:
            call()
        assert "broken" in str(err.value)
        assert snapshot(doc) == before


# --------------------------------------------------------------------------- 8. silent coercion


@pytest.mark.parametrize("bad_id", [3.5, True, "1", None, np.float64(1.0)])
def test_curve_ids_must_be_integers(bad_id):
    doc, cid = one_curve()
    with pytest.raises(CommandError, match="curve id"):
        doc.set_twist(bad_id, 0, 0.1)
    with pytest.raises(CommandError):
        doc.link((bad_id, 0), (cid, 1))


@pytest.mark.parametrize("bad_index", [1.9, True, "1", np.float32(1)])
def test_control_point_indices_must_be_integers(bad_index):
    doc, cid = one_curve()
    with pytest.raises(CommandError, match="index must be an integer"):
        doc.set_twist(cid, bad_index, 0.1)
    assert doc.set_twist(cid, np.int64(1), 0.1)  # numpy integers are integers


def test_labels_must_be_text():
    doc, cid = one_curve()
    with pytest.raises(CommandError, match="macro label must be text"):
        with doc.macro(5):
            pass
    command = edit(doc, cid, roll=0.5)
    command.label = ("not", "text")
    with pytest.raises(CommandError, match="label must be text"):
        doc.push(command)


@pytest.mark.parametrize("influence", [-5.0, 2.0])
def test_influence_outside_0_1_is_refused(influence):
    class Source:
        name, version = "weighted", "1"

        def create(self, mesh, **params):
            spec = sdeform.HandleSpec(POINTS, np.full(mesh.n_vertices, 1, np.int8))
            spec.influence = np.full(mesh.n_vertices, influence)
            return [spec]

    class Plugin:
        @sdeform.hookimpl
        def sdeform_handle_sources(self):
            return [Source()]

    doc = sdeform.Document(block_mesh(), plugins=[Plugin()])
    with pytest.raises(HandleError, match=r"influence outside \[0, 1\]"):
        doc.add_handle("weighted")


@pytest.mark.parametrize("change, message", [
    (lambda p: p["state"]["curves"][0].update(extra=1), r"unknown \['extra'\]"),
    (lambda p: p["history"]["commands"][0]["data"].update(extra=1), r"unknown \['extra'\]"),
    (lambda p: p["history"]["commands"][0]["data"]["curves"][0].update(id=True), "curve id must be int"),
    (lambda p: p["history"]["commands"][0]["data"]["curves"][0].update(roll=0), "curve roll must be float"),
    (lambda p: p["history"]["commands"][-1]["data"].update(label=7), "text label"),
    (lambda p: p["history"]["commands"][-1]["data"].update(drag=1.5), "drag token"),
    (lambda p: p["state"].update(next_id=2**53 + 1), "next_id"),
])
def test_files_with_extra_keys_or_coerced_types_are_refused(change, message):
    doc, cid = one_curve()
    doc.set_twist(cid, 1, 0.5, drag="d")
    outer, payload = containers(session.dumps_session(doc))
    change(payload)
    with pytest.raises(SessionError, match=message):
        session.loads_session(resign(outer, payload))


def test_a_vertex_in_both_roi_and_end_side_is_refused_in_a_file():
    doc, cid = one_curve()
    outer, payload = containers(session.dumps_session(doc))
    for record in (payload["state"]["curves"][0], payload["history"]["commands"][0]["data"]["curves"][0]):
        roi = np.frombuffer(record["roi"]["data"], "<i8")
        end = np.unique(np.concatenate([np.frombuffer(record["end"]["data"], "<i8"), roi[:1]]))
        record["end"] = {"dtype": "<i8", "shape": [end.size], "data": end.tobytes()}
    with pytest.raises(SessionError, match="a vertex has one label"):
        session.loads_session(resign(outer, payload))


def test_a_restored_state_is_validated():
    doc, cid = one_curve()
    bad = doc.state.with_curve_fields(cid, scale=np.full((3, 3), 1e9))
    with pytest.raises(CommandError, match="scale must lie in"):
        doc.restore(bad)


def test_a_command_adding_an_invalid_curve_is_refused_by_the_api_and_the_reader():
    doc, cid = one_curve()
    curve = doc.curve(cid)
    bad = curve.replace(id=doc.state.next_id, n_frames=1)
    refused_alike(doc, AddHandle("polyline", [bad]))


@pytest.mark.parametrize("kwargs", [{"width": "x"}, {"height": 2.5}, {"width": True}, {"fov_y": "wide"},
                                    {"eye": "abc"}])
def test_camera_arguments_of_the_wrong_type_raise_camera_errors(kwargs):
    args = dict(eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0)) | kwargs
    with pytest.raises(sdeform.CameraError):
        sdeform.Camera(**args)


@pytest.mark.parametrize("labels", [np.array([0, 1, 4]), np.array([-1, 1, 2]), np.array([0.0, 1.5, 2.0]),
                                    np.array([0, 1, 2], dtype=np.uint8) + 250])
def test_a_handle_spec_with_labels_outside_the_four_is_refused(labels):
    """A handle source's region must hold only START, ROI, END and FIXED (0-3): another integer, a
    fraction or a wrapped unsigned value is refused, naming the source."""
    from sdeform.errors import HandleError
    from sdeform.protocols import HandleSpec
    spec = HandleSpec(np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]], labels)
    with pytest.raises(HandleError, match="'mine' produced region labels"):
        spec.validate(3, "mine")
    good = HandleSpec(spec.control_points, np.array([0, 1, 3], dtype=labels.dtype if labels.dtype.kind != "f" else float))
    assert np.array_equal(good.validate(3, "mine").region, [0, 1, 3])
