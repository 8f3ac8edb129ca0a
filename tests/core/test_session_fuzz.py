"""Fuzzing the session loader: raw byte damage, and structural damage behind a valid checksum.

Bounded in time (max_examples, small mesh) so it runs in CI with the rest.
The property: ``loads_session`` either raises SessionError, or returns a
document that is whole: its pose is finite, undoing everything gives the
rest mesh bit for bit, and redoing everything works.
"""

from __future__ import annotations

import hashlib

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sdeform
import sdeform.shapes
from sdeform import session, session_writer
from sdeform.errors import SessionError

FUZZ = settings(max_examples=200, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _small_session() -> bytes:
    doc = sdeform.Document(sdeform.shapes.block(divisions=(16, 4, 4)), n_frames=24)
    a, = doc.add_handle("polyline", points=[[-1.8, 0, 0], [-1.2, 0, 0], [-0.6, 0, 0]])
    b, = doc.add_handle("polyline", points=[[0.3, 0, 0], [1.0, 0, 0], [1.7, 0, 0]])
    doc.link((b, 0), (a, 2))
    for i in range(3):
        doc.move_control_points(a, {2: (-0.6, 0.05 * (i + 1), 0)}, drag="d")
    doc.set_twist(b, 1, 0.5)
    doc.set_scale(b, 2, 1.2)
    with doc.macro("both"):
        doc.move_control_points(b, {0: (0.3, 0.05, 0)})
        doc.set_twist(a, 0, 0.1)
    doc.undo()
    return session.dumps_session(doc)


DATA = _small_session()
OUTER = msgpack.unpackb(DATA, raw=False)
BLOBS_AND_TREE = OUTER["payload"]


def _assert_whole(doc) -> None:
    positions = doc.positions
    assert positions.shape == (doc.mesh.n_vertices, 3) and np.isfinite(positions).all()
    while doc.can_undo:
        doc.undo()
    assert doc.positions.tobytes() == doc.mesh.vertices.tobytes()
    while doc.can_redo:
        doc.redo()
    assert np.isfinite(doc.positions).all()


def _load(data: bytes):
    try:
        doc = session.loads_session(data, name="fuzz")
    except SessionError:
        return None
    _assert_whole(doc)
    return doc


def test_the_unfuzzed_session_is_whole():
    assert _load(DATA) is not None


@FUZZ
@given(st.data())
def test_damaged_bytes_never_escape_as_other_errors(data):
    raw = bytearray(DATA)
    for _ in range(data.draw(st.integers(1, 4), label="edits")):
        op = data.draw(st.sampled_from(["flip", "set", "cut", "insert", "delete"]), label="op")
        at = data.draw(st.integers(0, max(len(raw) - 1, 0)), label="offset")
        if op == "flip" and raw:
            raw[at] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "set" and raw:
            raw[at] = data.draw(st.integers(0, 255))
        elif op == "cut":
            del raw[at:]
        elif op == "insert":
            raw[at:at] = data.draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del raw[at:at + data.draw(st.integers(1, 8))]
    if bytes(raw) == DATA:
        return
    with pytest.raises(SessionError):
        session.loads_session(bytes(raw), name="fuzz")


# Structural fuzzing: decode the payload, damage one node, re-pack with a valid checksum.

_LEAVES = st.one_of(
    st.none(), st.booleans(), st.integers(-2**63, 2**64 - 1), st.sampled_from([0, 1, -1, 2, 3, 7, 2**31, 2**53]),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from(["edit-curve", "add-handle", "delete-curve", "macro", "gaussian", "polyline", "<f8", "<i8",
                     "|i1", "tuple", "dtype", "shape", "data"]),
    st.binary(max_size=48),
)
_VALUES = st.recursive(_LEAVES, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)), max_leaves=8)


def _paths(node, prefix=()):
    """Every (path, node) in the payload tree."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _repack(payload) -> bytes:
    blobs: list = []
    tree = session_writer._extract_blobs(payload, blobs, {}, 0)
    packed = msgpack.packb(blobs, use_bin_type=True) + msgpack.packb(tree, use_bin_type=True)
    outer = dict(OUTER, sha256=hashlib.sha256(packed).digest(), payload=packed)
    return msgpack.packb(outer, use_bin_type=True)


#: Where damage lands: mostly the history and state, where the checks are subtle.
_SECTIONS = ["history"] * 4 + ["state"] * 3 + ["mesh", "components", "writer"]


def _mutate(data, payload):
    section = data.draw(st.sampled_from(_SECTIONS), label="section")
    if section not in payload:
        payload[section] = data.draw(_VALUES, label="section value")
        return
    paths = [p for p, _ in _paths(payload[section], (section,))]
    path = paths[data.draw(st.integers(0, 2**32 - 1), label="path") % len(paths)]
    parent = payload
    for key in path[:-1]:
        parent = parent[key]
    key = path[-1]
    node = parent[key]
    action = data.draw(st.sampled_from(["replace", "delete", "duplicate", "tweak", "bytes"]), label="action")
    if action == "replace":
        parent[key] = data.draw(_VALUES, label="value")
    elif action == "delete":
        del parent[key]
    elif action == "duplicate" and isinstance(parent, list):
        parent.insert(key, parent[key])
    elif action == "tweak" and type(node) in (int, float):
        parent[key] = node + data.draw(st.sampled_from([1, -1, 0.5, 1e-12, -1e300, 2**40]), label="delta")
    elif action == "bytes" and isinstance(node, bytes) and node:
        raw = bytearray(node)
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= 0xFF
        if data.draw(st.booleans(), label="resize"):
            raw = raw[: data.draw(st.integers(0, len(raw)))]
        parent[key] = bytes(raw)
    else:
        parent[key] = data.draw(_VALUES, label="fallback value")


@FUZZ
@given(st.data())
def test_damaged_structure_behind_a_valid_checksum_is_refused_or_whole(data):
    payload = session._unpack_payload(BLOBS_AND_TREE)
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        _mutate(data, payload)
    try:
        damaged = _repack(payload)
    except (TypeError, ValueError, OverflowError, SessionError):
        return  # not representable in msgpack: cannot be in a file
    _load(damaged)
