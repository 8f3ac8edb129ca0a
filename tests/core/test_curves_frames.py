"""Catmull-Rom curves and frame fields: analytic cases."""

import numpy as np
import pytest

import sdeform
from sdeform.curves import catmull_rom, catmull_rom_tangents, hermite_curve, segment_parameters
from sdeform.frames import first_frame_v, propagate_frames, rest_frames, rotate_onto


def test_segment_index_lands_t1_on_last_point():
    seg, local = segment_parameters(5, np.array([0.0, 0.25, 0.5, 0.999, 1.0]))
    assert seg.tolist() == [0, 1, 2, 3, 3]
    assert local[-1] == 1.0
    pts = np.random.default_rng(0).normal(size=(5, 3))
    pos, _ = catmull_rom(pts, np.linspace(0, 1, 5))
    np.testing.assert_allclose(pos, pts, atol=1e-14)


def test_two_points_give_the_line():
    a, b = np.array([0.0, 1, 2]), np.array([3.0, -1, 0])
    pos, der = catmull_rom([a, b], np.linspace(0, 1, 50))
    # every point on the segment, derivative parallel to it
    d = b - a
    off = np.cross(pos - a, d)
    assert np.abs(off).max() < 1e-12
    assert np.abs(np.cross(der, d)).max() < 1e-12


def test_derivative_matches_finite_differences():
    pts = np.random.default_rng(1).normal(size=(6, 3))
    t = np.linspace(0.01, 0.99, 40)
    h = 1e-6
    pos, der = catmull_rom(pts, t)
    fd = (catmull_rom(pts, t + h)[0] - catmull_rom(pts, t - h)[0]) / (2 * h)
    np.testing.assert_allclose(der, fd, atol=1e-5)


def test_curve_is_c1_at_control_points():
    pts = np.random.default_rng(2).normal(size=(5, 3))
    tans = catmull_rom_tangents(pts) * 0.1  # also for scaled (rigid-segment) tangents
    for i in range(1, 4):
        t = i / 4
        _, left = hermite_curve(pts, tans, [t - 1e-9])
        _, right = hermite_curve(pts, tans, [t + 1e-9])
        np.testing.assert_allclose(left, right, atol=1e-6)


def test_bad_control_points():
    with pytest.raises(sdeform.CurveError, match="at least 2"):
        catmull_rom([[0, 0, 0]], [0.5])
    with pytest.raises(sdeform.CurveError, match="non-finite"):
        catmull_rom([[0, 0, 0], [np.nan, 0, 0]], [0.5])


@pytest.mark.parametrize("u0", [(0, 0, 1), (0, 1, 0), (1, 0, 0), (0.3, -0.9, 0.1), (1e-9, 1, 1e-9)])
def test_first_frame_is_orthonormal_for_any_tangent(u0):
    u = np.asarray(u0, float) / np.linalg.norm(u0)
    v = first_frame_v(u)
    assert abs(np.dot(u, v)) < 1e-12
    assert abs(np.linalg.norm(v) - 1) < 1e-12


def test_frames_orthonormal_right_handed_for_vertical_curve():
    f = rest_frames(np.array([[0, 0, 0], [0, 0, 1.0], [0, 0.3, 2]]), catmull_rom_tangents(
        np.array([[0, 0, 0], [0, 0, 1.0], [0, 0.3, 2]])), 200)
    for a, b in ((f.u, f.v), (f.u, f.w), (f.v, f.w)):
        assert np.abs(np.einsum("ij,ij->i", a, b)).max() < 1e-12
    det = np.einsum("ij,ij->i", np.cross(f.u, f.v), f.w)
    np.testing.assert_allclose(det, 1.0, atol=1e-12)


def test_helix_twist_drift_against_rotation_minimizing_frame():
    # Helix r(s) = (a cos s, a sin s, b s): the rotation-minimizing frame turns
    # relative to the Frenet normal at minus the torsion per unit arc length.
    a, b, turns, K = 1.0, 0.4, 2.0, 200
    s = np.linspace(0, 2 * np.pi * turns, K)
    c = np.hypot(a, b)
    pos = np.stack([a * np.cos(s), a * np.sin(s), b * s], 1)
    T = np.stack([-a * np.sin(s), a * np.cos(s), np.full_like(s, b)], 1) / c
    N = np.stack([-np.cos(s), -np.sin(s), np.zeros_like(s)], 1)
    B = np.cross(T, N)
    tau = b / c**2
    v, w = propagate_frames(pos, T, N[0])
    angle = np.arctan2(np.einsum("ij,ij->i", v, B), np.einsum("ij,ij->i", v, N))
    expected = -tau * c * s  # arc length = c * s
    err = np.angle(np.exp(1j * (angle - expected)))
    assert np.abs(err).max() < 1e-6  # radians after two full turns (measured 1.2e-8)
    np.testing.assert_allclose(np.cross(T, v), w, atol=1e-12)


