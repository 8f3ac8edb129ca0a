"""Constraints rigid-segments (thesis ch. 7, docs/constraints.md) and self-intersection (thesis 5.5, docs/constraints.md)."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.frames import FrameField
from sdeform.shapes import block, cylinder
from sdeform_builtins.constraints.joint_fold import GAP
from sdeform_builtins.constraints.self_intersection import PlanePairs, SelfIntersection, _nonzero, plane_radii

LIMB_POINTS = [[-2.0, 0, 0], [0.0, 0, 0], [2.0, 0, 0]]
SEGMENT = 2.0


# -- helpers -------------------------------------------------------------------


def rigid_residual(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance of ``b`` from the best rigid motion of ``a`` (Kabsch)."""
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return float(np.linalg.norm((a - ca) @ R.T + cb - b, axis=1).max())


def bent_limb(constrained: bool, **params):
    """A long cylinder on a 3-point curve, bent 90 degrees at the middle point."""
    doc = sdeform.Document(cylinder(radius=0.25, length=4.0, segments=48, rings=160))
    cid = doc.add_handle("polyline", points=LIMB_POINTS)[0]
    if constrained:
        doc.set_constraint(cid, "rigid-segments", **params)
    doc.move_control_points(cid, {2: (0.0, 2.0, 0.0)})
    return doc, cid


def bone_residuals(doc, cid) -> list[float]:
    """Rigid residual of the bound vertices in the middle 80% of each of the two bones."""
    x = doc.mesh.vertices
    roi = doc.curves[cid].roi
    out = []
    for lo, hi in ((-2.0, 0.0), (0.0, 2.0)):
        a, b = lo + 0.1 * SEGMENT, hi - 0.1 * SEGMENT
        sel = roi[(x[roi, 0] > a) & (x[roi, 0] < b)]
        assert sel.size > 1000
        out.append(rigid_residual(x[sel], doc.positions[sel]))
    return out


SHEET = dict(size=(4.0, 0.2, 1.0), divisions=(100, 4, 20))
SHEET_POINTS = [[-2.0, 0, 0], [0.0, 0, 0], [2.0, 0, 0]]
#: Bending the sheet within its own plane by 90 degrees: the inner edge (z = +0.5)
#: is 0.5 from the curve, more than the bend's radius, so it folds through itself.
SHARP = {2: (0.0, 0.0, 2.0)}
GENTLE = {2: (2.0, 0.0, 0.4)}


def sheet_doc(mode: str | None = None):
    doc = sdeform.Document(block(**SHEET))
    cid = doc.add_handle("polyline", points=SHEET_POINTS)[0]
    if mode is not None:
        doc.set_constraint(cid, "self-intersection", mode=mode)
    return doc, cid


def intersecting_triangles(mesh, positions) -> int:
    """Number of triangles that intersect another, by Open3D's triangle-triangle test.

    The sheet's faces stay exactly coplanar under an in-plane bend, and
    Open3D's coplanar branch reports separated coplanar triangles as
    intersecting; a 1e-7 jitter (far below the 0.04 edge length) sends every
    pair through the general test instead.
    """
    o3d = pytest.importorskip("open3d")
    jitter = np.random.default_rng(1).standard_normal(positions.shape) * 1e-7
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(positions) + jitter),
                                  o3d.utility.Vector3iVector(np.asarray(mesh.faces, dtype=np.int32)))
    return int(np.unique(np.asarray(m.get_self_intersecting_triangles())).size)


def frames_close(a: FrameField, b: FrameField, tol: float = 1e-9) -> bool:
    return all(np.allclose(getattr(a, f), getattr(b, f), rtol=0, atol=tol) for f in ("positions", "u", "v", "w"))


# -- discovery -----------------------------------------------------------------


def test_both_constraints_are_plugin_components():
    doc = sdeform.Document(block(size=(2, 1, 1), divisions=(8, 4, 4)))
    names = set(doc.components.constraints)
    assert {"rigid-segments", "self-intersection"} <= names
    for name in ("rigid-segments", "self-intersection"):
        assert doc.components.constraints.owners[name].startswith("constraint_")
        assert doc.components.constraints.version(name) == "1.0"
    # Only rigid-segments reshapes the curve; only self-intersection adjusts frames.
    rigid = doc.components.constraints.get("rigid-segments")
    si = doc.components.constraints.get("self-intersection")
    assert hasattr(rigid, "tangents") and not hasattr(rigid, "adjust_frames")
    assert hasattr(si, "adjust_frames") and not hasattr(si, "tangents")


