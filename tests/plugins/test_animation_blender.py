"""Blender reads our animations (issue 16): Blender 5.0 as a Python module imports the animated glTF
with one shape key per key and an action of their values, and a Mesh Cache modifier on the rest mesh
plays our PC2; at each frame the evaluated mesh is sdeform's pose there (within 1e-5 of the mesh's
radius). Blender runs in a subprocess: point SDEFORM_BLENDER_PYTHON at a python with bpy==5.0.1
(``python3 -m venv /work/bpy-venv && /work/bpy-venv/bin/pip install bpy==5.0.1``); without it
these tests skip with that reason. docs/animation.md says how to open the files in Blender.
"""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pytest

import sdeform
from sdeform_builtins.formats import gltf as gltf_format
from test_animation_export import animated, animated_spot
from test_export_blender import BLENDER, z_up

pytestmark = pytest.mark.skipif(
    not BLENDER or not os.path.exists(BLENDER),
    reason="Blender as a module is not configured: set SDEFORM_BLENDER_PYTHON to a python with bpy==5.0.1 "
           "installed (a separate venv, about 1 GB)")

FPS = 24

SCRIPT = r"""
import json, sys
import bpy
import numpy as np

mode, path, fps = sys.argv[1], sys.argv[2], int(sys.argv[3])
frames = json.loads(sys.argv[4])
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = fps
if mode == "gltf":
    bpy.ops.import_scene.gltf(filepath=path)
else:  # the rest mesh, then a Mesh Cache modifier reading the PC2 as docs/animation.md says
    bpy.ops.wm.obj_import(filepath=sys.argv[5])
obj = next(o for o in scene.objects if o.type == "MESH")
out = {"frames": {}}
if mode == "gltf":
    keys = obj.data.shape_keys
    out["shape_keys"] = [k.name for k in keys.key_blocks]
    action = keys.animation_data.action if keys.animation_data else None
    out["action"] = action.name if action else None
    fcurves = []
    if action is not None:
        channelbag = None
        try:
            from bpy_extras import anim_utils
            channelbag = anim_utils.action_get_channelbag_for_slot(action, keys.animation_data.action_slot)
        except Exception:
            pass
        curves = channelbag.fcurves if channelbag is not None else getattr(action, "fcurves", [])
        fcurves = [{"path": c.data_path, "keys": [list(p.co) for p in c.keyframe_points]} for c in curves]
    out["fcurves"] = fcurves
else:
    mod = obj.modifiers.new("sdeform", "MESH_CACHE")
    mod.cache_format = "PC2"
    mod.filepath = path  # its axes left as they are: the OBJ importer turns the object, not its data
    mod.frame_start = float(sys.argv[6])
for f in frames:
    scene.frame_set(f)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    world = np.array(evaluated.matrix_world)
    out["frames"][str(f)] = (co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]).tolist()
    evaluated.to_mesh_clear()
print("RESULT " + json.dumps(out))
"""


def run_blender(*args) -> dict:
    done = subprocess.run([BLENDER, "-c", SCRIPT, *map(str, args)], capture_output=True, text=True, timeout=900)
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert done.returncode == 0 and lines, (done.stdout[-2000:], done.stderr[-2000:])
    return json.loads(lines[-1][7:])


def test_blender_imports_the_glb_with_a_shape_key_per_key_and_their_action(tmp_path):
    doc = animated()
    path = tmp_path / "walk.glb"
    doc.export_animation(path, fps=FPS)
    key_frames = [round(t * FPS) for t in doc.keys]  # 0, 12, 30
    got = run_blender("gltf", path, FPS, json.dumps(key_frames + [6]))
    assert got["shape_keys"][1:] == ["key 0 s", "key 0.5 s", "key 1.25 s"]  # after Blender's Basis
    assert got["action"] and len(got["fcurves"]) == 3
    layout = gltf_format.gltf_layout(doc.mesh)
    radius = doc.mesh.radius
    for frame in key_frames:
        expected = z_up(doc.positions_at(frame / FPS)[layout.vertex])
        np.testing.assert_allclose(np.array(got["frames"][str(frame)]), expected, atol=1e-5 * radius)
    # between keys the file blends the key shapes with the keys' timing (docs/animation.md)
    w = sdeform.keyframes.track_weights(np.array(list(doc.keys)), 6 / FPS)
    blend = sum(wk * doc.positions_at(t) for wk, t in zip(w, doc.keys))
    np.testing.assert_allclose(np.array(got["frames"]["6"]), z_up(blend[layout.vertex]), atol=1e-5 * radius)


def test_blender_plays_a_baked_glb_exactly_at_every_frame(tmp_path):
    doc = animated()
    path = tmp_path / "baked.glb"
    doc.export_animation(path, fps=FPS, baked=True, end=0.5)
    frames = list(range(13))
    got = run_blender("gltf", path, FPS, json.dumps(frames))
    assert len(got["shape_keys"]) == 1 + 13
    layout = gltf_format.gltf_layout(doc.mesh)
    for frame in frames:
        np.testing.assert_allclose(np.array(got["frames"][str(frame)]), z_up(doc.positions_at(frame / FPS)[layout.vertex]),
                                   atol=1e-5 * doc.mesh.radius)


@pytest.mark.parametrize("start", [0.0, 0.5])
def test_blender_mesh_cache_plays_our_pc2_on_the_rest_mesh(tmp_path, start):
    doc = animated()
    written = doc.export_animation(tmp_path / "walk.pc2", fps=FPS, start=start)
    first = round(start * FPS)
    frames = list(range(first, round(1.25 * FPS) + 1, 3)) + [round(1.25 * FPS), round(1.25 * FPS) + 10]
    got = run_blender("pc2", written[0], FPS, json.dumps(frames), written[1], first)
    for frame in frames:
        expected = doc.positions_at(min(frame, round(1.25 * FPS)) / FPS)  # held after the last frame
        np.testing.assert_allclose(np.array(got["frames"][str(frame)]), z_up(expected), atol=1e-5 * doc.mesh.radius)


def test_blender_mesh_cache_plays_spot_with_its_uv_seams(tmp_path):
    doc = animated_spot()
    mesh = doc.mesh
    written = doc.export_animation(tmp_path / "spot.pc2", fps=FPS)
    frames = [0, 12, 30]
    got = run_blender("pc2", written[0], FPS, json.dumps(frames), written[1], 0)
    for frame in frames:
        np.testing.assert_allclose(np.array(got["frames"][str(frame)]), z_up(doc.positions_at(frame / FPS)),
                                   atol=1e-5 * mesh.radius)
