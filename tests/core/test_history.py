"""Undo/redo: exact, merging drags, clean index, macros, failed commands."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sdeform
from sdeform.shapes import block

MESH = block(size=(4.0, 1.0, 1.0), divisions=(24, 6, 6))
AXIS = [[-2.0, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]]


def new_doc():
    doc = sdeform.Document(MESH)
    cid = doc.add_handle("polyline", points=AXIS)[0]
    return doc, cid


coords = st.floats(-3, 3, allow_nan=False)
point = st.tuples(coords, coords, coords)
op = st.one_of(
    st.tuples(st.just("move"), st.integers(0, 4), point, st.sampled_from([None, "a", "b"])),
    st.tuples(st.just("twist"), st.integers(0, 4), st.floats(-6, 6), st.integers(1, 4)),
    st.tuples(st.just("scale"), st.integers(0, 4), st.floats(0.2, 3), st.sampled_from(["both", "v", "w"])),
    st.tuples(st.just("transform"), st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3)), point),
    st.tuples(st.just("add"), st.floats(-1.5, 0.0), st.floats(0.2, 1.5)),
    st.tuples(st.just("delete")),
    st.tuples(st.just("undo")),
)


def run(doc, cid, action):
    kind = action[0]
    curves = list(doc.curves)
    if kind == "move" and curves:
        last = curves[-1]
        doc.move_control_points(last, {min(action[1], doc.curves[last].n_points - 1): action[2]}, drag=action[3])
    elif kind == "twist" and curves:
        doc.set_twist(curves[0], min(action[1], doc.curves[curves[0]].n_points - 1), action[2], spread=action[3])
    elif kind == "scale" and curves:
        doc.set_scale(curves[0], min(action[1], doc.curves[curves[0]].n_points - 1), action[2], axis=action[3])
    elif kind == "transform" and curves:
        from scipy.spatial.transform import Rotation
        doc.transform_curve(curves[-1], Rotation.from_rotvec(action[1]).as_matrix(), action[2])
    elif kind == "add":
        # Cast on the posed mesh: once the block has moved away the polyline may bind nothing, and
        # the refused command must leave the document as it was.
        index, positions = doc.history.index, np.array(doc.positions)
        try:
            doc.add_handle("polyline", points=[[action[1], 0, 0], [action[2], 0.1, 0], [action[2] + 0.4, 0, 0]])
        except sdeform.HandleError:
            assert doc.history.index == index and np.array_equal(doc.positions, positions)
    elif kind == "delete" and len(curves) > 1:
        doc.delete_curve(curves[-1])
    elif kind == "undo" and doc.history.index > 1:  # never undo the fixture's handle
        doc.undo()


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(op, min_size=1, max_size=12))
def test_undo_all_and_redo_all_are_bit_identical(actions):
    doc, cid = new_doc()
    start = np.array(doc.positions)
    start_index = doc.history.index
    for action in actions:
        run(doc, cid, action)
    while doc.can_redo:  # the end state is the top of the stack
        doc.redo()
    end = np.array(doc.positions)
    end_state = {k: (c.control_points.tobytes(), c.twist.tobytes(), c.scale.tobytes(), c.roll)
                 for k, c in doc.curves.items()}
    while doc.history.index > start_index:
        doc.undo()
    assert np.array_equal(doc.positions, start)
    while doc.can_redo:
        doc.redo()
    assert np.array_equal(doc.positions, end)
    assert {k: (c.control_points.tobytes(), c.twist.tobytes(), c.scale.tobytes(), c.roll)
            for k, c in doc.curves.items()} == end_state


def test_a_drag_of_100_moves_is_one_undo_step():
    doc, cid = new_doc()
    n = len(doc.history.commands)
    for i in range(100):
        doc.move_control_points(cid, {4: (2.0, 0.01 * i, 0.0)}, drag="drag-1")
    assert len(doc.history.commands) == n + 1
    for i in range(5):
        doc.move_control_points(cid, {4: (2.0, 0.0, 0.01 * (i + 1))}, drag="drag-2")
    assert len(doc.history.commands) == n + 2
    doc.undo()
    np.testing.assert_array_equal(doc.curves[cid].control_points[4], (2.0, 0.99, 0.0))
    doc.undo()
    assert np.array_equal(doc.positions, MESH.vertices)  # back to the unedited curve: exactly rest
    assert doc.history.undo_label.startswith("Add polyline")


def test_drag_back_to_start_is_obsolete_and_removed():
    doc, cid = new_doc()
    n = len(doc.history.commands)
    doc.move_control_points(cid, {4: (2.0, 1.0, 0.0)}, drag=7)
    doc.move_control_points(cid, {4: (2.0, 0.0, 0.0)}, drag=7)
    assert len(doc.history.commands) == n


def test_no_change_is_not_recorded():
    doc, cid = new_doc()
    n = len(doc.history.commands)
    assert doc.move_control_points(cid, {2: (0.0, 0.0, 0.0)}) is False
    assert doc.set_twist(cid, 1, 0.0) is False
    assert len(doc.history.commands) == n


def test_never_merges_across_the_clean_index():
    doc, cid = new_doc()
    doc.move_control_points(cid, {4: (2.0, 0.5, 0.0)}, drag="d")
    doc.history.set_clean()
    assert not doc.is_dirty
    doc.move_control_points(cid, {4: (2.0, 0.7, 0.0)}, drag="d")
    assert doc.is_dirty
    assert len(doc.history.commands) == 3
    doc.undo()
    assert not doc.is_dirty


def test_macro_is_one_step_and_undoes_in_reverse():
    doc, cid = new_doc()
    start = np.array(doc.positions)
    with doc.macro("Pose"):
        doc.move_control_points(cid, {4: (2.0, 1.0, 0.0)})
        doc.set_twist(cid, 4, 1.0)
        doc.set_scale(cid, 2, 1.3)
    assert doc.history.undo_label == "Pose"
    posed = np.array(doc.positions)
    doc.undo()
    assert np.array_equal(doc.positions, start)
    doc.redo()
    assert np.array_equal(doc.positions, posed)


def test_failed_macro_leaves_document_as_before():
    doc, cid = new_doc()
    start, n = np.array(doc.positions), len(doc.history.commands)
    with pytest.raises(sdeform.CommandError):
        with doc.macro("Broken"):
            doc.move_control_points(cid, {4: (2.0, 1.0, 0.0)})
            doc.set_twist(cid, 99, 1.0)
    assert np.array_equal(doc.positions, start)
    assert len(doc.history.commands) == n


def test_failed_commands_leave_positions_and_history():
    doc, cid = new_doc()
    doc.move_control_points(cid, {4: (2.0, 1.0, 0.0)})
    before, n, idx = np.array(doc.positions), len(doc.history.commands), doc.history.index
    bad = [
        lambda: doc.move_control_points(cid, {9: (0, 0, 0)}),
        lambda: doc.move_control_points(cid, {1: (np.nan, 0, 0)}),
        lambda: doc.move_control_points(999, {1: (0, 0, 0)}),
        lambda: doc.set_twist(cid, 1, np.inf),
        lambda: doc.set_twist(cid, 1, 1.0, spread=0),
        lambda: doc.set_scale(cid, 1, -1.0),
        lambda: doc.set_scale(cid, 1, 2.0, axis="x"),
        lambda: doc.transform_curve(cid, np.diag([1.0, 1.0, -1.0])),
        lambda: doc.transform_curve(cid, np.ones((2, 2))),
        lambda: doc.delete_curve(12345),
    ]
    for call in bad:
        with pytest.raises(sdeform.CommandError):
            call()
        assert np.array_equal(doc.positions, before)
        assert (len(doc.history.commands), doc.history.index) == (n, idx)


def test_a_command_that_raises_while_applying_restores_the_state():
    doc, cid = new_doc()
    before = np.array(doc.positions)

    class Exploding(sdeform.Command):
        name = "exploding"
        label = "Explode"

        def apply(self, state):
            state.with_curve_fields(cid, twist=np.ones(5))
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        doc.push(Exploding())
    assert np.array_equal(doc.positions, before)
    assert not doc.curves[cid].twist.any()


def test_delete_and_undo_restores_ownership():
    doc = sdeform.Document(MESH)
    a = doc.add_handle("polyline", points=[[-2.0, 0, 0], [2.0, 0, 0]])[0]
    b = doc.add_handle("polyline", points=[[-0.5, 0, 0], [0.5, 0, 0]])[0]
    doc.move_control_points(a, {1: (2.0, 1.0, 0.0)})
    posed = np.array(doc.positions)
    doc.delete_curve(b)
    assert b not in doc.curves
    doc.undo()
    assert np.array_equal(doc.positions, posed)
