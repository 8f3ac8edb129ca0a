"""Directions carried through the deformation (``Deformer.directions``): J d per vertex.

Checked against the deformation itself: an unedited curve leaves every
direction exactly, a rigid motion rotates them all by its rotation, a twist
turns cross-section directions by the twist angle, and on a bend they match
finite differences of the deformed positions.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import sdeform
from sdeform.deformer import Deformer
from sdeform.shapes import block
from sdeform_test_support import linked_tee

AXIS = np.array([[-2.0, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])


@pytest.fixture(scope="module")
def block_mesh():
    return block(size=(4.0, 1.0, 1.0), divisions=(48, 10, 10))


def random_directions(n, seed=0):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def new_doc(mesh, points=AXIS):
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=points)[0]
    return doc, cid


def test_unedited_curve_leaves_every_direction_exactly(block_mesh):
    doc, cid = new_doc(block_mesh)
    d = random_directions(block_mesh.n_vertices)
    assert np.array_equal(doc.carried_directions(d), d.astype(np.float32))


def test_rigid_motion_rotates_every_direction(block_mesh):
    doc, cid = new_doc(block_mesh)
    R = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    doc.transform_curve(cid, R, (0.5, -0.2, 1.0))
    d = random_directions(block_mesh.n_vertices, 1)
    np.testing.assert_allclose(doc.carried_directions(d), d @ R.T, atol=2e-5)


def test_twist_turns_section_directions_by_the_local_angle(block_mesh):
    doc, cid = new_doc(block_mesh)
    theta = np.radians(80)
    doc.set_twist(cid, 4, theta)  # the last point; sections past the curve's end turn by theta
    v = block_mesh.vertices
    d = np.zeros_like(v)
    d[:, 1] = 1.0  # along y in every cross-section
    out = doc.carried_directions(d)
    end = v[:, 0] > 2.0 - 1e-9  # the end cap: rigid with the last frame
    angle = np.arctan2(out[end, 2], out[end, 1])
    np.testing.assert_allclose(angle, theta, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-5)  # a twist keeps lengths


@pytest.mark.parametrize("edit", ["bend", "stretch"])
def test_directions_match_finite_differences_of_the_deformation(block_mesh, edit):
    doc, cid = new_doc(block_mesh)
    if edit == "bend":
        doc.move_control_points(cid, {3: (1.0, 0.6, 0.2), 4: (1.4, 1.5, 0.4)})
    else:
        doc.move_control_points(cid, {4: (3.0, 0.0, 0.0)})
    d = random_directions(block_mesh.n_vertices, 2)
    h = 1e-4
    shifted = Deformer(sdeform.Mesh(block_mesh.vertices + h * d, block_mesh.faces))
    fd = (shifted.positions(list(doc.curves.values())) - doc.positions) / h
    got = doc.carried_directions(d)
    # The shifted copy is bound on its own: where it falls in another group
    # (another slab, or across the end planes) its difference is a step, not
    # a derivative. Compare the others.
    def groups(deformer):
        b = deformer.binding(cid)
        g = np.empty(block_mesh.n_vertices, dtype=np.int64)
        g[b.order] = b.groups
        return g
    same = groups(doc.deformer) == groups(shifted)
    assert same.mean() > 0.9
    moved = np.abs(got - d).max(axis=1) > 1e-3
    assert moved[same].mean() > 0.3  # the comparison is not vacuous: the edit turns many directions
    np.testing.assert_allclose(got[same], fd[same], rtol=0, atol=1e-3 * np.abs(fd).max())


def test_linked_curves_carry_directions_like_positions():
    """With a link (carried branch, blend weights, the joint seam) J d still matches finite differences."""
    doc, trunk, branch = linked_tee()
    mesh = doc.mesh
    pts = doc.curves[trunk].control_points
    R = Rotation.from_rotvec([0, 0, 0.5]).as_matrix()
    doc.move_control_points(trunk, {1: R @ pts[1], 0: R @ pts[0]})
    doc.move_control_points(branch, {3: pts[2] * 0 + (0.6, 2.2, 0.3)})
    d = random_directions(mesh.n_vertices, 5)
    h = 1e-6  # a strong bend: larger steps see the second derivative
    shifted = sdeform.Document(sdeform.Mesh(mesh.vertices + h * d, mesh.faces))
    shifted.deformer.scheme_lookup = doc.deformer.scheme_lookup
    fd = (shifted.deformer.positions(list(doc.curves.values()), doc.links) - doc.positions) / h
    got = doc.carried_directions(d)
    close = np.linalg.norm(got - fd, axis=1) < 1e-2 * np.abs(fd).max()
    # away from group boundaries of either binding (a step there, not a derivative) they agree
    assert close.mean() > 0.97
    assert (np.abs(got - d).max(axis=1) > 1e-3).mean() > 0.3


def test_one_and_two_threads_carry_directions_to_the_same_bits(block_mesh, monkeypatch):
    """The directions' pose sum runs in pieces shared with a helper thread like the positions'."""
    pytest.importorskip("numba")
    from sdeform import threads

    monkeypatch.setattr(threads, "MIN_PIECE", 64)
    d = random_directions(block_mesh.n_vertices, seed=4)
    before = threads.count()
    results = []
    try:
        for n in (1, 2):
            threads.set_count(n)
            doc, cid = new_doc(block_mesh)
            doc.set_twist(cid, 3, 0.7)
            doc.move_control_points(cid, {4: (2.0, 0.6, 0.2)})
            results.append(doc.carried_directions(d))
            if n == 2:
                cut = len(threads.bounds(block_mesh.n_vertices)) > 1
    finally:
        threads.set_count(before)
    assert cut  # the pass was cut into pieces
    assert not np.array_equal(results[0], d.astype(np.float32))
    assert np.array_equal(results[0], results[1])