def test_compiled_propagation_gives_the_python_loops_bits():
    pytest.importorskip("numba")
    from sdeform.frames import sample_curve

    rng = np.random.default_rng(5)
    for i in range(60):
        cps = rng.normal(size=(int(rng.integers(2, 8)), 3)) * [1e-3, 1.0, 100.0][i % 3]
        if i % 5 == 0:
            cps[1] = cps[0]  # a vanishing derivative: the kept tangent
        _, pos, u = sample_curve(cps, catmull_rom_tangents(cps), 200)
        v0 = first_frame_v(u[0])
        for a, b in zip(propagate_frames(pos, u, v0, compiled=False), propagate_frames(pos, u, v0, compiled=True)):
            assert np.array_equal(a, b)
    # the tangent turning onto the previous normal: both restart from first_frame_v there
    pos = np.arange(15.0).reshape(5, 3)
    u = np.array([[1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1.0]])
    for a, b in zip(propagate_frames(pos, u, np.array([0, 1.0, 0]), compiled=False),
                    propagate_frames(pos, u, np.array([0, 1.0, 0]), compiled=True)):
        assert np.array_equal(a, b)


def test_compiled_sampling_gives_numpys_bits(monkeypatch):
    """Positions and unit tangents of the compiled curve sampling equal numpy's to the bit, at every
    scale, with coincident control points (handed back to numpy: the kept tangent) and for rest
    frames; so does the compiled cross product of the frames' w. The compiled pass itself
    samples every curve whose derivative does not vanish (not numpy compared with itself)."""
    pytest.importorskip("numba")
    from sdeform import frames
    from sdeform.compiled import frame_kernel
    from sdeform.frames import rest_frames, sample_curve

    sampled = []

    def watched(name, compiled=None):
        kernel = frame_kernel(name, compiled)
        if name != "sample_hermite" or kernel is None:
            return kernel
        return lambda *args: sampled.append(kernel(*args)) or sampled[-1]

    monkeypatch.setattr(frames, "frame_kernel", watched)
    rng = np.random.default_rng(11)
    for i in range(90):
        cps = rng.normal(size=(int(rng.integers(2, 9)), 3)) * [1e-3, 1.0, 1e3][i % 3] + rng.normal(size=3)
        if i % 5 == 0:
            cps[1] = cps[0]  # a vanishing derivative
        if i % 7 == 0:
            cps[:] = cps[0]  # every point the same: the default direction
        tangents = catmull_rom_tangents(cps)
        for n in (2, 17, 200):
            sampled.clear()
            for a, b in zip(sample_curve(cps, tangents, n, compiled=False), sample_curve(cps, tangents, n, compiled=True)):
                assert np.array_equal(a, b)
            assert sampled == [bool(i % 5 and i % 7)]  # handed back to numpy only where a derivative vanishes
        if i % 7:
            fast = rest_frames(cps, tangents, 50)
            _, pos, u = sample_curve(cps, tangents, 50, compiled=False)
            v, w = propagate_frames(pos, u, first_frame_v(u[0]), compiled=False)
            assert np.array_equal(fast.v, v) and np.array_equal(fast.w, w) and np.array_equal(fast.u, u)


def test_rotate_onto_takes_a_to_b():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        a /= np.linalg.norm(a)
        b /= np.linalg.norm(b)
        np.testing.assert_allclose(rotate_onto(a, b, a), b, atol=1e-12)
    np.testing.assert_allclose(rotate_onto(a, -a, a), -a, atol=1e-12)


def test_cross3_is_numpys_cross_to_the_bit():
    """The frames' small cross product gives np.cross's bits (the same products and differences)."""
    from sdeform.frames import cross3

    rng = np.random.default_rng(7)
    for _ in range(2000):
        a, b = rng.normal(size=3) * 10.0 ** rng.uniform(-6, 6), rng.normal(size=3) * 10.0 ** rng.uniform(-6, 6)
        assert cross3(a, b).tobytes() == np.cross(a, b).tobytes()


def test_compiled_group_matrices_give_numpys_bits():
    """Every group's matrix from the compiled assembly equals numpy's to the bit: bent, twisted and
    scaled frames (v and w not unit), scaled along, with carried frames and without."""
    pytest.importorskip("numba")
    from dataclasses import replace

    from sdeform.binding import group_matrices
    from sdeform.frames import rest_frames, twist_and_scale

    rng = np.random.default_rng(17)
    for i in range(30):
        cps = np.cumsum(rng.normal(size=(int(rng.integers(2, 7)), 3)), axis=0)
        frames = rest_frames(cps, catmull_rom_tangents(cps), int(rng.integers(3, 120)))
        K = frames.n_frames
        frames = twist_and_scale(frames, rng.normal(size=K), np.exp(rng.normal(size=K)), np.exp(rng.normal(size=K)))
        if i % 2:
            frames = replace(frames, along=np.exp(0.3 * rng.normal(size=K)))
        carried = rng.integers(0, K, size=int(rng.integers(0, 4)))
        assert np.array_equal(group_matrices(frames, carried, compiled=True), group_matrices(frames, carried, compiled=False))
