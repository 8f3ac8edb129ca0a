"""Our own PLY reader: the header parsed, every declared count checked against the bytes present
before anything is allocated, every index checked against the vertex count.

Open3D's reader (rply) crashes the process on a face indexing past the
vertices, reads a truncated file silently in part and allocates whatever a
header declares; this one raises :class:`MeshError` naming the file and the
fault instead (docs/reliability.md, "Files"). It reads ASCII, binary little-
and big-endian PLY; the vertex positions are ``x``, ``y``, ``z`` of element
``vertex`` (any numeric type) and the polygons the ``vertex_indices`` (or
``vertex_index``) list of element ``face``, in file order. Other elements and
properties are skipped.
"""

from __future__ import annotations

import struct
from array import array
from itertools import accumulate, chain
from dataclasses import dataclass

import numpy as np

from sdeform import MeshError

#: A header longer than this is refused (real headers are a few hundred bytes).
MAX_HEADER_BYTES = 1 << 16

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I"}  # list counts, for the record walk
_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_FACE_LISTS = ("vertex_indices", "vertex_index")


@dataclass
class Property:
    """One property of an element: a scalar of ``dtype``, or a list of ``dtype`` prefixed by a ``count`` scalar."""

    name: str
    dtype: str
    count: str | None = None


@dataclass
class Element:
    name: str
    count: int
    properties: list


@dataclass
class Polygons:
    """What :func:`read_ply` returns: positions and polygons, each polygon's corners one after the other."""

    vertices: np.ndarray  # (n, 3) float64
    corners: np.ndarray  # (sum(counts),) int64, each in [0, n)
    counts: np.ndarray  # (p,) int64, each at least 3


