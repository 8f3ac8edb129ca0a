"""Deformation properties that fail when the maths is wrong."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import sdeform
from sdeform.curves import catmull_rom
from sdeform.shapes import block

AXIS = np.array([[-2.0, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])


@pytest.fixture(scope="module")
def block_mesh():
    return block(size=(4.0, 1.0, 1.0), divisions=(64, 12, 12))


def new_doc(mesh, points=AXIS):
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=points)[0]
    return doc, cid


def test_unedited_curve_leaves_every_vertex(block_mesh):
    doc, cid = new_doc(block_mesh)
    err = np.abs(doc.positions - block_mesh.vertices).max()
    assert err < 1e-9 * block_mesh.radius


def test_unedited_bent_curve_leaves_every_vertex(block_mesh):
    pts = np.array([[-2.0, 0, 0], [-1, 0.3, 0.1], [0, -0.2, 0], [1, 0.1, -0.2], [2, 0, 0]])
    doc, cid = new_doc(block_mesh, pts)
    assert np.abs(doc.positions - block_mesh.vertices).max() < 1e-9 * block_mesh.radius


def test_every_vertex_bound_once(block_mesh):
    doc, cid = new_doc(block_mesh)
    c = doc.curves[cid]
    counts = np.bincount(c.region, minlength=4)
    assert counts.sum() == block_mesh.n_vertices
    # the polyline spans the block: the end faces lie on the cutting planes
    assert counts[1] == block_mesh.n_vertices


def rigid(R, t, mesh):
    return mesh.vertices @ R.T + t


@pytest.mark.parametrize("axis", [(0, 1, 0), (0, 0.6, 0.8), (0, -1, 1)])
def test_rotating_all_points_about_a_perpendicular_axis_moves_the_mesh_rigidly(block_mesh, axis):
    pts = np.array([[-2.0, 0, 0], [-1, 0.3, 0.1], [0, -0.2, 0], [1, 0.1, -0.2], [2, 0, 0]])
    doc, cid = new_doc(block_mesh, pts)
    u0 = catmull_rom(pts, [0.0])[1][0]
    a = np.asarray(axis, float)
    a -= np.dot(a, u0) / np.dot(u0, u0) * u0  # perpendicular to the first tangent
    R = Rotation.from_rotvec(np.radians(120) * a / np.linalg.norm(a)).as_matrix()
    t = np.array([0.3, -1.0, 2.0])
    doc.move_control_points(cid, {i: R @ p + t for i, p in enumerate(pts)})
    assert np.abs(doc.positions - rigid(R, t, block_mesh)).max() < 1e-4 * block_mesh.radius


def test_transform_curve_moves_the_mesh_rigidly_for_any_rotation(block_mesh):
    pts = np.array([[-2.0, 0, 0], [-1, 0.3, 0.1], [0, -0.2, 0], [1, 0.1, -0.2], [2, 0, 0]])
    doc, cid = new_doc(block_mesh, pts)
    rng = np.random.default_rng(5)
    for _ in range(4):  # composed transforms, including rolls about the tangent
        R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        t = rng.normal(size=3)
        before = np.array(doc.positions)
        doc.transform_curve(cid, R, t)
        assert np.abs(doc.positions - (before @ R.T + t)).max() < 1e-4 * block_mesh.radius
    # a pure roll about the tangent is not lost
    R = Rotation.from_rotvec([np.pi / 2, 0, 0]).as_matrix()
    doc2, cid2 = new_doc(block_mesh)
    doc2.transform_curve(cid2, R, (0, 0, 0))
    assert np.abs(doc2.positions - rigid(R, 0, block_mesh)).max() < 1e-4 * block_mesh.radius


def test_points_alone_cannot_roll_about_the_first_tangent(block_mesh):
    # docs/math.md, Frames: the transported first frame ignores a roll about u0, so moving
    # the points of a bent curve about its first tangent twists the mesh;
    # transform_curve adds the roll and the motion is rigid again.
    pts = np.array([[-2.0, 0, 0], [-1, 0.3, 0.1], [0, -0.2, 0], [1, 0.1, -0.2], [2, 0, 0]])
    doc, cid = new_doc(block_mesh, pts)
    u0 = catmull_rom(pts, [0.0])[1][0]
    R = Rotation.from_rotvec(np.pi / 2 * u0 / np.linalg.norm(u0)).as_matrix()
    c = pts[0]
    doc.move_control_points(cid, {i: R @ (p - c) + c for i, p in enumerate(pts)})
    expected = (block_mesh.vertices - c) @ R.T + c
    assert np.abs(doc.positions - expected).max() > 0.1 * block_mesh.radius
    doc.undo()
    doc.transform_curve(cid, R, c - R @ c)
    assert np.abs(doc.positions - expected).max() < 1e-4 * block_mesh.radius


def section_angles(rest, deformed, mask):
    a0 = np.arctan2(rest[mask, 2], rest[mask, 1])
    a1 = np.arctan2(deformed[mask, 2], deformed[mask, 1])
    return np.angle(np.exp(1j * (a1 - a0)))


def test_twist_rotates_sections_by_the_interpolated_angle(block_mesh):
    doc, cid = new_doc(block_mesh)
    theta = np.radians(90)
    doc.set_twist(cid, 4, theta, spread=4)  # linear from 0 at t=0 to theta at t=1
    rest, out = block_mesh.vertices, doc.positions
    # t(x) by inverting the curve's x(t), monotone along the straight axis
    tt = np.linspace(0, 1, 20001)
    xt = catmull_rom(AXIS, tt)[0][:, 0]
    K = doc.curves[cid].n_frames
    far = np.hypot(rest[:, 1], rest[:, 2]) > 0.3
    for x in (-1.5, -0.75, 0.0, 0.625, 1.375):  # grid planes of the block
        sect = far & (np.abs(rest[:, 0] - x) < 1e-9)
        assert sect.sum() > 10
        expected = theta * np.interp(x, xt, tt)
        got = section_angles(rest, out, sect)
        # frames are discrete: a section takes the angle of its slab's frame
        assert np.abs(got - expected).max() < theta / (K - 1) * 1.01 + 1e-9
        # and the section keeps its shape: distances to the axis unchanged
        np.testing.assert_allclose(np.hypot(out[sect, 1], out[sect, 2]),
                                   np.hypot(rest[sect, 1], rest[sect, 2]), atol=1e-9)
        np.testing.assert_allclose(out[sect, 0], x, atol=1e-9)


def test_stretch_doubles_length_and_keeps_sections(block_mesh):
    doc, cid = new_doc(block_mesh)
    doc.move_control_points(cid, {i: p * (2, 1, 1) for i, p in enumerate(AXIS)})
    out = doc.positions
    assert np.ptp(out[:, 0]) == pytest.approx(2 * np.ptp(block_mesh.vertices[:, 0]), rel=1e-9)
    np.testing.assert_allclose(out[:, 1:], block_mesh.vertices[:, 1:], atol=1e-9)
    # uniform stretching along a uniformly stretched curve: x doubles everywhere
    np.testing.assert_allclose(out[:, 0], 2 * block_mesh.vertices[:, 0], atol=2e-2)


def test_scale_inflates_cross_sections(block_mesh):
    doc, cid = new_doc(block_mesh)
    doc.set_scale(cid, 2, 1.5, spread=1)
    out, rest = doc.positions, block_mesh.vertices
    mid = np.abs(rest[:, 0]) < 1e-9
    np.testing.assert_allclose(out[mid, 1:], 1.5 * rest[mid, 1:], atol=1e-2)
    ends = np.abs(rest[:, 0]) > 1.0 + 1e-6  # beyond the spread: untouched
    np.testing.assert_allclose(out[ends], rest[ends], atol=1e-9)
    doc.set_scale(cid, 2, 2.0, axis="v")
    out = doc.positions
    spans = sorted(np.ptp(out[mid, 1:], axis=0) / np.ptp(rest[mid, 1:], axis=0))
    np.testing.assert_allclose(spans, [1.5, 2.0], atol=2e-2)  # v doubled, w kept at 1.5


def test_bending_moves_end_side_rigidly_and_leaves_start(block_mesh):
    pts = np.array([[-1.0, 0, 0], [0, 0, 0], [1, 0, 0]])
    doc, cid = new_doc(block_mesh, pts)
    c = doc.curves[cid]
    start, end = c.start_side, c.end_side
    assert start.size and end.size
    doc.move_control_points(cid, {2: (0, 1, 0)})
    out, rest = doc.positions, block_mesh.vertices
    np.testing.assert_allclose(out[start], rest[start], atol=1e-12)
    # end side: one rigid motion (Procrustes residual ~ 0)
    a, b = rest[end] - rest[end].mean(0), out[end] - out[end].mean(0)
    U, _, Vt = np.linalg.svd(a.T @ b)
    R = (U @ Vt).T
    assert np.abs(a @ R.T - b).max() < 1e-6  # float32 kernel
    assert np.abs(out[end] - rest[end]).max() > 0.5


def test_two_curves_compose(block_mesh):
    doc = sdeform.Document(block_mesh)
    a = doc.add_handle("polyline", points=[[-2.0, 0, 0], [-0.5, 0, 0]])[0]
    b = doc.add_handle("polyline", points=[[0.5, 0, 0], [1.25, 0, 0], [2.0, 0, 0]])[0]
    assert np.abs(doc.positions - block_mesh.vertices).max() < 1e-9
    # the last point does not change b's first frame: b's start side (a) stays
    doc.move_control_points(b, {2: (2.0, 0.5, 0)})
    out = doc.positions
    owned_a = doc.curves[a].roi
    np.testing.assert_allclose(out[owned_a], block_mesh.vertices[owned_a], atol=1e-12)
