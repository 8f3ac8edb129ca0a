"""Skeletons: links carry children, blend schemes smooth the joints."""

import numpy as np
import pytest

import sdeform
from sdeform.blending import frame_index
from sdeform.protocols import BlendContext
from sdeform.shapes import t_shape, u_shape


def rot_z(deg):
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])


@pytest.fixture(scope="module")
def tee():
    return t_shape()


def tee_doc(mesh, linked=True):
    doc = sdeform.Document(mesh)
    trunk = doc.add_handle("polyline", points=[[-2, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])[0]
    branch = doc.add_handle("polyline", points=[[0, 0.35, 0], [0, 1.0, 0], [0, 1.65, 0], [0, 2.3, 0]])[0]
    if linked:
        doc.link((branch, 0), (trunk, 2))
    return doc, trunk, branch


def bend_right_half(doc, trunk, degrees=60):
    R = rot_z(degrees)
    pts = doc.curves[trunk].control_points
    doc.move_control_points(trunk, {3: R @ pts[3], 4: R @ pts[4]})


def assert_exact_undo(doc, edit):
    """``edit`` changes the positions; undo and redo return them bit for bit."""
    before = np.array(doc.positions)
    edit()
    after = np.array(doc.positions)
    assert not np.array_equal(before, after)
    doc.undo()
    assert np.array_equal(doc.positions, before)
    doc.redo()
    assert np.array_equal(doc.positions, after)
    return before, after


def edge_ratio(mesh, positions):
    f = mesh.faces
    before = np.linalg.norm(mesh.vertices[f[:, [1, 2, 0]]] - mesh.vertices[f], axis=2)
    after = np.linalg.norm(positions[f[:, [1, 2, 0]]] - positions[f], axis=2)
    return after / before


def test_bending_the_trunk_carries_the_linked_branch(tee):
    doc, trunk, branch = tee_doc(tee)
    bend_right_half(doc, trunk)
    V, P = tee.vertices, doc.positions
    rest, cur = doc.deformer.rest_frame_field(trunk), doc.frame_field(trunk)
    k = frame_index(doc.curves[trunk], 2)
    A = np.stack([rest.u[k], rest.v[k], rest.w[k]])
    B = np.stack([cur.u[k], cur.v[k], cur.w[k]])
    expected = cur.positions[k] + (V - rest.positions[k]) @ A.T @ B
    far = V[:, 1] > 1.2  # along the branch, away from the joint
    assert np.abs(P[far] - V[far]).max() > 0.5  # it did move
    assert np.abs(P[far] - expected[far]).max() < 1e-6 * tee.radius  # rigidly with the trunk's joint frame
    joint = np.abs(V[tee.faces].mean(1)[:, 0]) < 0.8
    assert edge_ratio(tee, P)[joint].max() < 3.0


def test_unlinked_curves_are_independent_rigid_end_curves(tee):
    doc, trunk, branch = tee_doc(tee, linked=False)
    linked, _, _ = tee_doc(tee)
    bend_right_half(doc, trunk)
    bend_right_half(linked, trunk)
    V, P = tee.vertices, doc.positions
    owned_branch = doc.deformer.owners(list(doc.curves.values())) == branch
    far = owned_branch & (V[:, 1] > 0.5)
    np.testing.assert_array_equal(P[far], V[far])  # nobody carries the branch
    # and every vertex the trunk owns moves exactly as with the link
    owned_trunk = doc.deformer.owners(list(doc.curves.values())) == trunk
    np.testing.assert_allclose(P[owned_trunk], linked.positions[owned_trunk], atol=1e-12)
    # the foundation rule: the branch's start side moves with its first frame, weight 1
    doc.move_control_points(branch, {1: (0.3, 1.0, 0.0), 2: (0.6, 1.6, 0), 3: (0.9, 2.2, 0)})
    start = doc.curves[branch].start_side
    far_trunk = start[np.abs(V[start, 0]) > 1.5]
    assert np.abs(doc.positions[far_trunk] - P[far_trunk]).max() > 0.05


def test_link_unlink_are_undoable_and_exact(tee):
    doc, trunk, branch = tee_doc(tee, linked=False)
    bend_right_half(doc, trunk)
    unlinked, linked = assert_exact_undo(doc, lambda: doc.link((branch, 0), (trunk, 2)))
    doc.unlink((trunk, 2), (branch, 0))  # keeps the branch where it is: back where it was, to rounding
    np.testing.assert_allclose(doc.positions, unlinked, atol=1e-9)
    doc.undo()
    assert np.array_equal(doc.positions, linked)


def u_doc(scheme):
    mesh = u_shape()
    doc = sdeform.Document(mesh)
    x = -0.25  # centre of the left arm
    lower = doc.add_handle("polyline", points=[[x, 0.45, 0], [x, 1.1, 0], [x, 1.8, 0]])[0]
    upper = doc.add_handle("polyline", points=[[x, 1.85, 0], [x, 2.6, 0], [x, 3.4, 0]])[0]
    doc.link((upper, 0), (lower, 2))
    doc.set_blend(upper, scheme)
    return mesh, doc, upper


@pytest.mark.parametrize("scheme, moves", [("gaussian", True), ("rings", False)])
def test_ring_geodesic_blend_does_not_leak_across_a_gap(scheme, moves):
    """Within the joint zone the Euclidean gaussian reaches the other arm, close in space; the
    ring-geodesic blend, far along the surface, does not."""
    mesh, doc, upper = u_doc(scheme)
    V = mesh.vertices
    pts = doc.curves[upper].control_points
    R = rot_z(-40)
    doc.move_control_points(upper, {i: R @ (pts[i] - pts[0]) + pts[0] for i in (1, 2)})
    far_arm = (V[:, 0] > 0.05) & (V[:, 1] > 1.2)  # close in space to the joint, far along the surface
    moved = np.abs(doc.positions[far_arm] - V[far_arm]).max()
    if moves:
        assert moved > 1e-3 * mesh.radius
    else:
        assert moved < 1e-6 * mesh.radius
    # the joint itself is blended smoothly in both schemes
    assert edge_ratio(mesh, doc.positions).max() < 3.0


def test_merge_curves_joins_points_and_roi(tee):
    doc = sdeform.Document(tee)
    a = doc.add_handle("polyline", points=[[-2, 0, 0], [-1, 0, 0], [0, 0, 0]])[0]
    b = doc.add_handle("polyline", points=[[0, 0, 0], [1, 0, 0], [2, 0, 0]])[0]
    roi = set(doc.curves[a].roi) | set(doc.curves[b].roi)
    before = np.array(doc.positions)
    m = doc.merge_curves(a, b)
    c = doc.curves[m]
    assert set(doc.curves) == {m}
    np.testing.assert_allclose(c.control_points[:, 0], [-2, -1, 0, 1, 2])
    assert set(c.roi) >= roi
    doc.move_control_points(m, {4: (2, 1, 0)})
    doc.undo()
    doc.undo()  # the merge is one step
    assert set(doc.curves) == {a, b}
    assert np.array_equal(doc.positions, before)


def test_merge_reverses_curves_to_meet_and_keeps_links(tee):
    doc = sdeform.Document(tee)
    a = doc.add_handle("polyline", points=[[0, 0, 0], [-1, 0, 0], [-2, 0, 0]])[0]  # starts at the joint
    b = doc.add_handle("polyline", points=[[2, 0, 0], [1, 0, 0], [0.1, 0, 0]])[0]  # ends near it
    c = doc.add_handle("polyline", points=[[0, 0.35, 0], [0, 1.3, 0], [0, 2.3, 0]])[0]
    doc.link((a, 0), (b, 2))
    doc.link((c, 0), (b, 1))
    m = doc.merge_curves(a, b)
    cps = doc.curves[m].control_points
    assert len(cps) == 6
    assert doc.links == {sdeform.skeleton.normalise_link((c, 0), (m, int(np.argmin(np.abs(cps[:, 0] - 1.0)))))}


@pytest.mark.parametrize("call, error", [
    (lambda d, t, b: d.link((t, 0), (t, 3)), "itself"),
    (lambda d, t, b: d.link((t, 0), (99, 0)), "no curve"),
    (lambda d, t, b: d.link((t, 9), (b, 0)), "control points"),
    (lambda d, t, b: d.unlink((t, 0), (b, 0)), "not linked"),
    (lambda d, t, b: d.merge_curves(t, b), "do not share an end"),
    (lambda d, t, b: d.merge_curves(t, t), "itself"),
    (lambda d, t, b: d.set_blend(t, "voronoi"), "unknown blend scheme"),
    (lambda d, t, b: d.set_blend(t, "gaussian", sigma_scale=-1), "positive"),
    (lambda d, t, b: d.set_blend(t, "rings", max_rings=-2), "positive"),
    (lambda d, t, b: d.set_blend(t, "rings", max_rings=4, sigma=0), "positive"),
])
def test_bad_skeleton_edits_leave_the_document(tee, call, error):
    doc, trunk, branch = tee_doc(tee)
    bend_right_half(doc, trunk, 30)
    before, n, links = np.array(doc.positions), len(doc.history.commands), doc.links
    with pytest.raises(sdeform.SdeformError, match=error):
        call(doc, trunk, branch)
    assert np.array_equal(doc.positions, before)
    assert len(doc.history.commands) == n and doc.links == links


def test_deleting_a_linked_curve_removes_its_links_in_one_step(tee):
    doc, trunk, branch = tee_doc(tee)
    bend_right_half(doc, trunk)
    posed = np.array(doc.positions)
    doc.delete_curve(branch)
    assert not doc.links and branch not in doc.curves
    doc.undo()
    assert doc.links and np.array_equal(doc.positions, posed)


def test_set_blend_is_undoable(tee):
    doc, trunk, branch = tee_doc(tee)
    doc.move_control_points(branch, {1: (0.3, 1.0, 0), 2: (0.6, 1.6, 0), 3: (0.9, 2.2, 0)})
    assert_exact_undo(doc, lambda: doc.set_blend(branch, "rings", max_rings=4))


def test_carried_children_are_drawn_where_their_mesh_went(tee):
    doc, trunk, branch = tee_doc(tee)
    bend_right_half(doc, trunk)
    drawn = doc.posed_control_points(branch)
    # the branch's far control points follow the rigid motion its far vertices made
    V, P = tee.vertices, doc.positions
    far = V[:, 1] > 1.2
    a, b = V[far] - V[far].mean(0), P[far] - P[far].mean(0)
    U, _, Vt = np.linalg.svd(a.T @ b)
    R = (U @ Vt).T
    cps = doc.curves[branch].control_points
    expected = (cps - V[far].mean(0)) @ R.T + P[far].mean(0)
    np.testing.assert_allclose(drawn[2:], expected[2:], atol=1e-5)
    np.testing.assert_array_equal(doc.posed_control_points(trunk), doc.curves[trunk].control_points)


def test_rings_weights_change_no_faster_along_an_edge_than_the_falloff_allows():
    """The ring distance is a shortest path over edges, so across any edge it changes by at most that
    edge's length (in rings: the median length of the edges leaving the ROI's border); the weight, a Gaussian of it, by at most its steepest
    slope times that. Integer ring indices broke this: an edge shorter than the median
    crossing from one ring to the next changed the weight by a full ring's step (the U's vertices are
    jittered so its edges are of many lengths)."""
    grid = u_shape()
    jitter = np.random.default_rng(7).uniform(-0.3, 0.3, grid.vertices.shape) * grid.mean_edge_length
    mesh = sdeform.Mesh(grid.vertices + jitter, grid.faces)
    doc = sdeform.Document(mesh)
    x = -0.25
    lower = doc.add_handle("polyline", points=[[x, 0.45, 0], [x, 1.1, 0], [x, 1.8, 0]])[0]
    upper = doc.add_handle("polyline", points=[[x, 1.85, 0], [x, 2.6, 0], [x, 3.4, 0]])[0]
    doc.link((upper, 0), (lower, 2))
    doc.positions
    curve = doc.curves[upper]
    side = curve.region == sdeform.START
    roi = curve.region == sdeform.ROI
    seeds = side & (np.asarray(mesh.vertex_adjacency @ roi.astype(np.int8)).ravel() > 0)
    scheme = doc.components.blend_schemes.get("rings")
    context = BlendContext(mesh, curve, "start", curve.rest_control_points[0], np.zeros((0, 3)),
                                   side, seeds, np.zeros(mesh.n_vertices, dtype=bool))
    max_rings, sigma = 8, 4.5
    w = scheme.precompute(context, max_rings=max_rings, sigma=sigma)
    assert w[seeds].min() == 1.0 and ((w > 0) & (w < 1)).sum() > 100 and not w[~side].any()
    e = mesh.edges[side[mesh.edges].all(axis=1)]
    length = np.linalg.norm(np.diff(mesh.vertices[e], axis=1)[:, 0], axis=1)
    unit = np.median(length[seeds[e].any(axis=1)])  # the edges leaving the ROI's border: one ring
    g_end = np.exp(-((max_rings + 1) ** 2) / (2 * sigma * sigma))
    steepest = np.exp(-0.5) / sigma / (1 - g_end)  # of (g(k) - g(K+1)) / (1 - g(K+1)), at k = sigma
    step = np.abs(w[e[:, 0]] - w[e[:, 1]])
    assert step.max() > 0.5 * steepest * (length / unit).min()  # the falloff is really there
    assert (step <= steepest * length / unit * (1 + 1e-9) + 1e-12).all()


@pytest.mark.parametrize("scheme", ["gaussian", "rings"])
@pytest.mark.parametrize("place, recomputed, refreshed", [("tip", 0, 0), ("past the joint", 0, 1), ("joint", 1, 0)])
def test_a_new_curve_recomputes_only_the_blends_it_reaches(tee, monkeypatch, scheme, place, recomputed, refreshed):
    """Each linked end's blend is kept on the owners of the vertices it reaches: a curve sketched on
    the posed branch's tip keeps it, one on the branch just past the joint's zone (within the
    clearance of the blend, outside what the joint reaches) computes its clearance again only, one
    across the joint computes it all again. Kept, refreshed or recomputed, it is the one a fresh
    Document computes for the same state, bit for bit, and undo is exact."""
    import sdeform.blending as blending

    doc, trunk, branch = tee_doc(tee)
    doc.set_blend(branch, scheme)
    bend_right_half(doc, trunk)
    before, weights = np.array(doc.positions), doc.blend_weights(branch)
    if place == "tip":
        p, q = doc.posed_control_points(branch)[2:4]
        points = [p + t * (q - p) for t in (0.2, 0.6, 1.0)]
    elif place == "past the joint":
        p, q = doc.posed_control_points(branch)[0:2]
        u = (q - p) / np.linalg.norm(q - p)
        points = [p + t * u for t in (0.5, 0.7, 0.9)]
    else:
        points = [[-0.45, 0, 0], [0.0, 0, 0], [0.45, 0, 0]]
    calls, refreshes = [], []
    grow, refresh = blending.grow_region, blending.EndFactors.refreshed
    monkeypatch.setattr(blending, "grow_region", lambda *a: calls.append(1) or grow(*a))
    monkeypatch.setattr(blending.EndFactors, "refreshed", lambda self, *a: refreshes.append(1) or refresh(self, *a))
    new = doc.add_handle("polyline", points=points)[0]
    assert (len(calls), len(refreshes)) == (recomputed, refreshed)
    if refreshed:  # the clearance of the branch's blend did change
        assert not np.array_equal(doc.blend_weights(branch), weights)
    fresh = sdeform.Document(tee)
    fresh.restore(doc.state)
    assert np.array_equal(fresh.positions, doc.positions)
    for cid in (trunk, branch, new):
        assert np.array_equal(fresh.blend_weights(cid), doc.blend_weights(cid))
    doc.undo()
    assert np.array_equal(doc.positions, before)


def test_undoing_a_link_finds_the_bindings_before_it(tee):
    """A link rebinds the parent (it carries the child now); undo and redo go back to the bindings
    each state had, with no rebinding, and to the same positions bit for bit."""
    doc, trunk, branch = tee_doc(tee, linked=False)
    bend_right_half(doc, trunk)
    before, bound = np.array(doc.positions), doc.deformer.binding(trunk)
    doc.link((branch, 0), (trunk, 2))
    after, linked = np.array(doc.positions), doc.deformer.binding(trunk)
    assert linked is not bound
    doc.undo()
    assert np.array_equal(doc.positions, before) and doc.deformer.binding(trunk) is bound
    doc.redo()
    assert np.array_equal(doc.positions, after) and doc.deformer.binding(trunk) is linked
