"""A real client reads our exports: Blender 5.0 as a Python module (bpy) opens the posed OBJ and glTF.

bpy is about 1 GB and must live in its own virtual environment; point
SDEFORM_BLENDER_PYTHON at that environment's python (for example
``python3 -m venv /work/bpy-venv && /work/bpy-venv/bin/pip install bpy==5.0.1``,
then ``SDEFORM_BLENDER_PYTHON=/work/bpy-venv/bin/python``). Without it these
tests skip with that reason.
"""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pytest

import sdeform
from sdeform_test_support import model_path

from test_export_attributes import bent, textured_obj

BLENDER = os.environ.get("SDEFORM_BLENDER_PYTHON")

pytestmark = pytest.mark.skipif(
    not BLENDER or not os.path.exists(BLENDER),
    reason="Blender as a module is not configured: set SDEFORM_BLENDER_PYTHON to a python with bpy==5.0.1 "
           "installed (a separate venv, about 1 GB)")

SCRIPT = r"""
import json, sys
import bpy
import numpy as np

path = sys.argv[1]
bpy.ops.wm.read_factory_settings(use_empty=True)
if path.endswith(".obj"):
    bpy.ops.wm.obj_import(filepath=path)
else:
    bpy.ops.import_scene.gltf(filepath=path)
meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
out = []
for o in meshes:
    m = o.data
    n = len(m.vertices)
    co = np.empty(n * 3); m.vertices.foreach_get("co", co)
    world = np.array(o.matrix_world)
    co = co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]
    loops = np.empty(len(m.loops), dtype=np.int64); m.loops.foreach_get("vertex_index", loops)
    sizes = np.empty(len(m.polygons), dtype=np.int64); m.polygons.foreach_get("loop_total", sizes)
    uv_layers = {}
    for layer in m.uv_layers:
        uv = np.empty(len(m.loops) * 2); layer.data.foreach_get("uv", uv)
        uv_layers[layer.name] = uv.tolist()
    normals = np.empty(len(m.loops) * 3); m.corner_normals.foreach_get("vector", normals) \
        if hasattr(m, "corner_normals") else None
    materials = []
    for mat in m.materials:
        if mat is None:
            continue
        images = [node.image for node in (mat.node_tree.nodes if mat.node_tree else []) if node.type == "TEX_IMAGE"]
        materials.append({"name": mat.name, "images": [list(im.size) for im in images if im is not None]})
    out.append({"vertices": co.tolist(), "loops": loops.tolist(), "sizes": sizes.tolist(), "uv": uv_layers,
                "normals": normals.tolist(), "materials": materials})
print("RESULT " + json.dumps(out))
"""


def blender_read(path) -> list:
    done = subprocess.run([BLENDER, "-c", SCRIPT, str(path)], capture_output=True, text=True, timeout=600)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert done.returncode == 0 and lines, done.stderr[-2000:]
    return json.loads(lines[-1][7:])


def z_up(points) -> np.ndarray:
    """Our Y-up coordinates as Blender's importers turn them (Y up to Z up): (x, y, z) -> (x, -z, y)."""
    p = np.asarray(points)
    return np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)


def test_blender_reads_the_posed_spot_obj_with_its_uv_layer(tmp_path):
    mesh = sdeform.load_mesh(model_path("spot.obj"))
    doc = bent(mesh)
    out = tmp_path / "spot.obj"
    doc.export_mesh(out)
    [got] = blender_read(out)
    att = mesh.attributes
    assert len(got["vertices"]) == 2930 and len(got["sizes"]) == 5856 and len(got["loops"]) == 3 * 5856
    np.testing.assert_array_equal(got["loops"], att.corners)  # corners in file order
    np.testing.assert_allclose(got["vertices"], z_up(doc.positions), atol=1e-5 * mesh.radius)
    [uv] = got["uv"].values()
    uv = np.array(uv).reshape(-1, 2)
    expected = att.texcoords.values[att.texcoords.index]
    np.testing.assert_allclose(uv, expected, atol=1e-6)
    assert np.unique(np.stack([att.corners, att.texcoords.index], 1), axis=0).shape[0] == 3225


def test_blender_reads_the_posed_beast_obj_with_its_quads(tmp_path):
    mesh = sdeform.load_mesh(model_path("beast.obj"))
    out = tmp_path / "beast.obj"
    bent(mesh, 30).export_mesh(out)
    [got] = blender_read(out)
    sizes = np.array(got["sizes"])
    assert (sizes == 4).sum() == 32228 and (sizes == 3).sum() == 124 and (sizes > 4).sum() == 12
    assert len(got["vertices"]) == mesh.n_vertices


