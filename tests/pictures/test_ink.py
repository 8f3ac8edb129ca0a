"""Ink lines over the shaded mesh: hidden-line removal by the picture's z-buffer, colours, widths, strokes."""

from __future__ import annotations

import numpy as np

import sdeform
from sdeform.shapes import block
from sdeform_apps.pictures import figures
from sdeform_apps.pictures.ink import paint_polyline, render_lines

RED, BLUE = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)


def _ink(image, color) -> np.ndarray:
    return np.all(image == np.round(np.asarray(color) * 255).astype(np.uint8), axis=2)


def test_lines_hidden_behind_the_mesh_are_not_inked():
    mesh = block((2.0, 1.0, 1.0), (16, 8, 8))
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0, 0, 0), fov_y=35, width=240, height=180)
    front = np.array([(-0.8, 0.2, 0.5), (0.8, 0.2, 0.5)])  # on the face towards the eye
    back = np.array([(-0.8, -0.2, -0.5), (0.8, -0.2, -0.5)])  # on the far face, behind the block
    lines = [(front, "contour"), (back, "suggestive")]
    colors = {"contour": RED, "suggestive": BLUE}
    image = render_lines(mesh, cam, lines, colors=colors, width=3)
    (f0, f1), _ = cam.project(front)
    red = _ink(image, RED)
    rows, cols = np.nonzero(red)
    assert red.sum() > 0.9 * 3 * (f1[0] - f0[0])  # the whole front line, 3 pixels wide ...
    assert np.abs(rows + 0.5 - f0[1]).max() <= 2.0  # ... where it projects
    assert not _ink(image, BLUE).any()  # the back line is hidden
    shown = render_lines(mesh, cam, lines, colors=colors, width=3, hidden=True)
    (b0, b1), _ = cam.project(back)
    assert _ink(shown, BLUE).sum() > 0.9 * 3 * (b1[0] - b0[0])


def test_a_posed_mesh_is_drawn_at_its_positions():
    mesh = block((2.0, 1.0, 1.0), (8, 4, 4))
    cam = sdeform.Camera.look_at((0.0, 0.0, 6.0), (0, 0, 0), fov_y=35, width=240, height=180)
    moved = mesh.vertices + (0.0, 0.0, -3.0)  # pushed away: the line at z = 0.5 is now in front of it
    line = [(np.array([(-0.5, 0.0, 0.5), (0.5, 0.0, 0.5)]), "contour")]
    at_rest = render_lines(mesh, cam, line, colors=RED)
    posed = render_lines(mesh, cam, line, positions=moved, colors=RED)
    assert _ink(at_rest, RED).sum() > 0 and _ink(posed, RED).sum() > 0
    assert (~np.all(posed == 255, axis=2)).sum() < (~np.all(at_rest == 255, axis=2)).sum()  # farther, smaller


def test_strokes_are_painted_as_wide_polylines():
    image = np.full((40, 60, 3), 255, np.uint8)
    paint_polyline(image, [(5.0, 10.0), (55.0, 10.0), (55.0, 30.0)], (0.0, 0.0, 0.0), width=3)
    dark = np.all(image == 0, axis=2)
    assert dark[9:12, 5:56].all() and dark[10:31, 54:57].all()
    assert not dark[15:40, :50].any()
    again = np.full((40, 60, 3), 255, np.uint8)
    assert np.array_equal(figures.draw_stroke(again, [(5.0, 10.0), (55.0, 10.0), (55.0, 30.0)], (0, 0, 0), 3),
                          image)