# -- rigid segments --------------------------------------------------------------


def test_rigid_segments_keep_bones_straight_when_bent_at_the_joint():
    doc, cid = bent_limb(True)
    for residual in bone_residuals(doc, cid):
        assert residual < 0.01 * SEGMENT
    # The joint really turned 90 degrees: the second bone now runs along +y.
    x, p = doc.mesh.vertices, doc.positions
    tip = np.flatnonzero((x[:, 0] > 1.7) & (x[:, 0] < 1.8))
    assert np.allclose(p[tip].mean(0)[[0, 2]], 0.0, atol=0.02) and 1.7 < p[tip].mean(0)[1] < 1.8


def test_without_rigid_segments_the_same_bend_is_smooth():
    doc, cid = bent_limb(False)
    for residual in bone_residuals(doc, cid):
        assert residual > 0.04 * SEGMENT


def test_smaller_tangent_scale_gives_straighter_bones():
    (d1, c1), (d2, c2) = bent_limb(True, tangent_scale=0.2), bent_limb(True, tangent_scale=0.05)
    assert max(bone_residuals(d2, c2)) < 0.6 * max(bone_residuals(d1, c1))


def test_rigid_segments_curve_is_c1_hermite_with_scaled_catmull_rom_tangents():
    doc = sdeform.Document(cylinder(radius=0.25, length=4.0, segments=16, rings=40))
    cid = doc.add_handle("polyline", points=LIMB_POINTS)[0]
    doc.set_constraint(cid, "rigid-segments", tangent_scale=0.1)
    pts = np.array([[-2.0, 0, 0], [0.0, 0, 0], [0.0, 2.0, 0]])
    tangents = doc.deformer.tangents(doc.curves[cid], pts)
    assert np.allclose(tangents, 0.1 * sdeform.catmull_rom_tangents(pts), rtol=0, atol=1e-15)
    # C1 at the joint: the derivatives of both segments meet at the middle point.
    eps = 1e-7
    pos, der = sdeform.hermite_curve(pts, tangents, np.array([0.5 - eps, 0.5, 0.5 + eps]))
    assert np.allclose(pos[1], pts[1], atol=1e-15)
    assert np.allclose(der[0], der[2], atol=1e-5)
    # Straight bones: mid-segment points lie within 1% of the segment length of the chord.
    t = np.linspace(0.1, 0.4, 31)
    p, _ = sdeform.hermite_curve(pts, tangents, t)
    assert np.abs(p[:, 1]).max() < 0.01 * SEGMENT


def test_rigid_segments_on_a_straight_rest_curve_move_nothing():
    doc = sdeform.Document(cylinder(radius=0.25, length=4.0, segments=16, rings=40))
    cid = doc.add_handle("polyline", points=LIMB_POINTS)[0]
    doc.set_constraint(cid, "rigid-segments")
    assert np.allclose(doc.positions, doc.mesh.vertices, rtol=0, atol=1e-6)


# -- self-intersection -------------------------------------------------------------


def test_sharp_bend_folds_the_sheet_and_the_constraint_removes_the_intersections():
    free, fid = sheet_doc()
    assert intersecting_triangles(free.mesh, free.positions) == 0  # the counter sees none at rest
    free.move_control_points(fid, SHARP)
    before = intersecting_triangles(free.mesh, free.positions)
    assert before > 100

    doc, cid = sheet_doc("rotate")
    doc.move_control_points(cid, SHARP)
    after = intersecting_triangles(doc.mesh, doc.positions)
    assert after <= 0.05 * before
    # Planes were really turned away from the curve's tangents, and no two discs meet now.
    frames, own = doc.frame_field(cid), free.frame_field(fid)
    turned = np.einsum("ij,ij->i", frames.u, own.u) < 1 - 1e-6
    assert turned.sum() > 5 and not turned[0]
    assert np.array_equal(frames.positions, own.positions)
    radii = doc.deformer.radii(doc.curves[cid])
    pairs = PlanePairs(frames.positions, frames.u, plane_radii(radii, frames))
    assert not pairs.all_conflicts().any()
    # Turned frames stay orthonormal and right-handed.
    for a, b in (("u", "v"), ("v", "w"), ("u", "w")):
        assert np.abs(np.einsum("ij,ij->i", getattr(frames, a), getattr(frames, b))).max() < 1e-12
    assert np.allclose(np.cross(frames.u, frames.v), frames.w, atol=1e-12)


