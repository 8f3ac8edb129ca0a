"""Exports keep every attribute the mesh was read with (issue 16): round trips through our readers,
unedited and posed documents, sessions, the write hook's versions, the CLI."""

from __future__ import annotations

import copy
import json
import logging
import struct
import zlib

import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform.attributes import Layer, MeshAttributes, fan_triangulate
from sdeform import MeshError
from sdeform.io import posed_mesh
from sdeform_apps import demo
from sdeform_apps.cli import main
from sdeform_builtins.formats import gltf as gltf_format
from sdeform_test_support import model_path

def png_image(width: int, height: int) -> bytes:
    """A real RGB PNG file (a texture for the material tests)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    rows = b"".join(b"\0" + b"".join(bytes((60 * x % 256, 120 * y % 256, 200)) for x in range(width))
                    for y in range(height))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


PNG = png_image(2, 2)


def attribute_arrays(mesh: sdeform.Mesh) -> dict:
    """Every attribute except positions and normals, as arrays/values to compare bit for bit."""
    att = mesh.attributes
    out = {"faces": mesh.faces, "counts": att.counts, "corners": att.corners,
           "materials": [(m.name, m.base_color, m.texture_bytes) for m in att.materials],
           "libraries": att.material_libraries,
           "polygon_material": att.polygon_material}
    for name in ("texcoords", "colors"):
        layer = getattr(att, name)
        out[name] = None if layer is None else (layer.values, layer.index)
    out["normal_index"] = None if att.normals is None else att.normals.index
    return out


def assert_same_attributes(a: sdeform.Mesh, b: sdeform.Mesh) -> None:
    x, y = attribute_arrays(a), attribute_arrays(b)
    assert x.keys() == y.keys()
    for key in x:
        if isinstance(x[key], tuple) and x[key] and isinstance(x[key][0], np.ndarray):
            for p, q in zip(x[key], y[key]):
                assert (p is None) == (q is None), key
                if p is not None:
                    assert p.dtype == q.dtype and p.shape == q.shape and p.tobytes() == q.tobytes(), key
        elif isinstance(x[key], np.ndarray):
            assert x[key].tobytes() == y[key].tobytes() and x[key].shape == y[key].shape, key
        else:
            assert x[key] == y[key], key


def bent(mesh: sdeform.Mesh, degrees: float = 60.0) -> sdeform.Document:
    doc = sdeform.Document(mesh)
    points, axes = demo.axis_points(mesh, 5)
    cid = doc.add_handle("polyline", points=points)[0]
    arc = demo.bent_points(doc.curves[cid].rest_control_points, axes.axes[1], np.radians(degrees))
    doc.move_control_points(cid, {i: p for i, p in enumerate(arc)})
    return doc


def coloured_ply(path, binary: bool = True) -> None:
    """A small PLY with normals, colours with alpha, an extra property ('quality') and quads."""
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(3.0), indexing="ij"), -1).reshape(-1, 2)
    z = 0.1 * np.sin(grid[:, 0]) * np.cos(grid[:, 1])
    xyz = np.column_stack([grid, z]).astype(np.float32)
    normals = np.tile(np.float32([0, 0, 1]), (len(xyz), 1))
    rgba = (np.arange(len(xyz) * 4) * 17 % 256).reshape(-1, 4).astype(np.uint8)
    quality = np.linspace(0, 1, len(xyz)).astype(np.float32)
    quads = [[i * 3 + j, (i + 1) * 3 + j, (i + 1) * 3 + j + 1, i * 3 + j + 1] for i in range(3) for j in range(2)]
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0", "comment made by a test",
            f"element vertex {len(xyz)}", "property float x", "property float y", "property float z",
            "property float nx", "property float ny", "property float nz", "property uchar red",
            "property uchar green", "property uchar blue", "property uchar alpha", "property float quality",
            f"element face {len(quads)}", "property list uchar int vertex_indices", "end_header"]
    if binary:
        record = np.dtype([("p", "<f4", 3), ("n", "<f4", 3), ("c", "u1", 4), ("q", "<f4")])
        rows = np.zeros(len(xyz), record)
        rows["p"], rows["n"], rows["c"], rows["q"] = xyz, normals, rgba, quality
        faces = b"".join(struct.pack("<B4i", 4, *q) for q in quads)
        path.write_bytes(("\n".join(head) + "\n").encode() + rows.tobytes() + faces)
    else:
        lines = [" ".join(map(str, [*map(float, p), *map(float, n), *map(int, c), float(q)]))
                 for p, n, c, q in zip(xyz, normals, rgba, quality)]
        lines += ["4 " + " ".join(map(str, q)) for q in quads]
        path.write_text("\n".join(head + lines) + "\n")


def textured_obj(folder) -> str:
    """A quad strip OBJ with UVs (a seam), normals, two groups, a material with a PNG texture."""
    (folder / "skin.png").write_bytes(PNG)
    (folder / "skin.mtl").write_text("newmtl skin\nKd 0.9 0.5 0.25\nmap_Kd skin.png\nnewmtl plain\nKd 0.1 0.2 0.3\n")
    lines = ["# a test strip", "mtllib skin.mtl", "o strip"]
    lines += [f"v {x} {y} {0.1 * x * y}" for x in range(5) for y in range(2)]
    lines += [f"vt {x / 4} {y}" for x in range(5) for y in range(2)] + ["vt 0.5 0.5", "vt 0.25 0.75"]
    lines += ["vn 0 0 1", "vn 0 0.6 0.8"]
    lines += ["g left", "usemtl skin"]
    lines += [f"f {2 * x + 1}/{2 * x + 1}/1 {2 * x + 3}/{2 * x + 3}/2 {2 * x + 4}/{2 * x + 4}/2 {2 * x + 2}/{2 * x + 2}/1"
              for x in range(2)]
    lines += ["g right", "usemtl plain", "s 1"]
    lines += [f"f {2 * x + 1}/11/1 {2 * x + 3}/{2 * x + 3}/2 {2 * x + 4}/12/2 {2 * x + 2}/{2 * x + 2}/1"
              for x in range(2, 4)]
    path = folder / "strip.obj"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


# --------------------------------------------------------------------------- reading keeps it all


def test_spot_keeps_its_3225_texture_coordinates_and_seams():
    mesh = sdeform.load_mesh(model_path("spot.obj"))
    att = mesh.attributes
    assert mesh.n_vertices == 2930 and att.texcoords.values.shape == (3225, 2)
    assert att.texcoords.index.shape == att.corners.shape and att.texcoords.index.min() == 0
    # seams: some vertices have corners with different UVs
    pairs = np.unique(np.stack([att.corners, att.texcoords.index], 1), axis=0)
    assert len(pairs) == 3225 and np.unique(pairs[:, 0]).size == 2930


def test_beast_keeps_its_quads_and_triangulates_them_only_for_deformation():
    mesh = sdeform.load_mesh(model_path("beast.obj"))
    counts = mesh.attributes.counts
    assert (counts == 4).sum() == 32228 and (counts == 3).sum() == 124 and (counts > 4).sum() == 12
    assert mesh.n_faces == 64618
    np.testing.assert_array_equal(mesh.faces, fan_triangulate(mesh.attributes.corners, counts))


def test_obj_materials_groups_and_normals_are_read(tmp_path):
    mesh = sdeform.load_mesh(textured_obj(tmp_path))
    att = mesh.attributes
    assert att.material_libraries == ("skin.mtl",)
    assert [m.name for m in att.materials] == ["skin", "plain"]
    assert att.materials[0].texture_bytes == PNG and att.materials[0].base_color == (0.9, 0.5, 0.25, 1.0)
    assert att.polygon_material.tolist() == [0, 0, 1, 1]
    assert att.normals.values.shape == (2, 3) and att.normals.index.max() == 1


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("name", ["spot.obj", "beast.obj"])
def test_obj_round_trip_keeps_every_attribute_and_an_unedited_export_is_the_file(tmp_path, name):
    source = model_path(name)
    mesh = sdeform.load_mesh(source)
    out = tmp_path / name
    sdeform.Document(mesh).export_mesh(out)
    assert out.read_bytes() == source.read_bytes()  # unedited: the file itself
    assert_same_attributes(mesh, sdeform.load_mesh(out))


@pytest.mark.parametrize("name", ["spot.obj", "beast.obj"])
def test_posed_obj_export_changes_only_positions(tmp_path, name):
    source = model_path(name)
    mesh = sdeform.load_mesh(source)
    doc = bent(mesh)
    out = tmp_path / name
    doc.export_mesh(out)
    back = sdeform.load_mesh(out)
    assert_same_attributes(mesh, back)
    assert back.vertices.tobytes() == doc.positions.tobytes()
    assert not np.array_equal(back.vertices, mesh.vertices)
    old, new = source.read_bytes().split(b"\n"), out.read_bytes().split(b"\n")
    assert len(old) == len(new)
    changed = {a.split()[0] for a, b in zip(old, new) if a != b}
    assert changed == {b"v"}  # only vertex lines differ


def test_posed_obj_normals_are_carried_and_everything_else_kept(tmp_path):
    mesh = sdeform.load_mesh(textured_obj(tmp_path))
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=[(-0.5, 0.5, 0), (2, 0.5, 0), (4.5, 0.5, 0)])[0]
    doc.move_control_points(cid, {2: (4.0, 2.5, 0.0)})
    out = tmp_path / "posed.obj"
    doc.export_mesh(out)
    back = sdeform.load_mesh(out)
    assert_same_attributes(mesh, back)
    assert back.vertices.tobytes() == doc.positions.tobytes()
    n = back.attributes.normals.values
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    lines_before = (tmp_path / "strip.obj").read_text().splitlines()
    lines_after = out.read_text().splitlines()
    kinds = {a.split()[0] for a, b in zip(lines_before, lines_after) if a != b}
    assert kinds <= {"v", "vn"} and "v" in kinds
    for keep in ("mtllib skin.mtl", "g left", "usemtl plain", "s 1", "o strip", "# a test strip"):
        assert keep in lines_after


@pytest.mark.parametrize("binary", [True, False])
def test_coloured_ply_round_trip_keeps_every_property(tmp_path, binary):
    path = tmp_path / "c.ply"
    coloured_ply(path, binary)
    mesh = sdeform.load_mesh(path)
    att = mesh.attributes
    assert att.normals.per_vertex and att.colors.values.shape == (12, 4) and (att.counts == 4).all()
    out = tmp_path / "out.ply"
    sdeform.Document(mesh).export_mesh(out)
    assert out.read_bytes() == path.read_bytes()
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=[(-0.5, 1, 0), (1.5, 1, 0), (3.5, 1, 0)])[0]
    doc.move_control_points(cid, {2: (3.0, 2.5, 0.5)})
    doc.export_mesh(out)
    back = sdeform.load_mesh(out)
    assert_same_attributes(mesh, back)
    np.testing.assert_array_equal(back.vertices.astype(np.float32), doc.positions.astype(np.float32))  # float32 x y z
    assert not np.array_equal(back.attributes.normals.values, att.normals.values)  # posed normals
    np.testing.assert_allclose(np.linalg.norm(back.attributes.normals.values, axis=1), 1.0, atol=1e-6)
    # the extra property and the header survive: only x y z nx ny nz differ
    if binary:
        record = np.dtype([("p", "<f4", 3), ("n", "<f4", 3), ("c", "u1", 4), ("q", "<f4")])
        head = path.read_bytes().index(b"end_header\n") + 11
        a = np.frombuffer(path.read_bytes(), record, 12, head)
        b = np.frombuffer(out.read_bytes(), record, 12, head)
        assert a["c"].tobytes() == b["c"].tobytes() and a["q"].tobytes() == b["q"].tobytes()
        assert out.read_bytes()[:head] == path.read_bytes()[:head]
        assert out.read_bytes()[head + 12 * record.itemsize:] == path.read_bytes()[head + 12 * record.itemsize:]


def test_textured_gltf_round_trip_keeps_every_attribute(tmp_path):
    obj = sdeform.load_mesh(textured_obj(tmp_path))
    first = tmp_path / "strip.glb"
    sdeform.Document(obj).export_mesh(first)
    mesh = sdeform.load_mesh(first)
    att = mesh.attributes
    assert att.texcoords is not None and att.normals is not None and att.materials[0].texture_bytes == PNG
    # the OBJ's UVs per triangle corner, through float32
    src = obj.attributes
    uv_obj = src.texcoords.values[src.texcoords.index[src.triangle_corners]]
    uv_gltf = att.texcoords.values[att.texcoords.index[att.triangle_corners]]
    np.testing.assert_allclose(uv_gltf, uv_obj, atol=1e-7)
    for suffix in (".glb", ".gltf"):
        out = tmp_path / f"again{suffix}"
        sdeform.Document(mesh).export_mesh(out)
        back = sdeform.load_mesh(out)
        assert_same_attributes(mesh, back)
        assert back.vertices.tobytes() == mesh.vertices.tobytes()
        assert back.attributes.normals.values.tobytes() == att.normals.values.tobytes()
    doc = bent(mesh, 40)
    out = tmp_path / "posed.glb"
    doc.export_mesh(out)
    back = sdeform.load_mesh(out)
    assert_same_attributes(mesh, back)
    np.testing.assert_array_equal(back.vertices, doc.positions.astype(np.float32))


def test_spot_as_glb_has_normals_uvs_and_the_obj_corners(tmp_path):
    mesh = sdeform.load_mesh(model_path("spot.obj"))
    doc = bent(mesh)
    out = tmp_path / "spot.glb"
    doc.export_mesh(out)
    gltf, _ = gltf_format.gltf_container(out.read_bytes(), str(out))
    attributes = gltf["meshes"][0]["primitives"][0]["attributes"]
    assert set(attributes) == {"POSITION", "NORMAL", "TEXCOORD_0"}
    assert gltf["accessors"][attributes["POSITION"]]["count"] == 3225  # split at the UV seams only
    back = sdeform.load_mesh(out)
    assert back.n_vertices == 2930  # welded back
    att, src = back.attributes, mesh.attributes
    np.testing.assert_allclose(att.texcoords.values[att.texcoords.index[att.triangle_corners]],
                               src.texcoords.values[src.texcoords.index[src.triangle_corners]], atol=1e-7)
    # recomputed smooth normals of the posed mesh (spot has none of its own)
    n = att.normals.values[att.normals.index]
    expected = sdeform.mesh.vertex_normals(doc.positions, doc.mesh.faces)[src.corners]
    np.testing.assert_allclose(n[att.triangle_corners].reshape(-1, 3),
                               expected[src.triangle_corners].reshape(-1, 3), atol=1e-6)


def test_ply_colours_and_normals_reach_the_glb(tmp_path):
    coloured_ply(tmp_path / "c.ply")
    mesh = sdeform.load_mesh(tmp_path / "c.ply")
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=[(-0.5, 1, 0), (1.5, 1, 0), (3.5, 1, 0)])[0]
    doc.move_control_points(cid, {2: (3.0, 2.5, 0.5)})
    doc.export_mesh(tmp_path / "c.glb")
    back = sdeform.load_mesh(tmp_path / "c.glb")
    att, src = back.attributes, mesh.attributes
    # per-vertex colours and normals stay per vertex: one glTF vertex per PLY vertex, in order
    np.testing.assert_array_equal(att.colors.values, src.colors.values.astype(np.float32))
    np.testing.assert_array_equal(att.colors.index, att.corners)
    posed = posed_mesh(mesh, doc.positions, doc.carried_directions).attributes.normals.values
    np.testing.assert_allclose(att.normals.values, posed, atol=1e-6)
    assert not np.allclose(posed, src.normals.values, atol=1e-3)


def test_beast_exports_keep_quads_in_obj_ply_off(tmp_path):
    mesh = sdeform.load_mesh(model_path("beast.obj"))
    doc = bent(mesh, 30)
    for suffix in (".ply", ".off", ".obj"):
        out = tmp_path / f"beast{suffix}"
        doc.export_mesh(out)
        back = sdeform.load_mesh(out)
        np.testing.assert_array_equal(back.attributes.counts, mesh.attributes.counts)
        np.testing.assert_array_equal(back.attributes.corners, mesh.attributes.corners)
        assert back.vertices.tobytes() == doc.positions.tobytes()


def test_stl_export_has_the_posed_face_normals(tmp_path):
    mesh = sdeform.load_mesh(model_path("spot.obj"))
    doc = bent(mesh)
    out = tmp_path / "spot.stl"
    doc.export_mesh(out)
    record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
    data = np.frombuffer(out.read_bytes(), record, offset=84)
    np.testing.assert_allclose(data["normal"], sdeform.mesh.face_normals(doc.positions, mesh.faces), atol=1e-6)


# --------------------------------------------------------------------------- posed normals


def test_posed_normals_follow_a_rigid_turn_exactly():
    """A document whose one curve turns everything rigidly: every normal turns with it (cof R = R)."""
    path_mesh = sdeform.shapes.block(divisions=(6, 2, 2))
    normals = sdeform.mesh.vertex_normals(path_mesh.vertices, path_mesh.faces)
    att = MeshAttributes(np.full(path_mesh.n_faces, 3), path_mesh.faces.ravel(), normals=Layer(normals))
    mesh = path_mesh.with_attributes(att)
    doc = sdeform.Document(mesh)
    points, _ = demo.axis_points(mesh, 3)
    cid = doc.add_handle("polyline", points=points)[0]
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    doc.move_control_points(cid, {i: R @ p for i, p in enumerate(doc.curves[cid].control_points)})
    posed = posed_mesh(mesh, doc.positions, doc.carried_directions)
    # where the whole neighbourhood turned rigidly, the normal turned by R
    moved = np.abs(doc.positions - mesh.vertices @ R.T).max(axis=1) < 1e-9 * mesh.radius
    assert moved.sum() > 10
    np.testing.assert_allclose(posed.attributes.normals.values[moved], normals[moved] @ R.T, atol=1e-5)


def test_posed_normals_of_a_tapered_tube_tilt_like_the_surface():
    """Scaling a tube's cross-section tapers it into a cone, whose normals tilt towards the axis: the
    cofactor of the Jacobian gets that tilt (the posed surface's own normals agree), the Jacobian
    itself (transporting normals like tangents) would leave them radial."""
    tube = sdeform.shapes.cylinder(radius=0.5, length=4.0, segments=48, rings=96, caps=False)
    radial = tube.vertices * [0.0, 1.0, 1.0]
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    mesh = tube.with_attributes(MeshAttributes(np.full(tube.n_faces, 3), tube.faces.ravel(), normals=Layer(radial)))
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=[(x, 0.0, 0.0) for x in np.linspace(-2.2, 2.2, 5)])[0]
    doc.set_scale(cid, 4, 2.0, spread=2)
    posed = posed_mesh(mesh, doc.positions, doc.carried_directions).attributes.normals.values
    surface = sdeform.mesh.vertex_normals(doc.positions, mesh.faces)
    middle = np.abs(mesh.vertices[:, 0]) < 1.0  # inside the taper, away from the open ends
    tilt = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", surface, radial), -1, 1)))[middle]
    assert tilt.mean() > 5  # the taper is real
    error = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", posed, surface), -1, 1)))[middle]
    assert error.max() < 0.2 * tilt.mean()
    np.testing.assert_allclose(np.linalg.norm(posed, axis=1), 1.0, atol=1e-12)


def test_non_unit_normals_keep_their_lengths_when_posed():
    mesh = sdeform.load_mesh(model_path("horse.ply"))
    doc = bent(mesh, 30)
    before = mesh.attributes.normals.values
    after = posed_mesh(mesh, doc.positions, doc.carried_directions).attributes.normals.values
    assert not np.allclose(np.linalg.norm(before, axis=1), 1.0, atol=0.1)  # horse.ply's are not unit
    np.testing.assert_allclose(np.linalg.norm(after, axis=1), np.linalg.norm(before, axis=1), rtol=1e-9)
    assert (np.abs(after - before).max(axis=1) > 1e-3).sum() > 1000


def test_unedited_document_exports_the_mesh_itself():
    mesh = sdeform.load_mesh(model_path("spot.obj"))
    doc = sdeform.Document(mesh)
    assert posed_mesh(mesh, doc.positions, doc.carried_directions) is mesh


# --------------------------------------------------------------------------- sessions and the CLI


def test_sessions_keep_the_attributes_and_the_cli_exports_them(tmp_path, capsys):
    obj = textured_obj(tmp_path)
    mesh = sdeform.load_mesh(obj)
    doc = bent(mesh, 30)
    session = tmp_path / "s.sdeform"
    doc.save(session)
    again = sdeform.open_session(session)
    assert_same_attributes(mesh, again.mesh)
    assert again.mesh.attributes.source.data == mesh.attributes.source.data
    for suffix in (".obj", ".gltf", ".glb", ".ply"):
        out = tmp_path / f"cli{suffix}"
        assert main(["export", str(session), str(out)]) == 0
        back = sdeform.load_mesh(out)
        direct = tmp_path / f"direct{suffix}"
        doc.export_mesh(direct)
        assert out.read_bytes() == direct.read_bytes()
        assert back.vertices.shape == mesh.vertices.shape
    capsys.readouterr()
    assert main(["info", str(session)]) == 0
    info = capsys.readouterr().out
    assert "4 polygons (4 quads); 12 texture coordinates on corners; 2 normals on corners; " \
           "2 materials (1 textured); source .obj file kept" in info
    assert main(["export", str(session), str(tmp_path / "x.fbx")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ".gltf" in err[0] and "'.fbx'" in err[0]


def test_plugins_lists_every_format_the_cli_exports(capsys):
    from sdeform_apps.session_cli import export_suffixes

    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    for suffix in export_suffixes():
        assert any(line.startswith("mesh format") and f" {suffix} " in line for line in out.splitlines()), suffix
    assert {".obj", ".ply", ".glb", ".gltf", ".off", ".stl"} <= set(export_suffixes())


@pytest.mark.parametrize("case", ["truncated obj", "missing buffer", "bad vt index"])
def test_broken_inputs_give_one_clear_line(tmp_path, capsys, case):
    source = model_path("spot.obj").read_bytes()
    if case == "truncated obj":
        path = tmp_path / "cut.obj"
        path.write_bytes(source[:len(source) * 2 // 3])  # cut inside the faces
        expect = "cut.obj: line"
    elif case == "bad vt index":
        path = tmp_path / "vt.obj"
        path.write_bytes(source.replace(b"f 739/1 ", b"f 739/99999 ", 1))
        expect = "vt index 99999 is out of range"
    else:
        from sdeform_builtins.formats.mesh_files import gltf_builder

        document = gltf_builder(sdeform.load_mesh(textured_obj(tmp_path))).json
        document["buffers"][0]["uri"] = "strip.bin"
        path = tmp_path / "nobuffer.gltf"
        path.write_text(json.dumps(document))
        expect = "'strip.bin', which is missing"
    assert main(["demo", "--mesh", str(path), "--out", str(tmp_path / "demo")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expect in err[0] and str(path) in err[0], err
    with pytest.raises(sdeform.MeshError) as caught:
        sdeform.load_mesh(path)
    message = str(caught.value)
    assert expect in message and "\n" not in message and str(path) in message


# --------------------------------------------------------------------------- the write hook's versions


class OldStyleWriter:
    """A plugin written for hook version 1: (path, vertices, faces)."""

    @sdeform.hookimpl
    def sdeform_write_mesh(self, path, vertices, faces):
        if not path.endswith(".xyz"):
            return None
        np.savetxt(path, vertices)
        return True


class NewStyleWriter:
    @sdeform.hookimpl
    def sdeform_mesh_formats(self):
        return [sdeform.io.MeshFormat(".uvs", read=False, write=True, description="texture coordinates")]

    @sdeform.hookimpl
    def sdeform_write_mesh(self, path, mesh):
        if not path.endswith(".uvs"):
            return None
        np.savetxt(path, mesh.attributes.texcoords.values)
        return True


def test_old_style_writers_still_work_and_warn_that_attributes_are_dropped(tmp_path, caplog):
    mesh = sdeform.load_mesh(model_path("spot.obj"))
    doc = sdeform.Document(mesh, plugins=[OldStyleWriter(), NewStyleWriter()])
    with caplog.at_level(logging.WARNING, logger="sdeform"):
        doc.export_mesh(tmp_path / "a.xyz")
    assert np.loadtxt(tmp_path / "a.xyz").shape == (2930, 3)
    assert any("old hook" in r.getMessage() for r in caplog.records)
    doc.export_mesh(tmp_path / "a.uvs")
    assert np.loadtxt(tmp_path / "a.uvs").shape == (3225, 2)
    doc.export_mesh(tmp_path / "a.obj")  # the built-in writer still answers its formats
    assert sdeform.load_mesh(tmp_path / "a.obj").attributes.texcoords.values.shape == (3225, 2)


# --------------------------------------------------------------------------- a hostile glTF


def _leaves(node, path=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield path + (key,)
            yield from _leaves(value, path + (key,))
    elif isinstance(node, list):
        for k, value in enumerate(node):
            yield path + (k,)
            yield from _leaves(value, path + (k,))


@pytest.mark.parametrize("container", [".glb", ".gltf"])
def test_random_damage_to_a_gltf_is_a_mesh_error_or_a_valid_mesh(tmp_path, container):
    """Seeded changes to the JSON (hostile values, missing keys) and to the bytes: nothing escapes but
    MeshError, and what loads is a valid mesh with attributes that fit it."""
    from sdeform_builtins.formats.mesh_files import gltf_builder

    builder = gltf_builder(bent(sdeform.load_mesh(textured_obj(tmp_path)), 20).mesh)
    good = builder.json
    rng = np.random.default_rng(16)
    hostile = [-1, 0, 1, 3, 2**31, 10**12, -2**63, 1.5, float("nan"), "x", None, True, [], {}, [0] * 16]
    path = tmp_path / f"damaged{container}"
    outcomes = {"MeshError": 0, "loaded": 0}
    for trial in range(300):
        document = json.loads(json.dumps(good))
        for _ in range(int(rng.integers(1, 3))):
            leaves = list(_leaves(document))
            where = leaves[int(rng.integers(0, len(leaves)))]
            parent = document
            for key in where[:-1]:
                parent = parent[key]
            if isinstance(parent, dict) and rng.random() < 0.3:
                del parent[where[-1]]
            else:
                parent[where[-1]] = copy.deepcopy(hostile[int(rng.integers(0, len(hostile)))])
        builder.json = document
        try:
            data = builder.glb() if container == ".glb" else builder.gltf()
        except (TypeError, ValueError, KeyError, IndexError, AttributeError):
            continue  # the damage broke our own writer's input (say, the buffers list): not a file
        if trial % 3 == 0:  # and some byte damage too
            data = bytearray(data)
            at = int(rng.integers(0, len(data)))
            data[at] = int(rng.integers(0, 256))
            data = bytes(data)
        path.write_bytes(data)
        try:
            mesh = sdeform.load_mesh(path)
        except MeshError as exc:
            assert str(exc).startswith(str(path)) and "\n" not in str(exc), exc
            outcomes["MeshError"] += 1
        else:
            assert mesh.faces.max() < mesh.n_vertices
            mesh.attributes.check(mesh.n_vertices, "loaded")
            outcomes["loaded"] += 1
    assert outcomes["MeshError"] > 50 and outcomes["loaded"] > 20, outcomes


def test_gltf_node_transforms_are_applied_to_positions_and_normals(tmp_path):
    from sdeform_builtins.formats.mesh_files import gltf_builder

    mesh = sdeform.load_mesh(textured_obj(tmp_path))
    builder = gltf_builder(mesh)
    plain = tmp_path / "plain.glb"
    plain.write_bytes(builder.glb())
    builder.json["nodes"] = [{"children": [1], "translation": [1.0, 2.0, 3.0]},
                             {"mesh": 0, "scale": [2.0, 1.0, 1.0], "rotation": [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]}]
    builder.json["scenes"][0]["nodes"] = [0]
    moved = tmp_path / "moved.glb"
    moved.write_bytes(builder.glb())
    a, b = sdeform.load_mesh(plain), sdeform.load_mesh(moved)
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # a quarter turn about z
    L = R @ np.diag([2.0, 1.0, 1.0])
    np.testing.assert_allclose(b.vertices, a.vertices @ L.T + [1, 2, 3], atol=1e-12)
    n = a.attributes.normals.values @ np.linalg.inv(L)  # normals by the inverse transpose
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(b.attributes.normals.values, n, atol=1e-12)
    assert_same_attributes(a, b)
