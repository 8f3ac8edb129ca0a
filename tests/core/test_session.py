"""Session files: exact round trips with history, corruption, crash safety, hostile files, size."""

from __future__ import annotations

import ast
import hashlib
import os
import stat
import tracemalloc
from pathlib import Path

import msgpack
import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform import replay, session
from sdeform.errors import SessionError
from sdeform.history import Command
from sdeform_test_support import armadillo, drag_history

REPO = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- helpers


def posed_document(mesh=None) -> sdeform.Document:
    """Three curves with merged and separate moves, twists, scales, a rigid motion, a macro,
    a deleted curve and two undone steps (a redo tail)."""
    doc = sdeform.Document(mesh or sdeform.shapes.block())
    a, = doc.add_handle("polyline", points=[[-1.8, 0, 0], [-1.3, 0, 0], [-0.8, 0, 0]])
    b, = doc.add_handle("polyline", points=[[-0.4, 0, 0], [0.1, 0, 0], [0.6, 0, 0]])
    c, = doc.add_handle("polyline", points=[[1.0, 0, 0], [1.4, 0, 0], [1.8, 0, 0]])
    d, = doc.add_handle("polyline", points=[[0.7, 0.0, 0.0], [0.95, 0.0, 0.0]])  # made at rest: polylines bind the posed mesh
    for i in range(1, 6):  # one drag: five events, one undo step
        doc.move_control_points(a, {2: (-0.8, 0.04 * i, 0.01 * i)}, drag="drag-1")
    doc.move_control_points(a, {1: (-1.3, 0.05, 0.0)})
    doc.set_twist(b, 2, 0.6, spread=2)
    doc.set_scale(b, 1, 1.25, axis="v")
    angle = 0.3
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    doc.transform_curve(c, rotation, (0.0, 0.1, 0.0))
    with doc.macro("Pose tip"):
        doc.set_twist(c, 0, -0.2)
        doc.move_control_points(c, {2: (1.7, 0.5, 0.1)})
    doc.set_twist(d, 1, 0.4)
    doc.delete_curve(d)  # stays deleted: the history holds the edited curve
    doc.delete_curve(b)
    doc.undo()  # this deletion goes to the redo tail and is dropped by the next edit
    doc.move_control_points(b, {0: (-0.4, 0.02, 0.0)}, drag="drag-2")
    doc.move_control_points(b, {0: (-0.4, 0.04, 0.0)}, drag="drag-2")
    doc.set_scale(c, 2, 0.8)
    doc.undo()
    doc.undo()
    return doc


def containers(data: bytes) -> tuple[dict, dict]:
    """The outer map and the payload map (blob references resolved) of session bytes."""
    outer = msgpack.unpackb(data, raw=False)
    return outer, session._unpack_payload(outer["payload"])


