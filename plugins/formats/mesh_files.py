"""Built-in mesh reading and writing through the ``sdeform_read_mesh`` / ``sdeform_write_mesh`` hooks.

Formats, by suffix (case-insensitive); docs/mesh-formats.md has the table of what each keeps:

======== ====================================== ==========================================
suffix   read                                   write
======== ====================================== ==========================================
.obj     own parser: polygons, ``vt``/``vn``    the source's lines with positions and
         per corner, ``usemtl``/``mtllib``      normals replaced, or a new file (exact
         (vertices = ``v`` lines)               shortest round-trip floats)
.off     own parser, polygons                   own writer, polygons, exact
.ply     own reader (``ply.py``), polygons,     the source with x y z / nx ny nz replaced,
         normals, colours, UVs; file kept       or a new binary file (float64 positions)
.stl     own reader (``stl.py``), then exactly  own binary writer, float32, face normals
         coincident corners welded
.glb     own reader (``gltf.py``), coincident   own writer (``gltf.py``): POSITION, NORMAL,
.gltf    positions welded, attributes per       TEXCOORD_0, COLOR_0, indices, materials
         corner                                 with the texture embedded
======== ====================================== ==========================================

Every reader reads only a regular file of at most ``sdeform.fileio.MAX_FILE_BYTES``
and checks declared counts against the bytes present before allocating
(docs/reliability.md, "Files"). Every write goes to a temporary file in the
destination folder and is moved into place with ``os.replace``, so a failed
export never leaves half a file where an old one was.
"""

from __future__ import annotations

import os
import re
from itertools import chain

import numpy as np

import sdeform
from sdeform import Mesh, MeshError
from sdeform.attributes import (Layer, Material, MeshAttributes, SourceFile, fan_triangulate,
                                polygon_vertex_normals, triangle_attributes)
from sdeform.fileio import read_regular_file, write_atomically
from sdeform.io import MeshFormat
from sdeform.mesh import face_normals

from .gltf import GltfBuilder, gltf_layout, mesh_gltf, read_gltf
from .ply import ply_bytes, read_ply
from .stl import read_stl

_COMMENT = re.compile(r"#[^\n]*")
# Statement bodies after "v" and "f" at a line start; an inline "#" ends them.
_OBJ_VERTEX = re.compile(rb"^v[ \t]+([^\n#]*)", re.MULTILINE)
_OBJ_FACE = re.compile(rb"^f[ \t]+([^\n#]*)", re.MULTILINE)
_INDENT = re.compile(rb"^[ \t]+", re.MULTILINE)
_AFTER_SLASH = re.compile(rb"/\S*")
_SPACES = re.compile(rb"[ \t\r\f\v]{2,}|[\t\r\f\v]")  # anything but a single space
_EDGE_SPACE = re.compile(rb" ?\n ?")
_OBJ_NORMAL = re.compile(rb"^vn[ \t]", re.MULTILINE)
_OBJ_USEMTL = re.compile(rb"^usemtl[ \t]+([^\n#]*)", re.MULTILINE)
_OBJ_MTLLIB = re.compile(rb"^mtllib[ \t]+([^\n#]*)", re.MULTILINE)


# --------------------------------------------------------------------------- reading


@sdeform.hookimpl
def sdeform_read_mesh(path):
    """Read ``path`` as a triangle mesh if its suffix is a known format, else ``None``."""
    path = os.fspath(path)
    reader = _READERS.get(os.path.splitext(path)[1].lower())
    if reader is None:
        return None
    try:
        vertices, attributes = reader(path)
    except OSError as exc:
        raise MeshError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return Mesh(vertices, fan_triangulate(attributes.corners, attributes.counts), name=path, attributes=attributes)


def _read_bytes(path: str) -> bytes:
    return read_regular_file(path, MeshError, what="mesh file")


def _read_text(path: str) -> str:
    return _read_bytes(path).decode("utf-8", errors="replace")