def test_block_mode_refuses_the_edit_and_keeps_positions():
    doc, cid = sheet_doc("block")
    doc.move_control_points(cid, GENTLE)  # a bend without conflict is allowed
    before = doc.positions.copy()
    curve = doc.curves[cid]
    steps = doc.history.index
    with pytest.raises(sdeform.ConstraintViolation, match="fold the mesh through itself") as info:
        doc.move_control_points(cid, SHARP)
    assert "mode='rotate'" in str(info.value) and "t=" in str(info.value)
    assert np.array_equal(doc.positions, before)
    assert doc.curves[cid] is curve and doc.history.index == steps
    doc.undo()
    assert np.allclose(doc.positions, doc.mesh.vertices, atol=1e-6)


def test_block_mode_cannot_be_switched_on_in_a_folded_pose():
    doc, cid = sheet_doc()
    doc.move_control_points(cid, SHARP)
    before = doc.positions.copy()
    with pytest.raises(sdeform.ConstraintViolation):
        doc.set_constraint(cid, "self-intersection", mode="block")
    assert doc.curves[cid].constraints == () and np.array_equal(doc.positions, before)


def test_straightening_returns_exactly_to_the_curves_own_frames():
    doc, cid = sheet_doc("rotate")
    free, fid = sheet_doc()
    doc.move_control_points(cid, SHARP, drag="d")
    free.move_control_points(fid, SHARP, drag="d")
    assert not frames_close(doc.frame_field(cid), free.frame_field(fid), 1e-3)
    for moves in (GENTLE, {2: (2.0, 0.0, 0.0)}):
        doc.move_control_points(cid, moves)
        free.move_control_points(fid, moves)
        assert frames_close(doc.frame_field(cid), free.frame_field(fid))
        assert np.allclose(doc.positions, free.positions, rtol=0, atol=1e-9)
    # Undoing back past the sharp bend restores the rest exactly as well.
    while doc.can_undo and doc.curves[cid].control_points.tolist() != SHEET_POINTS:
        doc.undo()
    assert np.allclose(doc.positions, doc.mesh.vertices, rtol=0, atol=1e-6)


def test_curved_rest_curve_is_never_counted_as_folded():
    """Planes that already meet at rest may come no closer: enabling moves nothing."""
    mesh = block(size=(4.0, 0.2, 1.0), divisions=(60, 2, 12))
    # A sharply curved sketch over a flat sheet: its planes meet inside the circles at rest.
    pts = [[-2.0, 0, 0], [-0.2, 0, 0.2], [0.0, 0, 0.45], [0.2, 0, 0.2], [2.0, 0, 0]]
    free = sdeform.Document(mesh)
    fid = free.add_handle("polyline", points=pts)[0]
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=pts)[0]
    doc.set_constraint(cid, "self-intersection", mode="block")  # refused if the rest counted
    si = doc.components.constraints.get("self-intersection")
    rest = doc.deformer.rest_frame_field(cid)
    assert si.rest_pairs(rest, doc.deformer.radii(doc.curves[cid])) is not None
    assert np.array_equal(doc.positions, free.positions)
    # A small translation of the whole curve changes no pair either.
    moved = np.asarray(pts) + [0.0, 0.1, 0.0]
    doc.move_control_points(cid, dict(enumerate(moved)))
    free.move_control_points(fid, dict(enumerate(moved)))
    assert frames_close(doc.frame_field(cid), free.frame_field(fid))


# -- the pair test and the turn (equation 5.8) -----------------------------------------


def two_planes(angle_deg: float, gap: float = 0.1):
    """Plane j at the origin with normal x; plane k at (gap, 0, 0) turned about z."""
    a = np.radians(angle_deg)
    p = np.array([[0.0, 0, 0], [gap, 0, 0]])
    u = np.array([[1.0, 0, 0], [np.cos(a), np.sin(a), 0]])
    v = np.array([[0.0, 1, 0], [-np.sin(a), np.cos(a), 0]])
    w = np.array([[0.0, 0, 1], [0.0, 0, 1]])
    return FrameField(np.array([0.0, 1.0]), p, u, v, w)