def resign(outer: dict, payload: dict | bytes) -> bytes:
    """Session bytes with this payload (a map, packed after an empty blob table, or raw bytes)
    and a correct checksum, to reach the checks behind it."""
    packed = payload if isinstance(payload, bytes) else msgpack.packb([]) + msgpack.packb(payload)
    outer = dict(outer, sha256=hashlib.sha256(packed).digest(), payload=packed)
    return msgpack.packb(outer, use_bin_type=True)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(document, path, file bytes, positions at save) of the posed document."""
    doc = posed_document()
    path = tmp_path_factory.mktemp("session") / "pose.sdeform"
    positions = doc.positions.copy()
    doc.save(path)
    return doc, path, path.read_bytes(), positions


# --------------------------------------------------------------------------- round trip


def test_reopened_positions_are_bit_identical(saved):
    doc, path, _, positions = saved
    again = sdeform.open_session(path)
    assert again.positions.tobytes() == positions.tobytes()
    assert again.mesh.vertices.tobytes() == doc.mesh.vertices.tobytes()
    assert np.array_equal(again.mesh.faces, doc.mesh.faces)


def test_reopened_history_undoes_to_rest_and_redoes_to_the_saved_pose(saved):
    doc, path, _, positions = saved
    again = sdeform.open_session(path)
    assert again.history.index == doc.history.index
    assert [c.label for c in again.history.commands] == [c.label for c in doc.history.commands]
    assert again.can_redo  # the redo tail survives
    steps = 0
    while again.can_undo:
        again.undo()
        steps += 1
    assert steps == doc.history.index
    assert again.curves == {}
    assert again.positions.tobytes() == again.mesh.vertices.tobytes()
    for _ in range(steps):
        again.redo()
    assert again.positions.tobytes() == positions.tobytes()
    # The redo tail reaches the same pose as in the original document.
    reference = posed_document()
    while reference.can_redo:
        reference.redo()
    while again.can_redo:
        again.redo()
    assert again.positions.tobytes() == reference.positions.tobytes()


def test_reopened_curves_equal_the_saved_ones(saved):
    doc, path, _, _ = saved
    again = sdeform.open_session(path)
    assert list(again.curves) == list(doc.curves)
    for cid, curve in doc.curves.items():
        assert replay._differs(curve, again.curves[cid]) is None
    assert again.state.next_id == doc.state.next_id
    new = again.add_handle("polyline", points=[[-1.0, 0.2, 0.0], [-0.6, 0.2, 0.0]])
    assert new == [doc.state.next_id]  # ids are never reused, not even those of undone curves


def test_saving_a_reopened_session_gives_the_same_bytes(saved, tmp_path):
    _, path, data, _ = saved
    again = sdeform.open_session(path)
    again.save(tmp_path / "again.sdeform")
    assert (tmp_path / "again.sdeform").read_bytes() == data
    assert session.dumps_session(again) == data


def test_dirty_flag_follows_saves_edits_and_undo(tmp_path):
    doc = sdeform.Document(sdeform.shapes.block())
    assert not doc.is_dirty
    a, = doc.add_handle("polyline", points=[[-1.5, 0, 0], [0, 0, 0], [1.5, 0, 0]])
    assert doc.is_dirty
    doc.save(tmp_path / "a.sdeform")
    assert not doc.is_dirty
    doc.move_control_points(a, {2: (1.5, 0.2, 0)}, drag="d")
    assert doc.is_dirty
    doc.undo()
    assert not doc.is_dirty
    doc.redo()
    again = sdeform.open_session(tmp_path / "a.sdeform")
    assert not again.is_dirty and again.history.index == 1
    again.move_control_points(a, {2: (1.5, 0.3, 0)}, drag="d")
    assert again.is_dirty
    again.undo()
    assert not again.is_dirty


def test_a_drag_never_merges_across_a_save(tmp_path):
    doc = sdeform.Document(sdeform.shapes.block())
    a, = doc.add_handle("polyline", points=[[-1.5, 0, 0], [0, 0, 0], [1.5, 0, 0]])
    doc.move_control_points(a, {2: (1.5, 0.1, 0)}, drag="d")
    doc.save(tmp_path / "a.sdeform")
    doc.move_control_points(a, {2: (1.5, 0.2, 0)}, drag="d")
    assert len(doc.history.commands) == 3
    again = sdeform.open_session(tmp_path / "a.sdeform")
    again.move_control_points(a, {2: (1.5, 0.2, 0)}, drag="d")
    assert len(again.history.commands) == 3
    again.undo()
    assert not again.is_dirty


def test_an_autosave_keeps_the_document_dirty(tmp_path):
    doc = posed_document()
    session.save_session(doc, tmp_path / "auto.sdeform", mark_clean=False)
    assert doc.is_dirty
    assert sdeform.open_session(tmp_path / "auto.sdeform").positions.tobytes() == doc.positions.tobytes()


def test_an_empty_document_round_trips(tmp_path):
    doc = sdeform.Document(sdeform.shapes.cylinder(), n_frames=64)
    doc.save(tmp_path / "empty.sdeform")
    again = sdeform.open_session(tmp_path / "empty.sdeform")
    assert again.curves == {} and again.n_frames == 64 and not again.can_undo
    assert again.positions.tobytes() == doc.mesh.vertices.tobytes()


def skeleton_document():
    """A T-shaped mesh: a linked trunk and branch, a rings blend, a bend, a merge, a deleted linked curve."""
    from sdeform.shapes import t_shape

    doc = sdeform.Document(t_shape())
    trunk, = doc.add_handle("polyline", points=[[-2, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])
    branch, = doc.add_handle("polyline", points=[[0, 0.35, 0], [0, 1.0, 0], [0, 1.65, 0], [0, 2.3, 0]])
    doc.link((branch, 0), (trunk, 2))
    doc.set_blend(branch, "rings", max_rings=6)
    points = doc.curves[trunk].control_points
    angle = np.radians(40)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    doc.move_control_points(trunk, {3: rotation @ points[3], 4: rotation @ points[4]}, drag="bend")
    doc.set_twist(branch, 3, 0.5)
    end = doc.posed_control_points(branch)[2:]  # a polyline is given where the posed figure is
    tip, = doc.add_handle("polyline", points=[end[1] - 0.15 * (end[1] - end[0]), end[1]])
    doc.link((tip, 1), (branch, 3))
    doc.delete_curve(tip)  # a macro: unlink, then delete
    return doc


def test_a_linked_skeleton_round_trips_exactly(tmp_path):
    doc = skeleton_document()
    assert doc.links and any(c.name == "macro" for c in doc.history.commands)
    positions = doc.positions.copy()
    doc.save(tmp_path / "skeleton.sdeform")
    again = sdeform.open_session(tmp_path / "skeleton.sdeform")
    assert again.links == doc.links
    assert again.positions.tobytes() == positions.tobytes()
    while again.can_undo:
        again.undo()
    assert again.links == frozenset() and again.positions.tobytes() == again.mesh.vertices.tobytes()
    while again.can_redo:
        again.redo()
    assert again.positions.tobytes() == positions.tobytes()
    assert session.dumps_session(again) == (tmp_path / "skeleton.sdeform").read_bytes()
    blend = {r["name"]: r for r in session.read_session(tmp_path / "skeleton.sdeform").components}["rings"]
    assert blend["kind"] == "blend scheme" and blend["plugin"] == "blend_rings"


def test_merged_curves_round_trip(tmp_path):
    from sdeform.shapes import t_shape

    doc = sdeform.Document(t_shape())
    a, = doc.add_handle("polyline", points=[[-2, 0, 0], [-1, 0, 0], [0, 0, 0]])
    b, = doc.add_handle("polyline", points=[[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    merged = doc.merge_curves(a, b)
    doc.move_control_points(merged, {4: (2.0, 0.6, 0.0)})
    doc.save(tmp_path / "merged.sdeform")
    again = sdeform.open_session(tmp_path / "merged.sdeform")
    assert list(again.curves) == [merged]
    assert again.positions.tobytes() == doc.positions.tobytes()
    again.undo()
    again.undo()
    assert set(again.curves) == {a, b}


def test_links_that_disagree_with_the_history_are_refused(tmp_path):
    data = session.dumps_session(skeleton_document())
    outer, payload = containers(data)
    step = next(c for c in payload["history"]["commands"] if c["name"] == "set-links")
    step["data"]["old"] = [[1, 0, 2, 0]]
    with pytest.raises(SessionError, match="links.*inconsistent"):
        session.loads_session(resign(outer, payload))


# --------------------------------------------------------------------------- corruption


def test_every_sampled_truncation_is_refused(saved):
    _, _, data, _ = saved
    rng = np.random.default_rng(4)
    lengths = set(range(0, 64)) | set(rng.integers(64, len(data), 200).tolist()) | {len(data) - 1}
    assert len(lengths) >= 200
    for n in sorted(lengths):
        with pytest.raises(SessionError):
            session.loads_session(data[:n], name="cut")


def test_every_sampled_byte_flip_is_refused(saved):
    _, _, data, _ = saved
    rng = np.random.default_rng(5)
    offsets = np.concatenate([np.arange(40), rng.integers(40, len(data), 220)])
    assert len(set(offsets.tolist())) >= 200
    for offset in offsets:
        flipped = bytearray(data)
        flipped[offset] ^= 1 << int(rng.integers(0, 8))
        with pytest.raises(SessionError):
            session.loads_session(bytes(flipped), name="flip")


def test_corrupt_payload_is_named_as_a_checksum_mismatch(saved):
    _, _, data, _ = saved
    flipped = bytearray(data)
    flipped[-100] ^= 0xFF
    with pytest.raises(SessionError, match="checksum"):
        session.loads_session(bytes(flipped), name="pose.sdeform")


@pytest.mark.parametrize("content, message", [
    (b"", "truncated"),
    (b"ply\nformat ascii 1.0\n", "not an sdeform session"),
    (msgpack.packb({"magic": "other", "format_version": 1}), "not an sdeform session"),
])
def test_files_that_are_not_sessions_are_refused(tmp_path, content, message):
    path = tmp_path / "x.sdeform"
    path.write_bytes(content)
    with pytest.raises(SessionError, match=message):
        sdeform.open_session(path)


def test_missing_file_and_folder_are_refused(tmp_path):
    with pytest.raises(SessionError, match="cannot read"):
        sdeform.open_session(tmp_path / "nope.sdeform")
    with pytest.raises(SessionError, match="folder"):
        sdeform.open_session(tmp_path)


# --------------------------------------------------------------------------- crash safety


@pytest.mark.parametrize("fail", ["replace", "fsync"])
def test_an_interrupted_save_leaves_the_old_file_and_the_document(tmp_path, monkeypatch, fail):
    path = tmp_path / "pose.sdeform"
    doc = sdeform.Document(sdeform.shapes.block())
    a, = doc.add_handle("polyline", points=[[-1.5, 0, 0], [0, 0, 0], [1.5, 0, 0]])
    doc.save(path)
    old = path.read_bytes()
    doc.move_control_points(a, {2: (1.5, 0.4, 0)})
    index, clean, positions = doc.history.index, doc.history.clean_index, doc.positions.copy()

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, fail, broken)
    with pytest.raises(SessionError, match="previous file is untouched"):
        doc.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pose.sdeform"]  # no temporary file left
    assert doc.is_dirty and doc.history.clean_index == clean and doc.history.index == index
    assert doc.positions.tobytes() == positions.tobytes()
    assert sdeform.open_session(path).history.index == 1


def test_an_interrupt_during_save_leaves_no_temporary_file(tmp_path, monkeypatch):
    path = tmp_path / "pose.sdeform"
    doc = posed_document()
    doc.save(path)
    old = path.read_bytes()
    doc.undo()

    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        doc.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == old and doc.is_dirty
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pose.sdeform"]


def test_an_unserialisable_command_fails_before_touching_the_file(tmp_path):
    class Stray(Command):
        name = "stray"
        label = "Stray"

        def apply(self, state):
            return state

        def revert(self, state):
            return state

    path = tmp_path / "pose.sdeform"
    doc = sdeform.Document(sdeform.shapes.block())
    doc.save(path)
    old = path.read_bytes()
    doc.push(Stray())
    with pytest.raises(SessionError, match="stray.*sdeform_commands"):
        doc.save(path)
    assert path.read_bytes() == old and doc.is_dirty
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pose.sdeform"]


def test_save_inside_a_macro_is_refused(tmp_path):
    doc = sdeform.Document(sdeform.shapes.block())
    with doc.macro("half done"):
        with pytest.raises(SessionError, match="grouped edit"):
            doc.save(tmp_path / "x.sdeform")
    assert not (tmp_path / "x.sdeform").exists()


def test_save_keeps_permissions_and_symlinks(tmp_path):
    doc = posed_document()
    real = tmp_path / "real.sdeform"
    doc.save(real)
    real.chmod(0o640)
    link = tmp_path / "link.sdeform"
    link.symlink_to(real)
    doc.move_control_points(1, {0: (-1.8, 0.1, 0.0)})
    doc.save(link)
    assert link.is_symlink() and stat.S_IMODE(real.stat().st_mode) == 0o640
    assert sdeform.open_session(real).positions.tobytes() == doc.positions.tobytes()


def test_save_onto_a_folder_is_refused(tmp_path):
    with pytest.raises(SessionError, match="folder"):
        sdeform.Document(sdeform.shapes.block()).save(tmp_path)


# --------------------------------------------------------------------------- versions and migrations


def test_a_newer_format_version_is_refused_naming_both_versions(saved):
    _, _, data, _ = saved
    outer, _ = containers(data)
    newer = resign(dict(outer, format_version=session.FORMAT_VERSION + 1), outer["payload"])
    with pytest.raises(SessionError, match=f"version {session.FORMAT_VERSION + 1}.*version {session.FORMAT_VERSION}"):
        session.loads_session(newer)


def test_an_older_version_opens_through_its_migration(saved, monkeypatch):
    doc, _, data, positions = saved
    calls = []

    def one_to_two(payload):
        calls.append(sorted(payload))
        return payload

    current = session.FORMAT_VERSION
    monkeypatch.setattr(session, "FORMAT_VERSION", current + 1)
    monkeypatch.setattr(session, "MIGRATIONS", {**session.MIGRATIONS, current: one_to_two})
    again = session.loads_session(data)
    assert calls == [sorted(session._PAYLOAD_KEYS)]
    assert again.positions.tobytes() == positions.tobytes()
    monkeypatch.setattr(session, "MIGRATIONS", {})
    with pytest.raises(SessionError, match=f"no migration from session format version {current} to {current + 1}"):
        session.loads_session(data)


def test_a_version_1_file_opens_and_warns_only_when_it_links_curves(saved, tmp_path):
    """Version 2 changed what a linked child's edits mean (they turn with the parent); the fields
    are the same, so a version-1 file opens through the migration, with a warning if it links."""
    outer, _ = containers(saved[2])
    old = resign(dict(outer, format_version=1), outer["payload"])
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = session.loads_session(old)  # no links: no warning
    assert again.positions.tobytes() == saved[3].tobytes()
    linked = skeleton_document()
    outer, _ = containers(session.dumps_session(linked))
    with pytest.warns(session.SessionWarning, match="format version 1.*composition"):
        again = session.loads_session(resign(dict(outer, format_version=1), outer["payload"]))
    assert again.positions.tobytes() == linked.positions.tobytes()
    again.save(tmp_path / "new.sdeform")
    assert session.read_session(tmp_path / "new.sdeform").format_version == session.FORMAT_VERSION == 5


@pytest.mark.parametrize("version", [0, -1, "1", 1.0, True, None])
def test_invalid_version_values_are_refused(saved, version):
    outer, _ = containers(saved[2])
    with pytest.raises(SessionError, match="version"):
        session.loads_session(resign(dict(outer, format_version=version), outer["payload"]))


# --------------------------------------------------------------------------- unknown names


def test_an_unknown_command_is_refused_by_name(saved):
    outer, payload = containers(saved[2])
    payload["history"]["commands"][1]["name"] = "frobnicate"
    with pytest.raises(SessionError, match="unknown command 'frobnicate'"):
        session.loads_session(resign(outer, payload))


def test_an_unknown_component_is_refused_naming_it_and_its_plugin(saved):
    outer, payload = containers(saved[2])
    record = next(r for r in payload["components"] if r["name"] == "polyline")
    record.update(name="lasso", plugin="lasso_tools", distribution="sdeform-lasso", distribution_version="2.1")
    with pytest.raises(SessionError, match=r"handle source 'lasso'.*plugin 'lasso_tools'.*sdeform-lasso 2\.1"):
        session.loads_session(resign(outer, payload))


def test_a_missing_builtin_plugin_is_named(saved):
    pm = sdeform.get_plugin_manager(entry_points=False)
    with pytest.raises(SessionError, match="'polyline'.*plugin 'source_polyline'"):
        session.loads_session(saved[2], plugin_manager=pm)


def test_an_unrecorded_component_in_the_data_is_refused(saved):
    outer, payload = containers(saved[2])
    payload["state"]["curves"][0]["blend"] = {"tuple": ["swirl", {"tuple": []}]}
    with pytest.raises(SessionError, match="blend scheme 'swirl'"):
        session.loads_session(resign(outer, payload))


def test_a_changed_component_version_opens_with_a_warning(saved):
    outer, payload = containers(saved[2])
    record = next(r for r in payload["components"] if r["name"] == "polyline")
    record["version"] = "0.1"
    with pytest.warns(session.SessionWarning, match="polyline.*0.1"):
        session.loads_session(resign(outer, payload))


def test_the_components_used_are_recorded_with_plugins_and_versions(saved):
    _, payload = containers(saved[2])
    polyline = next(r for r in payload["components"] if r["name"] == "polyline")
    assert polyline["kind"] == "handle source" and polyline["plugin"] == "source_polyline"
    assert polyline["version"] == sdeform.Document(sdeform.shapes.block()).components.handle_sources.version("polyline")
    assert polyline["distribution"] == "sdeform"


# --------------------------------------------------------------------------- checked contents


def _edit_index(payload) -> int:
    return next(i for i, c in enumerate(payload["history"]["commands"]) if c["name"] == "edit-curve")


@pytest.mark.parametrize("change, message", [
    (lambda p: p["history"].update(index=99), "history index 99 is out of range"),
    (lambda p: p["history"].update(index=-1), "out of range"),
    (lambda p: p["history"].update(clean_index=1000), "clean index"),
    (lambda p: p["state"].update(next_id=1), "next_id"),
    (lambda p: p["state"].update(layers=[]), "unknown.*layers"),
    (lambda p: p["state"].update(links=[[1, 0, 1, 2]]), "join two curves"),
    (lambda p: p["state"].update(links=[[2, 0, 1, 2]]), "smaller joint first"),
    (lambda p: p["state"].update(links=[[1, 0, 2, True]]), "not \\[curve, index"),
    (lambda p: p["state"].update(links=[[1, 2, 2, 0]]), "gives links"),
    (lambda p: p["state"]["settings"].update(n_frames=1), "n_frames"),
    (lambda p: p["history"]["commands"][_edit_index(p)]["data"].pop("old"), r"must hold exactly .*missing \['old'\]"),
    (lambda p: p["history"]["commands"][_edit_index(p)]["data"].update(curve="x"), "integer curve id"),
    (lambda p: p["history"]["commands"][_edit_index(p)].update(data=[1, 2]), "command name and its data"),
    (lambda p: p["history"]["commands"].insert(1, p["history"]["commands"][0]), "already exists"),
    (lambda p: p["history"]["commands"].pop(0), "does not exist|does not replay"),
    (lambda p: p["state"]["curves"].pop(), "saved state"),
    (lambda p: p["state"]["curves"][0].update(roll=0.5), "different roll"),
    (lambda p: p["mesh"]["faces"].update(dtype="<f8"), "dtype"),
    (lambda p: p["mesh"]["vertices"].update(shape=[10**8, 3]), "bytes of data"),
    (lambda p: p["mesh"].update(vertices={"dtype": "<f8", "shape": [1, 3], "data": b"\0" * 24}), "out of range"),
    (lambda p: p["mesh"]["vertices"].update(dtype="O"), "not allowed"),
    (lambda p: p["components"].append({"kind": "widget", "name": "w", "plugin": None, "version": None,
                                       "distribution": None, "distribution_version": None}), "kind 'widget'"),
    (lambda p: p.update(extra=1), "payload must hold exactly"),
    (lambda p: p["writer"].update(version=3), "writer 'version' must be str"),
])
def test_inconsistent_contents_are_refused(saved, change, message):
    outer, payload = containers(saved[2])
    change(payload)
    with pytest.raises(SessionError, match=message):
        session.loads_session(resign(outer, payload))


def test_an_edit_whose_old_values_disagree_with_the_history_is_refused(saved):
    outer, payload = containers(saved[2])
    data = payload["history"]["commands"][_edit_index(payload)]["data"]
    points = np.frombuffer(data["old"]["control_points"]["data"], "<f8").copy()
    points[0] += 1e-12
    data["old"]["control_points"]["data"] = points.tobytes()
    with pytest.raises(SessionError, match="inconsistent"):
        session.loads_session(resign(outer, payload))


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_edit_values_are_refused(saved, value):
    outer, payload = containers(saved[2])
    data = payload["history"]["commands"][_edit_index(payload)]["data"]
    points = np.frombuffer(data["new"]["control_points"]["data"], "<f8").copy()
    points[1] = value
    data["new"]["control_points"]["data"] = points.tobytes()
    with pytest.raises(SessionError, match="finite"):
        session.loads_session(resign(outer, payload))


# --------------------------------------------------------------------------- hostile files


def test_declared_sizes_are_refused_before_allocating(saved):
    outer, payload = containers(saved[2])
    payload["mesh"]["vertices"] = {"dtype": "<f8", "shape": [2**28, 3], "data": b"\0" * 48}
    hostile = resign(outer, payload)
    tracemalloc.start()
    with pytest.raises(SessionError, match="bytes of data"):
        session.loads_session(hostile)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20 * len(hostile)  # nowhere near the 24 GB declared


@pytest.mark.parametrize("raw", [
    b"\xc6\xff\xff\xff\xf0" + b"\0" * 16,   # bin of 4 GB
    b"\xdd\xff\xff\xff\xf0" + b"\0" * 16,   # array of 4 G items
    b"\xdf\xff\xff\xff\xf0" + b"\0" * 16,   # map of 4 G pairs
    b"\xdb\xff\xff\xff\xf0" + b"\0" * 16,   # str of 4 GB
    b"\xc7\x04\x05abcd",                    # an extension type
    b"\x91" * 5000 + b"\xc0",               # nesting 5000 deep
])
def test_hostile_msgpack_payloads_are_refused(saved, raw):
    outer, _ = containers(saved[2])
    tracemalloc.start()
    with pytest.raises(SessionError):
        session.loads_session(resign(outer, raw))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 50 * len(saved[2])


def test_blob_references_cannot_amplify_a_small_file(saved):
    outer, payload = containers(saved[2])
    ref = {"dtype": "<f8", "shape": [512], "blob": 0}
    payload["state"]["curves"] = [ref] * 20000  # 80 MB from a file of a few kB
    packed = msgpack.packb([b"\0" * 4096]) + msgpack.packb(payload)
    with pytest.raises(SessionError, match="more blob bytes"):
        session.loads_session(resign(outer, packed))


@pytest.mark.parametrize("table, message", [
    ([b"x" * 200], "blob 1, but there are 1 blobs"),
    ({"a": 1}, "blob table must be a list"),
    (["text"], "blob table must be a list"),
])
def test_bad_blob_tables_are_refused(saved, table, message):
    outer, payload = containers(saved[2])
    payload["state"]["curves"] = [{"dtype": "<f8", "shape": [25], "blob": 1}]
    packed = msgpack.packb(table) + msgpack.packb(payload)
    with pytest.raises(SessionError, match=message):
        session.loads_session(resign(outer, packed))


def test_trailing_bytes_after_the_payload_are_refused(saved):
    outer, payload = containers(saved[2])
    with pytest.raises(SessionError, match="extra bytes"):
        session.loads_session(resign(outer, msgpack.packb([]) + msgpack.packb(payload) + b"\xc0"))


def _with_raw_value(outer, payload, put, levels: int) -> bytes:
    """Session bytes where ``put(payload, marker)`` places ``levels`` nested {"tuple": [...]} maps,
    spliced in as raw msgpack (deeper than msgpack's packer would write)."""
    marker = "NESTED-VALUE-MARKER"
    put(payload, marker)
    packed = msgpack.packb(payload)
    deep = b"\x81\xa5tuple\x91" * levels + b"\xc0"
    packed = packed.replace(msgpack.packb(marker), deep)
    return resign(outer, msgpack.packb([]) + packed)


def _in_edit(payload, value):
    edit = payload["history"]["commands"][_edit_index(payload)]["data"]
    edit["old"]["roll"] = edit["new"]["roll"] = value


def _in_curve(payload, value):
    payload["state"]["curves"][0]["constraints"] = value


def _in_params(payload, value):
    payload["state"]["curves"][0]["blend"] = {"tuple": ["gaussian", {"tuple": [{"tuple": ["s", value]}]}]}


@pytest.mark.parametrize("levels", [50, 300, 505])
@pytest.mark.parametrize("put", [_in_edit, _in_curve, _in_params])
def test_deep_nesting_inside_commands_and_curves_is_refused(saved, levels, put):
    outer, payload = containers(saved[2])
    with pytest.raises(SessionError):
        session.loads_session(_with_raw_value(outer, payload, put, levels))


def test_deeply_nested_macros_are_refused(saved):
    outer, payload = containers(saved[2])
    commands = payload["history"]["commands"]
    entry = commands[-1]
    for _ in range(100):
        entry = {"name": "macro", "data": {"label": "m", "children": [entry]}}
    commands[-1] = entry
    with pytest.raises(SessionError, match="macros nested deeper"):
        session.loads_session(resign(outer, payload))


def test_loading_code_never_unpickles_or_evaluates():
    """No pickle, marshal or eval reachable from the session loader's modules."""
    banned_modules = {"pickle", "cPickle", "marshal", "shelve", "dill", "cloudpickle", "joblib"}
    banned_calls = {"eval", "exec", "compile", "__import__"}
    for name in ("session.py", "session_writer.py", "replay.py", "serial.py", "commands.py", "history.py", "state.py"):
        tree = ast.parse((REPO / "sdeform" / name).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                assert not {a.name.split(".")[0] for a in node.names} & banned_modules, name
            if isinstance(node, ast.ImportFrom):
                assert (node.module or "").split(".")[0] not in banned_modules, name
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                assert node.func.id not in banned_calls, name
            if isinstance(node, ast.Attribute):
                assert node.attr not in {"load", "loads"} or not isinstance(node.value, ast.Name) \
                    or node.value.id not in banned_modules, name


# --------------------------------------------------------------------------- size


@pytest.fixture(scope="module")
def armadillo_session(tmp_path_factory):
    mesh = armadillo(1)
    assert mesh.n_vertices == 172966
    doc = sdeform.Document(mesh)
    center, radius = mesh.bounding_sphere
    for offset in ([0.3, 0.2, 0.0], [-0.3, 0.2, 0.0], [0.0, -0.5, 0.0]):
        o = np.array(offset) * radius
        doc.add_handle("polyline", points=[center + o, center + 1.5 * o, center + 2 * o])
    drag_history(doc, 10_000)
    path = tmp_path_factory.mktemp("armadillo") / "armadillo.sdeform"
    doc.save(path)
    return doc, path


def test_ten_thousand_drag_steps_cost_at_most_5_mb_beyond_the_mesh(armadillo_session):
    doc, path = armadillo_session
    n_commands = len(doc.history.commands)
    assert 3000 < n_commands < 8000  # half the steps merged into drags, half did not
    mesh_bytes = doc.mesh.n_vertices * 3 * 8 + doc.mesh.n_faces * 3 * 4  # as stored: float64, int32
    size = path.stat().st_size
    assert size <= mesh_bytes + 5 * 2**20, (size, mesh_bytes, n_commands)
    again = sdeform.open_session(path)
    assert again.history.index == n_commands
    assert again.positions.tobytes() == doc.positions.tobytes()
