"""Property (issue 14): any sequence of valid API calls saves and reopens as the same document.

Each step of a random sequence (edits, links, blends, deletes, undo and
redo) is followed by a save and an open: the reopened document writes the
same bytes, holds the same curves, links, ids and history, and its
positions are bit-identical; undoing all of it gives the rest mesh.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sdeform
import sdeform.shapes
from sdeform import session
from sdeform.errors import SdeformError
from sdeform_test_support import curve_values

MESH = sdeform.shapes.block(divisions=(12, 3, 3))
unit = st.floats(-1.0, 1.0, allow_nan=False)
pick = st.integers(0, 1000)

steps = st.one_of(
    st.tuples(st.just("add"), st.floats(-1.8, 0.5), st.floats(-0.3, 0.3)),
    st.tuples(st.just("move"), pick, pick, st.tuples(unit, unit, unit), st.sampled_from([None, "a", "b", 7])),
    st.tuples(st.just("twist"), pick, pick, st.floats(-3, 3), st.floats(0.5, 4)),
    st.tuples(st.just("scale"), pick, pick, st.floats(0.3, 2.5), st.sampled_from(["both", "v", "w"])),
    st.tuples(st.just("transform"), pick, st.floats(-0.6, 0.6), st.tuples(unit, unit, unit)),
    st.tuples(st.just("link"), pick, pick, st.booleans(), st.booleans()),
    st.tuples(st.just("blend"), pick, st.floats(0.2, 3.0)),
    st.tuples(st.just("delete"), pick),
    st.tuples(st.just("undo")),
    st.tuples(st.just("redo")),
)


def rotation(angle: float, axis) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) + [0.0, 0.0, 1e-3]
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def apply(doc: sdeform.Document, step: tuple) -> None:
    name, *args = step
    ids = list(doc.curves)
    if name == "add" or not ids:
        x0, y = (args[0], args[1]) if name == "add" else (-0.5, 0.0)
        doc.add_handle("polyline", points=[[x0, y, 0.0], [x0 + 0.6, y, 0.05], [x0 + 1.2, y, 0.0]])
        return
    if name in ("undo", "redo"):
        getattr(doc, name)()
        return
    curve = doc.curve(ids[args[0] % len(ids)])
    if name == "move":
        doc.move_control_points(curve.id, {args[1] % curve.n_points: np.multiply(args[2], [1.5, 0.4, 0.4])},
                                drag=args[3])
    elif name == "twist":
        doc.set_twist(curve.id, args[1] % curve.n_points, args[2], args[3], drag="twist")
    elif name == "scale":
        doc.set_scale(curve.id, args[1] % curve.n_points, args[2], axis=args[3])
    elif name == "transform":
        doc.transform_curve(curve.id, rotation(args[1], args[2]), np.multiply(args[2], 0.2))
    elif name == "link":
        other = doc.curve(ids[args[1] % len(ids)])
        doc.link((curve.id, curve.n_points - 1 if args[2] else 0), (other.id, other.n_points - 1 if args[3] else 0))
    elif name == "blend":
        doc.set_blend(curve.id, "gaussian", sigma_scale=args[1])
    elif name == "delete":
        doc.delete_curve(curve.id)




@settings(max_examples=30, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(steps, min_size=1, max_size=8))
def test_valid_api_sequences_reopen_as_the_same_document(sequence):
    doc = sdeform.Document(MESH, n_frames=8)
    for step in sequence:
        try:
            apply(doc, step)
        except SdeformError:
            continue  # a refusal (a curve linked to itself, a veto) changes nothing: test_api_fuzz
        data = session.dumps_session(doc)
        reopened = session.loads_session(data)
        assert session.dumps_session(reopened) == data
        assert curve_values(reopened) == curve_values(doc)
        assert reopened.links == doc.links and reopened.state.next_id == doc.state.next_id
        assert reopened.history.index == doc.history.index
        assert [c.label for c in reopened.history.commands] == [c.label for c in doc.history.commands]
        assert reopened.positions.tobytes() == doc.positions.tobytes()
    reopened = session.loads_session(session.dumps_session(doc))
    while reopened.can_redo:  # the redo tail reopens too, and gives the original's poses
        reopened.redo()
        doc.redo()
        assert reopened.positions.tobytes() == doc.positions.tobytes()
    while reopened.can_undo:
        reopened.undo()
    assert reopened.positions.tobytes() == MESH.vertices.tobytes()
