"""Contours, suggestive contours, their chaining, ring regions and the suggestive-contours handle source."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.curves import catmull_rom
from sdeform.protocols import FIXED, ROI
from sdeform.regions import segment_between_planes
from sdeform.lines import Lines, chain_lines, chain_segments, extract_lines, view_terms
from sdeform.rings import ring_distance, ring_weights
from sdeform_builtins.sources.suggestive_contours import suggestive_lines, winding_number


def icosphere(radius=1.0, subdivisions=5, center=(0.0, 0.0, 0.0)):
    """A geodesic sphere: icosahedron split ``subdivisions`` times, vertices pushed onto the sphere."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mid = v[uniq].mean(axis=1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + len(v)  # midpoints of edges 01, 12, 20
        v = np.concatenate([v, mid])
        f = np.concatenate([np.stack([f[:, 0], m[:, 0], m[:, 2]], 1), np.stack([f[:, 1], m[:, 1], m[:, 0]], 1),
                            np.stack([f[:, 2], m[:, 2], m[:, 1]], 1), m])
    return sdeform.Mesh(v * radius + np.asarray(center), f, name="icosphere")


def cosine_sheet(a=0.5, nx=400, ny=81, half_x=3 * np.pi, half_y=4.0):
    """z = a cos(x) over [-half_x, half_x] x [-half_y, half_y]; the grid does not sample the inflections."""
    x, y = np.meshgrid(np.linspace(-half_x, half_x, nx), np.linspace(-half_y, half_y, ny), indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), a * np.cos(x.ravel())], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], axis=1)
    return sdeform.Mesh(v, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]), name="cosine sheet")


def max_edge(mesh):
    e = mesh.edges
    return float(np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1).max())


# -- the sphere ---------------------------------------------------------------------------


@pytest.mark.parametrize("d", [1.6, 3.0, 8.0])
def test_sphere_contour_is_the_tangent_cone_circle(d):
    r = 1.3
    center = np.array([0.2, -0.1, 0.4])
    mesh = icosphere(r, 5, center)
    direction = np.array([0.3, 0.5, 0.81])
    direction /= np.linalg.norm(direction)
    eye = center + d * direction
    lines = extract_lines(mesh, sdeform.Camera.look_at(eye, center))
    assert len(lines) > 0
    assert (lines.kind == "contour").all(), "a sphere has no suggestive contours (kappa_r = 1/r > 0)"
    p = lines.segments.reshape(-1, 3) - center
    along = p @ direction
    across = np.linalg.norm(p - along[:, None] * direction, axis=1)
    # End points lie on chords of the sphere: their error is the chord's sagitta h^2 / (8 r)
    # (plus the same order from interpolating n.v linearly along them).
    h = max_edge(mesh)
    tol = h * h / r
    assert np.abs(along - r * r / d).max() < tol
    assert np.abs(across - r * np.sqrt(1 - r * r / d ** 2)).max() < tol
    # ... and they chain into one closed loop around the circle
    loops = chain_lines(lines)
    assert len(loops) == 1 and loops[0].closed
    circumference = 2 * np.pi * r * np.sqrt(1 - r * r / d ** 2)
    assert loops[0].length == pytest.approx(circumference, rel=2e-3)
    np.testing.assert_allclose(loops[0].points[0], loops[0].points[-1])


# -- the extruded cosine ----------------------------------------------------------------------


