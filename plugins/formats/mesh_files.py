"""Built-in mesh reading and writing through the ``sdeform_read_mesh`` / ``sdeform_write_mesh`` hooks.

Formats, by suffix (case-insensitive):

======== ====================================== ==========================================
suffix   read                                   write
======== ====================================== ==========================================
.obj     own parser: polygons fan-triangulated, own writer, exact (shortest round-trip
         ``v/vt/vn`` and negative indices,      float text)
         texture coordinates and normals
         ignored, so vertices = ``v`` lines
.off     own parser, polygons fan-triangulated  own writer, exact
.ply     own reader (``ply.py``: ASCII and      Open3D, binary float64, exact
         binary, keeps the file's vertices,
         polygons fan-triangulated)
.stl     own reader (``stl.py``), then exactly  own binary writer, float32
         coincident corners welded
.glb     Open3D (ASSIMP) after our structural   own writer: one mesh, float32 positions,
.gltf    checks, then coincident positions      uint32 indices (.gltf: buffer embedded)
         welded
======== ====================================== ==========================================

Every reader reads only a regular file of at most ``sdeform.fileio.MAX_FILE_BYTES``
and checks declared counts against the bytes present before allocating
(docs/reliability.md, "Files"). Open3D is imported only inside the functions
that need it, so ``import sdeform`` and reading ``.obj``/``.off``/``.ply``/``.stl``
never load it. Every write goes to a
temporary file in the destination folder and is moved into place with
``os.replace``, so a failed export never leaves half a file where an old one was.
"""

from __future__ import annotations

import base64
import json
import os
import re
from itertools import chain

import numpy as np

import sdeform
from sdeform import Mesh, MeshError
from sdeform.fileio import checked_regular_file, read_regular_file, write_atomically

from .ply import read_ply
from .stl import read_stl

_COMMENT = re.compile(r"#[^\n]*")
# Statement bodies after "v" and "f" at a line start; an inline "#" ends them.
_OBJ_VERTEX = re.compile(rb"^v[ \t]+([^\n#]*)", re.MULTILINE)
_OBJ_FACE = re.compile(rb"^f[ \t]+([^\n#]*)", re.MULTILINE)
_INDENT = re.compile(rb"^[ \t]+", re.MULTILINE)
_AFTER_SLASH = re.compile(rb"/\S*")
_SPACES = re.compile(rb"[ \t\r\f\v]{2,}|[\t\r\f\v]")  # anything but a single space
_EDGE_SPACE = re.compile(rb" ?\n ?")


# --------------------------------------------------------------------------- reading


@sdeform.hookimpl
def sdeform_read_mesh(path):
    """Read ``path`` as a triangle mesh if its suffix is a known format, else ``None``."""
    path = os.fspath(path)
    reader = _READERS.get(os.path.splitext(path)[1].lower())
    if reader is None:
        return None
    try:
        vertices, faces = reader(path)
    except OSError as exc:
        raise MeshError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    return Mesh(vertices, faces, name=path)


def _read_bytes(path: str) -> bytes:
    return read_regular_file(path, MeshError, what="mesh file")


def _read_text(path: str) -> str:
    return _read_bytes(path).decode("utf-8", errors="replace")


