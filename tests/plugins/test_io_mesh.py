"""The built-in mesh reader/writer: exact vertex counts, triangulation, round trips, errors."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform import Document, Mesh, MeshError
from sdeform_builtins.formats import mesh_files as io_mesh

FORMATS = [".obj", ".off", ".ply", ".stl", ".glb", ".gltf"]
EXACT = {".obj", ".off", ".ply"}  # text with shortest round-trip floats, or float64 PLY

# The models README table, with two corrections: its counts for spot.obj and
# stanford-bunny.obj are not the number of `v` lines, which is what this reader
# (and the README's own footnote) defines as the vertex count.
MODELS = {
    "armadillo.obj": (43_243, 86_482),
    "horse.ply": (48_485, 96_966),
    "stanford-bunny.obj": (35_947, 69_451),  # README: 34,834 = vertices referenced by faces
    "homer.obj": (6_002, 12_000),
    "cow.obj": (2_903, 5_804),
    "beast.obj": (32_311, 64_618),
    "spot.obj": (2_930, 5_856),  # README: 3,225 = distinct v/vt pairs, the seam-split count
    "fertility.off": (4_494, 9_000),
    "elephant.obj": (6_034, 12_064),
    "cheburashka.obj": (6_669, 13_334),
}


def _v_lines(path) -> int:
    with open(path, "rb") as stream:
        return sum(1 for line in stream if re.match(rb"v[ \t]", line))


def _jittered_block() -> Mesh:
    """A block whose positions are not float32-representable, so float32 rounding shows."""
    block = sdeform.shapes.block(divisions=(16, 4, 4))
    rng = np.random.default_rng(7)
    return Mesh(block.vertices + rng.normal(scale=1e-3, size=block.vertices.shape), block.faces)


def _write(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# --------------------------------------------------------------------------- real models


def test_beast_quads_are_triangulated_not_dropped(models):
    path = models("beast.obj")
    mesh = sdeform.load_mesh(path)
    assert mesh.n_vertices == 32_311 == _v_lines(path)
    assert mesh.n_faces == 64_618  # 32,228 quads -> 2 each, 124 triangles, 12 larger polygons
    assert mesh.faces.max() < mesh.n_vertices


def test_spot_is_not_split_at_texture_seams(models):
    path = models("spot.obj")
    mesh = sdeform.load_mesh(path)
    text = path.read_text()
    corners = {token for line in text.splitlines() if line.startswith("f ") for token in line.split()[1:]}
    # 3,225 distinct v/vt corners: what a seam-splitting reader would return.
    assert len(corners) == 3_225
    assert mesh.n_vertices == _v_lines(path) == 2_930
    assert mesh.n_faces == 5_856
    assert mesh.n_components == 1  # split at seams it would fall apart into UV islands


def test_horse_ply_keeps_the_file_vertex_count(models):
    mesh = sdeform.load_mesh(models("horse.ply"))
    assert (mesh.n_vertices, mesh.n_faces) == (48_485, 96_966)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_shared_model_loads_with_its_vertex_count(models, name):
    path = models(name)
    mesh = sdeform.load_mesh(path)
    assert (mesh.n_vertices, mesh.n_faces) == MODELS[name]
    if name.endswith(".obj"):
        assert mesh.n_vertices == _v_lines(path)
    if name == "stanford-bunny.obj":
        assert np.unique(mesh.faces).size == 34_834


def test_obj_reader_matches_a_naive_reader_on_beast(models):
    """Vertex positions and fan triangles equal a line-by-line reference reader's."""
    path = models("beast.obj")
    vertices, triangles = [], []
    for line in path.read_text().splitlines():
        parts = line.split()
        if parts and parts[0] == "v":
            vertices.append([float(x) for x in parts[1:4]])
        elif parts and parts[0] == "f":
            corners = [int(p.split("/")[0]) - 1 for p in parts[1:]]
            triangles += [[corners[0], corners[j], corners[j + 1]] for j in range(1, len(corners) - 1)]
    mesh = sdeform.load_mesh(path)
    np.testing.assert_array_equal(mesh.vertices, vertices)
    np.testing.assert_array_equal(mesh.faces, triangles)


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("suffix", FORMATS)
def test_round_trip_preserves_faces_and_positions(tmp_path, suffix):
    mesh = _jittered_block()
    path = tmp_path / f"block{suffix}"
    assert io_mesh.sdeform_write_mesh(path=str(path), mesh=mesh) is True
    back = sdeform.load_mesh(path)
    assert back.n_vertices == mesh.n_vertices
    if suffix in EXACT:
        np.testing.assert_array_equal(back.faces, mesh.faces)
        np.testing.assert_array_equal(back.vertices, mesh.vertices)
        return
    # STL and glTF readers renumber vertices (STL has no shared vertices at all):
    # the triangles must be the same up to one consistent renumbering.
    renumber = np.full(mesh.n_vertices, -1)
    renumber[mesh.faces.ravel()] = back.faces.ravel()
    np.testing.assert_array_equal(renumber[mesh.faces], back.faces)
    assert np.unique(renumber).size == mesh.n_vertices
    rounded = mesh.vertices.astype(np.float32).astype(np.float64)
    assert not np.array_equal(rounded, mesh.vertices)  # the check below is not vacuous
    np.testing.assert_array_equal(back.vertices[renumber], rounded)