def test_pair_test_matches_the_analytic_intersection_line():
    f = two_planes(30.0, gap=0.1)
    # The planes x = 0 and cos30 (x - 0.1) + sin30 y = 0 meet at x = 0, y = 0.1 cot30 ... (along z)
    y = 0.1 * np.cos(np.radians(30)) / np.sin(np.radians(30))
    dist_k = np.hypot(0.1, y)
    pairs = PlanePairs(f.positions, f.u, np.array([1.0, 1.0]))
    s = np.sqrt(1 - pairs.C[1, 0] ** 2)
    assert abs(abs(pairs.H[1, 0]) / s - y) < 1e-12  # from p_j
    assert abs(abs(pairs.H[0, 1]) / s - dist_k) < 1e-12  # from p_k
    for r, meets in ((0.2, False), (y * 1.01, False), (dist_k * 1.01, True)):
        assert PlanePairs(f.positions, f.u, np.array([r, r])).all_conflicts()[1, 0] == meets


def test_nonzero_of_a_mask_matches_numpy_on_random_masks():
    """The fast (rows, cols) of the pair masks: same pairs, same row-major order as np.nonzero."""
    rng = np.random.default_rng(5)
    for shape, density in (((200, 200), 0.02), ((37, 200), 0.5), ((1, 9), 1.0), ((5, 5), 0.0)):
        mask = rng.random(shape) < density
        for m in (mask, mask.T, mask[:, ::2]):  # also non-contiguous views
            rows, cols = _nonzero(m)
            ref_rows, ref_cols = np.nonzero(m)
            assert np.array_equal(rows, ref_rows) and np.array_equal(cols, ref_cols)
            assert np.all(m[rows, cols]) and rows.size == int(m.sum())


def test_discs_whose_chords_do_not_overlap_do_not_meet():
    # Two planes whose line passes near both centres, but the centres are far apart along it.
    p = np.array([[0.0, 0, 0], [0.05, 0, 5.0]])
    u = np.array([[1.0, 0, 0], [np.cos(0.5), np.sin(0.5), 0]])
    assert not PlanePairs(p, u, np.array([1.0, 1.0])).all_conflicts().any()
    p[1, 2] = 0.5
    assert PlanePairs(p, u, np.array([1.0, 1.0])).all_conflicts().any()


def test_turn_puts_the_intersection_on_the_rim_of_the_earlier_circle():
    f = two_planes(30.0, gap=0.1)
    radii = np.array([0.5, 0.5])
    out = SelfIntersection().adjust_frames(f, two_planes(0.0, 0.1), radii)
    assert np.array_equal(out.u[0], f.u[0]) and np.array_equal(out.positions, f.positions)
    c = out.u[0] @ out.u[1]
    dist_j = abs(out.u[1] @ (out.positions[1] - out.positions[0])) / np.sqrt(1 - c * c)
    assert abs(dist_j - 0.5) < 1e-9
    # The turn was about the z axis (parallel to the planes' line), through p_k.
    assert np.allclose(out.w[1], [0, 0, 1], atol=1e-12) and abs(out.u[1][2]) < 1e-12
    assert np.allclose(np.cross(out.u[1], out.v[1]), out.w[1], atol=1e-12)
    # A turn smaller than the original angle: the plane leans back towards plane j.
    assert 0 < np.degrees(np.arccos(c)) < 30


def test_adjust_frames_is_invariant_under_rigid_motions():
    doc, cid = sheet_doc()
    doc.move_control_points(cid, SHARP)
    f = doc.frame_field(cid)
    rest = doc.deformer.rest_frame_field(cid)
    radii = doc.deformer.radii(doc.curves[cid])
    q, _ = np.linalg.qr(np.random.default_rng(3).standard_normal((3, 3)))
    R = q * np.sign(np.linalg.det(q))
    t = np.array([0.3, -1.0, 2.0])
    moved = FrameField(f.t, f.positions @ R.T + t, f.u @ R.T, f.v @ R.T, f.w @ R.T)
    moved_rest = FrameField(rest.t, rest.positions @ R.T + t, rest.u @ R.T, rest.v @ R.T, rest.w @ R.T)
    si = SelfIntersection()
    a = si.adjust_frames(f, rest, radii)
    b = si.adjust_frames(moved, moved_rest, radii)
    assert not frames_close(a, f, 1e-3)
    assert np.allclose(a.u @ R.T, b.u, atol=1e-7) and np.allclose(a.v @ R.T, b.v, atol=1e-7)