def read_obj(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Return ((n, 3) float64 positions, (m, 3) int64 triangles) of a Wavefront OBJ file.

    One vertex per ``v`` line (``vt``/``vn`` are ignored, so texture seams never
    split vertices); ``f`` polygons of any size are triangulated as a fan from
    their first corner; negative indices count back from the last ``v`` line
    before the face. Raises :class:`MeshError` naming the path and line.
    """
    data = _read_bytes(path)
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
    return vertices, fan_triangulate(index, counts)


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


def fan_triangulate(corners: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Return (sum(counts - 2), 3) triangles fanning each polygon from its first corner.

    Parameters
    ----------
    corners : (sum(counts),) int
        Vertex indices of all polygons, one after the other.
    counts : (p,) int
        Number of corners of each polygon, each at least 3.
    """
    starts = np.cumsum(counts) - counts
    per_polygon = counts - 2
    polygon = np.repeat(np.arange(counts.size), per_polygon)
    first = starts[polygon]
    step = np.arange(polygon.size) - np.repeat(np.cumsum(per_polygon) - per_polygon, per_polygon) + 1
    return np.stack([corners[first], corners[first + step], corners[first + step + 1]], axis=1)


def read_off(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Return ((n, 3) float64 positions, (m, 3) int64 triangles) of an ASCII OFF file.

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
    return vertices, fan_triangulate(corners, counts)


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


def _read_ply(path: str) -> tuple[np.ndarray, np.ndarray]:
    polygons = read_ply(_read_bytes(path), path)
    return polygons.vertices, fan_triangulate(polygons.corners, polygons.counts)


def _read_stl(path: str) -> tuple[np.ndarray, np.ndarray]:
    corners = read_stl(_read_bytes(path), path)
    return weld_coincident(corners.reshape(-1, 3), np.arange(corners.shape[0] * 3).reshape(-1, 3))


def _read_gltf(path: str) -> tuple[np.ndarray, np.ndarray]:
    check_gltf(_read_bytes(path), path)
    return _read_open3d(path, weld=True)


def check_gltf(data: bytes, path: str) -> None:
    """Refuse a .glb/.gltf file whose container is inconsistent, before ASSIMP reads it.

    A GLB's declared length must be the file's and its chunks must fit in it;
    the JSON must parse, and each buffer's ``byteLength`` must fit in what an
    embedded buffer holds. (ASSIMP's own checks of accessors remain.)
    """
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
        text, binary = chunks[0][1], [c for kind, c in chunks[1:] if kind == b"BIN\0"]
    else:
        text, binary = data, []
    try:
        gltf = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise MeshError(f"{path}: not a glTF file (its JSON does not parse)") from None
    if not isinstance(gltf, dict):
        raise MeshError(f"{path}: not a glTF file (its JSON is not an object)")
    buffers = gltf.get("buffers", [])
    if not isinstance(buffers, list):
        raise MeshError(f"{path}: glTF 'buffers' must be a list")
    for k, buffer in enumerate(buffers):
        length = buffer.get("byteLength") if isinstance(buffer, dict) else None
        if type(length) is not int or length < 0:
            raise MeshError(f"{path}: glTF buffer {k} has no valid byteLength")
        uri = buffer.get("uri")
        if uri is None:
            have = len(binary[0]) if binary and k == 0 else 0
        elif isinstance(uri, str) and uri.startswith("data:"):
            have = len(uri) * 3 // 4
        else:
            raise MeshError(f"{path}: glTF buffer {k} refers to another file ({str(uri)[:60]!r}); "
                            "sdeform reads self-contained .glb/.gltf files only")
        if length > have:
            raise MeshError(f"{path}: glTF buffer {k} declares {length:,} bytes but holds {have:,} (truncated)")


def _read_open3d(path: str, weld: bool) -> tuple[np.ndarray, np.ndarray]:
    """Positions and triangles through Open3D; ``weld`` merges exactly coincident positions."""
    import open3d as o3d

    checked_regular_file(path, MeshError, what="mesh file")

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh = o3d.io.read_triangle_mesh(path, enable_post_processing=False, print_progress=False)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.triangles, dtype=np.int64)
    if vertices.shape[0] == 0:
        kind = os.path.splitext(path)[1].lstrip(".").upper()
        raise MeshError(f"{path}: not a readable {kind} mesh (broken, empty, or unsupported variant)")
    if weld and faces.size:
        vertices, faces = weld_coincident(vertices, faces)
    return vertices, faces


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


@sdeform.hookimpl
def sdeform_write_mesh(path, vertices, faces):
    """Write a triangle mesh to ``path`` if its suffix is a known format; return ``True``, else ``None``."""
    path = os.fspath(path)
    writer = _WRITERS.get(os.path.splitext(path)[1].lower())
    if writer is None:
        return None
    vertices, faces = _checked_arrays(path, vertices, faces)
    write_atomically(path, lambda tmp: writer(tmp, vertices, faces), MeshError)
    return True


def _checked_arrays(path, vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise MeshError(f"{path}: vertices to write must be a non-empty (n, 3) array, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise MeshError(f"{path}: faces to write must be an (m, 3) integer array, got {f.dtype} {f.shape}")
    if not np.isfinite(v).all():
        raise MeshError(f"{path}: refusing to write non-finite vertex coordinates")
    if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
        raise MeshError(f"{path}: face indices out of range [0, {v.shape[0]})")
    return v, f.astype(np.int64)


def _write_bytes(tmp: str, chunks) -> None:
    with open(tmp, "wb") as stream:
        for chunk in chunks:
            stream.write(chunk)


def write_obj(tmp: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """OBJ text with shortest round-trip floats (``%r``), so reading back is exact."""
    n, m = len(vertices), len(faces)
    head = f"# sdeform\n# {n} vertices, {m} triangles\n".encode()
    body_v = (("v %r %r %r\n" * n) % tuple(vertices.ravel().tolist())).encode()
    body_f = (("f %d %d %d\n" * m) % tuple((faces + 1).ravel().tolist())).encode()
    _write_bytes(tmp, [head, body_v, body_f])


def write_off(tmp: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """ASCII OFF with shortest round-trip floats, so reading back is exact."""
    n, m = len(vertices), len(faces)
    body_v = (("%r %r %r\n" * n) % tuple(vertices.ravel().tolist())).encode()
    body_f = (("3 %d %d %d\n" * m) % tuple(faces.ravel().tolist())).encode()
    _write_bytes(tmp, [f"OFF\n{n} {m} 0\n".encode(), body_v, body_f])


def write_stl(tmp: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Binary STL (float32 corners and unit normals, zero for degenerate triangles)."""
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)
    record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
    data = np.zeros(len(faces), dtype=record)
    data["normal"] = normals
    data["corners"] = corners
    header = b"binary STL written by sdeform".ljust(80, b" ")
    _write_bytes(tmp, [header, np.uint32(len(faces)).tobytes(), data.tobytes()])


def _gltf_parts(vertices: np.ndarray, faces: np.ndarray) -> tuple[dict, bytes]:
    """The glTF 2.0 JSON and binary buffer of one triangle mesh (uint32 indices, float32 positions)."""
    indices = faces.astype("<u4").tobytes()
    positions32 = vertices.astype("<f4")
    positions = positions32.tobytes()
    offset = len(indices)  # a multiple of 4, as float32 accessors need
    buffer = indices + positions
    gltf = {
        "asset": {"version": "2.0", "generator": "sdeform"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0, "mode": 4}]}],
        "buffers": [{"byteLength": len(buffer)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(indices), "target": 34963},
            {"buffer": 0, "byteOffset": offset, "byteLength": len(positions), "target": 34962},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5125, "count": int(faces.size), "type": "SCALAR"},
            {
                "bufferView": 1,
                "componentType": 5126,
                "count": len(vertices),
                "type": "VEC3",
                "min": positions32.min(axis=0).astype(float).tolist(),
                "max": positions32.max(axis=0).astype(float).tolist(),
            },
        ],
    }
    return gltf, buffer


def write_glb(tmp: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Binary glTF 2.0: a JSON chunk and a BIN chunk, each padded to 4 bytes."""
    gltf, buffer = _gltf_parts(vertices, faces)
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    buffer += b"\0" * (-len(buffer) % 4)
    total = 12 + 8 + len(text) + 8 + len(buffer)
    _write_bytes(
        tmp,
        [
            b"glTF" + np.array([2, total], "<u4").tobytes(),
            np.array([len(text), 0x4E4F534A], "<u4").tobytes(),  # "JSON"
            text,
            np.array([len(buffer), 0x004E4942], "<u4").tobytes(),  # "BIN\0"
            buffer,
        ],
    )


def write_gltf(tmp: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Text glTF 2.0 with the buffer embedded as a base64 data URI (one self-contained file)."""
    gltf, buffer = _gltf_parts(vertices, faces)
    gltf["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(buffer).decode()
    _write_bytes(tmp, [json.dumps(gltf).encode()])


def write_ply(tmp: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Binary PLY with float64 positions through Open3D (exact)."""
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.array(vertices)), o3d.utility.Vector3iVector(faces.astype(np.int32))
    )
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        ok = o3d.io.write_triangle_mesh(tmp, mesh, write_ascii=False, write_vertex_normals=False)
    if not ok:
        raise OSError("Open3D's PLY writer failed")


_WRITERS = {
    ".obj": write_obj,
    ".off": write_off,
    ".ply": write_ply,
    ".stl": write_stl,
    ".glb": write_glb,
    ".gltf": write_gltf,
}