def test_cosine_sheet_suggestive_contours_sit_on_the_right_inflections():
    """z = a cos x seen from far along (cos alpha, 0, sin alpha), alpha = 45 degrees, a = 0.5.

    kappa_r vanishes only on the inflection lines x = pi/2 + k pi (w runs
    across the folds since v has no y part, and v.t_x > 0 everywhere here).
    There kappa_r' = -a sin x / (1 + a^2)^{3/2} along +x, and w points to
    +x (towards the eye), so D_w kappa_r > 0 exactly where sin x = -1:
    x = -pi/2 + 2 k pi. Those lines face the viewer (n.v ~ sin alpha - a cos
    alpha > 0), and n.v is positive everywhere (tan alpha > a): no contours.
    The lines with sin x = +1 fail the derivative test. Seen from the other
    side (-x), the roles swap.
    """
    mesh = cosine_sheet()
    for side, wanted_sin in ((1.0, -1.0), (-1.0, 1.0)):
        D = 80.0
        eye = (side * D * np.cos(np.pi / 4), 0.3, D * np.sin(np.pi / 4))
        lines = extract_lines(mesh, sdeform.Camera.look_at(eye, (0, 0, 0), up=(0, 0, 1)))
        assert len(lines) > 0 and (lines.kind == "suggestive").all()
        x = lines.segments[:, :, 0].ravel()
        k = np.round((x - np.pi / 2) / np.pi)
        h = 6 * np.pi / 399
        assert np.abs(x - (np.pi / 2 + k * np.pi)).max() < 0.05 * h  # on the inflection lines
        assert set(np.unique(np.sin(np.pi / 2 + k * np.pi)).round().tolist()) == {wanted_sin}
        expected = [x0 for x0 in np.pi / 2 + np.pi * np.arange(-4, 4) if abs(x0) < 3 * np.pi
                    and round(np.sin(x0)) == wanted_sin]
        chains = chain_lines(lines)
        assert len(chains) == len(expected) == 3
        for chain, x0 in zip(sorted(chains, key=lambda c: c.points[0, 0]), sorted(expected)):
            assert chain.length == pytest.approx(8.0, rel=1e-6)  # across the whole sheet
            assert np.abs(chain.points[:, 0] - x0).max() < 0.05 * h


def test_suggestive_threshold_is_dimensionless_and_cuts_weak_inflections():
    mesh = cosine_sheet()
    eye = (80 * np.cos(np.pi / 4), 0.3, 80 * np.sin(np.pi / 4))
    terms = view_terms(mesh, eye, threshold=0.0)
    assert (np.abs(terms.ndotv) <= 1 + 1e-12).all()
    # a huge threshold removes every suggestive contour, zero keeps them
    assert len(extract_lines(mesh, eye, threshold=1e6)) == 0
    assert len(extract_lines(mesh, eye, threshold=0.0)) == len(extract_lines(mesh, eye))


# -- scale invariance ------------------------------------------------------------------------------


def bumpy_sphere():
    base = icosphere(1.0, 4)
    v = base.vertices
    return base.with_vertices(v * (1 + 0.12 * np.sin(6 * v[:, :1]) * np.cos(6 * v[:, 1:2]) * np.sin(6 * v[:, 2:])))


def test_same_lines_at_any_scale(models):
    meshes = [bumpy_sphere()]
    try:
        meshes.append(sdeform.load_mesh(models("homer.obj")))
    except pytest.skip.Exception:
        pass
    for mesh in meshes:
        center, R = mesh.bounding_sphere
        eye = center + R * np.array([0.4, 0.9, 3.0])
        small = extract_lines(mesh, eye)
        big_mesh = mesh.with_vertices(mesh.vertices * 1000.0)
        big = extract_lines(big_mesh, eye * 1000.0)
        assert len(small) > 10 and (small.kind == "suggestive").any()
        a = sorted(zip(small.faces.tolist(), small.kind.tolist()))
        b = sorted(zip(big.faces.tolist(), big.kind.tolist()))
        assert a == b
        np.testing.assert_allclose(np.sort(big.segments.ravel()), np.sort(small.segments.ravel()) * 1000.0,
                                   rtol=1e-6, atol=1e-9 * R * 1000)


# -- chaining ------------------------------------------------------------------------------------