def test_blender_reads_our_glb_and_gltf_with_normals_uvs_and_the_textured_material(tmp_path):
    mesh = sdeform.load_mesh(textured_obj(tmp_path))
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=[(-0.5, 0.5, 0), (2, 0.5, 0), (4.5, 0.5, 0)])[0]
    doc.move_control_points(cid, {2: (4.0, 2.5, 0.0)})
    for suffix in (".glb", ".gltf"):
        out = tmp_path / f"strip{suffix}"
        doc.export_mesh(out)
        ours = sdeform.load_mesh(out)
        [got] = blender_read(out)
        att = ours.attributes
        assert len(got["sizes"]) == mesh.n_faces and len(got["loops"]) == 3 * mesh.n_faces
        # Blender keeps the glTF vertices (split at UV and normal seams): as many as our accessor holds
        assert len(got["vertices"]) == len(att.texcoords.values)
        [uv] = got["uv"].values()
        uv = np.array(uv).reshape(-1, 2)
        corner_uv = att.texcoords.values[att.texcoords.index]  # per corner of our triangles, in order
        np.testing.assert_allclose(uv, corner_uv, atol=1e-6)
        normals = np.array(got["normals"]).reshape(-1, 3)
        np.testing.assert_allclose(normals, z_up(att.normals.values[att.normals.index]), atol=1e-4)
        names = {m["name"]: m["images"] for m in got["materials"]}
        assert names.keys() == {"skin", "plain"} and names["skin"] == [[2, 2]] and names["plain"] == []


EXPORT_SCRIPT = r"""
import json, sys
import bpy
import numpy as np

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12)
obj = bpy.context.active_object
bpy.ops.object.shade_smooth()
m = obj.data
uv = np.empty(len(m.loops) * 2); m.uv_layers.active.data.foreach_get("uv", uv)
loops = np.empty(len(m.loops), dtype=np.int64); m.loops.foreach_get("vertex_index", loops)
co = np.empty(len(m.vertices) * 3); m.vertices.foreach_get("co", co)
bpy.ops.export_scene.gltf(filepath=sys.argv[1], export_format="GLB", export_normals=True, export_texcoords=True)
print("RESULT " + json.dumps({"vertices": co.tolist(), "loops": loops.tolist(), "uv": uv.tolist(),
                              "polygons": len(m.polygons)}))
"""


def test_we_read_a_glb_that_blender_writes(tmp_path):
    """Blender's own glTF export of a UV sphere (quads, triangles at the poles, a UV seam): our reader welds
    it back to Blender's vertices and keeps every corner's UV."""
    out = tmp_path / "sphere.glb"
    done = subprocess.run([BLENDER, "-c", EXPORT_SCRIPT, str(out)], capture_output=True, text=True, timeout=600)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert done.returncode == 0 and lines, done.stderr[-2000:]
    blender = json.loads(lines[-1][7:])
    mesh = sdeform.load_mesh(out)
    # Blender writes Y-up: (x, y, z) in Blender is (x, z, -y) in the file
    ours = np.array(blender["vertices"]).reshape(-1, 3)
    ours = np.stack([ours[:, 0], ours[:, 2], -ours[:, 1]], 1).astype(np.float32).astype(np.float64)
    assert mesh.n_vertices == len(ours)
    # the same points (in another order): match each of ours to Blender's
    order = np.lexsort(mesh.vertices.T)
    np.testing.assert_array_equal(mesh.vertices[order], ours[np.lexsort(ours.T)])
    assert mesh.attributes.normals is not None and mesh.attributes.texcoords is not None
    # every corner's UV is one of Blender's UVs at that vertex
    uv = np.array(blender["uv"]).reshape(-1, 2)
    at_vertex = {}
    for v, (a, b) in zip(blender["loops"], uv.astype(np.float32).tolist()):
        at_vertex.setdefault(tuple(ours[v]), set()).add((a, b))
    att = mesh.attributes
    corner_uv = att.texcoords.values[att.texcoords.index]
    for c, v in enumerate(att.corners.tolist()):
        assert tuple(np.float32(corner_uv[c]).tolist()) in at_vertex[tuple(mesh.vertices[v])]
