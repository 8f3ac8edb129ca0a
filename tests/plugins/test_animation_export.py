"""Exporting keyed animations (issue 16): PC2 point caches with their rest mesh, glTF morph targets
(per key, or baked per frame) with an animation of their weights, numbered mesh sequences; progress,
refusals and atomic writes; the CLI verb. docs/animation.md.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import numpy as np
import pytest

import sdeform
from sdeform.errors import KeyframeError, MeshError
from sdeform.shapes import block
from sdeform_builtins.formats import gltf as gltf_format
from sdeform_builtins.formats.mesh_files import gltf_normals
from sdeform_builtins.formats.point_cache import read_pc2
from sdeform_test_support import model_path
from test_export_gltf_valid import NODE_SCRIPT, VALIDATOR, structural_problems

MESH = block(size=(4.0, 1.0, 1.0), divisions=(24, 6, 6))
AXIS = [[-2.0, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]]


def animated(mesh=MESH, axis=AXIS):
    """Keys at 0 (rest), 0.5 (bent up, twisted) and 1.25 s (bent down, thicker) of one curve."""
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=axis)[0]
    lo, hi = np.array(axis[0], float), np.array(axis[-1], float)
    length = np.linalg.norm(hi - lo)
    up = np.cross(hi - lo, [0, 0, 1.0])
    up = up / np.linalg.norm(up) if np.linalg.norm(up) > 1e-9 else np.array([0, 1.0, 0])
    doc.set_key(0)
    doc.move_control_points(cid, {len(axis) - 1: hi + 0.25 * length * up})
    doc.set_twist(cid, len(axis) - 1, 0.8)
    doc.set_key(0.5)
    doc.move_control_points(cid, {len(axis) - 1: hi - 0.2 * length * up})
    doc.set_scale(cid, 1, 1.4)
    doc.set_key(1.25)
    return doc


def read_accessor(document: dict, buffer: bytes, index: int) -> np.ndarray:
    a = document["accessors"][index]
    view = document["bufferViews"][a["bufferView"]]
    width = {"SCALAR": 1, "VEC3": 3}[a["type"]]
    dtype = {5126: "<f4", 5125: "<u4"}[a["componentType"]]
    values = np.frombuffer(buffer, dtype, a["count"] * width, view.get("byteOffset", 0) + a.get("byteOffset", 0))
    return values.reshape(a["count"], width) if width > 1 else values


def read_glb(path):
    document, binary = gltf_format.gltf_container(path.read_bytes(), str(path))
    return document, binary


# --------------------------------------------------------------------------- PC2


def test_the_pc2_cache_holds_every_frame_and_its_rest_mesh(tmp_path):
    doc = animated()
    calls = []
    written = doc.export_animation(tmp_path / "walk.pc2", fps=8, progress=lambda done, total: calls.append((done, total)))
    assert written == [str(tmp_path / "walk.pc2"), str(tmp_path / "walk.obj")]
    cache = read_pc2(tmp_path / "walk.pc2")
    assert (cache.n_frames, cache.n_points, cache.start_frame, cache.sample_rate) == (11, MESH.n_vertices, 0.0, 1.0)
    radius = MESH.radius
    for frame in range(11):  # the key frames 0, 4 and 10 and every in-between
        np.testing.assert_allclose(cache.positions[frame], doc.positions_at(frame / 8), atol=1e-6 * radius)
    assert np.abs(cache.positions[4] - cache.positions[0]).max() > 0.1 * radius  # it moves
    assert calls == [(i, 11) for i in range(12)]
    rest = sdeform.load_mesh(tmp_path / "walk.obj")
    assert np.array_equal(rest.vertices, MESH.vertices) and np.array_equal(rest.faces, MESH.faces)


def test_a_pc2_range_starts_at_its_first_frame(tmp_path):
    doc = animated()
    doc.export_animation(tmp_path / "part.pc2", fps=10, start=0.45, end=1.0)
    cache = read_pc2(tmp_path / "part.pc2")
    assert cache.start_frame == 5.0 and cache.n_frames == 6  # frames 5..10
    np.testing.assert_allclose(cache.positions[0], doc.positions_at(0.5), atol=1e-6 * MESH.radius)


@pytest.mark.parametrize("damage, message", [
    (lambda b: b[:20], "32-byte header"), (lambda b: b"POINTCACHE3\0" + b[12:], "not a PC2"),
    (lambda b: b[:-4], "need"), (lambda b: b[:12] + (2).to_bytes(4, "little") + b[16:], "version 2"),
])
def test_the_pc2_reader_refuses_broken_files(tmp_path, damage, message):
    doc = animated()
    doc.export_animation(tmp_path / "a.pc2", fps=4)
    (tmp_path / "b.pc2").write_bytes(damage((tmp_path / "a.pc2").read_bytes()))
    with pytest.raises(MeshError, match=message):
        read_pc2(tmp_path / "b.pc2")


def test_a_failed_export_leaves_the_old_file_as_it_was(tmp_path):
    doc = animated()
    path = tmp_path / "a.pc2"
    path.write_bytes(b"the old file")

    def interrupt(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        doc.export_animation(path, fps=8, progress=interrupt)
    assert path.read_bytes() == b"the old file" and sorted(os.listdir(tmp_path)) == ["a.pc2"]


# --------------------------------------------------------------------------- sequences


def test_a_sequence_writes_one_numbered_mesh_per_frame(tmp_path):
    doc = animated()
    paths = doc.export_animation(tmp_path / "pose_###.obj", fps=4)
    assert [os.path.basename(p) for p in paths] == [f"pose_{k:03d}.obj" for k in range(6)]
    for k, path in enumerate(paths):
        assert sdeform.load_mesh(path).vertices.tobytes() == doc.positions_at(k / 4).tobytes()
    paths = doc.export_animation(tmp_path / "pose.ply", fps=2, start=0.5)
    assert [os.path.basename(p) for p in paths] == ["pose_0001.ply", "pose_0002.ply"]
    np.testing.assert_array_equal(sdeform.load_mesh(paths[1]).vertices, doc.positions_at(1.0))


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(fps=0), KeyframeError, "fps must be"), (dict(fps=True), KeyframeError, "fps must be"),
    (dict(fps=5000), KeyframeError, "fps must be"), (dict(start=2.0, end=1.0), KeyframeError, "before the start"),
    (dict(end=float("nan")), KeyframeError, "end time"), (dict(start=0.01, end=0.02), KeyframeError, "no frame"),
    (dict(fps=1000, end=200.0), KeyframeError, "at most 100000"), (dict(baked=1), KeyframeError, "baked"),
    (dict(progress=3), KeyframeError, "progress"), (dict(rest_path="r.obj"), MeshError, "only beside a .pc2"),
])
def test_bad_export_arguments_are_refused_before_anything_is_written(tmp_path, kwargs, error, message):
    doc = animated()
    with pytest.raises(error, match=message):
        doc.export_animation(tmp_path / "a.glb", **kwargs)
    assert os.listdir(tmp_path) == []


def test_an_animation_needs_keys_and_a_format(tmp_path):
    doc = sdeform.Document(MESH)
    with pytest.raises(KeyframeError, match="no keys"):
        doc.export_animation(tmp_path / "a.pc2")
    with pytest.raises(MeshError, match="not '.xyz'"):
        animated().export_animation(tmp_path / "a.xyz")
    with pytest.raises(MeshError, match="over the point cache"):
        animated().export_animation(tmp_path / "a.pc2", rest_path=tmp_path / "a.pc2")
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- glTF


def check_morph_targets(doc, path, baked: bool) -> dict:
    """base + target equals the pose of each key (or frame), per glTF vertex; returns the document."""
    document, binary = read_glb(path) if path.suffix == ".glb" else (json.loads(path.read_text()), None)
    if binary is None:
        import base64

        binary = base64.b64decode(document["buffers"][0]["uri"].split(",", 1)[1])
    layout = gltf_format.gltf_layout(doc.mesh)
    primitive = document["meshes"][0]["primitives"][0]
    base = read_accessor(document, binary, primitive["attributes"]["POSITION"]).astype(np.float64)
    times = sorted(doc.keys) if not baked else [f / 8 for f in range(11)]
    assert len(primitive["targets"]) == len(times)
    for t, target in zip(times, primitive["targets"]):
        moved = base + read_accessor(document, binary, target["POSITION"])
        np.testing.assert_allclose(moved, doc.positions_at(t)[layout.vertex], atol=1e-6 * doc.mesh.radius)
    animation = document["animations"][0]
    sampler = animation["samplers"][0]
    assert animation["channels"][0]["target"] == {"node": 0, "path": "weights"}
    inputs = read_accessor(document, binary, sampler["input"])
    weights = read_accessor(document, binary, sampler["output"]).reshape(len(inputs), len(times))
    for k, t in enumerate(times):  # at each key's (frame's) time its target has weight 1, the others 0
        row = int(np.argmin(np.abs(inputs - t)))
        assert abs(inputs[row] - t) < 1e-6 and np.array_equal(weights[row], np.eye(len(times))[k])
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)
    return document


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
@pytest.mark.parametrize("baked", [False, True])
def test_gltf_morph_targets_plus_the_base_are_each_key_or_frame(tmp_path, suffix, baked):
    doc = animated()
    path = tmp_path / f"a{suffix}"
    doc.export_animation(path, fps=8, baked=baked)
    document = check_morph_targets(doc, path, baked)
    names = document["meshes"][0]["extras"]["targetNames"]
    assert names == (["key 0 s", "key 0.5 s", "key 1.25 s"] if not baked else [f"frame {k}" for k in range(11)])
    assert structural_problems(path) == []
    assert sdeform.load_mesh(path).n_vertices == MESH.n_vertices  # our reader reads the base mesh


def test_key_morph_targets_carry_the_posed_normals_too(tmp_path):
    doc = animated()
    doc.export_animation(tmp_path / "a.glb", fps=8)
    document, binary = read_glb(tmp_path / "a.glb")
    primitive = document["meshes"][0]["primitives"][0]
    normals = read_accessor(document, binary, primitive["attributes"]["NORMAL"]).astype(np.float64)
    bent = normals + read_accessor(document, binary, primitive["targets"][1]["NORMAL"])
    np.testing.assert_allclose(np.linalg.norm(bent, axis=1), 1.0, atol=1e-5)
    assert np.abs(bent - normals).max() > 0.1  # the bend turns them
    posed = doc.mesh_at(0.5)  # key 1: the normals of the posed mesh
    carried = gltf_normals(posed, gltf_format.gltf_layout(posed))
    np.testing.assert_allclose(bent, carried, atol=1e-6)


def animated_spot(name: str = "spot.obj"):
    """spot.obj (UV seams) keyed like :func:`animated`, along its longest side (skips without the models)."""
    mesh = sdeform.load_mesh(model_path(name))
    v = mesh.vertices
    ax = int(np.argmax(np.ptp(v, axis=0)))
    axis = np.tile((v.min(0) + v.max(0)) / 2, (4, 1))
    axis[:, ax] = np.linspace(v[:, ax].min() - 1e-3, v[:, ax].max() + 1e-3, 4)
    return animated(mesh, axis.tolist())


def test_spot_keeps_its_seams_and_uvs_in_an_animated_glb(tmp_path):
    doc = animated_spot()
    doc.export_animation(tmp_path / "spot.glb", fps=8)
    document = check_morph_targets(doc, tmp_path / "spot.glb", baked=False)
    assert "TEXCOORD_0" in document["meshes"][0]["primitives"][0]["attributes"]
    assert structural_problems(tmp_path / "spot.glb") == []


def test_the_file_normals_of_horse_are_carried_into_the_key_targets(tmp_path):
    doc = animated_spot("horse.ply")
    assert doc.mesh.attributes.normals is not None  # horse.ply has its own per-vertex normals
    doc.export_animation(tmp_path / "horse.glb", fps=8)
    document, binary = read_glb(tmp_path / "horse.glb")
    primitive = document["meshes"][0]["primitives"][0]
    bent = read_accessor(document, binary, primitive["attributes"]["NORMAL"]).astype(np.float64) + \
        read_accessor(document, binary, primitive["targets"][1]["NORMAL"])
    posed = doc.mesh_at(0.5)
    np.testing.assert_allclose(bent, gltf_normals(posed, gltf_format.gltf_layout(posed)), atol=1e-6)
    assert np.abs(bent - gltf_normals(doc.mesh, gltf_format.gltf_layout(doc.mesh))).max() > 0.1


def test_a_baked_gltf_is_limited_to_what_it_can_hold(tmp_path):
    doc = animated()
    with pytest.raises(MeshError, match="at most 1000 frames"):
        doc.export_animation(tmp_path / "a.glb", fps=1000, baked=True)
    assert os.listdir(tmp_path) == []


@pytest.mark.skipif(not VALIDATOR or not shutil.which("node"),
                    reason="the Khronos glTF validator is not configured: npm install --prefix DIR gltf-validator "
                           "and set SDEFORM_GLTF_VALIDATOR=DIR (needs node)")
@pytest.mark.parametrize("baked", [False, True])
def test_animated_gltf_passes_the_khronos_validator(tmp_path, baked):
    script = tmp_path / "validate.js"
    script.write_text(NODE_SCRIPT)
    cases = [("block", animated(), suffix) for suffix in (".glb", ".gltf")]
    if os.path.exists(os.path.join(os.environ.get("SDEFORM_MODELS", ""), "spot.obj")):
        cases.append(("spot", animated_spot(), ".glb"))  # UV seams, a material
    for name, doc, suffix in cases:
        path = tmp_path / f"{name}{suffix}"
        doc.export_animation(path, fps=8, baked=baked)
        done = subprocess.run(["node", str(script), VALIDATOR, str(path)], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        report = json.loads(done.stdout)
        assert report["numErrors"] == 0 and report["numWarnings"] == 0, (path.name, report["messages"][:5])


# --------------------------------------------------------------------------- the command line


def test_the_cli_exports_an_animation_and_refuses_bad_requests(tmp_path, capsys):
    from sdeform_apps.cli import main

    animated().save(tmp_path / "walk.sdeform")
    assert main(["export-animation", str(tmp_path / "walk.sdeform"), str(tmp_path / "walk.pc2"), "--fps", "8"]) == 0
    out = capsys.readouterr().out
    assert "walk.pc2" in out and "walk.obj" in out and "keys at 0, 0.5, 1.25 s" in out
    assert read_pc2(tmp_path / "walk.pc2").n_frames == 11
    assert main(["export-animation", str(tmp_path / "walk.sdeform"), str(tmp_path / "w.glb"), "--baked",
                 "--start", "0.5", "--end", "1"]) == 0
    assert main(["info", str(tmp_path / "walk.sdeform")]) == 0
    assert "keys      3 at 0, 0.5, 1.25 s" in capsys.readouterr().out
    assert main(["export-animation", str(tmp_path / "walk.sdeform"), str(tmp_path / "w.glb"), "--fps", "-1"]) == 1
    assert "sdeform: error: fps must be" in capsys.readouterr().err
    assert main(["export-animation", str(tmp_path / "walk.sdeform"), str(tmp_path / "w.abc")]) == 1
    assert "an animation (.glb, .gltf, .pc2) or a numbered sequence of .obj, .off, .ply, .stl" in capsys.readouterr().err
    assert main(["plugins"]) == 0
    listed = [line.split()[:3] for line in capsys.readouterr().out.splitlines() if line.startswith("animation")]
    assert listed == [["animation", s, "io_animation"] for s in (".glb", ".gltf", ".pc2")]