def read_obj(path: str) -> tuple[np.ndarray, MeshAttributes]:
    """Return ((n, 3) float64 positions, attributes) of a Wavefront OBJ file.

    One vertex per ``v`` line (texture coordinates and normals are kept per
    corner, so their seams never split vertices); ``f`` polygons of any size
    are kept (the mesh's triangles fan them from their first corner);
    negative indices count back from the last line of their kind before the
    face. ``usemtl`` and ``mtllib`` give the materials (from the ``.mtl``
    files when they can be read). Raises :class:`MeshError` naming the path and line.
    """
    original = data = _read_bytes(path)
    if _INDENT.search(data):  # rare; removing it keeps the common case's patterns simple
        data = _INDENT.sub(b"", data)
    newlines = np.flatnonzero(np.frombuffer(data, dtype=np.uint8) == ord("\n"))

    def line_number(offset) -> np.ndarray:
        return np.searchsorted(newlines, offset) + 1

    def line_text(number: int) -> str:
        start = 0 if number == 1 else newlines[number - 2] + 1
        end = newlines[number - 1] if number - 1 < newlines.size else len(data)
        return data[start:end].decode("utf-8", errors="replace").strip()

    v_found = list(_OBJ_VERTEX.finditer(data))
    f_found = list(_OBJ_FACE.finditer(data))
    if not v_found:
        raise MeshError(f"{path}: no vertices ('v' lines): the file is empty or not an OBJ mesh")
    if not f_found:
        raise MeshError(f"{path}: no faces ('f' lines): a point cloud or curve file is not a mesh")
    v_lines = line_number([m.start() for m in v_found])
    f_lines = line_number([m.start() for m in f_found])

    vertices = _obj_vertices([m.group(1) for m in v_found])
    if isinstance(vertices, int):
        n = int(v_lines[vertices])
        raise MeshError(f"{path}: line {n}: a vertex needs 3 numbers: {line_text(n)!r}")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        n = int(v_lines[np.flatnonzero(bad)[0]])
        raise MeshError(
            f"{path}: line {n}: non-finite vertex coordinates {line_text(n)!r} ({int(bad.sum())} such vertices)"
        )

    # One polygon per line, corners reduced to their vertex index ("7/3/2", "7//2" -> "7")
    # and separated by single spaces, so a line's corner count is its spaces plus one.
    text = _AFTER_SLASH.sub(b"", b"\n".join(m.group(1) for m in f_found))
    text = _EDGE_SPACE.sub(b"\n", _SPACES.sub(b" ", text)).strip(b" ")
    chars = np.frombuffer(text, dtype=np.uint8)
    ends = np.append(np.flatnonzero(chars == ord("\n")), chars.size)
    spaces = np.searchsorted(np.flatnonzero(chars == ord(" ")), ends)
    lengths = np.diff(ends, prepend=-1) - 1
    counts = np.where(lengths > 0, np.diff(spaces, prepend=0) + 1, 0)
    short = np.flatnonzero(counts < 3)
    if short.size:
        n = int(f_lines[short[0]])
        raise MeshError(
            f"{path}: line {n}: a face needs at least 3 corners, got {int(counts[short[0]])}: {line_text(n)!r}"
        )
    try:
        try:
            raw = np.array(text.split(), dtype=np.int64)
        except OverflowError:  # an index past 2**63 is out of range whatever the vertex count
            raw = np.array([_clamped_int(t) for t in text.split()], dtype=np.int64)
    except ValueError:
        k = next(k for k, row in enumerate(text.split(b"\n")) if not _all_ints(row.split()))
        n = int(f_lines[k])
        raise MeshError(f"{path}: line {n}: face corners must be integer vertex indices: {line_text(n)!r}") from None
    # A negative index -k is the k-th last vertex defined before the face's line.
    seen = np.repeat(np.searchsorted(v_lines, f_lines), counts)
    index = np.where(raw < 0, seen + raw, raw - 1)
    bad = (raw == 0) | (index < 0) | (index >= len(vertices))
    if bad.any():
        c = int(np.flatnonzero(bad)[0])
        n = int(f_lines[np.searchsorted(np.cumsum(counts), c, side="right")])
        raise MeshError(
            f"{path}: line {n}: face index {text.split()[c].decode()[:40]} is out of range "
            f"(the file has {len(vertices)} vertices, numbered from 1): {line_text(n)!r}"
        )
    bodies = [m.group(1) for m in f_found]
    if any(b"/" in body for body in bodies):
        vt_refs, vn_refs = _corner_fields(bodies)
        if vt_refs.size != index.size:
            raise MeshError(f"{path}: face corners are malformed (expected v, v/vt, v//vn or v/vt/vn)")
    else:
        vt_refs = vn_refs = np.full(index.size, b"", dtype="S1")
    texcoords = _obj_layer(path, data, b"vt", 2, vt_refs, f_lines, counts, line_number, line_text)
    normals = _obj_layer(path, data, b"vn", 3, vn_refs, f_lines, counts, line_number, line_text)
    materials, polygon_material, libraries = _obj_materials(path, data, f_lines, line_number)
    source = SourceFile(".obj", original)
    source.cache["rest"] = (vertices, None if normals is None else normals.values)  # ObjSource.of uses them
    return vertices, MeshAttributes(counts, index, texcoords=texcoords, normals=normals,
                                    polygon_material=polygon_material, materials=materials,
                                    material_libraries=libraries, source=source)


