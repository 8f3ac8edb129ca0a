"""Posing a figure: children compose with their parents like bones, joints turn, points land where dragged."""

import numpy as np
import pytest

import sdeform
from sdeform.blending import joint_zone
from sdeform.shapes import l_shape, t_shape

TRUNKS = {"T": ([[-2, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]], 2),
          "L": ([[-2, 0, 0], [-1.5, 0, 0], [-1, 0, 0], [-0.5, 0, 0], [0, 0, 0]], 4)}
BRANCH = [[0, 0.35, 0], [0, 1.0, 0], [0, 1.65, 0], [0, 2.3, 0]]
MESHES = {"T": t_shape(), "L": l_shape()}


def rot(deg, axis=2):
    t = np.radians(deg)
    c, s = np.cos(t), np.sin(t)
    i, j = [k for k in range(3) if k != axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def figure(shape):
    mesh = MESHES[shape]
    points, joint = TRUNKS[shape]
    doc = sdeform.Document(mesh)
    trunk = doc.add_handle("polyline", points=points)[0]
    branch = doc.add_handle("polyline", points=BRANCH)[0]
    doc.link((branch, 0), (trunk, joint))
    return mesh, doc, trunk, branch


@pytest.mark.parametrize("shape", ["T", "L"])
@pytest.mark.parametrize("parent_first", [True, False])
def test_two_bones_compose_in_either_order(shape, parent_first):
    """Parent turned 90 degrees about its first point, child 60 degrees about its joint: the
    analytic two-bone pose beyond the joint zone, in either order, and the child's points on it."""
    mesh, doc, trunk, branch = figure(shape)
    edits = [lambda: doc.rotate_joint(trunk, 0, rot(90)), lambda: doc.rotate_joint(branch, 0, rot(60))]
    for edit in (edits if parent_first else edits[::-1]):
        edit()
    V, P = mesh.vertices, doc.positions
    a, b0 = np.array(TRUNKS[shape][0][0], float), np.array(BRANCH[0], float)
    joint = rot(90) @ (b0 - a) + a  # where the child's joint is once the parent turned
    trunk_pose = (V - a) @ rot(90).T + a
    branch_pose = (V - b0) @ rot(150).T + joint
    expected = np.where((V[:, 1] > 0.3 + 1e-9)[:, None], branch_pose, trunk_pose)
    zone = joint_zone(mesh, doc.curves[branch], "start")
    beyond = np.linalg.norm(V - b0, axis=1) > zone.outer + 2 * zone.radius
    assert beyond.sum() > 0.4 * len(V)  # the voxel meshes are densest at the joint
    assert np.linalg.norm(P[beyond] - expected[beyond], axis=1).max() < 1e-4 * mesh.radius
    posed = doc.posed_control_points(branch)
    np.testing.assert_allclose(posed, (np.array(BRANCH) - b0) @ rot(150).T + joint, atol=1e-9 * mesh.radius)
    # the skin through the joint neither tears nor balloons
    f = mesh.faces
    ratio = np.linalg.norm(P[f[:, [1, 2, 0]]] - P[f], axis=2) / np.linalg.norm(V[f[:, [1, 2, 0]]] - V[f], axis=2)
    assert ratio.max() < 3.0


def test_parent_and_child_edits_commute_exactly_in_the_childs_own_space():
    """An arbitrary 3D turn of the parent and an edit of the child given in the child's own space:
    the same state, and the same positions bit for bit, in either order."""
    mesh, first, trunk, branch = figure("T")
    _, second, _, _ = figure("T")
    own = np.array(BRANCH) + [[0, 0, 0], [0.2, 0, 0.1], [0.5, -0.1, 0.2], [0.8, -0.2, 0.4]]
    turn = rot(35, axis=0) @ rot(70)
    first.rotate_joint(trunk, 1, turn)
    first.move_control_points(branch, dict(enumerate(own)), posed=False)
    second.move_control_points(branch, dict(enumerate(own)), posed=False)
    second.rotate_joint(trunk, 1, turn)
    assert first.positions.tobytes() == second.positions.tobytes()
    np.testing.assert_array_equal(first.curves[branch].control_points, own)


def test_a_dragged_point_of_a_carried_child_lands_exactly_under_its_target():
    mesh, doc, trunk, branch = figure("T")
    doc.rotate_joint(trunk, 0, rot(40, axis=0) @ rot(-30))
    target = doc.posed_control_points(branch)[3] + [0.3, -0.2, 0.5]
    for step in np.linspace(0.2, 1.0, 5):  # one drag: several events, one token
        start = doc.posed_control_points(branch)[3]
        doc.move_control_points(branch, {3: start + step * (target - start)}, drag="d1")
    np.testing.assert_allclose(doc.posed_control_points(branch)[3], target, atol=1e-12 * mesh.radius)
    assert doc.history.undo_label == f"Move curve {branch}"
    before = doc.positions.copy()
    doc.undo()
    doc.redo()
    assert doc.positions.tobytes() == before.tobytes()


@pytest.mark.parametrize("index", [0, 1, 2])
def test_rotate_joint_keeps_every_bone_length_and_turns_what_hangs_beyond(index):
    mesh, doc, trunk, branch = figure("T")
    doc.rotate_joint(trunk, 0, rot(25, axis=1))  # a posed parent first
    before = doc.posed_control_points(branch)
    hanging = doc.posed_control_points(branch)  # the branch hangs from trunk point 2
    pivot = doc.posed_control_points(trunk)[index]
    R = rot(50, axis=0) @ rot(30)
    doc.rotate_joint(trunk, index, R)
    after = doc.posed_control_points(trunk)
    bones = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1)  # noqa: E731
    rest, start = np.array(TRUNKS["T"][0], float), np.array(TRUNKS["T"][0][0], float)
    trunk_before = (rest - start) @ rot(25, axis=1).T + start
    np.testing.assert_allclose(bones(after), bones(trunk_before), rtol=1e-6)
    np.testing.assert_allclose(after[:index + 1], trunk_before[:index + 1], atol=1e-12)
    moved = doc.posed_control_points(branch)
    if index < 2:  # the branch hangs beyond the turned point: it turns with it, rigidly
        np.testing.assert_allclose(moved, (hanging - pivot) @ R.T + pivot, atol=1e-9)
    else:  # at index 2 the joint's own frame turns (with its tangent, and by half the bone's roll); the
        # branch is carried rigidly by it, so it moves but keeps its distance from the joint point (to
        # within how far the frame nearest the point, half a frame spacing away, moves along the curve)
        assert np.abs(moved - before).max() > 1e-3
        np.testing.assert_allclose(bones(moved), bones(before), rtol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(moved - pivot, axis=1), np.linalg.norm(before - pivot, axis=1),
                                   atol=1e-4)