def test_scaled_cross_sections_widen_the_circles():
    f = two_planes(30.0, gap=0.1)
    wide = FrameField(f.t, f.positions, f.u, 2 * f.v, 2 * f.w)
    assert np.allclose(plane_radii([0.1, 0.1], wide), [0.2, 0.2])
    # A plane's circle also covers the previous slab, whose vertices are stretched onto it.
    assert np.allclose(plane_radii([0.3, 0.0], f), [0.3, 0.3])


# -- undo, sessions, bad input -------------------------------------------------------


@pytest.mark.parametrize("name, params", [("rigid-segments", {"tangent_scale": 0.1}),
                                          ("self-intersection", {"mode": "rotate"}),
                                          ("self-intersection", {"mode": "fold"})])
def test_toggling_a_constraint_is_one_bit_identical_undo_step(name, params):
    if name == "rigid-segments" or params.get("mode") == "fold":  # fold: a rigid limb's joint
        doc = sdeform.Document(cylinder(radius=0.25, length=4.0, segments=24, rings=80))
        cid = doc.add_handle("polyline", points=LIMB_POINTS)[0]
        if name != "rigid-segments":
            doc.set_constraint(cid, "rigid-segments")
        doc.move_control_points(cid, {2: (0.0, 2.0, 0.0)})
    else:
        doc, cid = sheet_doc()
        doc.move_control_points(cid, SHARP)
    off, before = doc.positions.copy(), doc.curves[cid].constraints
    steps = doc.history.index
    assert doc.set_constraint(cid, name, **params)
    on = doc.positions.copy()
    assert doc.history.index == steps + 1
    assert np.abs(on - off).max() > 1e-3
    assert doc.curves[cid].constraint_params(name) == params
    doc.undo()
    assert np.array_equal(doc.positions, off) and doc.curves[cid].constraints == before
    doc.redo()
    assert np.array_equal(doc.positions, on)
    doc.set_constraint(cid, name, enabled=False)
    assert np.array_equal(doc.positions, off) and doc.history.index == steps + 2
    doc.undo()
    assert np.array_equal(doc.positions, on)


def test_constraints_survive_a_session_round_trip(tmp_path):
    if not hasattr(sdeform.Document, "save") or not hasattr(sdeform, "open_session"):
        pytest.skip("sessions are not available yet")
    doc = sdeform.Document(cylinder(radius=0.25, length=4.0, segments=24, rings=80))
    cid = doc.add_handle("polyline", points=[[-2.0, 0, 0], [-0.5, 0, 0], [0.0, 0, 0], [2.0, 0, 0]])[0]
    doc.set_constraint(cid, "rigid-segments", tangent_scale=0.2)
    doc.set_constraint(cid, "self-intersection", mode="rotate")
    doc.move_control_points(cid, {3: (0.0, 2.0, 0.0)})
    path = tmp_path / "limb.sdeform"
    doc.save(path)
    back = sdeform.open_session(path)
    curve = back.curves[cid]
    assert curve.constraints == doc.curves[cid].constraints
    assert curve.constraint_params("rigid-segments") == {"tangent_scale": 0.2}
    assert curve.constraint_params("self-intersection") == {"mode": "rotate"}
    assert np.array_equal(back.positions, doc.positions)
    back.undo()
    back.undo()
    assert back.curves[cid].constraints == (("rigid-segments", (("tangent_scale", 0.2),)),)


