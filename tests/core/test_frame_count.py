"""Thesis 5.2: the frame count follows the triangles under the curve (issue 18).

A curve made without a count gets one frame per median edge length of its
ROI along its rest length, at least DEFAULT_FRAMES (the thesis' 200) and at
most MAX_ADAPTIVE_FRAMES. On a long thin tube with small triangles, 200
frames leave the steps of the thesis' figure 5.5 (edges between slabs
stretched by half again as much as a 2,000-frame reference after a wavy
bend); the adaptive count is within 1% of the reference.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.frames import DEFAULT_FRAMES, MAX_ADAPTIVE_FRAMES, adaptive_frame_count
from sdeform.shapes import block, cylinder

LENGTH = 100.0


def test_the_rule():
    assert adaptive_frame_count(1.0, 0.1) == DEFAULT_FRAMES  # few triangles along: the thesis' 200
    assert adaptive_frame_count(50.0, 0.1) == 501
    assert adaptive_frame_count(1e6, 1e-3) == MAX_ADAPTIVE_FRAMES
    assert adaptive_frame_count(1.0, 0.0) == DEFAULT_FRAMES and adaptive_frame_count(float("nan"), 1.0) == DEFAULT_FRAMES


@pytest.fixture(scope="module")
def snake():
    """A tube 100 long and 0.2 thick: 8,000 rings of 6 vertices (median edge 0.1)."""
    return cylinder(radius=0.1, length=LENGTH, segments=6, rings=8000)


def wavy_bend(mesh, n_frames):
    points = np.array([[x, 0.0, 0.0] for x in np.linspace(-LENGTH / 2 - 0.05, LENGTH / 2 + 0.05, 9)])
    doc = sdeform.Document(mesh, n_frames=n_frames)
    cid = doc.add_handle("polyline", points=points)[0]
    doc.move_control_points(cid, {i: points[i] + (0.0, 0.4 * LENGTH * np.sin(1.3 * i), 0.0) for i in range(9)})
    E = mesh.edges
    ratio = np.linalg.norm(doc.positions[E[:, 0]] - doc.positions[E[:, 1]], axis=1) / \
        np.linalg.norm(mesh.vertices[E[:, 0]] - mesh.vertices[E[:, 1]], axis=1)
    return doc, cid, ratio.max()


def test_a_long_thin_tube_gets_enough_frames_to_lose_the_steps(snake):
    doc, cid, adaptive = wavy_bend(snake, None)
    K = doc.curves[cid].n_frames
    assert 900 < K < 1100  # 100 / 0.1
    _, _, reference = wavy_bend(snake, 2000)
    _, _, fixed = wavy_bend(snake, DEFAULT_FRAMES)
    assert abs(adaptive / reference - 1) < 0.01  # the issue asks 10%; 0.2% measured
    assert abs(fixed / reference - 1) > 0.1  # what the fixed count gave: the steps of figure 5.5


def test_small_triangles_only_raise_the_count_and_a_given_count_wins():
    mesh = block()
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=[[-2.1, 0, 0], [0, 0, 0], [2.1, 0, 0]])[0]
    assert doc.curves[cid].n_frames == DEFAULT_FRAMES  # 64 cells along: fewer than 200
    cid = doc.add_handle("polyline", n_frames=37, points=[[-2.1, 0, 0], [0, 0, 0], [2.1, 0, 0]])[0]
    assert doc.curves[cid].n_frames == 37
    fixed = sdeform.Document(mesh, n_frames=120)
    cid = fixed.add_handle("polyline", points=[[-2.1, 0, 0], [0, 0, 0], [2.1, 0, 0]])[0]
    assert fixed.curves[cid].n_frames == 120


def test_the_setting_is_saved(tmp_path, snake):
    doc, cid, _ = wavy_bend(snake, None)
    doc.save(tmp_path / "s.sdeform")
    again = sdeform.open_session(tmp_path / "s.sdeform")
    assert again.n_frames is None
    assert again.curves[cid].n_frames == doc.curves[cid].n_frames
    assert np.array_equal(again.positions, doc.positions)
    fixed = sdeform.Document(snake, n_frames=300)
    fixed.save(tmp_path / "f.sdeform")
    assert sdeform.open_session(tmp_path / "f.sdeform").n_frames == 300