def _obj_layer(path, data, keyword, width, refs, f_lines, counts, line_number, line_text):
    """The ``vt`` or ``vn`` table and each corner's row in it (``refs``: the corners' fields), or ``None``."""
    pattern = re.compile(rb"^" + keyword + rb"[ \t]+([^\n#]*)", re.MULTILINE)
    found = list(pattern.finditer(data))
    if not found:
        return None
    bodies = [m.group(1) for m in found]
    values = None
    tokens = b" ".join(bodies).split()
    for per_line in (width, width + 1):  # the common cases: exactly "u v" ("u v w"), "x y z"
        if len(tokens) == per_line * len(bodies):
            try:
                values = np.array(tokens, dtype=np.float64).reshape(-1, per_line)[:, :width]
            except ValueError:
                pass
            break
    if values is None:
        lines = line_number([m.start() for m in found])
        rows = [body.split()[:width] for body in bodies]
        if keyword == b"vt":  # "vt u" alone means v = 0
            rows = [row + [b"0"] * (width - len(row)) if row else row for row in rows]
        for k, row in enumerate(rows):
            if len(row) < width or not _all_floats(row):
                n = int(lines[k])
                raise MeshError(f"{path}: line {n}: '{keyword.decode()}' needs {width} numbers: {line_text(n)!r}")
        values = np.array(rows, dtype=np.float64).reshape(-1, width)
    if not np.isfinite(values).all():
        lines = line_number([m.start() for m in found])
        n = int(lines[np.flatnonzero(~np.isfinite(values).all(axis=1))[0]])
        raise MeshError(f"{path}: line {n}: non-finite values {line_text(n)!r}")
    present = refs != b""
    raw = np.zeros(refs.size, dtype=np.int64)
    try:
        raw[present] = np.array(refs[present].tolist(), dtype=np.int64) if present.any() else 0
    except (ValueError, OverflowError):
        k = next(k for k, r in enumerate(refs.tolist()) if r and not _all_ints([r]))
        n = int(f_lines[np.searchsorted(np.cumsum(counts), k, side="right")])
        raise MeshError(f"{path}: line {n}: face corners' {keyword.decode()} indices must be integers: "
                        f"{line_text(n)!r}") from None
    lines = line_number([m.start() for m in found])
    seen = np.repeat(np.searchsorted(lines, f_lines), counts)
    index = np.where(raw < 0, seen + raw, raw - 1)
    bad = present & ((raw == 0) | (index < 0) | (index >= len(values)))
    if bad.any():
        c = int(np.flatnonzero(bad)[0])
        n = int(f_lines[np.searchsorted(np.cumsum(counts), c, side="right")])
        raise MeshError(f"{path}: line {n}: {keyword.decode()} index {int(raw[c])} is out of range "
                        f"(the file has {len(values)} '{keyword.decode()}' lines, numbered from 1): {line_text(n)!r}")
    index[~present] = -1
    return Layer(values, index)


_CORNER_FIELDS = re.compile(rb"(?<!\S)[^\s/]+(?:/([^\s/]*))?(?:/([^\s/]*))?")