def test_obj_and_off_writers_are_exact_for_awkward_floats(tmp_path):
    vertices = np.array([[0.1, 1 / 3, -2.0e-300], [1e300, -0.0, np.pi], [5e-324, 123456789.123456789, -1.0]])
    faces = np.array([[0, 1, 2]])
    for suffix in (".obj", ".off"):
        path = tmp_path / f"tri{suffix}"
        io_mesh.sdeform_write_mesh(path=str(path), mesh=sdeform.Mesh(vertices, faces))
        back = sdeform.load_mesh(path)
        assert back.vertices.tobytes() == np.asarray(vertices, dtype=np.float64).tobytes()


def test_writing_an_unknown_suffix_returns_none(tmp_path):
    block = sdeform.shapes.block(divisions=(4, 2, 2))
    assert io_mesh.sdeform_write_mesh(path=str(tmp_path / "a.xyz"), mesh=block) is None
    assert not os.listdir(tmp_path)


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    block = sdeform.shapes.block(divisions=(4, 2, 2))
    path = tmp_path / "mesh.obj"
    path.write_bytes(b"old contents")

    def half_written(tmp, mesh):
        with open(tmp, "wb") as stream:
            stream.write(b"v 1 2")
        raise OSError("disk full")

    monkeypatch.setitem(io_mesh._WRITERS, ".obj", half_written)
    with pytest.raises(MeshError, match=r"mesh\.obj.*disk full"):
        io_mesh.sdeform_write_mesh(path=str(path), mesh=block)
    assert path.read_bytes() == b"old contents"
    assert os.listdir(tmp_path) == ["mesh.obj"]


def test_successful_write_replaces_the_old_file_and_keeps_its_mode(tmp_path):
    block = sdeform.shapes.block(divisions=(4, 2, 2))
    path = tmp_path / "mesh.ply"
    path.write_bytes(b"old contents")
    os.chmod(path, 0o640)
    io_mesh.sdeform_write_mesh(path=str(path), mesh=block)
    assert os.stat(path).st_mode & 0o777 == 0o640
    assert sdeform.load_mesh(path).n_vertices == block.n_vertices
    assert os.listdir(tmp_path) == ["mesh.ply"]


def test_export_through_a_symlink_replaces_its_target_and_keeps_the_link(tmp_path):
    block = sdeform.shapes.block(divisions=(4, 2, 2))
    real = tmp_path / "real.obj"
    io_mesh.sdeform_write_mesh(path=str(real), mesh=block)
    link = tmp_path / "link.obj"
    link.symlink_to(real)
    moved = block.vertices + 1.0
    io_mesh.sdeform_write_mesh(path=str(link), mesh=block.with_vertices(moved))
    assert link.is_symlink() and np.array_equal(sdeform.load_mesh(real).vertices, moved)
    assert sorted(os.listdir(tmp_path)) == ["link.obj", "real.obj"]


def test_writing_into_a_missing_folder_names_the_path(tmp_path):
    block = sdeform.shapes.block(divisions=(4, 2, 2))
    target = tmp_path / "nowhere" / "mesh.obj"
    with pytest.raises(MeshError, match="nowhere"):
        io_mesh.sdeform_write_mesh(path=str(target), mesh=block)


def test_document_export_writes_the_posed_mesh(tmp_path):
    doc = Document(sdeform.shapes.block(divisions=(32, 8, 8)))
    cid = doc.add_handle("polyline", points=[[-2.0, 0, 0], [0.0, 0, 0], [2.0, 0, 0]])[0]
    doc.set_twist(cid, 2, 1.0)
    doc.move_control_points(cid, {1: [0.0, 0.7, 0.2]})
    posed = doc.positions
    assert np.abs(posed - doc.mesh.vertices).max() > 0.1
    for suffix in (".obj", ".ply", ".off"):
        path = tmp_path / f"posed{suffix}"
        doc.export_mesh(path)
        back = sdeform.load_mesh(path)
        np.testing.assert_array_equal(back.vertices, posed)
        np.testing.assert_array_equal(back.faces, doc.mesh.faces)
    with pytest.raises(MeshError, match=r"posed\.xyz"):
        doc.export_mesh(tmp_path / "posed.xyz")


# --------------------------------------------------------------------------- OBJ details


def test_handwritten_obj_with_polygons_relative_indices_and_attributes(tmp_path):
    path = _write(
        tmp_path,
        "poly.obj",
        """\
        # a hand-made file
        mtllib nothing.mtl
        o thing
        v 0 0 0
        v 1 0 0
        v 1 1 0
        v 0 1 0   # inline comment
        vt 0 0
        vt 1 0
        vt 1 1
        vt 0 1
        vn 0 0 1
        g quad
        usemtl red
        s 1
        f 1/1/1 2/2/1 3/3/1 4/4/1
        v 2 0 0 1.0
        v 2 1 0
          v 1.5 1.5 0
        f -5//1 -3//1 -2//1 -1//1 -4//1
        f\t2/2\t5/1  6/3 # triangle with tabs
        l 1 2
        p 3
        """,
    )
    mesh = sdeform.load_mesh(path)
    np.testing.assert_array_equal(
        mesh.vertices,
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0], [1.5, 1.5, 0]],
    )
    # quad 1 2 3 4; pentagon -5 -3 -2 -1 -4 after 7 vertices = 3 5 6 7 4; triangle 2 5 6 (1-based)
    np.testing.assert_array_equal(
        mesh.faces,
        [[0, 1, 2], [0, 2, 3], [2, 4, 5], [2, 5, 6], [2, 6, 3], [1, 4, 5]],
    )