def test_rotate_joint_keeps_bones_straight_with_rigid_segments():
    mesh = t_shape()
    doc = sdeform.Document(mesh)
    trunk = doc.add_handle("polyline", points=TRUNKS["T"][0])[0]
    doc.set_constraint(trunk, "rigid-segments", enabled=True)
    doc.rotate_joint(trunk, 2, rot(70))
    doc.rotate_joint(trunk, 3, rot(-40))
    cps = doc.posed_control_points(trunk)
    field = doc.frame_field(trunk)
    per_bone = len(field.t) // (len(cps) - 1)
    for j in range(len(cps) - 1):
        a, b = cps[j], cps[j + 1]
        chord = (b - a) / np.linalg.norm(b - a)
        inner = field.positions[j * per_bone + per_bone // 4:(j + 1) * per_bone - per_bone // 4]
        off = np.linalg.norm(np.cross(inner - a, chord), axis=1)
        assert off.max() < 0.01 * np.linalg.norm(b - a), j  # straight to 1% of the bone


def test_rotate_joint_as_a_drag_is_one_undo_step_and_undoes_exactly():
    mesh, doc, trunk, branch = figure("L")
    rest = doc.positions.copy()
    for _ in range(6):
        doc.rotate_joint(branch, 1, rot(10), drag="turn")
    assert len(doc.history.commands) == 3 + 1  # two handles and the link, then one turn
    turned = doc.positions.copy()
    assert np.abs(turned - rest).max() > 0.2
    doc.undo()
    assert doc.positions.tobytes() == rest.tobytes()
    doc.redo()
    assert doc.positions.tobytes() == turned.tobytes()


def test_a_turned_figure_reopens_identically(tmp_path):
    mesh, doc, trunk, branch = figure("T")
    doc.rotate_joint(trunk, 0, rot(90))
    doc.rotate_joint(branch, 1, rot(-45), drag="x")
    doc.move_control_points(branch, {3: doc.posed_control_points(branch)[3] + [0.1, 0.1, 0.2]})
    doc.save(tmp_path / "pose.sdeform")
    again = sdeform.open_session(tmp_path / "pose.sdeform")
    assert again.positions.tobytes() == doc.positions.tobytes()
    np.testing.assert_array_equal(again.posed_control_points(branch), doc.posed_control_points(branch))
    while again.can_undo:
        again.undo()
    assert again.positions.tobytes() == mesh.vertices.tobytes()


def test_bad_joint_rotations_are_refused_and_change_nothing():
    mesh, doc, trunk, branch = figure("T")
    before, steps = doc.positions.copy(), len(doc.history.commands)
    for index, R, message in [(9, np.eye(3), "control points 0..4"), (1, np.eye(3) * 2, "proper rotation"),
                              (1, np.diag([1, 1, -1.0]), "proper rotation"), (1, np.ones(4), "3x3")]:
        with pytest.raises(sdeform.CommandError, match=message):
            doc.rotate_joint(trunk, index, R)
    assert doc.positions.tobytes() == before.tobytes() and len(doc.history.commands) == steps


def test_a_link_between_middle_points_carries_the_later_curve():
    """Thesis 5.4 links control points anywhere: linking two middle points makes the later curve
    hang from the earlier there, carried by its frame (both of the child's far sides with it)."""
    mesh = t_shape()
    doc = sdeform.Document(mesh)
    trunk = doc.add_handle("polyline", points=TRUNKS["T"][0])[0]
    branch = doc.add_handle("polyline", points=[[0, 0.35, 0], [0, 0.8, 0], [0, 1.65, 0], [0, 2.3, 0]])[0]
    doc.link((branch, 1), (trunk, 2))
    from sdeform.skeleton import attachments

    (a,) = attachments(doc.curves, doc.links)
    assert (a.child, a.child_end, a.parent, a.parent_index) == (branch, "middle", trunk, 2)
    doc.rotate_joint(trunk, 0, rot(90))
    V, P = mesh.vertices, doc.positions
    start = np.array(TRUNKS["T"][0][0], float)
    expected = (V - start) @ rot(90).T + start  # the whole figure turned rigidly
    far = V[:, 1] > 1.0  # along the branch
    assert np.linalg.norm(P[far] - expected[far], axis=1).max() < 1e-4 * mesh.radius
    np.testing.assert_allclose(doc.posed_control_points(branch),
                               (doc.curves[branch].control_points - start) @ rot(90).T + start, atol=1e-9)
    turned, turned_points = doc.positions.copy(), doc.posed_control_points(branch)
    doc.unlink((branch, 1), (trunk, 2))  # unlinked, the branch stays where it is seen ...
    # (to the float32 kernel's rounding of a 90-degree turn: its edit is now that turn, not the carry)
    assert np.linalg.norm(doc.positions[far] - turned[far], axis=1).max() < 1e-6 * mesh.radius
    np.testing.assert_allclose(doc.posed_control_points(branch), turned_points, atol=1e-12)
    doc.rotate_joint(trunk, 0, rot(-90))  # ... and is no longer carried
    assert np.linalg.norm(doc.positions[far] - turned[far], axis=1).max() < 1e-6 * mesh.radius


def posed_figure():
    """The T with its branch bent at the elbow and the trunk's right half turned: a posed figure."""
    mesh, doc, trunk, branch = figure("T")
    doc.rotate_joint(branch, 1, rot(-50))
    doc.rotate_joint(trunk, 3, rot(30))
    return mesh, doc, trunk, branch


def test_a_curve_made_on_a_posed_figure_moves_nothing_until_it_is_edited():
    """A polyline along the bent branch, given where the branch is posed: it takes the forearm over
    from the branch, and no vertex moves (1e-9 R); its creation undoes and redoes exactly."""
    mesh, doc, trunk, branch = posed_figure()
    before = doc.positions.copy()
    elbow, hand = doc.posed_control_points(branch)[1:3]
    forearm, = doc.add_handle("polyline", points=[elbow + 0.1 * (hand - elbow), hand])
    curve = doc.curves[forearm]
    owner = doc.deformer.owners(list(doc.curves.values()))
    taken = owner == forearm
    assert taken.sum() > 500 and (np.abs(before - mesh.vertices)[taken].max() > 0.3)  # a posed part
    assert curve.posed_at is not None and curve.held is not None
    assert np.abs(doc.positions - before).max() < 1e-9 * mesh.radius
    made = doc.positions.copy()
    doc.undo()
    assert doc.positions.tobytes() == before.tobytes()
    doc.redo()
    assert doc.positions.tobytes() == made.tobytes()


def test_a_curve_made_on_a_posed_figure_binds_to_the_pose_and_edits_only_its_region():
    """Twisting its middle point (spread 1: its end frames stay) moves only the vertices it owns,
    and turns them about its posed axis: the bound pose, not the rest mesh, is what it deforms."""
    mesh, doc, trunk, branch = posed_figure()
    elbow, hand = doc.posed_control_points(branch)[1:3]
    forearm, = doc.add_handle("polyline", points=[elbow + 0.1 * (hand - elbow), 0.5 * (elbow + hand), hand],
                              )
    made = doc.positions.copy()
    doc.set_twist(forearm, 1, 0.8, spread=1)
    moved = np.abs(doc.positions - made).max(axis=1) > 0
    owner = doc.deformer.owners(list(doc.curves.values()))
    assert moved.sum() > 100 and (owner[moved] == forearm).all()
    # a twist keeps every vertex's distance to the posed axis
    a, b = elbow + 0.1 * (hand - elbow), hand
    u = (b - a) / np.linalg.norm(b - a)
    radial = lambda p: np.linalg.norm(np.cross(p - a, u), axis=1)  # noqa: E731
    middle = moved & (np.abs((made - a) @ u - 0.5 * np.linalg.norm(b - a)) < 0.05)
    assert middle.sum() > 20
    np.testing.assert_allclose(radial(doc.positions[middle]), radial(made[middle]), atol=0.02)


def test_a_curve_made_on_a_posed_figure_reopens_identically(tmp_path):
    mesh, doc, trunk, branch = posed_figure()
    elbow, hand = doc.posed_control_points(branch)[1:3]
    forearm, = doc.add_handle("polyline", points=[elbow + 0.1 * (hand - elbow), hand])
    doc.rotate_joint(forearm, 0, rot(20))
    doc.save(tmp_path / "posed.sdeform")
    again = sdeform.open_session(tmp_path / "posed.sdeform")
    assert again.positions.tobytes() == doc.positions.tobytes()
    for c in (doc.curves[forearm], again.curves[forearm]):
        assert c.posed_at is not None and c.held is not None
    np.testing.assert_array_equal(again.curves[forearm].held[1], doc.curves[forearm].held[1])
    while again.can_undo:
        again.undo()
    assert again.positions.tobytes() == mesh.vertices.tobytes()


def test_deleting_a_curve_made_on_a_posed_figure_gives_its_part_back():
    mesh, doc, trunk, branch = posed_figure()
    before = doc.positions.copy()
    elbow, hand = doc.posed_control_points(branch)[1:3]
    forearm, = doc.add_handle("polyline", points=[elbow + 0.1 * (hand - elbow), hand])
    doc.rotate_joint(forearm, 0, rot(20))
    doc.delete_curve(forearm)
    assert doc.positions.tobytes() == before.tobytes()


def test_linking_to_a_posed_parent_keeps_the_child_where_it_is_then_carries_it(tmp_path):
    """Blender's "keep offset": linking re-expresses the child in its parent's carried space, so
    its points stay where they are seen, and no vertex moves; turning the parent then carries it."""
    mesh = t_shape()
    doc = sdeform.Document(mesh)
    trunk = doc.add_handle("polyline", points=TRUNKS["T"][0])[0]
    branch = doc.add_handle("polyline", points=BRANCH)[0]
    doc.rotate_joint(branch, 1, rot(-40))  # the branch bent, then the trunk turned: both posed apart
    doc.rotate_joint(trunk, 1, rot(20, axis=0))
    seen, points = doc.positions.copy(), doc.posed_control_points(branch)
    steps = len(doc.history.commands)
    doc.link((branch, 0), (trunk, 2))
    assert len(doc.history.commands) == steps + 1  # one undo step
    np.testing.assert_allclose(doc.posed_control_points(branch), points, atol=1e-12)
    # nothing moves: what the new blend would move at once the branch holds back (Curve.held)
    assert np.abs(doc.positions - seen).max() < 1e-9 * mesh.radius
    assert doc.curves[branch].held is not None
    L0, t0 = doc.world_map(branch)
    doc.rotate_joint(trunk, 2, rot(30, axis=0))  # turning the joint's frame carries the branch rigidly
    L1, t1 = doc.world_map(branch)
    M = L1 @ np.linalg.inv(L0)
    np.testing.assert_allclose(doc.posed_control_points(branch), points @ M.T + (t1 - M @ t0), atol=1e-9)
    doc.save(tmp_path / "kept.sdeform")
    again = sdeform.open_session(tmp_path / "kept.sdeform")
    assert again.positions.tobytes() == doc.positions.tobytes()
    again.undo()
    again.undo()
    assert again.positions.tobytes() == seen.tobytes()


def test_a_curve_made_on_a_posed_figure_keeps_the_shading_normals_it_takes_over():
    """Carried directions (the editor's normals during a drag) of the vertices it holds stay turned
    as the pose had them, not back at rest: the ring-fitted turn of the pose it was made on."""
    mesh, doc, trunk, branch = posed_figure()
    normals = mesh.vertex_normals.astype(np.float32)
    before = doc.carried_directions(normals)
    elbow, hand = doc.posed_control_points(branch)[1:3]
    forearm, = doc.add_handle("polyline", points=[elbow + 0.1 * (hand - elbow), hand])
    held = doc.curves[forearm].held[0]
    after = doc.carried_directions(normals)
    unit = lambda a: a / np.linalg.norm(a, axis=1, keepdims=True)  # noqa: E731
    angle = np.degrees(np.arccos(np.clip((unit(before[held]) * unit(after[held])).sum(axis=1), -1, 1)))
    turned = np.degrees(np.arccos(np.clip((unit(before[held]) * unit(normals[held])).sum(axis=1), -1, 1)))
    big = turned > 20
    assert big.sum() > 300  # the pose turned most by 30-50 degrees ...
    # ... and they stay turned: to a degree where the pose was rigid; in the elbow's bend, where the
    # pose's Jacobian is no rotation, the ring's fitted turn misses by up to about 20 degrees
    assert np.median(angle[big]) < 1.0 and angle.mean() < 0.2 * turned.mean()
    others = np.setdiff1d(np.arange(mesh.n_vertices), held)
    np.testing.assert_allclose(after[others], before[others], atol=1e-6)


def test_a_posed_document_nobody_holds_is_freed_at_once():
    """No reference cycle keeps a document (and its arrays) alive after its last user lets go:
    with the cycle collector off, a posed, linked, edited and undone figure is gone on ``del``."""
    import gc
    import weakref

    enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        mesh, doc, trunk, branch = posed_figure()
        elbow, hand = doc.posed_control_points(branch)[1:3]
        doc.add_handle("polyline", points=[elbow + 0.1 * (hand - elbow), hand])
        doc.positions
        doc.carried_directions(mesh.vertex_normals)
        doc.undo()
        doc.positions
        gone = weakref.ref(doc)
        held = weakref.ref(doc.deformer)
        del doc
        assert gone() is None and held() is None
    finally:
        if enabled:
            gc.enable()