def test_chaining_orders_segments_into_polylines():
    # A 3-segment path over faces 0-1-2 given out of order and with flipped segments, a separate
    # 2-segment path, and a lone segment whose end lies inside its face.
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    segs = np.array([[pts[2], pts[1]], [pts[2], pts[3]], [pts[0], pts[1]],
                     [[0, 5, 0], [1, 5, 0]], [[2, 5, 0], [1, 5, 0]], [[9, 9, 9], [9, 9, 10]]], dtype=float)
    keys = np.array([[11, 10], [11, 12], [9, 10], [20, 21], [22, 21], [-1, -1]])
    lines = Lines(segs, np.arange(6), np.array(["contour"] * 6), keys)
    chains = chain_lines(lines)
    assert [len(c.points) for c in chains] == [4, 3, 2]
    first = chains[0].points
    assert np.allclose(first, pts) or np.allclose(first, pts[::-1])
    assert chains[0].length == pytest.approx(3.0) and not chains[0].closed
    assert sorted(chains[0].faces.tolist()) == [0, 1, 2]
    assert np.allclose(chains[1].points[:, 1], 5) and chains[1].length == pytest.approx(2.0)
    # a contour and a suggestive contour meeting on an edge are different lines
    mixed = Lines(segs[:3], np.arange(3), np.array(["contour", "suggestive", "contour"]), keys[:3])
    assert sorted(len(c.points) for c in chain_lines(mixed)) == [2, 3]
    assert len(chain_lines(lines, min_length=2.5)) == 1


def test_chaining_a_loop_and_a_non_manifold_edge():
    angles = np.linspace(0, 2 * np.pi, 7)
    ring = np.stack([np.cos(angles), np.sin(angles), 0 * angles], axis=1)
    segs = np.stack([ring[:-1], ring[1:]], axis=1)[[3, 0, 5, 1, 4, 2]]
    k = np.arange(6)
    keys = np.stack([k, (k + 1) % 6], axis=1)[[3, 0, 5, 1, 4, 2]] + 100
    loop = chain_lines(Lines(segs, np.arange(6), np.array(["suggestive"] * 6), keys))
    assert len(loop) == 1 and loop[0].closed and len(loop[0].points) == 7
    np.testing.assert_allclose(loop[0].length, 6.0, rtol=1e-12)
    assert np.allclose(loop[0].points[0], loop[0].points[-1])
    step = np.linalg.norm(np.diff(loop[0].points, axis=0), axis=1)
    np.testing.assert_allclose(step, 1.0)
    # three segment ends on one edge: no link through it
    segs3 = np.array([[[0, 0, 0], [1, 0, 0]], [[1, 0, 0], [2, 0, 0]], [[1, 0, 0], [1, 1, 0]]], dtype=float)
    keys3 = np.array([[1, 7], [7, 2], [7, 3]])
    chains = chain_segments(Lines(segs3, np.arange(3), np.array(["contour"] * 3), keys3))
    assert len(chains.length) == 3


# -- rings -------------------------------------------------------------------------------------------


def test_ring_distance_is_breadth_first_and_stops_at_barriers():
    mesh = cosine_sheet(a=0.0, nx=21, ny=21, half_x=10.0, half_y=10.0)  # a flat unit grid with diagonals
    x = np.round(mesh.vertices[:, 0] + 10).astype(int)  # column of each vertex, 0..20
    fx = x[mesh.faces]

    def faces_between(c0, c1):
        return np.flatnonzero(((fx == c0) | (fx == c1)).all(axis=1))

    dist = ring_distance(mesh, faces_between(10, 11), max_rings=4)
    # every edge changes the column by at most one: rings are column distances
    expected = np.maximum(np.maximum(10 - x, x - 11), 0)
    np.testing.assert_array_equal(dist, np.where(expected <= 4, expected, -1))
    # another line's triangles in columns 13-14 stop the growth on that side only
    blocked = ring_distance(mesh, faces_between(10, 11), max_rings=6, barrier_faces=faces_between(13, 14))
    assert (blocked[x >= 13] == -1).all()
    assert (blocked[x == 12] == 1).all() and (blocked[x == 4] == 6).all() and (blocked[x == 3] == -1).all()
    w = ring_weights(blocked, 6)
    assert (w[blocked == 0] == 1.0).all() and (w[blocked < 0] == 0).all()
    levels = [w[blocked == k][0] for k in range(7)]
    assert np.all(np.diff(levels) < 0) and levels[-1] > 0
    assert ring_weights(np.array([7]), 6)[0] == pytest.approx(0.0, abs=1e-12)