def _corner_fields(bodies: list) -> tuple[np.ndarray, np.ndarray]:
    """The ``vt`` and ``vn`` fields of every face corner (b"" where absent), as byte-string arrays."""
    found = _CORNER_FIELDS.findall(b" ".join(bodies))
    if not found:
        return np.zeros(0, dtype="S1"), np.zeros(0, dtype="S1")
    fields = np.array(found, dtype=bytes)
    return fields[:, 0], fields[:, 1]


def _obj_materials(path, data, f_lines, line_number):
    """(materials, per-face material index or None, mtllib names) from ``usemtl``/``mtllib`` lines."""
    libraries = tuple(name.decode("utf-8", "replace") for m in _OBJ_MTLLIB.finditer(data) for name in m.group(1).split())
    uses = list(_OBJ_USEMTL.finditer(data))
    if not uses:
        return (), None, libraries
    names = [m.group(1).strip().decode("utf-8", "replace") for m in uses]
    unique = list(dict.fromkeys(names))
    use_lines = line_number([m.start() for m in uses])
    which = np.searchsorted(use_lines, f_lines) - 1  # the last usemtl before each face
    code = np.array([unique.index(name) for name in names], dtype=np.int64)
    polygon_material = np.where(which >= 0, code[np.maximum(which, 0)], -1)
    library = read_mtl_files(path, libraries)
    materials = tuple(library.get(name, Material(name)) for name in unique)
    return materials, polygon_material, libraries


def read_mtl_files(obj_path: str, libraries) -> dict:
    """Materials by name from the ``.mtl`` files (``Kd``, ``d``, ``map_Kd``); unreadable files give none.

    A material file or texture that is missing is not an error (the OBJ's
    geometry is whole without it): its materials get the default colour.
    """
    folder = os.path.dirname(os.path.abspath(obj_path))
    out = {}
    for name in libraries:
        file = os.path.join(folder, name)
        try:
            text = read_regular_file(file, MeshError, what="material file").decode("utf-8", "replace")
        except MeshError:
            continue
        current, fields = None, {}
        for line in (text + "\nnewmtl").splitlines():
            words = line.split("#")[0].split()
            if not words:
                continue
            if words[0] == "newmtl":
                if current is not None:
                    out.setdefault(current, _mtl_material(current, fields, os.path.dirname(file)))
                current, fields = " ".join(words[1:]), {}
            elif current is not None:
                fields[words[0]] = words[1:]
    return out


def _mtl_material(name: str, fields: dict, folder: str) -> Material:
    try:
        kd = [float(x) for x in fields.get("Kd", [0.8, 0.8, 0.8])[:3]]
        alpha = float(fields.get("d", [1.0])[0])
    except ValueError:
        kd, alpha = [0.8, 0.8, 0.8], 1.0
    texture = fields.get("map_Kd")
    if not texture:
        return Material(name, (*kd, alpha))
    file = os.path.join(folder, texture[-1])  # options (-s, -o, ...) come before the file name
    try:
        data = read_regular_file(file, MeshError, what="texture image")
    except MeshError:
        data = None
    mime = None if data is None else "image/png" if data.startswith(b"\x89PNG") else \
        "image/jpeg" if data.startswith(b"\xff\xd8") else None
    if mime is None:
        data = None
    return Material(name, (*kd, alpha) if "Kd" in fields else (1.0, 1.0, 1.0, alpha), texture=file,
                    texture_bytes=data, texture_mime=mime)


