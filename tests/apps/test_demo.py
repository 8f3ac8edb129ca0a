"""``sdeform demo`` and ``sdeform plugins`` end to end, in a subprocess like a user runs them."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import sdeform
from sdeform.shapes import block, cylinder
from sdeform_apps import demo
from sdeform_apps.pictures import read_png

STATE_FILES = ["rest.ply", "twisted.ply", "bent.ply", "twisted_bent.ply"]


def _run(*args, timeout=900):
    out = subprocess.run([sys.executable, "-m", "sdeform_apps.cli", *args], capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return out.stdout


def _check_picture(path, panel_width, panel_height):
    image = read_png(path)
    assert image.shape == (panel_height, 4 * panel_width, 3)
    quarters = [image[:, i * panel_width:(i + 1) * panel_width] for i in range(4)]
    ink = [np.any(q < 235, axis=2) for q in quarters]
    for i, mask in enumerate(ink):
        assert mask.sum() > 0.05 * mask.size, f"panel {i} is nearly blank"
        assert mask.sum() < 0.9 * mask.size, f"panel {i} is nearly full"
    # The poses differ: every pair of panels differs in a good number of pixels.
    for i in range(4):
        for j in range(i + 1, 4):
            assert (ink[i] != ink[j]).sum() > 0.01 * ink[i].size, f"panels {i} and {j} look the same"
    # Shaded, not flat: each panel has many distinct colours.
    for q in quarters:
        assert len(np.unique(q.reshape(-1, 3), axis=0)) > 50


def test_demo_block_end_to_end(tmp_path):
    out = tmp_path / "demo"
    log = _run("demo", "--out", str(out), "--panel-size", "320x240")
    assert "binding" in log and "rendering" in log
    rest_mesh = block(demo.BLOCK_SIZE, demo.BLOCK_DIVISIONS)
    meshes = {name: sdeform.load_mesh(out / name) for name in STATE_FILES}
    radius = np.ptp(rest_mesh.vertices, axis=0).max()
    for name, mesh in meshes.items():
        assert mesh.n_vertices == rest_mesh.n_vertices, name
        assert np.array_equal(mesh.faces, rest_mesh.faces), name
    assert np.abs(meshes["rest.ply"].vertices - rest_mesh.vertices).max() < 1e-6 * radius
    for name in ("twisted.ply", "bent.ply", "twisted_bent.ply"):
        moved = np.linalg.norm(meshes[name].vertices - rest_mesh.vertices, axis=1)
        assert moved.max() > 0.1 * radius, name
    assert np.abs(meshes["twisted_bent.ply"].vertices - meshes["bent.ply"].vertices).max() > 0.05 * radius
    _check_picture(out / "demo.png", 320, 240)
    if hasattr(sdeform, "open_session"):
        doc = sdeform.open_session(out / "demo.sdeform")
        assert np.abs(doc.positions - meshes["twisted_bent.ply"].vertices).max() < 1e-5 * radius


def test_demo_twist_turns_the_far_end_by_the_angle(tmp_path):
    """In the twisted pose the end beyond the last cutting plane is the rest end turned 90 degrees about x."""
    paths = demo.run_demo(out_dir=tmp_path, render=False, log=lambda message: None)
    rest = sdeform.load_mesh(paths["rest"]).vertices
    twisted = sdeform.load_mesh(paths["twisted"]).vertices
    curve = paths["document"].curves[1]
    end = curve.region == sdeform.END
    assert end.sum() > 100
    yz_rest, yz_twisted = rest[end][:, 1:], twisted[end][:, 1:]
    cross = yz_rest[:, 0] * yz_twisted[:, 1] - yz_rest[:, 1] * yz_twisted[:, 0]
    angle = np.arctan2(cross, (yz_rest * yz_twisted).sum(axis=1))
    far = np.linalg.norm(yz_rest, axis=1) > 0.1
    assert np.allclose(np.abs(angle[far]), np.pi / 2, atol=0.02)
    assert np.allclose(twisted[end][:, 0], rest[end][:, 0], atol=1e-6)


def test_bent_points_keep_spacing_and_bend_by_the_angle():
    points = np.stack([np.linspace(-2, 2, 5), np.zeros(5), np.zeros(5)], 1)
    arc = demo.bent_points(points, (0, 1, 0), np.pi / 2)
    chords = np.linalg.norm(np.diff(arc, axis=0), axis=1)
    radius = 4 / (np.pi / 2)
    assert np.allclose(chords, 2 * radius * np.sin(np.pi / 16))  # equal arc steps of 1
    assert np.allclose(arc[2], 0)  # the middle stays
    ends = np.diff(arc[[0, 1]], axis=0)[0], np.diff(arc[[3, 4]], axis=0)[0]
    turn = np.degrees(np.arccos(ends[0] @ ends[1] / np.linalg.norm(ends[0]) / np.linalg.norm(ends[1])))
    assert turn == pytest.approx(90 * 3 / 4, abs=1e-6)  # chords of the outer quarter-steps turn 3/4 of it
    assert (arc[[0, 4], 1] > 0).all()  # bent towards +y
    assert np.allclose(demo.bent_points(points, (0, 1, 0), 0.0), points)


def test_principal_axis_points_follow_a_rotated_cylinder():
    angle = np.radians(30)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    tube = cylinder(radius=0.3, length=3.0, segments=24, rings=30)
    mesh = sdeform.Mesh(tube.vertices @ rotation.T + (1.0, 2.0, 3.0), tube.faces)
    points, axes = demo.axis_points(mesh, 5, inset=0.05)
    assert np.allclose(np.abs(axes.axes[0] @ rotation[:, 0]), 1, atol=1e-6)
    s = (points - (1.0, 2.0, 3.0)) @ rotation[:, 0]
    assert np.allclose(np.sort(np.abs(s)), [0, 0.675, 0.675, 1.35, 1.35], atol=1e-6)
    assert np.allclose(np.linalg.norm(np.cross(points - (1.0, 2.0, 3.0), rotation[:, 0]), axis=1), 0, atol=1e-6)


def test_demo_with_a_user_mesh(tmp_path):
    # A flat bar along y, tilted, so that the principal axis is no world axis and a twist shows.
    bar = block((0.8, 3.0, 0.3), (12, 60, 6))
    tilt = np.radians(20)
    rotation = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    mesh = sdeform.Mesh(bar.vertices @ rotation.T, bar.faces)
    path = tmp_path / "tube.ply"
    doc = sdeform.Document(mesh)
    doc.export_mesh(path)
    out = tmp_path / "out"
    log = _run("demo", "--mesh", str(path), "--out", str(out), "--panel-size", "240x200", "--twist", "80")
    assert "loading" in log
    meshes = {name: sdeform.load_mesh(out / name) for name in STATE_FILES}
    assert all(m.n_vertices == mesh.n_vertices for m in meshes.values())
    assert np.abs(meshes["rest.ply"].vertices - mesh.vertices).max() < 1e-6
    for name in ("twisted.ply", "bent.ply", "twisted_bent.ply"):
        assert np.abs(meshes[name].vertices - mesh.vertices).max() > 0.05, name
    _check_picture(out / "demo.png", 240, 200)


def test_demo_reports_a_missing_mesh(tmp_path):
    out = subprocess.run([sys.executable, "-m", "sdeform_apps.cli", "demo", "--mesh", str(tmp_path / "none.ply"),
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 1
    assert "none.ply" in out.stderr and "no such file" in out.stderr


def test_plugins_lists_polyline_with_plugin_and_version():
    import re

    from sdeform_builtins.sources import polyline as source_polyline

    log = _run("plugins", timeout=300)
    rows = [re.match(r"^handle source\s+(\S+)\s+(\S+)\s+(\S+)\s*$", line) for line in log.splitlines()]
    found = {m.group(1): (m.group(2), m.group(3)) for m in rows if m}
    assert found.get("polyline") == ("source_polyline", source_polyline.VERSION), log