# -- the handle source ------------------------------------------------------------------------------


def test_winding_number():
    s = icosphere(1.0, 2)
    assert winding_number(s, (0.1, 0.2, 0.0)) == pytest.approx(1.0, abs=1e-9)
    assert winding_number(s, (3.0, 0.0, 0.0)) == pytest.approx(0.0, abs=1e-9)


def test_bumpy_sphere_lines_become_one_undo_step_of_curves(tmp_path):
    mesh = bumpy_sphere()
    doc = sdeform.Document(mesh)
    cam = sdeform.Camera.look_at((0.3, 0.4, 4.0), (0, 0, 0))
    found = suggestive_lines(mesh, cam, min_length=0.2)
    assert len(found) >= 2
    ids = doc.add_handle("suggestive-contours", camera=cam, min_length=0.2, max_rings=4, n_points=5)
    assert len(ids) == len(found)
    for cid, line in zip(ids, found):
        c = doc.curves[cid]
        assert c.n_points == 5 and c.kind == "surface"
        # control points lie on the line, equally spaced along it
        gaps = np.linalg.norm(np.diff(c.control_points, axis=0), axis=1)
        assert gaps.max() < 1.5 * line.length / 4 and gaps.min() > 0
        ring0 = np.unique(mesh.faces[line.faces])
        assert (c.region[ring0] == ROI).all() and np.allclose(c.influence[ring0], 1.0)
        assert set(np.unique(c.region).tolist()) <= {ROI, FIXED}
        assert (c.influence[c.region == FIXED] == 0).all()
    doc.undo()
    assert not doc.curves
    doc.redo()
    assert sorted(doc.curves) == sorted(ids)
    # an edit, saved and reopened: the same curves, influence and pose
    c = doc.curves[ids[0]]
    doc.move_control_points(ids[0], {2: c.control_points[2] * 1.05})
    doc.save(tmp_path / "lines.sdeform")
    again = sdeform.open_session(tmp_path / "lines.sdeform")
    np.testing.assert_array_equal(again.positions, doc.positions)
    np.testing.assert_array_equal(again.curves[ids[0]].influence, doc.curves[ids[0]].influence)
    # excluding a line: one curve fewer, and the others grow into its place
    doc2 = sdeform.Document(mesh)
    ids2 = doc2.add_handle("suggestive-contours", camera=cam, min_length=0.2, max_rings=4, exclude=[1])
    assert len(ids2) == len(found) - 1
    assert (doc2.curves[ids2[0]].region == ROI).sum() >= (doc.curves[ids[0]].region == ROI).sum()


def homer_front(models):
    mesh = sdeform.load_mesh(models("homer.obj"))
    center, R = mesh.bounding_sphere
    cam = sdeform.Camera.look_at(center + np.array([0.0, 0.0, 4.5 * R]), center, fov_y=30, width=700, height=700)
    return mesh, cam