class ObjSource:
    """An OBJ file's lines, for writing it back with new positions and normals and every other line kept.

    Built from the file's bytes (:class:`sdeform.attributes.SourceFile`); the
    rest positions and normals are those the file's lines give, so lines
    whose values are unchanged are kept byte for byte.
    """

    def __init__(self, data: bytes, positions=None, normals=None):
        self.lines = data.split(b"\n")
        kinds = [line.lstrip()[:3] for line in self.lines]
        self.v_lines = np.array([k for k, w in enumerate(kinds) if w[:2] in (b"v ", b"v\t")], dtype=np.int64)
        self.vn_lines = np.array([k for k, w in enumerate(kinds) if w in (b"vn ", b"vn\t")], dtype=np.int64)
        self.positions = positions if positions is not None else self._numbers(self.v_lines)
        self.normals = normals if normals is not None else self._numbers(self.vn_lines)

    @classmethod
    def of(cls, source: SourceFile) -> "ObjSource":
        if "obj" not in source.cache:
            source.cache["obj"] = cls(source.data, *source.cache.get("rest", (None, None)))
        return source.cache["obj"]

    def _numbers(self, rows) -> np.ndarray:
        return np.array([[float(t) for t in self.lines[i].split(b"#")[0].split()[1:4]] for i in rows.tolist()],
                        dtype=np.float64).reshape(-1, 3)

    def fits(self, mesh) -> bool:
        att = mesh.attributes
        return mesh.n_vertices == self.v_lines.size and (
            att.normals is None or len(att.normals.values) == self.vn_lines.size)

    def rewritten(self, positions: np.ndarray, normals) -> bytes:
        lines = list(self.lines)
        changed = np.flatnonzero((positions != self.positions).any(axis=1))
        for k, line_index in zip(changed.tolist(), self.v_lines[changed].tolist()):
            lines[line_index] = _replaced_numbers(lines[line_index], b"v", positions[k])
        if normals is not None and self.vn_lines.size:
            moved = np.flatnonzero((normals.values != self.normals).any(axis=1))
            for k, line_index in zip(moved.tolist(), self.vn_lines[moved].tolist()):
                lines[line_index] = _replaced_numbers(lines[line_index], b"vn", normals.values[k])
        return b"\n".join(lines)


def _replaced_numbers(line: bytes, keyword: bytes, values) -> bytes:
    """``line`` with its first three numbers replaced (extra numbers, such as vertex colours, kept)."""
    end = b"\r" if line.endswith(b"\r") else b""
    body, hash_, comment = line.rstrip(b"\r").partition(b"#")
    indent = body[:len(body) - len(body.lstrip())]
    extra = body.split()[4:]
    text = indent + keyword + (" %r %r %r" % tuple(float(x) for x in values)).encode()
    if extra:
        text += b" " + b" ".join(extra)
    if hash_:
        text += b" #" + comment
    return text + end


def _obj_vertices(bodies: list) -> "np.ndarray | int":
    """(n, 3) positions from the text after each ``v``, or the index of the first bad line.

    Extra numbers (a ``w`` weight or vertex colours) are ignored.
    """
    tokens = b" ".join(bodies).split()
    if len(tokens) == 3 * len(bodies):  # the common case: exactly x y z on every line
        try:
            return np.array(tokens, dtype=np.float64).reshape(-1, 3)
        except ValueError:
            pass
    rows = [body.split()[:3] for body in bodies]
    for k, row in enumerate(rows):
        if len(row) < 3 or not _all_floats(row):
            return k
    return np.array(rows, dtype=np.float64)


