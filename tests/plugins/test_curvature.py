"""Curvature estimation (Rusinkiewicz 2004): analytic surfaces, invariances, caching, messy meshes."""

from __future__ import annotations

import gc
import weakref

import numpy as np
import pytest

import sdeform
from sdeform import curvature as curv
from sdeform.curvature import compute_curvature, corner_areas, curvature


def sphere(radius=2.0, resolution=40):
    o3d = pytest.importorskip("open3d")
    s = o3d.geometry.TriangleMesh.create_sphere(radius, resolution=resolution)
    return sdeform.Mesh(np.asarray(s.vertices), np.asarray(s.triangles))


def grid_surface(height, nx=241, ny=81, x_range=(-6.0, 6.0), y_range=(-3.0, 3.0)):
    """A height field z = height(x, y) triangulated on a regular grid."""
    x, y = np.meshgrid(np.linspace(*x_range, nx), np.linspace(*y_range, ny), indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), height(x.ravel(), y.ravel())], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], axis=1)
    return sdeform.Mesh(v, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]))


def test_sphere_has_both_curvatures_one_over_radius():
    m = sphere(2.0)
    c = compute_curvature(m.vertices, m.faces, m.radius)
    np.testing.assert_allclose(c.k1, 0.5, rtol=1e-6)
    np.testing.assert_allclose(c.k2, 0.5, rtol=1e-6)
    # outward normals, derivative of curvature zero on a sphere
    np.testing.assert_allclose(np.einsum("ij,ij->i", c.normals, m.vertices / 2.0), 1.0, atol=1e-9)
    assert np.abs(c.dcurv).max() < 1e-6
    # frames are orthonormal and tangent
    for a in (c.pdir1, c.pdir2):
        np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-12)
        assert np.abs(np.einsum("ij,ij->i", a, c.normals)).max() < 1e-12
    assert np.abs(np.einsum("ij,ij->i", c.pdir1, c.pdir2)).max() < 1e-12


def test_cylinder_principal_directions():
    o3d = pytest.importorskip("open3d")
    cyl = o3d.geometry.TriangleMesh.create_cylinder(1.5, 4.0, resolution=80, split=40)
    m = sdeform.Mesh(np.asarray(cyl.vertices), np.asarray(cyl.triangles))
    c = compute_curvature(m.vertices, m.faces, m.radius)
    side = np.abs(m.vertices[:, 2]) < 1.5  # away from the caps
    np.testing.assert_allclose(c.k1[side], 1 / 1.5, rtol=1e-6)
    assert np.abs(c.k2[side]).max() < 1e-9
    # the largest curvature goes around the axis, the zero one along it
    assert np.abs(c.pdir1[side, 2]).max() < 1e-9
    np.testing.assert_allclose(np.abs(c.pdir2[side, 2]), 1.0, atol=1e-9)


def cosine_truth(x, a):
    """Curvature of z = a cos x across the folds and its arc-length derivative."""
    q = 1 + (a * np.sin(x)) ** 2
    kappa = a * np.cos(x) / q ** 1.5
    dkappa_dx = -a * np.sin(x) / q ** 1.5 - 3 * a ** 3 * np.cos(x) ** 2 * np.sin(x) / q ** 2.5
    return kappa, dkappa_dx / np.sqrt(q)


def test_cosine_sheet_curvature_and_derivative_match_analytic():
    a = 0.5
    m = grid_surface(lambda x, y: a * np.cos(x))
    c = curvature(m)
    x = m.vertices[:, 0]
    inner = (np.abs(x) < 5.5) & (np.abs(m.vertices[:, 1]) < 2.5)
    kappa, dkappa = cosine_truth(x, a)
    across = np.abs(c.pdir1[:, 0]) > 0.5  # which principal direction runs across the folds
    assert across[inner & (np.abs(kappa) > 0.05)].all()
    k_across = np.where(across, c.k1, c.k2)
    k_along = np.where(across, c.k2, c.k1)
    assert np.abs(k_across - kappa)[inner].max() < 2e-3
    assert np.abs(k_along)[inner].max() < 1e-9
    # C(e, e, e) along the unit direction e = +x projected on the surface
    d = np.where(across[:, None], c.pdir1, c.pdir2)
    sign = np.sign(d[:, 0])
    ccc = np.where(across, c.dcurv[:, 0], c.dcurv[:, 3]) * sign
    assert np.abs(ccc - dkappa)[inner].max() < 5e-3 * np.abs(dkappa).max() * 10