@pytest.mark.models
def test_homer_mouth_line_drags_the_mouth_and_nothing_past_the_rings(models):
    mesh, cam = homer_front(models)
    doc = sdeform.Document(mesh)
    rings = 6
    ids = doc.add_handle("suggestive-contours", camera=cam, max_rings=rings)
    assert ids
    mouth = MOUTH_CENTER
    near = [cid for cid in ids
            if np.linalg.norm(doc.curves[cid].control_points - mouth, axis=1).min() < MOUTH_RADIUS * mesh.radius]
    assert near, "a kept line runs near Homer's mouth"
    cid = near[0]
    curve = doc.curves[cid]
    mid = curve.n_points // 2
    normal = mesh.vertex_normals[np.argmin(np.linalg.norm(mesh.vertices - curve.control_points[mid], axis=1))]
    before = np.array(doc.positions)
    step = 0.04 * mesh.radius
    doc.move_control_points(cid, {mid: curve.control_points[mid] + step * normal})
    moved = np.linalg.norm(doc.positions - before, axis=1)
    fixed = curve.region == FIXED
    assert fixed.sum() > 0.5 * mesh.n_vertices
    assert moved[fixed].max() < 1e-9
    # the mouth region moves outward, by up to about the drag
    roi = curve.region == ROI
    assert 0.3 * step < moved[roi].max() < 1.5 * step
    out = ((doc.positions - before)[roi] @ normal)
    assert out.max() > 0.3 * step
    doc.undo()
    np.testing.assert_array_equal(doc.positions, before)


MOUTH_CENTER = np.array([0.5, 0.757, 0.571])  # the lip line, seen in docs/images/contours-homer-front.png
MOUTH_RADIUS = 0.1


# -- the chapter-6 region and falloff, and ours -------------------------------------------------------


def test_falloffs_thesis_by_default_and_the_shifted_gaussian_when_asked():
    """Thesis 6.4: exp(-d^2 / 2 sigma^2) with sigma = sqrt(d), i.e. exp(-d/2) in rings; ours on request."""
    mesh = bumpy_sphere()
    cam = sdeform.Camera.look_at((0.3, 0.4, 4.0), (0, 0, 0))
    found = suggestive_lines(mesh, cam, min_length=0.2)
    K = 4
    made = {}
    for name, params in {"default": {}, "thesis": {"falloff": "thesis"}, "gaussian": {"falloff": "gaussian"},
                         "sigma": {"sigma": 1.5}}.items():
        doc = sdeform.Document(mesh)
        ids = doc.add_handle("suggestive-contours", camera=cam, min_length=0.2, max_rings=K, **params)
        made[name] = [doc.curves[cid].influence for cid in ids]
    for i, line in enumerate(found):
        dist = ring_distance(mesh, line.faces, K, np.concatenate([o.faces for j, o in enumerate(found) if j != i]))
        thesis = np.where(dist >= 0, np.exp(-dist / 2.0), 0.0)
        np.testing.assert_allclose(made["default"][i], thesis, rtol=1e-15, atol=0)
        np.testing.assert_array_equal(made["thesis"][i], made["default"][i])
        assert made["default"][i][dist == K].min() == pytest.approx(np.exp(-K / 2))  # the step past the last ring
        np.testing.assert_array_equal(made["gaussian"][i], ring_weights(dist, K))  # the earlier default, unchanged
        np.testing.assert_array_equal(made["sigma"][i], ring_weights(dist, K, 1.5))
        assert made["gaussian"][i][dist == K].max() < 0.2 and (made["gaussian"][i][dist < 0] == 0).all()