@pytest.mark.parametrize("name, params, message", [
    ("rigid-segments", {"tangent_scale": -0.1}, "tangent_scale must be a positive number no larger than 1"),
    ("rigid-segments", {"tangent_scale": 0.0}, "tangent_scale must be a positive number no larger than 1"),
    ("rigid-segments", {"tangent_scale": float("nan")}, "tangent_scale must be a positive number no larger than 1"),
    ("rigid-segments", {"tangent_scale": "small"}, "must be a positive number"),
    ("rigid-segments", {"scale": 0.1}, "unknown parameters"),
    ("self-intersection", {"mode": "push"}, "mode must be 'rotate'"),
    ("self-intersection", {"radius": 2}, "unknown parameters"),
])
def test_bad_constraint_parameters_are_refused_clearly(name, params, message):
    doc = sdeform.Document(block(size=(2, 1, 1), divisions=(8, 4, 4)))
    cid = doc.add_handle("polyline", points=[[-1.0, 0, 0], [1.0, 0, 0]])[0]
    with pytest.raises(sdeform.CommandError, match=message):
        doc.set_constraint(cid, name, **params)
    assert doc.curves[cid].constraints == () and doc.history.index == 1


def test_unknown_constraint_name_is_a_plugin_error_naming_the_installed_ones():
    doc = sdeform.Document(block(size=(2, 1, 1), divisions=(8, 4, 4)))
    cid = doc.add_handle("polyline", points=[[-1.0, 0, 0], [1.0, 0, 0]])[0]
    with pytest.raises(sdeform.PluginError, match="unknown constraint 'rigid'.*rigid-segments"):
        doc.set_constraint(cid, "rigid")
    assert doc.curves[cid].constraints == ()