def parse_header(data: bytes, path: str) -> tuple[str | None, list[Element], int]:
    """The format's byte order (None for ASCII), the elements and the offset of the body."""
    if not data.startswith(b"ply"):
        raise MeshError(f"{path}: not a PLY file (it does not start with 'ply')")
    end = data.find(b"end_header", 0, MAX_HEADER_BYTES)
    if end < 0:
        what = "has no 'end_header'" if len(data) < MAX_HEADER_BYTES else f"has no 'end_header' in its first {MAX_HEADER_BYTES:,} bytes"
        raise MeshError(f"{path}: the PLY header {what} (truncated or not a PLY file)")
    body = end + len(b"end_header")
    if data[body:body + 2] == b"\r\n":
        body += 2
    elif data[body:body + 1] in (b"\n", b"\r"):
        body += 1
    else:
        raise MeshError(f"{path}: the PLY header's 'end_header' must end its line")
    try:
        lines = data[:end].decode("ascii").replace("\r\n", "\n").replace("\r", "\n").split("\n")
    except UnicodeDecodeError:
        raise MeshError(f"{path}: the PLY header is not ASCII text") from None
    if lines[0].strip() != "ply":
        raise MeshError(f"{path}: not a PLY file (its first line is not 'ply')")
    order, elements, seen_format = None, [], False
    for number, line in enumerate(lines[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        where = f"{path}: PLY header line {number}"
        if words[0] == "format":
            if seen_format or len(words) != 3 or words[1] not in _FORMATS or words[2] != "1.0":
                raise MeshError(f"{where}: expected 'format ascii|binary_little_endian|binary_big_endian 1.0', "
                                f"got {line.strip()!r}")
            order, seen_format = _FORMATS[words[1]], True
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise MeshError(f"{where}: expected 'element NAME COUNT', got {line.strip()!r}")
            elements.append(Element(words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                raise MeshError(f"{where}: a property before any element")
            elements[-1].properties.append(_property(words, where, line))
        else:
            raise MeshError(f"{where}: unknown header keyword {words[0][:40]!r}")
    if not seen_format:
        raise MeshError(f"{path}: the PLY header has no 'format' line")
    return order, elements, body


def _property(words: list, where: str, line: str) -> Property:
    if len(words) == 3 and words[1] in _TYPES:
        return Property(words[2], _TYPES[words[1]])
    if len(words) == 5 and words[1] == "list" and words[2] in _TYPES and words[3] in _TYPES:
        if _TYPES[words[2]][0] == "f":
            raise MeshError(f"{where}: a list's count must be an integer type, got {words[2]!r}")
        return Property(words[4], _TYPES[words[3]], _TYPES[words[2]])
    raise MeshError(f"{where}: expected 'property TYPE NAME' or 'property list COUNT_TYPE TYPE NAME' "
                    f"with PLY types, got {line.strip()[:80]!r}")


#: Vertex properties read into the mesh's attributes (all of them are kept by the PLY writer).
_NORMAL = ("nx", "ny", "nz")
_COLOR = ("red", "green", "blue", "alpha")
_UV = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))


def read_ply(data: bytes, path: str):
    """(positions, attributes) of the PLY file whose bytes are ``data``; :class:`MeshError` naming ``path``.

    Besides x, y, z and the polygons: per-vertex normals (nx ny nz), colours
    (red green blue [alpha]) and texture coordinates (s t, u v, texture_u
    texture_v). The file itself is kept (:class:`PlySource`) so that the writer
    writes every property back.
    """
    from sdeform.attributes import Layer, MeshAttributes, SourceFile

    order, elements, offset = parse_header(data, path)
    by_name = {e.name: e for e in elements}
    vertex, face = by_name.get("vertex"), by_name.get("face")
    if vertex is None or vertex.count == 0:
        raise MeshError(f"{path}: the PLY file declares no vertices")
    names = [p.name for p in vertex.properties]
    missing = [axis for axis in "xyz" if axis not in names]
    if missing or any(p.count is not None for p in vertex.properties if p.name in "xyz"):
        raise MeshError(f"{path}: the PLY vertices need scalar x, y and z properties, got {names}")
    if face is None or face.count == 0:
        raise MeshError(f"{path}: the PLY file declares no faces (a point cloud is not a mesh)")
    lists = [p for p in face.properties if p.count is not None and p.name in _FACE_LISTS]
    if not lists:
        raise MeshError(f"{path}: the PLY faces have no 'vertex_indices' list, got "
                        f"{[p.name for p in face.properties]}")
    scalars = {p.name: p for p in vertex.properties if p.count is None}
    wanted_vertex = ["x", "y", "z"] + [n for n in _NORMAL + _COLOR + tuple(chain(*_UV)) if n in scalars]
    read = _read_ascii if order is None else _read_binary
    spans = {}
    columns = read(data, offset, elements, order, path, wanted={"vertex": wanted_vertex, "face": [lists[0].name]},
                   spans=spans)
    table = columns["vertex"]
    vertices = np.stack([table[axis].astype(np.float64) for axis in "xyz"], axis=1)
    corners, counts = columns["face"][lists[0].name]
    polygons = _checked(path, vertices, corners, counts)
    normals = colors = texcoords = None
    if all(n in scalars for n in _NORMAL):
        normals = Layer(np.stack([table[n].astype(np.float64) for n in _NORMAL], axis=1))
    if all(n in scalars for n in _COLOR[:3]):
        rgba = [_unit(table[n], scalars[n].dtype) for n in _COLOR[:3]]
        rgba.append(_unit(table["alpha"], scalars["alpha"].dtype) if "alpha" in scalars
                    else np.ones(vertex.count))
        colors = Layer(np.stack(rgba, axis=1))
    for u, v in _UV:
        if u in scalars and v in scalars:
            texcoords = Layer(np.stack([table[u].astype(np.float64), table[v].astype(np.float64)], axis=1))
            break
    source = SourceFile(".ply", data)
    source.cache["ply"] = PlySource(data, order, elements, vertex, spans.get("vertex"), vertices, normals)
    return polygons.vertices, MeshAttributes(polygons.counts, polygons.corners, texcoords=texcoords,
                                             normals=normals, colors=colors, source=source)


def _unit(values: np.ndarray, dtype: str) -> np.ndarray:
    """A colour channel in [0, 1]: integer types scaled by their maximum, floats as they are."""
    values = np.asarray(values, dtype=np.float64)
    if dtype[0] in "iu":
        return values / float(np.iinfo(np.dtype(dtype)).max)
    return values


class PlySource:
    """A PLY file as read: written back with new positions and normals, every other byte kept."""

    def __init__(self, data: bytes, order, elements: list, vertex: Element, span, positions, normals):
        self.data, self.order, self.elements, self.vertex = data, order, elements, vertex
        self.span = span  # (start, end) of the vertex records: bytes, or lines for ASCII
        self.positions = positions
        self.normals = None if normals is None else normals.values

    @classmethod
    def of(cls, source) -> "PlySource":
        """The PlySource of a :class:`sdeform.attributes.SourceFile` holding a PLY file (parsed once)."""
        if "ply" not in source.cache:
            source.cache["ply"] = read_ply(source.data, "the source PLY")[1].source.cache["ply"]
        return source.cache["ply"]

    def fits(self, mesh) -> bool:
        return self.span is not None and mesh.n_vertices == self.vertex.count and \
            all(p.count is None for p in self.vertex.properties)

    def rewritten(self, positions: np.ndarray, normals) -> bytes:
        changed_rows = (positions != self.positions).any(axis=1)
        new_normals = None
        if normals is not None and self.normals is not None:
            new_normals = normals.values
            changed_rows |= (new_normals != self.normals).any(axis=1)
        if not changed_rows.any():
            return self.data
        start, end = self.span
        props = self.vertex.properties
        names = [p.name for p in props]
        if self.order is not None:
            dtype = _record_dtype(props, self.order)
            records = np.frombuffer(self.data, dtype=dtype, count=self.vertex.count, offset=start).copy()
            for k, axis in enumerate("xyz"):
                records[f"p{names.index(axis)}"] = positions[:, k]
            if new_normals is not None:
                for k, axis in enumerate(_NORMAL):
                    records[f"p{names.index(axis)}"] = new_normals[:, k]
            return self.data[:start] + records.tobytes() + self.data[end:]
        # ASCII: the changed records' lines are rewritten, shortest round-trip floats for float properties
        text = self.data[start:end].split(b"\n")
        replace = {names.index(axis): positions[:, k] for k, axis in enumerate("xyz")}
        if new_normals is not None:
            replace.update({names.index(axis): new_normals[:, k] for k, axis in enumerate(_NORMAL)})
        for row in np.flatnonzero(changed_rows).tolist():
            end_cr = text[row].endswith(b"\r")
            tokens = text[row].split()
            for column, values in replace.items():
                tokens[column] = _ascii_value(values[row], props[column].dtype)
            text[row] = b" ".join(tokens) + (b"\r" if end_cr else b"")
        return self.data[:start] + b"\n".join(text) + self.data[end:]


def _ascii_value(value: float, dtype: str) -> bytes:
    if dtype[0] == "f":
        return (str(np.float32(value)) if dtype == "f4" else repr(float(value))).encode()
    return str(int(round(value))).encode()


def ply_bytes(mesh) -> bytes:
    """A PLY file of ``mesh``: its source file with positions and normals replaced when it was read from
    one, else binary little-endian with float64 positions, float32 normals, uchar colours, float32 s t
    (per-vertex layers only) and the polygons."""
    att = mesh.attributes
    if att is not None and att.source is not None and att.source.suffix == ".ply":
        source = PlySource.of(att.source)
        if source.fits(mesh):
            return source.rewritten(mesh.vertices, att.normals)
    from sdeform.attributes import triangle_attributes

    if att is None:
        att = triangle_attributes(mesh.faces)
    n = mesh.n_vertices
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    header = ["ply", "format binary_little_endian 1.0", "comment written by sdeform", f"element vertex {n}",
              "property double x", "property double y", "property double z"]
    columns = {"x": mesh.vertices[:, 0], "y": mesh.vertices[:, 1], "z": mesh.vertices[:, 2]}
    if att.normals is not None and att.normals.per_vertex:
        for k, name in enumerate(_NORMAL):
            fields.append((name, "<f4"))
            header.append(f"property float {name}")
            columns[name] = att.normals.values[:, k]
    if att.colors is not None and att.colors.per_vertex:
        for k, name in enumerate(_COLOR):
            fields.append((name, "u1"))
            header.append(f"property uchar {name}")
            columns[name] = np.clip(np.round(att.colors.values[:, k] * 255), 0, 255)
    if att.texcoords is not None and att.texcoords.per_vertex:
        for k, name in enumerate(("s", "t")):
            fields.append((name, "<f4"))
            header.append(f"property float {name}")
            columns[name] = att.texcoords.values[:, k]
    header += [f"element face {att.n_polygons}", "property list uchar int vertex_indices", "end_header"]
    records = np.zeros(n, dtype=np.dtype(fields))
    for name, values in columns.items():
        records[name] = values
    if att.counts.max() > 255:
        raise MeshError(f"{mesh.name}: a polygon of {int(att.counts.max())} corners does not fit a PLY uchar count")
    starts = np.cumsum(att.counts) - att.counts
    out = np.empty(att.n_polygons + att.corners.size * 4, dtype=np.uint8)  # bytes: count, then int32 corners
    position = starts * 4 + np.arange(att.n_polygons)  # byte offset of each polygon's count
    out[position] = att.counts
    corner_bytes = att.corners.astype("<i4").view(np.uint8).reshape(-1, 4)
    owner = np.repeat(np.arange(att.n_polygons), att.counts)
    at = position[owner] + 1 + (np.arange(att.corners.size) - starts[owner]) * 4
    for b in range(4):
        out[at + b] = corner_bytes[:, b]
    return ("\n".join(header) + "\n").encode() + records.tobytes() + out.tobytes()


def _checked(path: str, vertices: np.ndarray, corners: np.ndarray, counts: np.ndarray) -> Polygons:
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise MeshError(f"{path}: vertex {k} has non-finite coordinates {vertices[k].tolist()} "
                        f"({int(bad.sum())} such vertices)")
    short = np.flatnonzero(counts < 3)
    if short.size:
        k = int(short[0])
        raise MeshError(f"{path}: face {k} has {int(counts[k])} corners; a face needs at least 3")
    out = np.flatnonzero((corners < 0) | (corners >= len(vertices)))
    if out.size:
        k = int(np.searchsorted(np.cumsum(counts), out[0], side="right"))
        raise MeshError(f"{path}: face {k} has vertex index {int(corners[out[0]])}, out of range "
                        f"[0, {len(vertices)}) ({out.size:,} such corners)")
    return Polygons(vertices, corners.astype(np.int64), counts.astype(np.int64))


# --------------------------------------------------------------------------- binary


def _read_binary(data: bytes, offset: int, elements: list, order: str, path: str, wanted: dict,
                 spans: dict | None = None) -> dict:
    """Wanted columns of each element: scalars as arrays, lists as (items, counts); ``spans`` gets each
    element's (start, end) byte offsets."""
    found = {}
    for element in elements:
        if element.count == 0:
            continue
        start = offset
        if all(p.count is None for p in element.properties):
            table, offset = _fixed_records(data, offset, element, order, path)
            found[element.name] = {name: table[name] for name in wanted.get(element.name, ())}
        else:
            found[element.name], offset = _list_records(data, offset, element, order, path,
                                                        wanted.get(element.name, ()))
        if spans is not None:
            spans[element.name] = (start, offset)
    extra = data[offset:]
    if extra.strip(b" \t\r\n\0"):
        raise MeshError(f"{path}: {len(extra):,} bytes follow the last element the header declares "
                        "(its counts are too small, or the file is not what its header says)")
    return found


def _record_dtype(properties: list, order: str, lengths=None) -> np.dtype:
    fields = []
    for k, p in enumerate(properties):
        if p.count is None:
            fields.append((f"p{k}", order + p.dtype))
        else:
            fields.append((f"n{k}", order + p.count))
            fields.append((f"p{k}", order + p.dtype, (lengths[k],)))
    return np.dtype(fields)


def _too_short(path: str, element: Element, size: int, need: int, have: int) -> MeshError:
    return MeshError(f"{path}: truncated: the header declares {element.count:,} {element.name} records of at least "
                     f"{size} bytes each ({need:,} bytes) but only {have:,} bytes are left")


def _fixed_records(data: bytes, offset: int, element: Element, order: str, path: str):
    dtype = _record_dtype(element.properties, order)
    need = element.count * dtype.itemsize  # Python ints: a lying count cannot overflow
    if need > len(data) - offset:
        raise _too_short(path, element, dtype.itemsize, need, len(data) - offset)
    records = np.frombuffer(data, dtype=dtype, count=element.count, offset=offset)  # a view: nothing copied
    table = {p.name: records[f"p{k}"] for k, p in enumerate(element.properties)}
    return table, offset + need


def _list_records(data: bytes, offset: int, element: Element, order: str, path: str, wanted):
    """Records with lists: all lists as long as the first record's (one vectorised read), else one by one."""
    props = element.properties
    # The smallest a record can be: its scalars, its lists' counts, and 3 corners in a face's list.
    minimum = sum(np.dtype(p.count or p.dtype).itemsize for p in props) + sum(
        3 * np.dtype(p.dtype).itemsize for p in props
        if p.count is not None and element.name == "face" and p.name in _FACE_LISTS)
    if element.count * minimum > len(data) - offset:
        raise _too_short(path, element, minimum, element.count * minimum, len(data) - offset)
    lengths, at = {}, offset
    for k, p in enumerate(props):  # the first record's list lengths
        if p.count is None:
            at += np.dtype(p.dtype).itemsize
            continue
        n = _count_at(data, at, p, order, path, element, 0)
        lengths[k] = n
        at += np.dtype(p.count).itemsize + n * np.dtype(p.dtype).itemsize
    if at > len(data):  # the first record alone does not fit: the walk names where the file ends
        return _varying_records(data, offset, element, order, path, wanted)
    dtype = _record_dtype(props, order, lengths)
    need = element.count * dtype.itemsize
    if need <= len(data) - offset:
        records = np.frombuffer(data, dtype=dtype, count=element.count, offset=offset)
        if all((records[f"n{k}"] == lengths[k]).all() for k in lengths):
            out = {}
            for k, p in enumerate(props):
                if p.name in wanted:
                    items = records[f"p{k}"] if p.count is not None else records[f"p{k}"][:, None]
                    out[p.name] = (items.reshape(-1), np.full(element.count, lengths.get(k, 1), dtype=np.int64))
            return out, offset + need
    return _varying_records(data, offset, element, order, path, wanted)


def _count_at(data: bytes, at: int, p: Property, order: str, path: str, element: Element, record: int) -> int:
    size = np.dtype(p.count).itemsize
    if at + size > len(data):
        raise MeshError(f"{path}: truncated in {element.name} {record:,} of {element.count:,}")
    n = int(np.frombuffer(data, dtype=order + p.count, count=1, offset=at)[0])
    if n < 0:
        raise MeshError(f"{path}: {element.name} {record:,} has a list of {n} {p.name}")
    return n


def _varying_records(data: bytes, offset: int, element: Element, order: str, path: str, wanted):
    """Records whose lists vary in length (polygon meshes), read one by one: linear in the records.

    Only the start and length of each wanted list are kept while walking (16
    bytes a record); the items are then gathered in one vectorised read.
    """
    props = element.properties
    steps = []  # per property: (fixed bytes, count struct, item size)
    for p in props:
        if p.count is None:
            steps.append((np.dtype(p.dtype).itemsize, None, 0))
        else:
            steps.append((0, struct.Struct(order + _STRUCT[p.count]), np.dtype(p.dtype).itemsize))
    keep = [k for k, p in enumerate(props) if p.name in wanted]
    lists = [k for k, p in enumerate(props) if p.count is not None]
    if len(lists) == 1 and keep == lists:  # a face with one list, the common polygon mesh: a tight loop
        starts, counts, at = _one_list_walk(data, offset, element, steps, lists[0], path)
    else:
        starts, counts, at = _general_walk(data, offset, element, steps, keep, path)
    return _gather_lists(data, props, keep, starts, counts, order), at


def _general_walk(data: bytes, offset: int, element: Element, steps: list, keep: list, path: str):
    """Start and length of each wanted list of every record, walking the records one by one."""
    props = element.properties
    starts = {k: np.empty(element.count, dtype=np.int64) for k in keep}
    counts = {k: np.empty(element.count, dtype=np.int64) for k in keep}
    end, at = len(data), offset
    for record in range(element.count):
        for k, (fixed, count, item) in enumerate(steps):
            if count is None:
                at += fixed
                continue
            if at + count.size > end:
                raise MeshError(f"{path}: truncated in {element.name} {record:,} of {element.count:,}")
            n = count.unpack_from(data, at)[0]
            at += count.size
            if n < 0:
                raise MeshError(f"{path}: {element.name} {record:,} has a list of {n} {props[k].name}")
            if k in starts:
                starts[k][record], counts[k][record] = at, n
            at += n * item
        if at > end:
            raise MeshError(f"{path}: truncated in {element.name} {record:,} of {element.count:,}")
    return starts, counts, at


def _one_list_walk(data: bytes, offset: int, element: Element, steps: list, k: int, path: str):
    """What :func:`_general_walk` finds, for records with a single list: about ten times faster.

    The record starts follow ``start + fixed + count * item`` from one to the
    next; ``itertools.accumulate`` runs that recurrence in C, and the counts
    are then read at the starts in one vectorised step.
    """
    before = sum(fixed for fixed, _, _ in steps[:k])
    count, item = steps[k][1], steps[k][2]
    fixed = before + count.size + sum(fixed for fixed, _, _ in steps[k + 1:])
    if count.format[-1] == "B":  # a uchar count: one byte, read by indexing
        def step(start, _):
            return start + fixed + data[start + before] * item
    else:
        unpack = count.unpack_from

        def step(start, _):
            return start + fixed + unpack(data, start + before)[0] * item
    try:
        starts = np.frombuffer(array("q", accumulate(range(element.count), step, initial=offset)), dtype=np.int64)
    except (IndexError, struct.error):
        starts = None
    n = None
    if starts is not None and starts[-1] <= len(data):
        n = (starts[1:] - starts[:-1] - fixed) // item if item else np.zeros(element.count, dtype=np.int64)
    if n is None or (n < 0).any():  # a negative count or a walk past the end: find the record to name
        _general_walk(data, offset, element, steps, [k], path)
        raise MeshError(f"{path}: truncated in the {element.name} records")
    return {k: starts[:-1] + before + count.size}, {k: n}, int(starts[-1])


def _gather_lists(data: bytes, props: list, keep: list, starts: dict, counts: dict, order: str) -> dict:
    """(items, counts) of each kept list, read through aligned views of ``data``."""
    out = {}
    for k in keep:
        p, n = props[k], counts[k]
        dtype = np.dtype(order + p.dtype)
        size = dtype.itemsize
        # Byte offset of every corner: its list's start plus its place in the list.
        position = np.repeat(starts[k] - np.cumsum(n * size) + n * size, n) + np.arange(int(n.sum())) * size
        items = np.empty(position.size, dtype=dtype)
        for shift in range(size):  # one aligned view per byte offset modulo the item size
            view = np.frombuffer(data, dtype=dtype, offset=shift, count=(len(data) - shift) // size)
            take = position % size == shift
            items[take] = view[(position[take] - shift) // size]
        out[p.name] = (items, n)
    return out


# --------------------------------------------------------------------------- ASCII


def _read_ascii(data: bytes, offset: int, elements: list, order, path: str, wanted: dict,
                spans: dict | None = None) -> dict:
    """Wanted columns of each element from text records, one record a line; ``spans`` gets each
    element's (start, end) byte offsets (its lines without the last line end)."""
    body = data[offset:]
    at = offset
    found, line = {}, 0
    for element in elements:
        if element.count == 0:
            continue
        if element.count > (len(body) + 1) // 2:  # a record is at least one digit and a line end
            raise MeshError(f"{path}: truncated: the header declares {element.count:,} {element.name} records "
                            f"but the file has only {len(body):,} bytes after its header")
        rows = body.split(b"\n", element.count)
        if len(rows) <= element.count:  # every record ends its line: a file cut inside its last line is refused
            raise MeshError(f"{path}: truncated: the header declares {element.count:,} {element.name} records "
                            f"but {max(len(rows) - 1, 0):,} complete lines follow")
        if spans is not None:
            length = sum(len(r) + 1 for r in rows[:element.count]) - 1
            spans[element.name] = (at, at + length)
            at += length + 1
        body = rows[element.count]
        found[element.name] = _ascii_records(rows[:element.count], element, path, line, wanted.get(element.name, ()))
        line += element.count
    if body.strip():
        raise MeshError(f"{path}: text follows the last element the header declares (its counts are too small)")
    return found


def _ascii_records(rows: list, element: Element, path: str, line: int, wanted) -> dict:
    props = element.properties
    tokens = [row.split() for row in rows]
    widths = np.fromiter(map(len, tokens), dtype=np.int64, count=len(tokens))
    if all(p.count is None for p in props) or (widths == widths[0]).all():
        try:
            table = np.array(tokens, dtype=np.float64)
        except ValueError:
            table = None
        if table is not None and table.ndim == 2:
            return _ascii_table(table, element, path, line, wanted)
    # Lists of varying length (a polygon mesh): record by record.
    out = {p.name: ([], []) for p in props if p.name in wanted}
    for r, row in enumerate(tokens):
        at = 0
        try:
            for p in props:
                if p.count is None:
                    value, at = row[at:at + 1], at + 1
                else:
                    n = int(row[at])
                    value, at = row[at + 1:at + 1 + n], at + 1 + max(n, 0)
                    if n < 0 or len(value) != n:
                        raise ValueError
                if p.name in out:
                    out[p.name][0].extend(float(v) for v in value)
                    out[p.name][1].append(len(value))
            if at != len(row):
                raise ValueError
        except (ValueError, IndexError):
            raise MeshError(f"{path}: {element.name} {r:,}: the record does not match the header's properties: "
                            f"{b' '.join(row)[:80].decode('ascii', 'replace')!r}") from None
    columns = {}
    for p in props:
        if p.name in out:
            items, n = out[p.name]
            values = np.array(items, dtype=np.float64)
            columns[p.name] = values if p.count is None else (_integral(values, path, element, p.name),
                                                               np.array(n, dtype=np.int64))
    return columns


def _ascii_table(table: np.ndarray, element: Element, path: str, line: int, wanted) -> dict:
    """Columns of records that all have the same number of tokens."""
    mismatch = MeshError(f"{path}: the {element.name} records have {table.shape[1]} numbers each, "
                         "which does not match the header's properties")
    out, column = {}, 0
    for p in element.properties:
        if column >= table.shape[1]:
            raise mismatch
        if p.count is None:
            if p.name in wanted:
                out[p.name] = table[:, column]
            column += 1
            continue
        n = table[:, column]
        if not (n == n[0]).all() or n[0] != int(n[0]) or not 0 <= n[0] <= table.shape[1] - column - 1:
            raise mismatch
        width = int(n[0])
        if p.name in wanted:
            items = table[:, column + 1:column + 1 + width]
            out[p.name] = (_integral(items.reshape(-1), path, element, p.name),
                           np.full(len(table), width, dtype=np.int64))
        column += 1 + width
    if column != table.shape[1]:
        raise mismatch
    return out


def _integral(values: np.ndarray, path: str, element: Element, name: str) -> np.ndarray:
    """Float tokens that must be integer indices (a huge or fractional one is refused, never wrapped)."""
    if values.size and not (np.isfinite(values).all() and (values == np.round(values)).all()
                            and np.abs(values).max() < 2 ** 53):
        raise MeshError(f"{path}: the {element.name} {name} must be integers in range")
    return values.astype(np.int64)