def read_off(path: str) -> tuple[np.ndarray, MeshAttributes]:
    """Return ((n, 3) float64 positions, the polygons) of an ASCII OFF file.

    Accepts the ``OFF``/``COFF``/``NOFF``/``4OFF`` headers (extra per-vertex
    columns and face colours are ignored) and polygons of any size, fan
    triangulated. Raises :class:`MeshError` naming the path and line.
    """
    lines = [(i, line) for i, line in enumerate(_COMMENT.sub("", _read_text(path)).splitlines()) if line.strip()]
    if not lines:
        raise MeshError(f"{path}: the file is empty")
    first = lines[0][1].split()
    at = 0
    if first[0].upper().endswith("OFF"):
        if "BINARY" in (token.upper() for token in first[1:]):
            raise MeshError(f"{path}: binary OFF is not supported; save it as ASCII OFF or PLY")
        counts_row = first[1:] if len(first) > 1 else None
        at = 1
    else:
        counts_row = None
    if counts_row is None:
        if len(lines) <= at:
            raise MeshError(f"{path}: no vertex and face counts after the OFF header")
        counts_row = lines[at][1].split()
        at += 1
    try:
        n_vertices, n_faces = int(counts_row[0]), int(counts_row[1])
    except (ValueError, IndexError):
        raise MeshError(f"{path}: expected 'vertices faces edges' counts, got {' '.join(counts_row)!r}") from None
    if n_vertices <= 0:
        raise MeshError(f"{path}: the file declares no vertices")
    if n_faces <= 0:
        raise MeshError(f"{path}: the file declares no faces")
    if len(lines) < at + n_vertices + n_faces:
        raise MeshError(
            f"{path}: truncated: declares {n_vertices} vertices and {n_faces} faces "
            f"but has only {len(lines) - at} data lines"
        )
    vertex_rows = [line.split()[:3] for _, line in lines[at : at + n_vertices]]
    try:
        vertices = np.array(vertex_rows, dtype=np.float64)
    except ValueError:
        vertices = None
    if vertices is None or vertices.shape != (n_vertices, 3):
        k = next(k for k, row in enumerate(vertex_rows) if len(row) < 3 or not _all_floats(row))
        line_no, text = lines[at + k]
        raise MeshError(f"{path}: line {line_no + 1}: a vertex needs 3 numbers: {text.strip()!r}")
    face_rows = lines[at + n_vertices : at + n_vertices + n_faces]
    try:
        tokens = [line.split() for _, line in face_rows]
        counts = np.array([_clamped_int(row[0]) for row in tokens], dtype=np.int64)
        polygons = [row[1 : 1 + int(n)] for row, n in zip(tokens, counts)]
        sizes = np.fromiter(map(len, polygons), dtype=np.int64, count=len(polygons))
        corners = np.array([_clamped_int(t) for t in chain.from_iterable(polygons)], dtype=np.int64)
    except ValueError:
        k = next(k for k, (_, line) in enumerate(face_rows) if not _all_ints(line.split()))
        raise MeshError(f"{path}: line {face_rows[k][0] + 1}: a face must be integers: {face_rows[k][1].strip()!r}") from None
    bad = np.flatnonzero((counts < 3) | (sizes != counts))
    if bad.size:
        line_no, text = face_rows[int(bad[0])]
        raise MeshError(f"{path}: line {line_no + 1}: a face needs a corner count of at least 3 and that many indices: {text.strip()!r}")
    out = np.flatnonzero((corners < 0) | (corners >= n_vertices))
    if out.size:
        k = int(np.repeat(np.arange(counts.size), counts)[out[0]])
        line_no, text = face_rows[k]
        raise MeshError(
            f"{path}: line {line_no + 1}: face index {list(chain.from_iterable(polygons))[out[0]][:40]} is out of range "
            f"[0, {n_vertices}): {text.strip()!r}"
        )
    return vertices, MeshAttributes(counts, corners)


def _clamped_int(token) -> int:
    """``int(token)`` held within int64, so a huge index is reported as out of range rather than overflowing."""
    return max(min(int(token), _INT64_MAX), -_INT64_MAX)


_INT64_MAX = 2**63 - 1


def _all_floats(tokens) -> bool:
    try:
        [float(t) for t in tokens]
    except ValueError:
        return False
    return True


def _all_ints(tokens) -> bool:
    try:
        [int(t) for t in tokens]
    except ValueError:
        return False
    return bool(tokens)


def _read_ply(path: str) -> tuple[np.ndarray, MeshAttributes]:
    return read_ply(_read_bytes(path), path)


def _read_stl(path: str) -> tuple[np.ndarray, MeshAttributes]:
    corners = read_stl(_read_bytes(path), path)
    vertices, faces = weld_coincident(corners.reshape(-1, 3), np.arange(corners.shape[0] * 3).reshape(-1, 3))
    return vertices, triangle_attributes(faces)


def _read_gltf(path: str) -> tuple[np.ndarray, MeshAttributes]:
    vertices, _, attributes = read_gltf(_read_bytes(path), path)
    return vertices, attributes


