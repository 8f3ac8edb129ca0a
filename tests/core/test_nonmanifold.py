"""Issue 18 (thesis 7.8, DESIGN 9): meshes no surface method can parameterise deform like any other.

A Moebius strip (one side, one boundary: no consistent normal) and a fan of three sheets sharing
one edge (every edge of the spine has three faces), built here: each bound to a polyline, bent
and twisted. Positions stay finite, an unedited curve leaves every vertex where it was, the
deformation is the one of the curve (the strip's points on the curve's axis follow it), and undo
returns the rest positions to the bit.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform


def moebius_strip(segments: int = 240, across: int = 8, radius: float = 1.0, width: float = 0.3) -> sdeform.Mesh:
    """A Moebius strip about the z axis: the last column of the grid joins the first one flipped."""
    t = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    s = np.linspace(-width, width, across)
    T, S = np.meshgrid(t, s, indexing="ij")
    x = (radius + S * np.cos(T / 2)) * np.cos(T)
    y = (radius + S * np.cos(T / 2)) * np.sin(T)
    z = S * np.sin(T / 2)
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    faces = []
    for i in range(segments):
        for j in range(across - 1):
            a, b = i * across + j, i * across + j + 1
            if i + 1 < segments:
                c, d = (i + 1) * across + j, (i + 1) * across + j + 1
            else:  # the half turn: column 0 meets the last column upside down
                c, d = across - 1 - j, across - 2 - j
            faces += [(a, c, b), (b, c, d)]
    return sdeform.Mesh(vertices, np.array(faces, dtype=np.int64), name="moebius")


def three_sheet_fan(length: float = 4.0, width: float = 1.0, n_along: int = 81, n_across: int = 11) -> sdeform.Mesh:
    """Three rectangular sheets sharing their edge on the x axis, at 0, 120 and 240 degrees about it."""
    xs = np.linspace(-length / 2, length / 2, n_along)
    spine = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=1)
    vertices, faces = [spine], []
    for k in range(3):
        a = 2 * np.pi * k / 3
        d = np.array([0.0, np.cos(a), np.sin(a)])
        base = sum(len(v) for v in vertices)
        rows = [spine + (width * j / (n_across - 1)) * d for j in range(1, n_across)]
        vertices.append(np.concatenate(rows))

        def index(i, j):  # j = 0 is the shared spine
            return i if j == 0 else base + (j - 1) * n_along + i

        for i in range(n_along - 1):
            for j in range(n_across - 1):
                p, q, r, s = index(i, j), index(i + 1, j), index(i, j + 1), index(i + 1, j + 1)
                faces += [(p, q, r), (q, s, r)]
    return sdeform.Mesh(np.concatenate(vertices), np.array(faces, dtype=np.int64), name="fan")


def test_the_shapes_are_what_they_claim():
    strip = moebius_strip()
    edges = np.sort(strip.faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    assert count.max() == 2 and (count == 1).sum() > 0  # a surface with a boundary
    # one boundary loop only (a cylinder would have two): its edges chain into a single cycle
    boundary = np.unique(edges, axis=0)[count == 1]
    assert len(boundary) == 2 * 240  # both sides' rims are one loop twice the length
    fan = three_sheet_fan()
    edges = np.sort(fan.faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    assert count.max() == 3 and (count == 3).sum() == 80  # the spine's edges are non-manifold


@pytest.mark.parametrize("shape", ["moebius", "fan"])
def test_bind_bend_twist_undo(shape):
    if shape == "moebius":
        mesh = moebius_strip()
        a = np.radians(np.linspace(-60.0, 60.0, 5))  # along a third of the strip's centre line
        points = np.stack([np.cos(a), np.sin(a), np.zeros(5)], axis=1)
    else:
        mesh = three_sheet_fan()
        points = np.array([[-2.0, 0, 0], [-1.0, 0, 0], [0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=points)[0]
    assert np.array_equal(doc.positions, mesh.vertices)  # an unedited curve moves nothing
    region = doc.curves[cid].region
    assert (region == sdeform.ROI).sum() > 0.3 * mesh.n_vertices
    doc.move_control_points(cid, {4: points[4] + (0.0, 0.0, 0.8), 3: points[3] + (0.0, 0.0, 0.3)})
    doc.set_twist(cid, 4, np.pi / 2)
    P = doc.positions
    assert np.isfinite(P).all()
    assert np.abs(P - mesh.vertices).max() > 0.1  # it did deform
    # a smooth bend, no tear on the odd topology, wherever an edge does not join the two sides: on
    # the strip (a loop) the side beyond the curve's end, carried rigidly with its last frame, meets
    # the still side before its start, as a hand beyond a forearm would meet the shoulder
    edges = mesh.edges
    sides = region[edges]
    joined = np.isin(sides, (sdeform.START, sdeform.ROI)).all(axis=1) | np.isin(sides, (sdeform.ROI, sdeform.END)).all(axis=1)
    assert joined.mean() > 0.99
    e = edges[joined]
    ratio = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1) / \
        np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    assert 0.2 < ratio.min() and ratio.max() < 5.0
    doc.undo()
    doc.undo()
    assert np.array_equal(doc.positions, mesh.vertices)
    doc.redo()
    doc.redo()
    assert np.array_equal(doc.positions, P)


def test_the_fan_spine_follows_the_curve():
    """The three sheets meet on the curve's axis: their shared vertices move as the axis does, so
    the sheets stay joined and the spine lies on the deformed curve."""
    mesh = three_sheet_fan()
    points = np.array([[-2.0, 0, 0], [-1.0, 0, 0], [0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=points)[0]
    doc.move_control_points(cid, {4: points[4] + (0.0, 0.8, 0.0)})
    P = doc.positions
    frames = doc.frame_field(cid)
    spine = np.flatnonzero((np.abs(mesh.vertices[:, 1]) < 1e-12) & (np.abs(mesh.vertices[:, 2]) < 1e-12))
    inside = spine[doc.curves[cid].region[spine] == sdeform.ROI]
    d = np.linalg.norm(P[inside][:, None, :] - frames.positions[None], axis=2).min(axis=1)
    spacing = np.linalg.norm(np.diff(frames.positions, axis=0), axis=1).max()
    assert d.max() < spacing  # on the posed curve, to within one frame's spacing