def test_planes_region_labels_the_rings_by_the_cutting_planes_and_moves_nothing_past_them(tmp_path):
    mesh = bumpy_sphere()
    cam = sdeform.Camera.look_at((0.3, 0.4, 4.0), (0, 0, 0))
    found = suggestive_lines(mesh, cam, min_length=0.2)
    K = 4
    rings_doc, planes_doc = sdeform.Document(mesh), sdeform.Document(mesh)
    ids_r = rings_doc.add_handle("suggestive-contours", camera=cam, min_length=0.2, max_rings=K)
    ids_p = planes_doc.add_handle("suggestive-contours", camera=cam, min_length=0.2, max_rings=K, region="planes")
    sides = 0
    for i, (a, b) in enumerate(zip(ids_r, ids_p)):
        ra, rb = rings_doc.curves[a].region, planes_doc.curves[b].region
        reach = ra == ROI
        assert ((rb == FIXED) == ~reach).all()  # the same rings ...
        assert (rb[reach] != FIXED).all() and (rb == ROI).any()  # ... labelled by the planes
        sides += int(np.isin(rb, (sdeform.START, sdeform.END)).sum())
        np.testing.assert_array_equal(rings_doc.curves[a].influence, planes_doc.curves[b].influence)
        # the labels are the section 3.1 segmentation of the curve, where the rings reach
        pts = planes_doc.curves[b].control_points
        _, tang = catmull_rom(pts, np.array([0.0, 1.0]))
        seg = segment_between_planes(mesh, pts[0], tang[0], pts[-1], -tang[-1], np.unique(mesh.faces[found[i].faces]))
        np.testing.assert_array_equal(rb[reach], seg[reach])
    assert sides > 0, "some ring vertices lie past a line's end planes"
    # a drag moves nothing past the rings, and undo is exact
    cid = ids_p[0]
    c = planes_doc.curves[cid]
    before = np.array(planes_doc.positions)
    planes_doc.move_control_points(cid, {2: c.control_points[2] * 1.05, 1: c.control_points[1] * 1.03})
    moved = np.linalg.norm(planes_doc.positions - before, axis=1)
    assert moved.max() > 1e-3 and moved[c.region == FIXED].max() == 0.0
    planes_doc.save(tmp_path / "planes.sdeform")
    again = sdeform.open_session(tmp_path / "planes.sdeform")
    np.testing.assert_array_equal(again.positions, planes_doc.positions)
    np.testing.assert_array_equal(again.curves[cid].region, c.region)
    planes_doc.undo()
    np.testing.assert_array_equal(planes_doc.positions, before)


# -- bad input ----------------------------------------------------------------------------------------


def check_refused(doc, match, **params):
    before = np.array(doc.positions)
    steps = len(doc.history) if hasattr(doc.history, "__len__") else None
    with pytest.raises(sdeform.HandleError, match=match):
        doc.add_handle("suggestive-contours", **params)
    assert not doc.curves and not doc.can_undo
    np.testing.assert_array_equal(doc.positions, before)
    if steps is not None:
        assert len(doc.history) == steps


def test_bad_input_is_refused_and_changes_nothing():
    mesh = bumpy_sphere()
    doc = sdeform.Document(mesh)
    check_refused(doc, "inside the mesh", camera=sdeform.Camera.look_at((0.1, 0.0, 0.05), (1, 0, 0)))
    check_refused(doc, "sees no part", camera=sdeform.Camera.look_at((0, 0, 4), (0, 0, 8)))
    cam = sdeform.Camera.look_at((0.3, 0.4, 4.0), (0, 0, 0))
    check_refused(doc, "no contour or suggestive line", camera=cam, min_length=100.0)
    check_refused(doc, "needs camera", camera=None)
    check_refused(doc, "max_rings", camera=cam, max_rings=-1)
    check_refused(doc, "unknown parameters", camera=cam, rings=3)
    check_refused(doc, "exclude names lines", camera=cam, min_length=0.2, exclude=[99])
    check_refused(doc, "kinds", camera=cam, kinds=["ridges"])
    check_refused(doc, "region must be one of", camera=cam, region="cones")
    check_refused(doc, "falloff must be one of", camera=cam, falloff="linear")
    check_refused(doc, "sigma sets the 'gaussian' falloff", camera=cam, sigma=2.0, falloff="thesis")
    # a flat sheet has neither contours nor suggestive contours from above
    flat = cosine_sheet(a=0.0, nx=30, ny=30)
    check_refused(sdeform.Document(flat), "no contour or suggestive line",
                  camera=sdeform.Camera.look_at((0.5, 0.2, 20.0), (0, 0, 0)))


# -- pictures -------------------------------------------------------------------------------------------