def weld_coincident(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices with bit-identical positions, keeping first-occurrence order.

    Formats without shared vertices (STL) or with vertices split at every
    attribute seam (glTF) would otherwise fall apart into pieces that the
    topology-based region growing of a handle cannot cross.
    """
    keys = vertices + 0.0  # -0.0 -> 0.0
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    remap = np.empty_like(order)
    remap[order] = np.arange(order.size)
    return vertices[first[order]], remap[inverse.ravel()][faces]


_READERS = {
    ".obj": read_obj,
    ".off": read_off,
    ".ply": _read_ply,
    ".stl": _read_stl,
    ".glb": _read_gltf,
    ".gltf": _read_gltf,
}


# --------------------------------------------------------------------------- writing


#: What ``sdeform plugins`` lists and ``sdeform export`` accepts (through ``sdeform_mesh_formats``).
FORMATS = [
    MeshFormat(".obj", read=True, write=True, description="Wavefront OBJ: polygons, UVs, normals, groups, materials"),
    MeshFormat(".ply", read=True, write=True, description="PLY: polygons and every vertex property"),
    MeshFormat(".glb", read=True, write=True, description="binary glTF 2.0: normals, UVs, colours, material"),
    MeshFormat(".gltf", read=True, write=True, description="glTF 2.0 text, buffer and textures embedded"),
    MeshFormat(".off", read=True, write=True, description="ASCII OFF: polygons"),
    MeshFormat(".stl", read=True, write=True, description="binary STL: triangles and face normals"),
]


@sdeform.hookimpl
def sdeform_mesh_formats():
    return FORMATS


@sdeform.hookimpl
def sdeform_write_mesh(path, mesh):
    """Write ``mesh`` (posed positions, attributes) to ``path`` if its suffix is a known format; ``True``, else ``None``."""
    path = os.fspath(path)
    writer = _WRITERS.get(os.path.splitext(path)[1].lower())
    if writer is None:
        return None
    if not isinstance(mesh, Mesh):
        raise MeshError(f"{path}: the mesh to write must be a sdeform.Mesh, got {type(mesh).__name__}")
    write_atomically(path, lambda tmp: writer(tmp, mesh), MeshError)
    return True


def _write_bytes(tmp: str, chunks) -> None:
    with open(tmp, "wb") as stream:
        for chunk in chunks:
            stream.write(chunk)


def _polygons(mesh: Mesh):
    """The attributes of ``mesh``, its triangles as polygons when it has none."""
    return mesh.attributes if mesh.attributes is not None else triangle_attributes(mesh.faces)


def write_obj(tmp: str, mesh: Mesh) -> None:
    """OBJ text: the source file's lines with positions and normals replaced, or a new file.

    Floats are written as shortest round-trip text (``%r``), so reading back is exact.
    """
    att = mesh.attributes
    if att is not None and att.source is not None and att.source.suffix == ".obj":
        source = ObjSource.of(att.source)
        if source.fits(mesh):
            _write_bytes(tmp, [source.rewritten(mesh.vertices, att.normals)])
            return
    att = _polygons(mesh)
    n = mesh.n_vertices
    parts = [f"# sdeform\n# {n} vertices, {att.n_polygons} polygons\n".encode(),
             (("v %r %r %r\n" * n) % tuple(mesh.vertices.ravel().tolist())).encode()]
    refs = [(att.corners + 1).tolist()]
    for prefix, layer in (("vt", att.texcoords), ("vn", att.normals)):
        if layer is None:
            refs.append(None)
            continue
        rows = att.corners if layer.index is None else layer.index
        parts.append(((f"{prefix}" + " %r" * layer.values.shape[1] + "\n") * len(layer.values)
                      % tuple(layer.values.ravel().tolist())).encode())
        refs.append((rows + 1).tolist())  # 0: the corner has none
    v, t, n = refs
    if t is None and n is None:
        tokens = list(map(str, v))
    elif n is None:
        tokens = [f"{a}/{b}" if b else str(a) for a, b in zip(v, t)]
    elif t is None:
        tokens = [f"{a}//{c}" if c else str(a) for a, c in zip(v, n)]
    else:
        tokens = [f"{a}/{b or ''}/{c}" if c else (f"{a}/{b}" if b else str(a)) for a, b, c in zip(v, t, n)]
    if (att.counts == att.counts[0]).all():
        k = int(att.counts[0])
        parts.append((("f" + " %s" * k + "\n") * att.n_polygons % tuple(tokens)).encode())
    else:
        ends = np.cumsum(att.counts).tolist()
        parts.append("".join("f " + " ".join(tokens[a:b]) + "\n"
                             for a, b in zip([0] + ends[:-1], ends)).encode())
    _write_bytes(tmp, parts)


def write_off(tmp: str, mesh: Mesh) -> None:
    """ASCII OFF with shortest round-trip floats (exact) and the polygons as they were."""
    att = _polygons(mesh)
    n, p = mesh.n_vertices, att.n_polygons
    body_v = (("%r %r %r\n" * n) % tuple(mesh.vertices.ravel().tolist())).encode()
    ends = np.cumsum(att.counts).tolist()
    corners = att.corners.astype(str).tolist()
    body_f = "".join(f"{b - a} " + " ".join(corners[a:b]) + "\n"
                     for a, b in zip([0] + ends[:-1], ends)).encode()
    _write_bytes(tmp, [f"OFF\n{n} {p} 0\n".encode(), body_v, body_f])


def write_stl(tmp: str, mesh: Mesh) -> None:
    """Binary STL (float32 corners and unit normals, zero for degenerate triangles)."""
    corners = mesh.vertices[mesh.faces]
    record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
    data = np.zeros(mesh.n_faces, dtype=record)
    data["normal"] = face_normals(mesh.vertices, mesh.faces)
    data["corners"] = corners
    header = b"binary STL written by sdeform".ljust(80, b" ")
    _write_bytes(tmp, [header, np.uint32(mesh.n_faces).tobytes(), data.tobytes()])


def gltf_builder(mesh: Mesh) -> GltfBuilder:
    """The glTF document of ``mesh`` (its positions, normals, UVs, colours and materials)."""
    layout = gltf_layout(mesh)
    return mesh_gltf(layout, mesh.vertices[layout.vertex], gltf_normals(mesh, layout),
                     name=os.path.splitext(os.path.basename(mesh.name))[0] or "mesh")


def gltf_normals(mesh: Mesh, layout) -> np.ndarray:
    """(w, 3) unit normals per glTF vertex (glTF requires unit NORMAL): the mesh's own, normalised, where it
    has them; recomputed from its polygons where it has none or one of no length. ``layout`` may be that of
    another pose of the mesh (the same polygons and layers: an animation's frames share the rest layout);
    the normals are this mesh's."""
    att = _polygons(mesh)
    smooth = polygon_vertex_normals(mesh.vertices, att.counts, att.corners)[layout.vertex]
    if layout.normals is None:
        out = smooth
    else:
        own = mesh.attributes.normals.values[np.maximum(layout.normal_rows, 0)]
        length = np.linalg.norm(own, axis=1, keepdims=True)
        usable = (layout.normal_rows >= 0) & (length[:, 0] > 1e-12)
        out = np.where(usable[:, None], own / np.where(usable[:, None], length, 1.0), smooth)
    bad = np.linalg.norm(out, axis=1) < 0.5  # a vertex no face uses, or of no area: any unit vector
    out[bad] = (0.0, 0.0, 1.0)
    return out


def write_glb(tmp: str, mesh: Mesh) -> None:
    """Binary glTF 2.0 (float32 attributes, uint32 indices, the texture embedded)."""
    _write_bytes(tmp, [gltf_builder(mesh).glb()])


def write_gltf(tmp: str, mesh: Mesh) -> None:
    """Text glTF 2.0 with the buffer (and texture) embedded as a base64 data URI: one self-contained file."""
    _write_bytes(tmp, [gltf_builder(mesh).gltf()])


def write_ply(tmp: str, mesh: Mesh) -> None:
    """PLY: the source file with positions and normals replaced, or a new binary file (float64 positions)."""
    _write_bytes(tmp, [ply_bytes(mesh)])


_WRITERS = {
    ".obj": write_obj,
    ".off": write_off,
    ".ply": write_ply,
    ".stl": write_stl,
    ".glb": write_glb,
    ".gltf": write_gltf,
}