def test_fold_mode_keeps_each_joints_bones_on_their_sides_of_its_plane():
    """Mode "fold" leaves the frames alone and clamps the positions: every slab vertex after the
    bent joint ends in front of the joint's posed plane (behind it, before the joint), up to the
    rest distance of those already across at rest, less the clamp's small gap; the intersections of
    the fold go."""
    from sdeform.blending import frame_index

    counts = []
    for mode in (None, "fold"):
        doc = sdeform.Document(cylinder(radius=0.25, length=4.0, segments=48, rings=160))
        cid = doc.add_handle("polyline", points=LIMB_POINTS)[0]
        doc.set_constraint(cid, "rigid-segments")
        if mode:
            assert doc.set_constraint(cid, "self-intersection", mode=mode)
            assert np.array_equal(doc.positions, doc.mesh.vertices)  # at rest nothing moves
        doc.move_control_points(cid, {2: (0.0, 2.0, 0.0)})
        counts.append(intersecting_triangles(doc.mesh, doc.positions))
    curve = doc.curves[cid]
    frames, rest, b = doc.frame_field(cid), doc.deformer.rest_frame_field(cid), doc.deformer.binding(cid)
    j = frame_index(curve, 1)
    vertices = b.vertices_in(1, b.n_frames)
    side = np.where(b.groups[b.bounds[1]:b.bounds[b.n_frames]] - 1 >= j, 1.0, -1.0)
    posed = side * ((doc.positions[vertices] - frames.positions[j]) @ frames.u[j])
    at_rest = side * ((doc.mesh.vertices[vertices] - rest.positions[j]) @ rest.u[j])
    reach = max(2, b.n_frames // 50)
    gap = GAP * doc.deformer.radii(curve)[max(j - reach, 0):j + reach + 1].max()
    bad = posed < np.minimum(at_rest, 0.0) - gap - 1e-9
    assert not bad.any(), (posed[bad], at_rest[bad], gap)
    assert counts[0] > 50 and counts[1] <= 0.05 * counts[0], counts


def test_self_intersection_removes_the_inner_fold_of_a_rigid_joint():
    """Both constraints at once: the curve is reshaped first, then its frames adjusted."""
    counts = []
    for names in (["rigid-segments"], ["rigid-segments", "self-intersection"]):
        doc = sdeform.Document(cylinder(radius=0.25, length=4.0, segments=48, rings=160))
        cid = doc.add_handle("polyline", points=LIMB_POINTS)[0]
        for name in names:
            doc.set_constraint(cid, name)
        doc.move_control_points(cid, {2: (0.0, 2.0, 0.0)})
        counts.append(intersecting_triangles(doc.mesh, doc.positions))
        assert [n for n, _ in doc.curves[cid].constraints] == sorted(names)
    assert counts[0] > 50 and counts[1] == 0


def _bent_frames(seed: int, K: int = 200):
    """Rest and bent frames of a random sharply bent curve, the bound radii and the rest pairs."""
    from sdeform.curves import catmull_rom_tangents
    from sdeform.frames import rest_frames, transported_frames

    rng = np.random.default_rng(seed)
    rest_pts = np.stack([np.linspace(0, 4, 6), np.zeros(6), np.zeros(6)], axis=1) + rng.normal(scale=0.05, size=(6, 3))
    rest = rest_frames(rest_pts, catmull_rom_tangents(rest_pts), K)
    pts = rest_pts.copy()
    angle = rng.uniform(1.2, 2.6)  # fold the last half back over the first
    c, s = np.cos(angle), np.sin(angle)
    pivot = pts[3]
    for i in (4, 5):
        d = pts[i] - pivot
        pts[i] = pivot + (c * d[0] - s * d[1], s * d[0] + c * d[1], d[2] + rng.normal(scale=0.1))
    frames = transported_frames(pts, catmull_rom_tangents(pts), rest)
    radii = rng.uniform(0.3, 0.9, size=K)
    return rest, frames, radii


@pytest.mark.parametrize("seed", range(6))
def test_compiled_rotate_pass_is_the_numpy_pass(seed):
    """The numba ordered pass turns the same planes by the same angles as the numpy one."""
    from sdeform_builtins.constraints.self_intersection import turn_apart

    rest, frames, radii = _bent_frames(seed)
    si = SelfIntersection()
    rho = plane_radii(radii, frames)
    for rest_pairs in (None, si.rest_pairs(rest, radii)):
        fast, fast_pairs = turn_apart(frames, rho, rest_pairs, compiled=True)
        ref, ref_pairs = turn_apart(frames, rho, rest_pairs, compiled=False)
        assert ref_pairs.turned > 5  # a real fold: many planes turn
        assert fast_pairs.turned == ref_pairs.turned
        for a in ("u", "v", "w"):
            np.testing.assert_allclose(getattr(fast, a), getattr(ref, a), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.isfinite(fast_pairs.depth), np.isfinite(ref_pairs.depth))


@pytest.mark.parametrize("seed", range(4))
def test_compiled_refresh_is_the_numpy_refresh_on_random_planes(seed):
    """Random planes: every branch of the pair test (parallel, too far, chords apart) is taken."""
    from sdeform_builtins.constraints._self_intersection_jit import _refresh
    from sdeform_builtins.constraints.self_intersection import _PARALLEL

    rng = np.random.default_rng(seed)
    K = 120
    P = rng.uniform(-1, 1, size=(K, 3))
    U = rng.normal(size=(K, 3))
    U[::7] = U[0]  # some exactly parallel planes
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    rho = rng.uniform(0.05, 1.5, size=K)
    rest_pairs = None
    if seed % 2:  # with rest limits on some pairs
        r, c = np.nonzero(np.tri(K, K, -1, dtype=bool) & (rng.random((K, K)) < 0.05))
        rest_pairs = (r, c, rng.uniform(0.01, 1.0, r.size), rng.uniform(0.01, 1.0, r.size))
    pairs = PlanePairs(P, U, rho, rest_pairs)
    pairs._need_cross()
    LX, LY, _ = pairs.pair_limits()
    outcomes = set()
    for k in rng.choice(K, 12, replace=False).tolist():
        d_ref, d_jit = np.full((K, K), 7.0), np.full((K, K), 7.0)
        dirty_ref, dirty_jit = np.zeros(K, dtype=bool), np.zeros(K, dtype=bool)
        pairs.refresh(k, d_ref, dirty_ref)
        _refresh(k, pairs.P, pairs.U, pairs.PU, pairs.CPU, pairs.rho2, LX, LY, d_jit, dirty_jit, _PARALLEL ** 2)
        np.testing.assert_allclose(d_jit, d_ref, rtol=1e-12, atol=0)
        np.testing.assert_array_equal(dirty_jit, dirty_ref)
        outcomes |= set(np.isfinite(d_ref[k, :k]).tolist())
    assert outcomes == {True, False}  # some pairs meet, some do not


def test_warm_up_compiles_a_pass_that_turns():
    from sdeform_builtins.constraints._self_intersection_jit import warm_up

    assert warm_up() == 1
    # the component offers it publicly, for apps to call off their GUI thread
    assert sdeform.Document(block()).components.constraints.get("self-intersection").warm_up() == 1