def test_negative_indices_count_from_the_face_line_not_the_file_end(tmp_path):
    path = _write(tmp_path, "rel.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 0 0 1\nf -4 -3 -1\n")
    np.testing.assert_array_equal(sdeform.load_mesh(path).faces, [[0, 1, 2], [0, 1, 3]])


def test_crlf_line_ends_are_read(tmp_path):
    path = tmp_path / "crlf.obj"
    path.write_bytes(b"v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r\n")
    mesh = sdeform.load_mesh(path)
    assert (mesh.n_vertices, mesh.faces.tolist()) == (3, [[0, 1, 2]])


def test_loading_an_obj_does_not_need_open3d(models):
    path = models("cow.obj")
    code = textwrap.dedent(
        f"""
        import sys
        sys.modules["open3d"] = None  # any "import open3d" now raises ImportError
        import sdeform
        mesh = sdeform.load_mesh({str(path)!r})
        assert mesh.n_vertices == 2903, mesh
        """
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    code = f"import sys, sdeform; sdeform.load_mesh({str(path)!r}); assert 'open3d' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_import_sdeform_does_not_import_open3d():
    code = "import sys, sdeform; assert 'open3d' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# --------------------------------------------------------------------------- errors


def test_missing_file_names_the_path(tmp_path):
    path = tmp_path / "absent.obj"
    with pytest.raises(MeshError, match=re.escape(str(path))):
        sdeform.load_mesh(path)


def test_unknown_suffix_is_refused(tmp_path):
    path = _write(tmp_path, "mesh.xyz", "v 0 0 0\n")
    assert io_mesh.sdeform_read_mesh(path=str(path)) is None
    with pytest.raises(MeshError, match=r"mesh\.xyz.*\.xyz"):
        sdeform.load_mesh(path)


@pytest.mark.parametrize(
    "text, message",
    [
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", r"line 4: face index 4 is out of range"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 -2 -1\n", r"line 4: face index -4 is out of range"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", r"line 4: face index 0 is out of range"),
        ("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", r"line 2: non-finite vertex"),
        ("v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n", r"line 2: a vertex needs 3 numbers"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2\n", r"line 5: a face needs at least 3 corners, got 2"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", r"line 4: face corners must be integer"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", r"no faces"),
        ("", r"no vertices"),
        ("v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n", r"degenerate"),
    ],
    ids=["index-past-end", "relative-before-start", "index-zero", "nan", "short-vertex", "two-corners",
         "non-integer", "no-faces", "empty", "one-point"],
)
def test_broken_obj_raises_mesh_error_naming_file_and_problem(tmp_path, text, message):
    path = _write(tmp_path, "broken.obj", text)
    with pytest.raises(MeshError, match=re.escape(str(path)) + r".*" + message):
        sdeform.load_mesh(path)


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("empty.off", "", "empty"),
        ("short.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n", "truncated"),
        ("range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", r"line 6: face index 3 is out of range"),
        ("two.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", r"line 6: a face needs"),
        ("empty.ply", "", "not a PLY file"),
        ("garbage.ply", "this is not a ply file\n", "not a PLY file"),
        (
            "range.ply",
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
            "out of range",
        ),
        (
            "points.ply",
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "end_header\n0 0 0\n1 0 0\n0 1 0\n",
            "no faces",
        ),
        ("empty.stl", "", "not an STL file"),
        ("empty.glb", "", "not a glTF file"),
    ],
)
def test_broken_files_of_other_formats_name_the_file(tmp_path, name, content, message):
    path = _write(tmp_path, name, content)
    with pytest.raises(MeshError, match=re.escape(str(path)) + r".*" + message):
        sdeform.load_mesh(path)


def test_off_with_polygons_and_comments_is_triangulated(tmp_path):
    path = _write(
        tmp_path,
        "quad.off",
        "OFF # header comment\n# counts follow\n5 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n4 0 1 2 3\n3 1 4 2 255 0 0\n",
    )
    mesh = sdeform.load_mesh(path)
    assert mesh.n_vertices == 5
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])


def test_fan_triangulation_of_mixed_polygons():
    corners = np.array([10, 11, 12, 20, 21, 22, 23, 24, 30, 31, 32, 33])
    counts = np.array([3, 5, 4])
    np.testing.assert_array_equal(
        io_mesh.fan_triangulate(corners, counts),
        [[10, 11, 12], [20, 21, 22], [20, 22, 23], [20, 23, 24], [30, 31, 32], [30, 32, 33]],
    )
