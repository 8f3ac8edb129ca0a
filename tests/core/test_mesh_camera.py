"""Mesh validation, topology caches and the camera."""

import subprocess
import sys

import numpy as np
import pytest

import sdeform
from sdeform.shapes import block, cylinder

TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
FACES = np.array([[0, 1, 2], [0, 1, 3]])


def test_mesh_arrays_are_read_only_and_typed():
    m = sdeform.Mesh(TRI, FACES)
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    with pytest.raises(ValueError):
        m.vertices[0, 0] = 5


@pytest.mark.parametrize("vertices, faces, match", [
    (np.zeros((0, 3)), FACES, "empty"),
    (TRI, np.zeros((0, 3), int), "no faces"),
    (np.array([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0], [0, 0, 1]]), FACES, "non-finite"),
    (TRI, np.array([[0, 1, 7]]), "out of range"),
    (TRI, np.array([[0, -1, 2]]), "out of range"),
    (TRI[:, :2], FACES, r"\(n, 3\)"),
    (TRI, np.array([[0, 1, 2, 3]]), "triangles"),
    (np.ones((4, 3)), FACES, "degenerate"),
])
def test_bad_meshes_raise_mesh_error_naming_the_input(vertices, faces, match):
    with pytest.raises(sdeform.MeshError, match=match) as info:
        sdeform.Mesh(vertices, faces, name="scan.ply")
    assert "scan.ply" in str(info.value)


def test_messy_meshes_are_accepted():
    # non-manifold edge (3 faces on edge 0-1), duplicated and unreferenced vertices, zero-area face
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, -1, 0], [0, 0, 0], [5, 5, 5], [2, 0, 0]], float)
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [5, 1, 2], [0, 1, 7]])
    m = sdeform.Mesh(v, f)
    assert m.vertex_adjacency.shape == (8, 8)
    assert m.n_components == 2  # the unreferenced vertex is a piece of its own
    assert not m.referenced[6]


def test_components_and_bounding_sphere():
    a = block(divisions=(4, 2, 2))
    b = a.vertices + (10, 0, 0)
    m = sdeform.Mesh(np.concatenate([a.vertices, b]), np.concatenate([a.faces, a.faces + a.n_vertices]))
    assert m.n_components == 2
    c, r = m.bounding_sphere
    np.testing.assert_allclose(c, (5, 0, 0))
    assert np.linalg.norm(m.vertices - c, axis=1).max() == pytest.approx(r)


def test_adjacency_matches_edges():
    m = cylinder(segments=8, rings=4)
    A = m.vertex_adjacency
    assert (A != A.T).nnz == 0
    assert A.nnz == 2 * len(m.edges)


def test_camera_projects_and_casts_consistent_rays():
    cam = sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), up=(0, 1, 0), fov_y=60, width=640, height=480)
    px, depth = cam.project([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(px[0], (320, 240))
    assert px[1, 0] > 320 and px[2, 1] < 240  # x to the right, y down on screen
    np.testing.assert_allclose(depth, 5)
    origins, dirs = cam.rays(px)
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    # each point lies on its ray
    t = np.einsum("ij,ij->i", pts - origins, dirs)
    np.testing.assert_allclose(origins + t[:, None] * dirs, pts, atol=1e-12)
    np.testing.assert_allclose(cam.unproject(px, depth), pts, atol=1e-12)
    assert sdeform.Camera.from_dict(cam.to_dict()) == cam


def test_bad_cameras():
    with pytest.raises(sdeform.CameraError):
        sdeform.Camera.look_at((0, 0, 0), (0, 0, 0))
    with pytest.raises(sdeform.CameraError):
        sdeform.Camera.look_at((0, 5, 0), (0, 0, 0), up=(0, 1, 0))
    with pytest.raises(sdeform.CameraError):
        sdeform.Camera.look_at((0, 0, 5), (0, 0, 0), fov_y=0)


def test_importing_the_core_imports_no_gui_open3d_or_plugins():
    code = ("import sys, sdeform; bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('open3d', 'sdeform_builtins', 'sdeform_apps')); print(bad); sys.exit(1 if bad else 0)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr


def test_unknown_handle_source_and_bad_points():
    doc = sdeform.Document(block(divisions=(8, 2, 2)))
    with pytest.raises(sdeform.HandleError, match="unknown handle source 'lasso'"):
        doc.add_handle("lasso", points=[[0, 0, 0], [1, 0, 0]])
    with pytest.raises(sdeform.HandleError, match="at least 2"):
        doc.add_handle("polyline", points=[[0, 0, 0]])
    with pytest.raises(sdeform.HandleError, match="non-finite"):
        doc.add_handle("polyline", points=[[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(sdeform.HandleError, match="unknown parameters"):
        doc.add_handle("polyline", points=[[0, 0, 0], [1, 0, 0]], colour="red")
    assert not doc.curves and doc.history.index == 0
