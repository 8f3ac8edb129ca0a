"""glTF 2.0 (``.glb`` and ``.gltf``): our own reader and writer, the one place for the format.

Writing: :func:`gltf_layout` splits a mesh's vertices where its attributes
have seams (glTF has one set of attributes per vertex), :func:`mesh_gltf`
builds the document of one mesh (POSITION, NORMAL, TEXCOORD_0, COLOR_0,
indices, one primitive per material, the base-colour texture embedded) on a
:class:`GltfBuilder`, whose ``glb()``/``gltf()`` give the file's bytes.
:func:`add_morph_animation` adds morph targets and an animation of their
weights on the same builder (docs/mesh-formats.md, "glTF"; docs/animation.md).

Reading: :func:`read_gltf` reads the default scene's triangle primitives (node
transforms applied), welds exactly coincident positions into one vertex
(glTF splits vertices at every seam) and keeps the attributes per corner.
Texture coordinates are stored with OBJ's origin (bottom-left): ``v`` is
flipped on reading and writing.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
from dataclasses import dataclass

import numpy as np

from sdeform import MeshError
from sdeform.attributes import Layer, Material, MeshAttributes, normal_transforms
from sdeform.fileio import read_regular_file

ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
_COMPONENT = {np.dtype("float32"): 5126, np.dtype("uint32"): 5125, np.dtype("uint16"): 5123,
              np.dtype("uint8"): 5121, np.dtype("int16"): 5122, np.dtype("int8"): 5120}
_DTYPE = {code: dtype.newbyteorder("<") for dtype, code in _COMPONENT.items()}
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


# --------------------------------------------------------------------------- writing


class GltfBuilder:
    """A glTF 2.0 document and its single binary buffer, built up accessor by accessor.

    ``json`` is the document (a dict the caller may extend: morph targets,
    animations); binary data goes into one buffer through :meth:`add_view`
    and :meth:`add_accessor`, each view 4-byte aligned.
    """

    def __init__(self, generator: str = "sdeform"):
        self.json = {"asset": {"version": "2.0", "generator": generator}, "scene": 0, "scenes": [{"nodes": []}],
                     "nodes": [], "meshes": [], "buffers": [{"byteLength": 0}], "bufferViews": [], "accessors": []}
        self._chunks: list[bytes] = []
        self._length = 0

    def add_view(self, data: bytes, target: int | None = None) -> int:
        """Append ``data`` to the buffer as a new bufferView; return its index."""
        pad = -self._length % 4
        if pad:
            self._chunks.append(b"\0" * pad)
            self._length += pad
        view = {"buffer": 0, "byteOffset": self._length, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self._chunks.append(bytes(data))
        self._length += len(data)
        self.json["buffers"][0]["byteLength"] = self._length
        self.json["bufferViews"].append(view)
        return len(self.json["bufferViews"]) - 1

    def add_accessor(self, array, target: int | None = ARRAY_BUFFER, bounds: bool = False,
                     normalized: bool = False) -> int:
        """Store ``array`` ((k,) or (k, d) of float32, uint32, uint16 or uint8) as an accessor; return its index.

        ``bounds`` writes ``min``/``max`` (required for POSITION and animation inputs).
        """
        a = np.ascontiguousarray(array)
        code = _COMPONENT.get(a.dtype.newbyteorder("="))
        if code is None or a.ndim not in (1, 2) or (a.ndim == 2 and a.shape[1] not in _TYPE):
            raise ValueError(f"cannot store a {a.dtype} array of shape {a.shape} as a glTF accessor")
        width = 1 if a.ndim == 1 else a.shape[1]
        accessor = {"bufferView": self.add_view(a.astype(a.dtype.newbyteorder("<")).tobytes(), target),
                    "componentType": code, "count": int(a.shape[0]), "type": _TYPE[width]}
        if normalized:
            accessor["normalized"] = True
        if bounds and a.shape[0]:
            flat = a.reshape(a.shape[0], width)
            cast = float if a.dtype.kind == "f" else int
            accessor["min"] = [cast(x) for x in flat.min(axis=0)]
            accessor["max"] = [cast(x) for x in flat.max(axis=0)]
        self.json["accessors"].append(accessor)
        return len(self.json["accessors"]) - 1

    def add_material(self, material: Material) -> int:
        """A metallic-roughness material with the base colour and, when it has one, the texture embedded."""
        pbr = {"baseColorFactor": [float(x) for x in material.base_color], "metallicFactor": 0.0,
               "roughnessFactor": 1.0}
        if material.texture_bytes is not None:
            view = self.add_view(material.texture_bytes)
            images = self.json.setdefault("images", [])
            images.append({"bufferView": view, "mimeType": material.texture_mime or "image/png"})
            textures = self.json.setdefault("textures", [])
            textures.append({"source": len(images) - 1})
            pbr["baseColorTexture"] = {"index": len(textures) - 1}
        materials = self.json.setdefault("materials", [])
        materials.append({"name": material.name, "pbrMetallicRoughness": pbr})
        return len(materials) - 1

    def buffer(self) -> bytes:
        return b"".join(self._chunks)

    def glb(self) -> bytes:
        """The binary glTF file: a JSON chunk and a BIN chunk, each padded to 4 bytes."""
        text = json.dumps(self.json, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 4)
        buffer = self.buffer()
        buffer += b"\0" * (-len(buffer) % 4)
        total = 12 + 8 + len(text) + (8 + len(buffer) if buffer else 0)
        parts = [b"glTF" + np.array([2, total], "<u4").tobytes(),
                 np.array([len(text), 0x4E4F534A], "<u4").tobytes(), text]  # "JSON"
        if buffer:
            parts += [np.array([len(buffer), 0x004E4942], "<u4").tobytes(), buffer]  # "BIN\0"
        return b"".join(parts)

    def gltf(self) -> bytes:
        """The text glTF file, its buffer embedded as a base64 data URI (one self-contained file)."""
        document = json.loads(json.dumps(self.json))
        document["buffers"][0]["uri"] = "data:application/octet-stream;base64," + \
            base64.b64encode(self.buffer()).decode()
        return json.dumps(document).encode()


@dataclass(frozen=True, eq=False)
class GltfLayout:
    """How a mesh becomes glTF vertices: split wherever a corner attribute has a seam.

    Attributes
    ----------
    vertex : (w,) int64
        The mesh vertex of each glTF vertex (``positions[layout.vertex]`` are its positions).
    primitives : list of (material index or None, (t, 3) int64 triangles in glTF vertices)
    corner : (c,) int64
        The glTF vertex of every polygon corner of the mesh's attributes.
    texcoords, colors, normals : (w, 2|4|3) float64 or None
        Per glTF vertex (texture coordinates with OBJ's bottom-left origin).
    normal_rows : (w,) int64 or None
        The row of the normals layer each glTF vertex takes (-1: none), to carry posed normals.
    materials : tuple of Material
    """

    vertex: np.ndarray
    primitives: list
    corner: np.ndarray
    texcoords: np.ndarray | None
    colors: np.ndarray | None
    normals: np.ndarray | None
    normal_rows: np.ndarray | None
    materials: tuple

    @property
    def n_vertices(self) -> int:
        return int(self.vertex.size)


def gltf_layout(mesh) -> GltfLayout:
    """Split ``mesh`` (a :class:`sdeform.Mesh`, with or without attributes) into glTF vertices.

    A glTF vertex is a distinct (vertex, texture row, normal row, colour row)
    of the corners, in the order of first use; a mesh without corner layers
    keeps its vertices (and their order) one to one.
    """
    from sdeform.attributes import triangle_attributes

    att = mesh.attributes if mesh.attributes is not None else triangle_attributes(mesh.faces)
    corners = att.corners
    columns = [corners]
    for layer in (att.texcoords, att.normals, att.colors):
        if layer is not None and layer.index is not None:
            columns.append(layer.index)
    if len(columns) == 1:
        vertex = np.arange(mesh.n_vertices, dtype=np.int64)
        corner = corners
    else:
        keys = np.stack(columns, axis=1)
        order = np.lexsort(keys.T[::-1])
        sorted_keys = keys[order]
        new = np.ones(len(keys), dtype=bool)
        new[1:] = (sorted_keys[1:] != sorted_keys[:-1]).any(axis=1)
        group = np.cumsum(new) - 1
        first = np.full(int(group[-1]) + 1, len(keys), dtype=np.int64)
        np.minimum.at(first, group, order)
        rank = np.empty_like(first)
        rank[np.argsort(first, kind="stable")] = np.arange(first.size)  # first-use order
        corner = np.empty(len(keys), dtype=np.int64)
        corner[order] = rank[group]
        vertex = np.empty(first.size, dtype=np.int64)
        vertex[corner] = corners
    triangles = corner[att.triangle_corners]
    materials = tuple(att.materials)
    if att.polygon_material is not None and materials:
        per_triangle = att.polygon_material[att.triangle_polygon]
        primitives = [(None if m < 0 else int(m), triangles[per_triangle == m]) for m in np.unique(per_triangle)]
    else:
        primitives = [(None, triangles)]

    def per_wedge(layer):
        if layer is None:
            return None, None
        rows = vertex if layer.index is None else np.empty(vertex.size, dtype=np.int64)
        if layer.index is not None:
            rows[corner] = layer.index
        values = layer.values[np.maximum(rows, 0)]
        values[rows < 0] = 0.0
        return values, rows

    texcoords, _ = per_wedge(att.texcoords)
    colors, _ = per_wedge(att.colors)
    normals, normal_rows = per_wedge(att.normals)
    return GltfLayout(vertex, primitives, corner, texcoords, colors, normals, normal_rows, materials)


def mesh_gltf(layout: GltfLayout, positions: np.ndarray, normals: np.ndarray | None = None,
              name: str = "mesh") -> GltfBuilder:
    """A glTF document of one mesh node: ``positions`` (w, 3) and ``normals`` (w, 3) per glTF vertex.

    ``normals`` default to the layout's; texture coordinates and colours are
    the layout's. Each primitive references the same vertex accessors.
    """
    builder = GltfBuilder()
    attributes = {"POSITION": builder.add_accessor(np.asarray(positions, dtype=np.float32), bounds=True)}
    normals = layout.normals if normals is None else normals
    if normals is not None:
        attributes["NORMAL"] = builder.add_accessor(np.asarray(normals, dtype=np.float32))
    if layout.texcoords is not None:
        uv = np.array(layout.texcoords, dtype=np.float64)
        uv[:, 1] = 1.0 - uv[:, 1]
        attributes["TEXCOORD_0"] = builder.add_accessor(uv.astype(np.float32))
    if layout.colors is not None:
        attributes["COLOR_0"] = builder.add_accessor(np.asarray(layout.colors, dtype=np.float32))
    material_index = {}
    primitives = []
    for material, triangles in layout.primitives:
        primitive = {"attributes": dict(attributes), "mode": 4,
                     "indices": builder.add_accessor(triangles.astype(np.uint32).ravel(), ELEMENT_ARRAY_BUFFER)}
        if material is not None:
            if material not in material_index:
                material_index[material] = builder.add_material(layout.materials[material])
            primitive["material"] = material_index[material]
        primitives.append(primitive)
    builder.json["meshes"].append({"name": name, "primitives": primitives})
    builder.json["nodes"].append({"mesh": 0, "name": name})
    builder.json["scenes"][0]["nodes"].append(0)
    return builder


def add_morph_animation(builder: GltfBuilder, targets: list[dict], names: list[str], times: np.ndarray,
                        weights: np.ndarray, name: str = "animation") -> None:
    """Give the builder's mesh morph targets and one animation of their weights.

    ``targets``: one map per target of attribute name (``"POSITION"``, ``"NORMAL"``) -> (w, 3)
    displacement per glTF vertex; ``names`` their names (the mesh's ``extras.targetNames``, which
    Blender names its shape keys by); ``weights`` (len(times), targets) each target's weight at
    ``times`` (seconds), interpolated linearly between them.
    """
    if not targets or len(names) != len(targets) or weights.shape != (len(times), len(targets)):
        raise ValueError("one name per morph target and one weight per target and time are needed")
    records = []
    for target in targets:
        record = {}
        for attribute, displacement in target.items():
            record[attribute] = builder.add_accessor(np.asarray(displacement, dtype=np.float32),
                                                     bounds=attribute == "POSITION")
        records.append(record)
    mesh = builder.json["meshes"][0]
    for primitive in mesh["primitives"]:
        primitive["targets"] = [dict(r) for r in records]
    mesh["weights"] = [0.0] * len(targets)
    mesh.setdefault("extras", {})["targetNames"] = list(names)
    node = next(i for i, n in enumerate(builder.json["nodes"]) if n.get("mesh") == 0)
    sampler = {"input": builder.add_accessor(np.asarray(times, dtype=np.float32), target=None, bounds=True),
               "output": builder.add_accessor(np.asarray(weights, dtype=np.float32).ravel(), target=None),
               "interpolation": "LINEAR"}
    builder.json.setdefault("animations", []).append(
        {"name": name, "samplers": [sampler], "channels": [{"sampler": 0, "target": {"node": node, "path": "weights"}}]})


# --------------------------------------------------------------------------- reading


def gltf_container(data: bytes, path: str) -> tuple[dict, bytes | None]:
    """The JSON document and the GLB's BIN chunk (``None`` for a text .gltf), the container checked."""
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise MeshError(f"{path}: truncated GLB ({len(data)} bytes)")
        version, length = int.from_bytes(data[4:8], "little"), int.from_bytes(data[8:12], "little")
        if version != 2:
            raise MeshError(f"{path}: GLB version {version}; sdeform reads glTF 2.0")
        if length != len(data):
            raise MeshError(f"{path}: the GLB header declares {length:,} bytes but the file has {len(data):,} "
                            "(truncated or damaged)")
        at, chunks = 12, []
        while at < len(data):
            if at + 8 > len(data):
                raise MeshError(f"{path}: truncated GLB chunk header at byte {at:,}")
            size = int.from_bytes(data[at:at + 4], "little")
            if at + 8 + size > len(data):
                raise MeshError(f"{path}: a GLB chunk declares {size:,} bytes but only {len(data) - at - 8:,} are left")
            chunks.append((data[at + 4:at + 8], data[at + 8:at + 8 + size]))
            at += 8 + size
        if not chunks or chunks[0][0] != b"JSON":
            raise MeshError(f"{path}: a GLB file must start with its JSON chunk")
        text = chunks[0][1]
        binary = next((c for kind, c in chunks[1:] if kind == b"BIN\0"), None)
    else:
        text, binary = data, None
    try:
        gltf = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise MeshError(f"{path}: not a glTF file (its JSON does not parse)") from None
    if not isinstance(gltf, dict):
        raise MeshError(f"{path}: not a glTF file (its JSON is not an object)")
    version = gltf.get("asset", {}).get("version") if isinstance(gltf.get("asset"), dict) else None
    if not isinstance(version, str) or not version.startswith("2."):
        raise MeshError(f"{path}: not a glTF 2.0 file (asset.version is {version!r})")
    return gltf, binary


class _Reader:
    """Checked access to a glTF document's buffers and accessors; every fault a MeshError naming the file."""

    def __init__(self, gltf: dict, binary: bytes | None, path: str):
        self.gltf, self.path = gltf, path
        self.folder = os.path.dirname(os.path.abspath(path))
        self._buffers = [self._buffer(k, b, binary) for k, b in enumerate(self._list("buffers"))]

    def fail(self, message: str) -> MeshError:
        return MeshError(f"{self.path}: {message}")

    def _list(self, key: str) -> list:
        value = self.gltf.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.fail(f"glTF '{key}' must be a list of objects")
        return value

    def mapping(self, value, what: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(f"{what} must be an object")
        return value

    def item(self, key: str, index, what: str) -> dict:
        items = self._list(key)
        if type(index) is not int or not 0 <= index < len(items):
            raise self.fail(f"{what} refers to {key}[{index!r}], which does not exist ({len(items)} {key})")
        return items[index]

    def _buffer(self, k: int, buffer: dict, binary: bytes | None) -> bytes:
        length = buffer.get("byteLength")
        if type(length) is not int or length < 0:
            raise self.fail(f"glTF buffer {k} has no valid byteLength")
        uri = buffer.get("uri")
        if uri is None:
            if k != 0 or binary is None:
                raise self.fail(f"glTF buffer {k} has no data (no uri and no GLB BIN chunk)")
            data = binary
        elif isinstance(uri, str) and uri.startswith("data:"):
            data = self._data_uri(uri, f"glTF buffer {k}")
        elif isinstance(uri, str):
            data = self._file(uri, f"glTF buffer {k}")
        else:
            raise self.fail(f"glTF buffer {k} has a uri that is not text")
        if length > len(data):
            raise self.fail(f"glTF buffer {k} declares {length:,} bytes but holds {len(data):,} (truncated)")
        return data[:length]

    def _data_uri(self, uri: str, what: str) -> bytes:
        head, _, body = uri.partition(",")
        if not head.endswith(";base64"):
            raise self.fail(f"{what} is a data URI that is not base64")
        try:
            return base64.b64decode(body, validate=True)
        except (binascii.Error, ValueError):
            raise self.fail(f"{what} is a data URI whose base64 is damaged") from None

    def _file(self, uri: str, what: str) -> bytes:
        from urllib.parse import unquote

        name = unquote(uri)
        if "://" in name or os.path.isabs(name):
            raise self.fail(f"{what} refers to {uri[:60]!r}: only files next to the glTF file are read")
        full = os.path.normpath(os.path.join(self.folder, name))
        if os.path.commonpath([full, self.folder]) != self.folder:
            raise self.fail(f"{what} refers to {uri[:60]!r}, outside the glTF file's folder")
        if not os.path.exists(full):
            raise self.fail(f"{what} refers to the file {uri[:60]!r}, which is missing")
        return read_regular_file(full, MeshError, what=f"glTF {what.split()[1]} file")

    def view(self, index, what: str) -> tuple[bytes, int, int, int | None]:
        view = self.item("bufferViews", index, what)
        buffer = view.get("buffer")
        if type(buffer) is not int or not 0 <= buffer < len(self._buffers):
            raise self.fail(f"bufferView {index} refers to buffer {buffer!r}, which does not exist")
        data = self._buffers[buffer]
        offset, length, stride = view.get("byteOffset", 0), view.get("byteLength"), view.get("byteStride")
        if type(offset) is not int or type(length) is not int or offset < 0 or length < 0 \
                or offset + length > len(data):
            raise self.fail(f"bufferView {index} (offset {offset!r}, length {length!r}) does not fit "
                            f"its buffer of {len(data):,} bytes")
        if stride is not None and (type(stride) is not int or not 4 <= stride <= 252):
            raise self.fail(f"bufferView {index} has an invalid byteStride {stride!r}")
        return data, offset, length, stride

    def accessor(self, index, what: str) -> np.ndarray:
        """(count, width) float64 (or (count,) for scalars) values of an accessor, normalised integers scaled."""
        accessor = self.item("accessors", index, what)
        where = f"accessor {index} ({what})"
        kind, code, count = accessor.get("type"), accessor.get("componentType"), accessor.get("count")
        if not isinstance(kind, str) or kind not in _WIDTH or type(code) is not int or code not in _DTYPE \
                or type(count) is not int or count < 0:
            raise self.fail(f"{where} has an invalid type, componentType or count")
        if "sparse" in accessor:
            raise self.fail(f"{where} is sparse, which sdeform does not read")
        dtype, width = _DTYPE[code], _WIDTH[kind]
        if "bufferView" not in accessor:
            values = np.zeros((count, width))
        else:
            data, offset, length, stride = self.view(accessor["bufferView"], where)
            start = accessor.get("byteOffset", 0)
            if type(start) is not int or start < 0:
                raise self.fail(f"{where} has an invalid byteOffset")
            item = dtype.itemsize * width
            stride = stride or item
            need = start + stride * (count - 1) + item if count else 0
            if need > length:
                raise self.fail(f"{where} needs {need:,} bytes but its bufferView has {length:,} (out of bounds)")
            raw = np.frombuffer(data, dtype=np.uint8, count=need, offset=offset) if count else np.zeros(0, np.uint8)
            if stride == item:
                values = raw[:count * item].view(dtype).reshape(count, width)
            else:
                rows = np.lib.stride_tricks.as_strided(raw, shape=(count, item), strides=(stride, 1))
                values = np.ascontiguousarray(rows).view(dtype).reshape(count, width)
            values = values.astype(np.float64)
        if accessor.get("normalized") and dtype.kind in "iu":
            values = np.maximum(values / float(np.iinfo(dtype).max), -1.0)
        return values[:, 0] if kind == "SCALAR" else values

    def indices(self, index, what: str, n: int) -> np.ndarray:
        values = self.accessor(index, what)
        code = self.item("accessors", index, what).get("componentType")
        if values.ndim != 1 or code not in (5121, 5123, 5125):
            raise self.fail(f"accessor {index} ({what}) must be unsigned integer scalars")
        values = values.astype(np.int64)
        if values.size and values.max() >= n:
            raise self.fail(f"{what} has index {int(values.max())}, out of range for {n:,} vertices")
        return values

    def image(self, index, what: str) -> tuple[str | None, bytes | None, str | None]:
        """(file path or None, bytes, mime type) of an image; (None, None, None) when its file is missing."""
        image = self.item("images", index, what)
        mime = image.get("mimeType")
        if "bufferView" in image:
            data, offset, length, _ = self.view(image["bufferView"], f"image {index}")
            return None, bytes(data[offset:offset + length]), mime or _sniff_mime(data[offset:offset + 8])
        uri = image.get("uri")
        if isinstance(uri, str) and uri.startswith("data:"):
            head = uri.partition(",")[0]
            return None, self._data_uri(uri, f"image {index}"), mime or head[5:].split(";")[0]
        if isinstance(uri, str):
            from urllib.parse import unquote

            full = os.path.normpath(os.path.join(self.folder, unquote(uri)))
            if os.path.isfile(full):
                data = read_regular_file(full, MeshError, what="texture image")
                return full, data, mime or _sniff_mime(data[:8])
            return full, None, mime
        return None, None, None


def _sniff_mime(head: bytes) -> str | None:
    if head.startswith(b"\x89PNG"):
        return "image/png"
    if head.startswith(b"\xff\xd8"):
        return "image/jpeg"
    return None


def _node_matrix(node: dict, reader: _Reader, k: int) -> np.ndarray:
    def numbers(key, default, size):
        value = node.get(key, default)
        if not isinstance(value, list) or len(value) != size or not all(type(x) in (int, float) for x in value):
            raise reader.fail(f"node {k} has an invalid {key} ({size} numbers)")
        array = np.array(value, dtype=np.float64)
        if not np.isfinite(array).all():
            raise reader.fail(f"node {k} has a non-finite {key}")
        return array

    if "matrix" in node:
        return numbers("matrix", None, 16).reshape(4, 4).T  # column-major
    t = numbers("translation", [0, 0, 0], 3)
    q = numbers("rotation", [0, 0, 0, 1], 4)
    s = numbers("scale", [1, 1, 1], 3)
    x, y, z, w = q / (np.linalg.norm(q) or 1.0)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = R * s
    m[:3, 3] = t
    return m


def _mesh_instances(reader: _Reader) -> list:
    """(mesh index, world matrix) of every node with a mesh in the default scene (or all roots)."""
    nodes = reader._list("nodes")
    scenes = reader._list("scenes")
    if scenes:
        scene = reader.item("scenes", reader.gltf.get("scene", 0), "the default scene")
        roots = scene.get("nodes", [])
    else:
        children = {c for n in nodes for c in n.get("children", [])}
        roots = [k for k in range(len(nodes)) if k not in children]
    if not isinstance(roots, list):
        raise reader.fail("the scene's 'nodes' must be a list")
    out, stack, seen = [], [(k, np.eye(4)) for k in roots], set()
    while stack:
        k, parent = stack.pop()
        node = reader.item("nodes", k, "a scene")
        if k in seen:
            raise reader.fail(f"node {k} is reached twice (the node hierarchy must be a tree)")
        seen.add(k)
        matrix = parent @ _node_matrix(node, reader, k)
        if "mesh" in node:
            out.append((node["mesh"], matrix))
        children = node.get("children", [])
        if not isinstance(children, list):
            raise reader.fail(f"node {k} children must be a list")
        stack.extend((c, matrix) for c in reversed(children))
    return out


def _triangles(mode: int, index: np.ndarray, reader: _Reader, where: str) -> np.ndarray | None:
    if mode == 4:
        if index.size % 3:
            raise reader.fail(f"{where}: {index.size} triangle indices is not a multiple of 3")
        return index.reshape(-1, 3)
    if mode == 5 and index.size >= 3:  # strip: every other triangle turned to keep the winding
        k = np.arange(index.size - 2)
        t = np.stack([index[k], index[k + 1], index[k + 2]], axis=1)
        t[1::2, [0, 1]] = t[1::2, [1, 0]]
        return t
    if mode == 6 and index.size >= 3:  # fan
        k = np.arange(1, index.size - 1)
        return np.stack([np.full(k.size, index[0]), index[k], index[k + 1]], axis=1)
    return None  # points and lines are not surfaces


def read_gltf(data: bytes, path: str) -> tuple[np.ndarray, np.ndarray, MeshAttributes]:
    """(positions, triangles, attributes) of a glTF 2.0 file's default scene; MeshError naming ``path``."""
    gltf, binary = gltf_container(data, path)
    reader = _Reader(gltf, binary, path)
    positions, normals, texcoords, colors, triangles, material_of = [], [], [], [], [], []
    has = {"NORMAL": False, "TEXCOORD_0": False, "COLOR_0": False}
    materials, material_index, first_base, presence = [], {}, {}, []
    base = 0
    for mesh_index, matrix in _mesh_instances(reader):
        mesh = reader.item("meshes", mesh_index, "a node")
        primitives = mesh.get("primitives")
        if not isinstance(primitives, list):
            raise reader.fail(f"mesh {mesh_index} has no primitives list")
        for p, primitive in enumerate(primitives):
            where = f"mesh {mesh_index} primitive {p}"
            if not isinstance(primitive, dict) or not isinstance(primitive.get("attributes"), dict) \
                    or "POSITION" not in primitive["attributes"]:
                raise reader.fail(f"{where} has no POSITION attribute")
            attributes = primitive["attributes"]
            xyz = reader.accessor(attributes["POSITION"], f"{where} POSITION")
            if xyz.ndim != 2 or xyz.shape[1] != 3:
                raise reader.fail(f"{where} POSITION must be VEC3")
            n = len(xyz)
            index = reader.indices(primitive["indices"], f"{where} indices", n) if "indices" in primitive \
                else np.arange(n)
            tri = _triangles(primitive.get("mode", 4), index, reader, where)
            if tri is None:
                continue
            # primitives sharing their vertex accessors (one per material, as we write them) share vertices
            shared = (tuple(str(attributes.get(k)) for k in ("POSITION", "NORMAL", "TEXCOORD_0", "COLOR_0")),
                      matrix.tobytes())
            if shared in first_base:
                triangles.append((tri + first_base[shared], None))
                material_of.append(_primitive_material(reader, primitive, materials, material_index, len(tri)))
                continue
            first_base[shared] = base
            linear = matrix[:3, :3]
            identity = np.array_equal(matrix, np.eye(4))
            positions.append(xyz if identity else xyz @ linear.T + matrix[:3, 3])
            wanted = {"NORMAL": 3, "TEXCOORD_0": 2, "COLOR_0": (3, 4)}
            got = {}
            for key, width in wanted.items():
                if key not in attributes:
                    continue
                values = reader.accessor(attributes[key], f"{where} {key}")
                if values.ndim != 2 or len(values) != n or values.shape[1] not in np.atleast_1d(width):
                    raise reader.fail(f"{where} {key} does not match POSITION ({values.shape})")
                got[key] = values
                has[key] = True
            normal = got.get("NORMAL", np.zeros((n, 3)))
            if "NORMAL" in got and not identity:  # by the cofactor, det(L) L^-T: no inverse of a singular L
                cofactor = normal_transforms(linear[None])[0] * (-1.0 if np.linalg.det(linear) < 0 else 1.0)
                normal = normal @ cofactor.T
                normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
            normals.append(normal)
            uv = got.get("TEXCOORD_0", np.zeros((n, 2))).copy()
            uv[:, 1] = 1.0 - uv[:, 1]
            texcoords.append(uv)
            color = got.get("COLOR_0", np.ones((n, 4)))
            if color.shape[1] == 3:
                color = np.concatenate([color, np.ones((n, 1))], axis=1)
            colors.append(color)
            present = np.zeros((n, 3), dtype=bool)
            present[:, 0], present[:, 1], present[:, 2] = "NORMAL" in got, "TEXCOORD_0" in got, "COLOR_0" in got
            triangles.append((tri + base, None))
            presence.append(present)
            material_of.append(_primitive_material(reader, primitive, materials, material_index, len(tri)))
            base += n
    if not triangles:
        raise reader.fail("the glTF file has no triangles (no mesh, or only points and lines)")
    from .mesh_files import weld_coincident

    wedge_positions = np.concatenate(positions)
    wedge_triangles = np.concatenate([t for t, _ in triangles])
    present = np.concatenate(presence)
    if not np.isfinite(wedge_positions).all():
        raise reader.fail("glTF POSITION values are not finite")
    vertices, faces = weld_coincident(wedge_positions, wedge_triangles)
    wedge_index = wedge_triangles.ravel()

    def layer(values, column):
        if not has[["NORMAL", "TEXCOORD_0", "COLOR_0"][column]]:
            return None
        index = np.where(present[wedge_index, column], wedge_index, -1)
        return Layer(np.concatenate(values), index)

    material = np.concatenate(material_of)
    att = MeshAttributes(np.full(len(faces), 3), faces.ravel(), texcoords=layer(texcoords, 1),
                         normals=layer(normals, 0), colors=layer(colors, 2),
                         polygon_material=material if materials else None, materials=tuple(materials))
    return vertices, faces, att


def _primitive_material(reader: _Reader, primitive: dict, materials: list, material_index: dict,
                        n_triangles: int) -> np.ndarray:
    """(t,) the index in ``materials`` of a primitive's material (read once), -1 without one."""
    m = primitive.get("material")
    if m is None:
        return np.full(n_triangles, -1)
    if type(m) is not int:
        raise reader.fail(f"a primitive's material must be an index, got {str(m)[:40]!r}")
    if m not in material_index:
        material_index[m] = len(materials)
        materials.append(_material(reader, m))
    return np.full(n_triangles, material_index[m])


def _material(reader: _Reader, index: int) -> Material:
    material = reader.item("materials", index, "a primitive")
    pbr = reader.mapping(material.get("pbrMetallicRoughness", {}), f"material {index} pbrMetallicRoughness")
    factor = pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])
    if not isinstance(factor, list) or len(factor) != 4 or not all(
            type(x) in (int, float) and np.isfinite(x) for x in factor):
        raise reader.fail(f"material {index} has an invalid baseColorFactor (4 finite numbers)")
    color = tuple(float(x) for x in factor)
    name = material.get("name") if isinstance(material.get("name"), str) else f"material{index}"
    texture = pbr.get("baseColorTexture")
    if texture is not None:
        texture = reader.mapping(texture, f"material {index} baseColorTexture")
    if texture is not None and "index" in texture:
        source = reader.item("textures", texture["index"], f"material {index}").get("source")
        if source is not None:
            file, data, mime = reader.image(source, f"texture {texture['index']}")
            return Material(name, color, texture=file, texture_bytes=data, texture_mime=mime)
    return Material(name, color)
