"""Our glTF exports are valid glTF 2.0: the Khronos glTF validator when it is installed, and always a
structural check of the spec's required fields and of every buffer bound.

The validator is the npm package ``gltf-validator`` (JavaScript, run with node):
``npm install --prefix DIR gltf-validator`` and set ``SDEFORM_GLTF_VALIDATOR=DIR``;
without it the validator test skips with that reason (the structural check still runs).
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess

import numpy as np
import pytest

import sdeform
from sdeform_test_support import model_path
from test_export_attributes import bent, coloured_ply, textured_obj

VALIDATOR = os.environ.get("SDEFORM_GLTF_VALIDATOR")

NODE_SCRIPT = r"""
const fs = require("fs"), path = require("path");
const validator = require(path.join(process.argv[2], "node_modules", "gltf-validator"));
const file = process.argv[3];
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {uri: path.basename(file)})
  .then((report) => console.log(JSON.stringify(report.issues)))
  .catch((error) => { console.error("Validation failed: " + error); process.exit(2); });
"""


def exports(tmp_path) -> list:
    """Posed exports of spot (UVs), the textured strip (two materials, one texture) and a coloured PLY."""
    out = []
    spot = bent(sdeform.load_mesh(model_path("spot.obj")))
    strip = bent(sdeform.load_mesh(textured_obj(tmp_path)), 20)
    coloured_ply(tmp_path / "c.ply")
    ply = sdeform.Document(sdeform.load_mesh(tmp_path / "c.ply"))
    for name, doc in (("spot", spot), ("strip", strip), ("coloured", ply)):
        for suffix in (".glb", ".gltf"):
            path = tmp_path / f"{name}{suffix}"
            doc.export_mesh(path)
            out.append(path)
    return out


_COMPONENT_SIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def structural_problems(path) -> list[str]:
    """What in the file breaks the glTF 2.0 spec's required fields, alignment or bounds (empty: none)."""
    data = path.read_bytes()
    problems = []
    if data[:4] == b"glTF":
        version, length = struct.unpack("<II", data[4:12])
        problems += [] if version == 2 and length == len(data) else ["GLB header"]
        json_length, kind = struct.unpack("<II", data[12:20])
        problems += [] if kind == 0x4E4F534A and json_length % 4 == 0 else ["JSON chunk"]
        document = json.loads(data[20:20 + json_length])
        rest = data[20 + json_length:]
        bin_length, kind = struct.unpack("<II", rest[:8])
        problems += [] if kind == 0x004E4942 and bin_length % 4 == 0 and 8 + bin_length == len(rest) else ["BIN chunk"]
        buffers = [rest[8:8 + bin_length]]
    else:
        import base64

        document = json.loads(data)
        buffers = [base64.b64decode(b["uri"].split(",", 1)[1]) for b in document["buffers"]]
    if document.get("asset", {}).get("version") != "2.0":
        problems.append("asset.version")
    for k, b in enumerate(document["buffers"]):
        if not isinstance(b.get("byteLength"), int) or b["byteLength"] > len(buffers[k]):
            problems.append(f"buffer {k} byteLength")
    for k, view in enumerate(document["bufferViews"]):
        end = view.get("byteOffset", 0) + view["byteLength"]
        if view["buffer"] >= len(buffers) or end > document["buffers"][view["buffer"]]["byteLength"]:
            problems.append(f"bufferView {k} out of its buffer")
    for k, a in enumerate(document["accessors"]):
        if a.get("componentType") not in _COMPONENT_SIZE or a.get("type") not in _WIDTH or a.get("count", 0) < 1:
            problems.append(f"accessor {k} required fields")
            continue
        view = document["bufferViews"][a["bufferView"]]
        size = _COMPONENT_SIZE[a["componentType"]]
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        if start % size:
            problems.append(f"accessor {k} misaligned")
        if a.get("byteOffset", 0) + a["count"] * size * _WIDTH[a["type"]] > view["byteLength"]:
            problems.append(f"accessor {k} out of its bufferView")
    for m, mesh in enumerate(document["meshes"]):
        for p, prim in enumerate(mesh["primitives"]):
            position = document["accessors"][prim["attributes"]["POSITION"]]
            if "min" not in position or "max" not in position:
                problems.append(f"mesh {m} primitive {p}: POSITION needs min and max")
            counts = {document["accessors"][i]["count"] for i in prim["attributes"].values()}
            if len(counts) != 1:
                problems.append(f"mesh {m} primitive {p}: attributes of different counts")
            if "indices" in prim:
                a = document["accessors"][prim["indices"]]
                view = document["bufferViews"][a["bufferView"]]
                start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
                values = np.frombuffer(buffers[view["buffer"]], "<u4", a["count"], start)
                if a["componentType"] != 5125 or values.max() >= position["count"] or a["count"] % 3:
                    problems.append(f"mesh {m} primitive {p}: indices")
            if "material" in prim and prim["material"] >= len(document.get("materials", [])):
                problems.append(f"mesh {m} primitive {p}: material")
    for k, texture in enumerate(document.get("textures", [])):
        image = document["images"][texture["source"]]
        if "bufferView" in image and "mimeType" not in image:
            problems.append(f"image {texture['source']}: mimeType required with a bufferView")
    return problems


def test_our_gltf_exports_pass_the_structural_check(tmp_path):
    for path in exports(tmp_path):
        assert structural_problems(path) == [], path.name


def test_the_structural_check_finds_a_broken_file(tmp_path):
    path = exports(tmp_path)[1]  # spot.gltf
    document = json.loads(path.read_text())
    document["accessors"][0]["count"] *= 2
    del document["accessors"][0]["min"]
    path.write_text(json.dumps(document))
    found = structural_problems(path)
    assert "accessor 0 out of its bufferView" in found and any("min and max" in p for p in found)


@pytest.mark.skipif(not VALIDATOR or not shutil.which("node"),
                    reason="the Khronos glTF validator is not configured: npm install --prefix DIR gltf-validator "
                           "and set SDEFORM_GLTF_VALIDATOR=DIR (needs node)")
def test_our_gltf_exports_pass_the_khronos_validator(tmp_path):
    script = tmp_path / "validate.js"
    script.write_text(NODE_SCRIPT)
    for path in exports(tmp_path):
        done = subprocess.run(["node", str(script), VALIDATOR, str(path)], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
        report = json.loads(done.stdout)
        assert report["numErrors"] == 0 and report["numWarnings"] == 0, (path.name, report["messages"][:5])
        # infos allowed: UVs without a textured material are reported as possibly unused
        assert {m["code"] for m in report["messages"]} <= {"UNUSED_OBJECT"}, (path.name, report["messages"][:5])
