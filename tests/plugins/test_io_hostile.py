"""Hostile and broken mesh files (issue 14, item 5): each is a MeshError naming the file, never a crash,
a partial mesh, a huge allocation or a hang; and the own PLY/STL readers read what Open3D read."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import sdeform
import sdeform.shapes
from sdeform import MeshError
from sdeform_builtins.formats import mesh_files as io_mesh
from sdeform_builtins.formats.ply import MAX_HEADER_BYTES

TETRA_V = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
TETRA_F = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]


def binary_ply(vertices, faces, n_vertices=None, n_faces=None, order="<", count="uchar", index="int",
               extra_vertex="", tail=b"") -> bytes:
    """A binary PLY of float32 positions and ``count``-prefixed ``index`` lists; counts may lie."""
    fmt = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    types = {"uchar": "u1", "ushort": "u2", "int": "i4", "uint": "u4", "char": "i1"}
    n_vertices = len(vertices) if n_vertices is None else n_vertices
    n_faces = len(faces) if n_faces is None else n_faces
    head = (f"ply\nformat {fmt} 1.0\ncomment made by a test\nelement vertex {n_vertices}\nproperty float x\n"
            f"property float y\nproperty float z\n{extra_vertex}element face {n_faces}\n"
            f"property list {count} {index} vertex_indices\nend_header\n").encode()
    body = np.asarray(vertices, order + "f4").tobytes()
    if extra_vertex:
        body = np.concatenate([np.asarray(vertices), np.ones((len(vertices), 1))], axis=1).astype(order + "f4").tobytes()
    chunks = [np.array([len(f)], order + types[count]).tobytes() + np.asarray(f, order + types[index]).tobytes()
              for f in faces]
    return head + body + b"".join(chunks) + tail


def block_ply() -> bytes:
    block = sdeform.shapes.block(divisions=(8, 4, 4))
    return binary_ply(block.vertices, block.faces)


def _header_end(data: bytes) -> int:
    return data.index(b"end_header\n") + len(b"end_header\n")


def malformed_family() -> dict[str, bytes]:
    """Name -> bytes of every broken PLY the reader must refuse."""
    good = block_ply()
    n = len(sdeform.shapes.block(divisions=(8, 4, 4)).vertices)
    head = _header_end(good)
    cases = {
        "index past the vertex count": binary_ply(TETRA_V, TETRA_F[:3] + [[1, 2, 4]]),
        "index far past the vertex count": binary_ply(TETRA_V, TETRA_F[:3] + [[1, 2, 2**31 - 1]]),
        "negative index": binary_ply(TETRA_V, TETRA_F[:3] + [[1, 2, -1]]),
        "unsigned index past int32": binary_ply(TETRA_V, TETRA_F[:3] + [[1, 2, 2**32 - 1]], index="uint"),
        "face of two corners": binary_ply(TETRA_V, TETRA_F[:3] + [[1, 2]]),
        "face of no corners": binary_ply(TETRA_V, TETRA_F[:3] + [[]]),
        "negative list count": binary_ply(TETRA_V, TETRA_F, count="char").replace(b"\x03\x00\x00\x00\x00",
                                                                                  b"\xff\x00\x00\x00\x00", 1),
        "list count past the end": binary_ply(TETRA_V, TETRA_F)[:-13] + b"\xff" + b"\0" * 12,
        "big-endian index past the count": binary_ply(TETRA_V, TETRA_F[:3] + [[1, 2, 7]], order=">"),
        "mixed polygons with an index past": binary_ply(TETRA_V, [[0, 1, 2, 3], [0, 1, 9]]),
        "first face's list past the end": binary_ply(TETRA_V, TETRA_F, count="uint")[:-len(TETRA_F) * 16]
                                           + np.array([2**32 - 1], "<u4").tobytes() + b"\0" * 12,
        "ASCII list count past its line": b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                          b"property float y\nproperty float z\nelement face 1\n"
                                          b"property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n"
                                          b"0 1 0\n1e30 0 1 2\n",
        "ASCII property missing": b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                  b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                                  b"property uchar flags\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        "mixed polygons truncated": binary_ply(TETRA_V, [[0, 1, 2, 3], [0, 1, 3]] * 50)[:-7],
        "negative count in a later face": binary_ply(TETRA_V, [[0, 1, 2, 3], [0, 1, 3]], count="char")[:-13]
                                          + b"\xfd" + np.array([0, 1, 3], "<i4").tobytes(),
        "short-count lists walking past the end": binary_ply(TETRA_V, [[0, 1, 2, 3], [0, 1, 3]], count="ushort")[:-14]
                                                  + np.array([60000], "<u2").tobytes() + b"\0" * 12,
        "non-finite vertex": binary_ply([[np.nan, 0, 0]] + TETRA_V[1:], TETRA_F),
        "no faces": binary_ply(TETRA_V, [], n_faces=0),
        "no vertices": binary_ply([], TETRA_F, n_vertices=0),
        "no end_header": good[:head - len(b"end_header\n")],
        "header too long": b"ply\nformat ascii 1.0\n" + b"comment x\n" * (MAX_HEADER_BYTES // 10) + good[head - 11:],
        "not a PLY": b"\x00" * 300,
        "unknown format": good.replace(b"binary_little_endian", b"binary_middle_endian", 1),
        "unknown type": good.replace(b"property float x", b"property quad x", 1),
        "float list count": good.replace(b"list uchar int", b"list float int", 1),
        "no x property": good.replace(b"property float x", b"property float w", 1),
        "non-ASCII header": good.replace(b"comment", b"comm\xffnt", 1) if b"comment" in good else b"ply\n\xff",
        "trailing garbage": good + b"\x01\x02\x03\x04",
        "ASCII cut inside the last line": b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                                           b"property float z\nelement face 4\nproperty list uchar int vertex_indices\n"
                                           b"end_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2",
        "ASCII index past": b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                            b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                            b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 99999999999999999999\n",
        "ASCII declares 10^8 vertices": b"ply\nformat ascii 1.0\nelement vertex 100000000\nproperty float x\n"
                                        b"property float y\nproperty float z\nelement face 1\n"
                                        b"property list uchar int vertex_indices\nend_header\n0 0 0\n",
    }
    for declared in (n + 1, n - 1, 10**8, 2 * 10**9, 2**63, 10**30):
        cases[f"lying vertex count {declared}"] = good.replace(f"element vertex {n}\n".encode(),
                                                               f"element vertex {declared}\n".encode(), 1)
    m = len(sdeform.shapes.block(divisions=(8, 4, 4)).faces)
    for declared in (m + 1, m - 1, 10**8, 2 * 10**9, 2**64):
        cases[f"lying face count {declared}"] = good.replace(f"element face {m}\n".encode(),
                                                             f"element face {declared}\n".encode(), 1)
    for percent in range(10, 100):
        cases[f"truncated at {percent}%"] = good[:len(good) * percent // 100]
    return cases


# One interpreter reads the whole family and reports each outcome: a crash (SIGSEGV in a reader)
# would show as a non-zero exit, a huge allocation as the peak memory.
_FAMILY_RUNNER = textwrap.dedent("""
    import json, resource, sys
    import sdeform
    folder = sys.argv[1]
    names = json.load(open(folder + "/names.json"))
    sdeform.load_mesh(folder + "/ok.ply")  # load everything a read needs before measuring
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = {}
    for k, name in enumerate(names):
        try:
            mesh = sdeform.load_mesh(f"{folder}/{k}.ply")
            out[name] = ["loaded", mesh.n_vertices, mesh.n_faces]
        except sdeform.MeshError as exc:
            out[name] = ["MeshError", str(exc)]
        except BaseException as exc:
            out[name] = [type(exc).__name__, str(exc)]
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    print(json.dumps({"results": out, "grown_kb": grown}))
""")


def test_the_malformed_ply_family_raises_mesh_error_in_a_process_that_exits_normally(tmp_path):
    cases = malformed_family()
    (tmp_path / "ok.ply").write_bytes(binary_ply(TETRA_V, TETRA_F))
    for k, data in enumerate(cases.values()):
        (tmp_path / f"{k}.ply").write_bytes(data)
    (tmp_path / "names.json").write_text(json.dumps(list(cases)))
    run = subprocess.run([sys.executable, "-c", _FAMILY_RUNNER, str(tmp_path)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, (run.returncode, run.stderr[-2000:])
    report = json.loads(run.stdout)
    wrong = {name: result for name, result in report["results"].items() if result[0] != "MeshError"}
    assert not wrong, wrong
    for k, (name, result) in enumerate(report["results"].items()):
        assert result[1].startswith(str(tmp_path / f"{k}.ply") + ": "), (name, result)  # names the file
    # Declared counts of up to 10^30 allocate nothing (they took 4.8 GB, or MemoryError, before).
    assert report["grown_kb"] < 100_000, report["grown_kb"]


def test_the_family_covers_what_issue_14_names():
    names = set(malformed_family())
    assert "index past the vertex count" in names and "lying vertex count 100000000" in names
    assert {f"truncated at {p}%" for p in range(10, 100)} <= names


def test_a_truncated_real_scan_is_refused_not_read_in_part(models, tmp_path):
    data = open(models("horse.ply"), "rb").read()
    for fraction in (0.5, 0.9, 0.999):
        path = tmp_path / "horse.ply"
        path.write_bytes(data[:int(len(data) * fraction)])
        with pytest.raises(MeshError, match="truncated"):  # it kept 3,717 of 96,966 faces at half
            sdeform.load_mesh(path)


def test_a_lying_count_is_refused_before_allocating(tmp_path):
    path = tmp_path / "lie.ply"
    path.write_bytes(binary_ply(TETRA_V, TETRA_F, n_vertices=10**8))
    assert path.stat().st_size < 400
    with pytest.raises(MeshError, match=r"declares 100,000,000 vertex records .* only \d+ bytes are left"):
        sdeform.load_mesh(path)


@pytest.mark.parametrize("suffix, text", [
    (".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9223372036854775808\n"),
    (".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9223372036854775809\n"),
    (".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 " + "9" * 400 + "\n"),
    (".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 99999999999999999999 2 3f\n"),  # found by fuzzing: ValueError
    (".off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9223372036854775808\n"),
    (".off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n9223372036854775808 0 1 2\n"),
    (".off", "OFF\n9223372036854775808 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
])
def test_obj_and_off_indices_past_int64_are_out_of_range_not_overflow(tmp_path, suffix, text):
    path = tmp_path / f"big{suffix}"
    path.write_text(text)
    with pytest.raises(MeshError, match=str(path)):  # was OverflowError
        sdeform.load_mesh(path)


# --------------------------------------------------------------------------- only regular files


def test_a_character_device_is_refused_as_a_mesh_and_as_a_session(tmp_path):
    link = tmp_path / "zero.ply"
    link.symlink_to("/dev/zero")  # it filled memory
    with pytest.raises(MeshError, match="character device, not a mesh file"):
        sdeform.load_mesh(link)
    with pytest.raises(MeshError, match="character device"):
        sdeform.load_mesh("/dev/zero")
    with pytest.raises(sdeform.SessionError, match="character device, not a session file"):
        sdeform.open_session("/dev/zero")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this platform")
def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.obj"
    os.mkfifo(fifo)
    code = ("import sys, sdeform\n"
            "for read in (sdeform.load_mesh, sdeform.open_session):\n"
            "    try:\n        read(sys.argv[1])\n    except sdeform.SdeformError as exc:\n        print(exc)\n")
    run = subprocess.run([sys.executable, "-c", code, str(fifo)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr  # it blocked forever
    assert run.stdout.count("is a pipe (FIFO)") == 2, run.stdout


def test_a_folder_is_refused(tmp_path):
    folder = tmp_path / "dir.ply"
    folder.mkdir()
    with pytest.raises(MeshError, match="is a folder"):
        sdeform.load_mesh(folder)


def test_a_file_larger_than_the_limit_is_refused_before_reading(tmp_path, monkeypatch):
    path = tmp_path / "big.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n" + "# padding\n" * 100)
    from sdeform import fileio
    monkeypatch.setattr(fileio, "MAX_FILE_BYTES", 100)
    with pytest.raises(MeshError, match="more than the 100 a mesh file may have"):
        sdeform.load_mesh(path)


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".off", ".stl", ".glb"])
def test_the_built_in_reader_itself_refuses_a_device(tmp_path, suffix):
    """A caller of the hook that skips load_mesh still cannot make a reader read a device."""
    link = tmp_path / f"zero{suffix}"
    link.symlink_to("/dev/zero")
    with pytest.raises(MeshError, match="character device"):
        io_mesh.sdeform_read_mesh(path=str(link))


# --------------------------------------------------------------------------- the own readers read what Open3D read


def test_the_ply_reader_gives_open3d_s_arrays_for_the_horse(models):
    o3d = pytest.importorskip("open3d")
    path = models("horse.ply")
    mesh = sdeform.load_mesh(path)
    theirs = o3d.io.read_triangle_mesh(str(path), enable_post_processing=False)
    assert np.array_equal(mesh.vertices, np.asarray(theirs.vertices))
    assert np.array_equal(mesh.faces, np.asarray(theirs.triangles))


@pytest.mark.parametrize("ascii_", [False, True])
def test_the_ply_reader_reads_open3d_s_files_with_normals_and_colours(tmp_path, ascii_):
    o3d = pytest.importorskip("open3d")
    block = sdeform.shapes.block(divisions=(6, 3, 3))
    tri = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(block.vertices)),
                                    o3d.utility.Vector3iVector(block.faces.astype(np.int32)))
    tri.compute_vertex_normals()
    tri.vertex_colors = o3d.utility.Vector3dVector(np.random.default_rng(0).random((block.n_vertices, 3)))
    path = tmp_path / "block.ply"
    o3d.io.write_triangle_mesh(str(path), tri, write_ascii=ascii_)
    mesh = sdeform.load_mesh(path)
    theirs = o3d.io.read_triangle_mesh(str(path), enable_post_processing=False)
    assert np.array_equal(mesh.vertices, np.asarray(theirs.vertices))
    assert np.array_equal(mesh.faces, np.asarray(theirs.triangles))


@pytest.mark.parametrize("order", ["<", ">"])
@pytest.mark.parametrize("count, index", [("uchar", "int"), ("uchar", "uint"), ("ushort", "int"), ("int", "uint")])
def test_binary_ply_of_either_byte_order_and_any_index_type(tmp_path, order, count, index):
    path = tmp_path / "t.ply"
    path.write_bytes(binary_ply(TETRA_V, TETRA_F, order=order, count=count, index=index,
                                extra_vertex="property float confidence\n"))
    mesh = sdeform.load_mesh(path)
    assert mesh.vertices.tolist() == TETRA_V and mesh.faces.tolist() == TETRA_F


def test_ply_polygons_of_mixed_sizes_are_fan_triangulated_in_file_order(tmp_path):
    vertices = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0], [3, 0.5, 0]]
    polygons = [[0, 1, 2, 3], [1, 4, 5, 2], [4, 6, 5], [0, 1, 2, 3, 4]]
    expected = [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2], [4, 6, 5], [0, 1, 2], [0, 2, 3], [0, 3, 4]]
    binary = tmp_path / "quads.ply"
    binary.write_bytes(binary_ply(vertices, polygons))
    text = tmp_path / "quads_ascii.ply"
    text.write_text("ply\nformat ascii 1.0\nelement vertex 7\nproperty double x\nproperty double y\n"
                    "property double z\nelement face 4\nproperty list uchar int vertex_indices\nend_header\n"
                    + "".join(" ".join(map(str, v)) + "\n" for v in vertices)
                    + "".join(f"{len(p)} " + " ".join(map(str, p)) + "\n" for p in polygons))
    for path in (binary, text):
        mesh = sdeform.load_mesh(path)
        assert mesh.faces.tolist() == expected, path.name
        assert mesh.vertices.tolist() == vertices


def test_ply_elements_before_and_after_the_faces_are_skipped(tmp_path):
    head = ("ply\nformat binary_little_endian 1.0\nelement material 2\nproperty uchar r\nproperty list uchar float k\n"
            "element vertex 4\nproperty double x\nproperty double y\nproperty double z\n"
            "element face 4\nproperty uchar flags\nproperty list uchar int vertex_indices\nproperty float quality\n"
            "element edge 1\nproperty int a\nproperty int b\nend_header\n").encode()
    material = b"\x01\x02" + np.array([0.5, 0.25], "<f4").tobytes() + b"\x03\x00"
    body = np.asarray(TETRA_V, "<f8").tobytes()
    faces = b"".join(b"\x07\x03" + np.asarray(f, "<i4").tobytes() + np.float32(0.5).tobytes() for f in TETRA_F)
    edge = np.array([0, 1], "<i4").tobytes()
    path = tmp_path / "extra.ply"
    path.write_bytes(head + material + body + faces + edge)
    mesh = sdeform.load_mesh(path)
    assert mesh.vertices.tolist() == TETRA_V and mesh.faces.tolist() == TETRA_F


def test_the_stl_reader_gives_open3d_s_welded_mesh(tmp_path):
    o3d = pytest.importorskip("open3d")
    block = sdeform.shapes.block(divisions=(6, 3, 3))
    path = tmp_path / "block.stl"
    io_mesh.write_stl(str(path), block)
    mesh = sdeform.load_mesh(path)
    theirs = o3d.io.read_triangle_mesh(str(path), enable_post_processing=False)
    v, f = io_mesh.weld_coincident(np.asarray(theirs.vertices), np.asarray(theirs.triangles))
    assert np.array_equal(mesh.vertices, v) and np.array_equal(mesh.faces, f)
    assert mesh.n_vertices == block.n_vertices


def test_ascii_stl_is_read_and_a_truncated_one_refused(tmp_path):
    text = "solid t\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {' '.join(map(str, TETRA_V[i]))}\n" for i in f)
        + "endloop\nendfacet\n" for f in TETRA_F) + "endsolid t\n"
    path = tmp_path / "t.stl"
    path.write_text(text)
    assert sdeform.load_mesh(path).n_faces == 4
    path.write_text(text[:text.rindex("vertex")])
    with pytest.raises(MeshError, match="not three per facet"):
        sdeform.load_mesh(path)


@pytest.mark.parametrize("cut", [0.3, 0.7, 0.99])
def test_a_truncated_binary_stl_is_refused(tmp_path, cut):
    block = sdeform.shapes.block(divisions=(4, 2, 2))
    path = tmp_path / "b.stl"
    io_mesh.write_stl(str(path), block)
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * cut)])
    with pytest.raises(MeshError, match="declares .* triangles"):
        sdeform.load_mesh(path)


def test_a_binary_stl_declaring_2_to_the_32_triangles_is_refused(tmp_path):
    path = tmp_path / "lie.stl"
    path.write_bytes(b"\0" * 80 + struct.pack("<I", 2**32 - 1) + b"\0" * 50)
    with pytest.raises(MeshError, match="4,294,967,295 triangles"):
        sdeform.load_mesh(path)


@pytest.mark.parametrize("damage", ["length", "chunk", "buffer", "external"])
def test_inconsistent_glb_files_are_refused_before_assimp_reads_them(tmp_path, damage):
    block = sdeform.shapes.block(divisions=(4, 2, 2))
    path = tmp_path / "b.glb"
    io_mesh.write_glb(str(path), block)
    data = bytearray(path.read_bytes())
    if damage == "length":
        data = data[:len(data) // 2]
    elif damage == "chunk":
        data[12:16] = struct.pack("<I", 10**9)
    else:
        size = struct.unpack("<I", data[12:16])[0]
        gltf = json.loads(bytes(data[20:20 + size]))
        if damage == "buffer":
            gltf["buffers"][0]["byteLength"] = 10**9
        else:
            gltf["buffers"][0]["uri"] = "../../etc/passwd"
        text = json.dumps(gltf).encode()
        text += b" " * (-len(text) % 4)
        rest = bytes(data[20 + size:])
        data = bytearray(b"glTF" + struct.pack("<II", 2, 12 + 8 + len(text) + len(rest))
                         + struct.pack("<I", len(text)) + b"JSON" + text + rest)
    path.write_bytes(bytes(data))
    with pytest.raises(MeshError, match=str(path)):
        sdeform.load_mesh(path)


def _ascii_ply(vertices, polygons) -> bytes:
    return ("ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\nproperty float z\n"
            "element face %d\nproperty list uchar int vertex_indices\nend_header\n" % (len(vertices), len(polygons))
            + "".join(" ".join(map(str, v)) + "\n" for v in vertices)
            + "".join(f"{len(p)} " + " ".join(map(str, p)) + "\n" for p in polygons)).encode()


@pytest.mark.parametrize("kind", ["binary", "binary polygons", "ascii"])
def test_random_damage_to_a_ply_is_a_mesh_error_or_a_valid_mesh(tmp_path, kind):
    """Seeded byte flips, insertions, deletions and cuts: nothing escapes but MeshError."""
    if kind == "binary":
        good = binary_ply(TETRA_V, TETRA_F)
    elif kind == "binary polygons":
        good = binary_ply(TETRA_V + [[1, 1, 1]], [[0, 1, 2, 3], [1, 2, 4], [0, 1, 4, 3, 2]], count="ushort")
    else:
        good = _ascii_ply(TETRA_V, [[0, 1, 2, 3], [1, 2, 3]])
    rng = np.random.default_rng(14)
    path = tmp_path / "damaged.ply"
    outcomes = {"MeshError": 0, "loaded": 0}
    for _ in range(400):
        data = bytearray(good)
        for _ in range(int(rng.integers(1, 4))):
            at = int(rng.integers(0, max(len(data), 1)))
            action = rng.integers(0, 4)
            if action == 0:
                data[at] = int(rng.integers(0, 256))
            elif action == 1:
                data.insert(at, int(rng.choice([ord("0"), ord(" "), ord("\n"), 0xFF, 3])))
            elif action == 2:
                del data[at:at + 1]
            else:
                del data[at + 1:]
        path.write_bytes(bytes(data))
        try:
            mesh = sdeform.load_mesh(path)
        except MeshError as exc:
            assert str(exc).startswith(str(path)), exc
            outcomes["MeshError"] += 1
        else:
            assert mesh.faces.max() < mesh.n_vertices
            outcomes["loaded"] += 1
    assert outcomes["MeshError"] > 100, outcomes