def test_line_picture_shades_the_disc_and_inks_the_visible_contour(tmp_path):
    from sdeform_apps.pictures import read_png
    from sdeform_apps.pictures.ink import render_lines
    from sdeform_apps.pictures.rasterize import rasterize
    from sdeform_builtins._open3d_raycast import visible_points

    mesh = icosphere(1.0, 4)
    cam = sdeform.Camera.look_at((0.0, 0.0, 5.0), (0, 0, 0), fov_y=30, width=200, height=200)
    image = rasterize([(mesh.vertices, mesh.faces, (0.7, 0.7, 0.7))], cam).image()
    covered = (image != 255).any(axis=2)
    rho = cam.focal * np.tan(np.arcsin(1.0 / 5.0))  # the silhouette's radius in pixels
    assert covered.sum() == pytest.approx(np.pi * rho ** 2, rel=0.03)
    # the front pole is seen, the back pole is hidden behind the sphere
    seen = visible_points(mesh, cam, [[0, 0, 1.0], [0, 0, -1.0]], [[0, 0, 1.0], [0, 0, -1.0]])
    assert seen.tolist() == [True, False]
    path = tmp_path / "lines.png"
    render_lines(mesh, cam, extract_lines(mesh, cam), path, colors=(1.0, 0.0, 0.0), width=2)
    picture = read_png(path)
    red = (picture[..., 0] > 200) & (picture[..., 1] < 60) & (picture[..., 2] < 60)
    rows, cols = np.nonzero(red)
    r = np.hypot(cols + 0.5 - 100, rows + 0.5 - 100)
    assert red.sum() > 2 * np.pi * rho  # a whole ring ...
    assert np.abs(r - rho).max() < 3.0  # ... on the silhouette


def test_curves_are_fitted_to_their_lines_unless_a_count_is_given():
    """Thesis 6.1 fits the curves to the lines: by default each curve has the fewest points (of
    FIT_COUNTS) whose Catmull-Rom curve stays within FIT_TOLERANCE R of its line both ways; six
    points on the bumpy sphere's silhouette loop (7 R long) strayed 0.62 R from it."""
    from scipy.spatial import cKDTree

    from sdeform.curves import catmull_rom, resample_polyline
    from sdeform_builtins.sources import suggestive_contours as sc

    mesh = bumpy_sphere()
    cam = sdeform.Camera.look_at((0.3, 0.4, 4.0), (0, 0, 0))
    found = suggestive_lines(mesh, cam)
    doc = sdeform.Document(mesh)
    ids = doc.add_handle("suggestive-contours", camera=cam, max_rings=3)
    counts = [doc.curves[cid].n_points for cid in ids]
    assert counts[0] > 20 and min(counts) == sc.DEFAULT_POINTS and set(counts) <= set(sc.FIT_COUNTS)
    tolerance = sc.FIT_TOLERANCE * mesh.radius
    for cid, line in zip(ids, found):
        if line.closed:
            continue
        samples, _ = catmull_rom(doc.curves[cid].control_points, np.linspace(0, 1, 2000))
        along = resample_polyline(line.points, 2000)
        gap = max(cKDTree(along).query(samples)[0].max(), cKDTree(samples).query(along)[0].max())
        fewer = sc.FIT_COUNTS.index(doc.curves[cid].n_points)
        assert gap <= tolerance * 1.05 or fewer == len(sc.FIT_COUNTS) - 1
        if fewer:  # the count before did not fit
            coarse, _ = catmull_rom(sc.control_points(line, sc.FIT_COUNTS[fewer - 1]), np.linspace(0, 1, 2000))
            assert max(cKDTree(along).query(coarse)[0].max(), cKDTree(coarse).query(along)[0].max()) > tolerance
    given = sdeform.Document(mesh).add_handle("suggestive-contours", camera=cam, max_rings=3, n_points=5)
    assert len(given) == len(ids)