def test_scale_and_rotation_invariance():
    rng = np.random.default_rng(3)
    base = sphere(1.0, 24)
    bumpy = base.with_vertices(base.vertices * (1 + 0.05 * np.sin(3 * base.vertices[:, :1]) * np.cos(2 * base.vertices[:, 1:2])))
    c = compute_curvature(bumpy.vertices, bumpy.faces, bumpy.radius)
    big = bumpy.with_vertices(bumpy.vertices * 1000.0)
    cb = compute_curvature(big.vertices, big.faces, big.radius)
    np.testing.assert_allclose(cb.k1 * 1000.0, c.k1, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(cb.dcurv * 1e6, c.dcurv, rtol=1e-6, atol=1e-8)
    assert cb.feature_size == pytest.approx(1000.0 * c.feature_size, rel=1e-9)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    rot = bumpy.with_vertices(bumpy.vertices @ q.T)
    cr = compute_curvature(rot.vertices, rot.faces, rot.radius)
    np.testing.assert_allclose(cr.k1, c.k1, atol=1e-9)
    np.testing.assert_allclose(cr.k2, c.k2, atol=1e-9)
    np.testing.assert_allclose(cr.normals, c.normals @ q.T, atol=1e-9)
    distinct = np.abs(c.k1 - c.k2) > 1e-3  # principal directions are defined up to sign
    cos = np.abs(np.einsum("ij,ij->i", cr.pdir1, c.pdir1 @ q.T))
    np.testing.assert_allclose(cos[distinct], 1.0, atol=1e-6)


def test_corner_areas_partition_the_surface():
    m = sphere(1.0, 20)
    ca = corner_areas(m.vertices, m.faces)
    a, b, c = (m.vertices[m.faces[:, j]] for j in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    np.testing.assert_allclose(ca.sum(axis=1), area, rtol=1e-12)
    assert (ca >= -1e-15).all()
    # An obtuse triangle (area 1): each acute corner gets its Voronoi cell clipped to the
    # triangle, the small triangle p0, (1.0625, 0), (1, 0.25) of area 17/128; the obtuse corner the rest.
    v = np.array([[0.0, 0, 0], [4, 0, 0], [2, 0.5, 0]])
    obtuse = corner_areas(v, np.array([[0, 1, 2]]))[0]
    np.testing.assert_allclose(obtuse, [17 / 128, 17 / 128, 94 / 128], rtol=1e-12)


def test_cached_per_mesh_and_released_with_it():
    m = sphere(1.0, 10)
    first = curvature(m)
    assert curvature(m) is first
    other = sdeform.Mesh(m.vertices, m.faces)
    second = curvature(other)
    assert second is not first and other in curv._CACHE
    released = weakref.ref(second)
    del other, second
    gc.collect()
    assert released() is None  # the cache does not keep a dropped mesh's curvature alive
    assert m in curv._CACHE
    assert not first.k1.flags.writeable


def test_messy_mesh_gives_finite_values():
    m = sphere(1.0, 16)
    v = np.concatenate([m.vertices, [[5.0, 5.0, 5.0]]])  # an unreferenced vertex
    f = np.concatenate([m.faces, [[0, 0, 1], [2, 3, 3]]])  # degenerate faces
    c = compute_curvature(v, f, 2.0)
    for arr in (c.normals, c.pdir1, c.pdir2, c.k1, c.k2, c.dcurv):
        assert np.isfinite(arr).all()
    np.testing.assert_allclose(c.k1[: m.n_vertices], 1.0, rtol=1e-3)
    assert c.k1[-1] == 0.0 and c.point_areas[-1] == 0.0


def test_feature_size_rule():
    m = sphere(2.0, 20)
    c = curvature(m)
    # 1% of 1 / |k| = 0.02 for r = 2, below the cap of 5% of R = 0.1
    assert c.feature_size == pytest.approx(0.02, rel=1e-6)
    flat = grid_surface(lambda x, y: 0 * x, nx=11, ny=11)
    assert curvature(flat).feature_size == pytest.approx(0.05 * flat.radius)
