"""``sdeform info``, ``sdeform export`` and ``sdeform render`` on session files."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform_apps import session_cli


def run(argv) -> int:
    """Parse and run a session verb the way ``sdeform`` does (errors -> exit code 1)."""
    parser = argparse.ArgumentParser(prog="sdeform")
    session_cli.add_subcommands(parser.add_subparsers(dest="command"))
    args = parser.parse_args([str(a) for a in argv])
    try:
        return args.func(args)
    except sdeform.SdeformError as exc:
        print(f"sdeform: error: {exc}")
        return 1


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    doc = sdeform.Document(sdeform.shapes.block())
    a, = doc.add_handle("polyline", points=[[-1.8, 0, 0], [-1.0, 0, 0], [-0.2, 0, 0]])
    b, = doc.add_handle("polyline", points=[[0.4, 0, 0], [1.1, 0, 0], [1.8, 0, 0]])
    doc.move_control_points(b, {2: (1.6, 0.8, 0.0)})
    doc.set_twist(b, 2, 0.8)
    doc.move_control_points(a, {0: (-1.8, -0.3, 0.0)})
    doc.undo()
    path = tmp_path_factory.mktemp("cli") / "pose.sdeform"
    doc.save(path)
    return path, doc


def test_the_verbs_are_registered_in_the_sdeform_cli():
    from sdeform_apps import cli

    assert "sdeform_apps.session_cli" in cli.APP_MODULES


def test_info_describes_mesh_curves_history_and_plugins(session_file, capsys):
    path, doc = session_file
    assert run(["info", path]) == 0
    out = capsys.readouterr().out
    assert f"{doc.mesh.n_vertices:,} vertices, {doc.mesh.n_faces:,} faces" in out
    assert "curves    2" in out and "links     0" in out
    assert "5 steps, at step 4 (1 to redo)" in out
    assert "polyline" in out and "source_polyline" in out and "installed" in out
    assert out.count("posed") == 1 and out.count("at rest") == 1  # curve b is posed, a is back at rest


def test_info_refuses_a_corrupt_file(session_file, tmp_path, capsys):
    data = bytearray(session_file[0].read_bytes())
    data[len(data) // 2] ^= 0x40
    (tmp_path / "bad.sdeform").write_bytes(bytes(data))
    assert run(["info", tmp_path / "bad.sdeform"]) == 1
    assert "checksum mismatch" in capsys.readouterr().out


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".off", ".stl", ".glb"])
def test_export_writes_the_posed_mesh(session_file, tmp_path, suffix):
    path, doc = session_file
    out = tmp_path / f"posed{suffix}"
    assert run(["export", path, out]) == 0
    posed = sdeform.load_mesh(out)
    if suffix in (".stl", ".glb"):  # float32 formats
        assert posed.n_vertices == doc.mesh.n_vertices
        assert np.abs(np.sort(posed.vertices, axis=0) - np.sort(doc.positions, axis=0)).max() < 1e-5
    else:
        assert np.allclose(posed.vertices, doc.positions, atol=1e-12)
        assert np.array_equal(posed.faces, doc.mesh.faces)
    assert not np.allclose(posed.vertices.max(axis=0), doc.mesh.vertices.max(axis=0))  # posed, not rest


def test_export_refuses_an_unknown_format(session_file, tmp_path, capsys):
    assert run(["export", session_file[0], tmp_path / "posed.xyz"]) == 1
    assert "export writes" in capsys.readouterr().out
    assert not (tmp_path / "posed.xyz").exists()


@pytest.mark.parametrize("view", ["front", "iso"])
def test_render_writes_a_picture_of_the_pose(session_file, tmp_path, view):
    pytest.importorskip("open3d")  # read_png reads through Open3D
    from sdeform_apps.pictures import read_png

    out = tmp_path / f"pose-{view}.png"
    assert run(["render", session_file[0], out, "--view", view, "--width", "320", "--height", "240"]) == 0
    image = read_png(out)
    assert image.shape == (240, 320, 3)
    background = np.all(image >= 250, axis=2)
    assert 0.05 < 1 - background.mean() < 0.95  # a mesh, not a blank (or full) picture
    assert (np.abs(image.astype(int) - image[..., :1]).max(axis=2) > 60).any()  # the orange curves are drawn
