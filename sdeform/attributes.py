"""What a mesh file holds besides positions and triangles: polygons, texture coordinates,
normals, colours, groups and materials, kept so that an export writes them back.

The deformation works on :class:`sdeform.Mesh`'s triangles; a mesh read from a
file also carries a :class:`MeshAttributes` (``Mesh.attributes``) with the
file's polygons and the attributes on them. Positions are never stored here:
they are the mesh's (at rest) or the document's (posed). docs/mesh-formats.md
says what each format keeps.

Per-corner attributes are indexed, as in OBJ: a :class:`Layer` holds a table
of values and, for every polygon corner, the row it uses (so UV and normal
seams are kept without splitting vertices); a layer without an index has one
row per vertex.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import numpy as np

from .errors import MeshError


def _frozen(array, dtype) -> np.ndarray:
    a = np.array(array, dtype=dtype, copy=True)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Layer:
    """One attribute: ``values`` (k, d) and, per polygon corner, the row it uses.

    ``index`` is (c,) int64 with one entry per corner of ``MeshAttributes.corners``
    (-1 where a corner has none), or ``None`` for a per-vertex layer whose
    ``values`` has one row per vertex.
    """

    values: np.ndarray
    index: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "values", _frozen(self.values, np.float64))
        if self.index is not None:
            object.__setattr__(self, "index", _frozen(self.index, np.int64))

    @property
    def per_vertex(self) -> bool:
        return self.index is None

    def at_corners(self, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(c, d) the value at every corner and (c,) bool whether it has one."""
        rows = corners if self.index is None else self.index
        has = rows >= 0
        return self.values[np.where(has, rows, 0)], has

    def with_values(self, values) -> "Layer":
        return Layer(values, self.index)


@dataclass(frozen=True)
class Material:
    """A material as far as exports need it: a base colour and, optionally, its texture image."""

    name: str
    base_color: tuple = (0.8, 0.8, 0.8, 1.0)  # linear RGBA
    texture: str | None = None  # path of the base-colour image file, as resolved when read
    texture_bytes: bytes | None = field(default=None, repr=False)  # the image itself, for an embedded one
    texture_mime: str | None = None


@dataclass(frozen=True, eq=False)
class SourceFile:
    """The bytes of the file a mesh was read from, for a writer of the same format to write it back
    with only positions and normals replaced (``suffix`` names the format: ".obj", ".ply").

    Plain data (sessions store it); ``cache`` holds what a writer parsed from it.
    """

    suffix: str
    data: bytes = field(repr=False)
    cache: dict = field(default_factory=dict, repr=False, compare=False)


@dataclass(frozen=True, eq=False)
class MeshAttributes:
    """A mesh file's polygons and the attributes on them (everything but positions).

    Attributes
    ----------
    counts : (p,) int64
        Corners of each polygon, in file order (each at least 3).
    corners : (c,) int64
        Vertex index of every polygon corner, polygon after polygon.
    texcoords, normals, colors : Layer or None
        Texture coordinates (d = 2), normals (d = 3, unit), colours (d = 4, RGBA in [0, 1]).
    polygon_material : (p,) int64 or None
        Index into ``materials`` per polygon (-1: none).
    materials : tuple of Material
    material_libraries : tuple of str
        The ``mtllib`` files as the source names them (referenced, never rewritten).
    source : SourceFile or None
        The file as read, for a writer of the same format to write back what
        the generic fields do not hold (OBJ lines, PLY properties). ``None``
        for a mesh built in code or read from a format written from scratch.
    """

    counts: np.ndarray
    corners: np.ndarray
    texcoords: Layer | None = None
    normals: Layer | None = None
    colors: Layer | None = None
    polygon_material: np.ndarray | None = None
    materials: tuple = ()
    material_libraries: tuple = ()
    source: SourceFile | None = None

    def __post_init__(self):
        object.__setattr__(self, "counts", _frozen(self.counts, np.int64))
        object.__setattr__(self, "corners", _frozen(self.corners, np.int64))
        if self.polygon_material is not None:
            object.__setattr__(self, "polygon_material", _frozen(self.polygon_material, np.int64))

    @property
    def n_polygons(self) -> int:
        return int(self.counts.size)

    @property
    def triangle_corners(self) -> np.ndarray:
        """(m, 3) int64 for every triangle of the fan triangulation, its corners' places in ``corners``."""
        return fan_triangulate(np.arange(self.corners.size), self.counts)

    @property
    def triangle_polygon(self) -> np.ndarray:
        """(m,) int64 the polygon each triangle of the fan triangulation comes from."""
        return np.repeat(np.arange(self.counts.size), self.counts - 2)

    def check(self, n_vertices: int, name: str) -> None:
        """Raise :class:`MeshError` if the attributes do not fit a mesh of ``n_vertices`` vertices."""
        if self.counts.ndim != 1 or self.corners.ndim != 1 or int(self.counts.sum()) != self.corners.size:
            raise MeshError(f"{name}: polygon counts and corners do not match")
        if self.counts.size and self.counts.min() < 3:
            raise MeshError(f"{name}: a polygon needs at least 3 corners")
        if self.corners.size and (self.corners.min() < 0 or self.corners.max() >= n_vertices):
            raise MeshError(f"{name}: polygon corners out of range [0, {n_vertices})")
        for what, layer, width in (("texcoords", self.texcoords, 2), ("normals", self.normals, 3),
                                   ("colors", self.colors, 4)):
            if layer is None:
                continue
            if layer.values.ndim != 2 or layer.values.shape[1] != width:
                raise MeshError(f"{name}: {what} must be (k, {width}), got {layer.values.shape}")
            if layer.index is None:
                if len(layer.values) != n_vertices:
                    raise MeshError(f"{name}: per-vertex {what} need {n_vertices} rows, got {len(layer.values)}")
            elif layer.index.shape != self.corners.shape or (layer.index.size and (
                    layer.index.min() < -1 or layer.index.max() >= len(layer.values))):
                raise MeshError(f"{name}: {what} index does not match the corners or is out of range")

    def describe(self) -> str:
        """One line of what the attributes hold, for ``sdeform info``."""
        sizes = np.bincount(np.minimum(self.counts, 5))
        kinds = [f"{int(sizes[k]):,} {name}" for k, name in ((3, "triangles"), (4, "quads"), (5, "larger polygons"))
                 if k < sizes.size and sizes[k]]
        parts = [f"{self.n_polygons:,} polygons ({', '.join(kinds)})"]
        for name, layer in (("texture coordinates", self.texcoords), ("normals", self.normals),
                            ("colours", self.colors)):
            if layer is not None:
                parts.append(f"{len(layer.values):,} {name} " + ("per vertex" if layer.per_vertex else "on corners"))
        if self.materials:
            textured = sum(m.texture_bytes is not None for m in self.materials)
            parts.append(f"{len(self.materials)} materials ({textured} textured)")
        if self.source is not None:
            parts.append(f"source {self.source.suffix} file kept ({len(self.source.data):,} bytes)")
        return "; ".join(parts)

    def replace(self, **changes) -> "MeshAttributes":
        return replace(self, **changes)


def fan_triangulate(corners: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Return (sum(counts - 2), 3) triangles fanning each polygon from its first corner.

    Parameters
    ----------
    corners : (sum(counts),) int
        Vertex indices of all polygons, one after the other.
    counts : (p,) int
        Number of corners of each polygon, each at least 3.
    """
    corners = np.asarray(corners)
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.cumsum(counts) - counts
    per_polygon = counts - 2
    polygon = np.repeat(np.arange(counts.size), per_polygon)
    first = starts[polygon]
    step = np.arange(polygon.size) - np.repeat(np.cumsum(per_polygon) - per_polygon, per_polygon) + 1
    return np.stack([corners[first], corners[first + step], corners[first + step + 1]], axis=1)


def triangle_attributes(faces: np.ndarray) -> MeshAttributes:
    """The attributes of a plain triangle mesh: its triangles as polygons, nothing else."""
    faces = np.asarray(faces, dtype=np.int64)
    return MeshAttributes(np.full(len(faces), 3, dtype=np.int64), faces.ravel())


# --------------------------------------------------------------------------- posed normals


def normal_transforms(jacobian: np.ndarray) -> np.ndarray:
    """(n, 3, 3) the matrices that carry normals through a deformation with these Jacobians.

    A normal n at a vertex whose neighbourhood is mapped by J becomes
    cof(J) n = det(J) J^-T n (its direction stays perpendicular to the carried
    tangent plane whatever the stretch); computed as the cofactor matrix so
    that a singular J needs no inverse.
    """
    J = np.asarray(jacobian, dtype=np.float64)
    c0, c1, c2 = J[:, :, 0], J[:, :, 1], J[:, :, 2]
    # cof(J) columns: cross products of J's columns
    return np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=2)


def carry_normals(values: np.ndarray, vertex: np.ndarray, cofactors: np.ndarray,
                  fallback: np.ndarray) -> np.ndarray:
    """Unit normals ``values`` at vertices ``vertex`` carried by ``cofactors`` (per vertex).

    Where the carried normal has no length (a collapsed neighbourhood) the
    ``fallback`` normal is used.
    """
    carried = np.einsum("kij,kj->ki", cofactors[vertex], values)
    length = np.linalg.norm(carried, axis=1, keepdims=True)
    ok = length[:, 0] > 1e-30
    out = np.array(fallback, dtype=np.float64, copy=True)
    out[ok] = carried[ok] / length[ok]
    return out


def turned_onto(a: np.ndarray, b: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Each row of ``x`` turned by the smallest rotation taking unit ``a`` onto unit ``b`` (row by row).

    Rows where ``a`` or ``b`` is zero, or they are opposite, are left as they are.
    """
    v = np.cross(a, b)
    c = np.einsum("ij,ij->i", a, b)
    ok = (np.einsum("ij,ij->i", a, a) > 0.25) & (np.einsum("ij,ij->i", b, b) > 0.25) & (c > -1 + 1e-9)
    k = np.where(ok, 1.0 / np.where(ok, 1.0 + c, 1.0), 0.0)
    turned = x * c[:, None] + np.cross(v, x) + v * (np.einsum("ij,ij->i", v, x) * k)[:, None]
    return np.where(ok[:, None], turned, x)


def polygon_vertex_normals(positions: np.ndarray, counts: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(n, 3) area-weighted unit vertex normals of the polygons (through their fan triangles)."""
    from .mesh import vertex_normals

    return vertex_normals(positions, fan_triangulate(corners, counts))


# --------------------------------------------------------------------------- sessions


def encode_attributes(att: MeshAttributes) -> dict:
    """The attributes as a session's plain data (docs/session-format.md, ``mesh.attributes``)."""
    from .serial import encode_array

    def layer(value):
        if value is None:
            return None
        return {"values": encode_array(value.values.astype("<f8")),
                "index": None if value.index is None else encode_array(value.index.astype("<i8"))}

    def blob(data):
        return None if data is None else encode_array(np.frombuffer(data, dtype="|u1"))

    return {
        "counts": encode_array(att.counts.astype("<i8")), "corners": encode_array(att.corners.astype("<i8")),
        "texcoords": layer(att.texcoords), "normals": layer(att.normals), "colors": layer(att.colors),
        "polygon_material": None if att.polygon_material is None else encode_array(att.polygon_material.astype("<i8")),
        "materials": [{"name": m.name, "base_color": [float(x) for x in m.base_color], "texture": m.texture,
                       "texture_bytes": blob(m.texture_bytes), "texture_mime": m.texture_mime}
                      for m in att.materials],
        "material_libraries": list(att.material_libraries),
        "source": None if att.source is None else {"suffix": att.source.suffix, "zlib": blob(_compressed(att.source))},
    }


def _compressed(source: SourceFile) -> bytes:
    """The source file zlib-compressed, once per source (every save of a session stores it)."""
    import zlib

    if "zlib" not in source.cache:
        source.cache["zlib"] = zlib.compress(source.data, 6)
    return source.cache["zlib"]


_ATTRIBUTE_KEYS = {"counts", "corners", "texcoords", "normals", "colors", "polygon_material", "materials",
                   "material_libraries", "source"}


def decode_attributes(data, n_vertices: int, name: str) -> MeshAttributes:
    """The attributes from a session's plain data; :class:`SessionError` on any fault."""
    import zlib

    from .errors import SessionError
    from .serial import decode_array

    if not isinstance(data, dict) or set(data) != _ATTRIBUTE_KEYS:
        raise SessionError(f"the mesh attributes must hold exactly {sorted(_ATTRIBUTE_KEYS)}")

    def layer(value, what):
        if value is None:
            return None
        if not isinstance(value, dict) or set(value) != {"values", "index"}:
            raise SessionError(f"mesh attributes {what}: must hold exactly values and index")
        index = None if value["index"] is None else decode_array(value["index"], f"mesh {what} index", "<i8", 1)
        return Layer(decode_array(value["values"], f"mesh {what} values", "<f8", 2), index)

    def blob(value, what):
        return None if value is None else decode_array(value, what, "|u1", 1).tobytes()

    def text(value, what, optional=True):
        if (value is None and optional) or isinstance(value, str):
            return value
        raise SessionError(f"mesh attributes {what} must be text")

    materials = []
    if not isinstance(data["materials"], list) or not isinstance(data["material_libraries"], list):
        raise SessionError("mesh attributes materials and material_libraries must be lists")
    for k, m in enumerate(data["materials"]):
        keys = {"name", "base_color", "texture", "texture_bytes", "texture_mime"}
        if not isinstance(m, dict) or set(m) != keys:
            raise SessionError(f"mesh material {k} must hold exactly {sorted(keys)}")
        color = m["base_color"]
        if not isinstance(color, list) or len(color) != 4 or not all(isinstance(x, (int, float)) for x in color):
            raise SessionError(f"mesh material {k}: base_color must be 4 numbers")
        materials.append(Material(text(m["name"], "material name", False), tuple(float(x) for x in color),
                                  text(m["texture"], "texture"), blob(m["texture_bytes"], f"material {k} texture"),
                                  text(m["texture_mime"], "texture mime type")))
    source = data["source"]
    if source is not None:
        if not isinstance(source, dict) or set(source) != {"suffix", "zlib"}:
            raise SessionError("mesh attributes source must hold exactly suffix and zlib")
        from .fileio import MAX_FILE_BYTES

        try:
            inflate = zlib.decompressobj()
            raw = inflate.decompress(blob(source["zlib"], "mesh source file"), MAX_FILE_BYTES + 1)
        except zlib.error as exc:
            raise SessionError(f"mesh source file: cannot be decompressed ({exc})") from None
        if len(raw) > MAX_FILE_BYTES or inflate.unconsumed_tail or not inflate.eof:
            raise SessionError("mesh source file: larger than a mesh file may be, or its compressed data is cut short")
        packed = blob(source["zlib"], "mesh source file")
        source = SourceFile(text(source["suffix"], "source suffix", False), raw)
        source.cache["zlib"] = packed
    material = data["polygon_material"]
    att = MeshAttributes(decode_array(data["counts"], "mesh polygon counts", "<i8", 1),
                         decode_array(data["corners"], "mesh polygon corners", "<i8", 1),
                         texcoords=layer(data["texcoords"], "texcoords"), normals=layer(data["normals"], "normals"),
                         colors=layer(data["colors"], "colors"),
                         polygon_material=None if material is None else decode_array(material, "mesh polygon materials",
                                                                                     "<i8", 1),
                         materials=tuple(materials),
                         material_libraries=tuple(text(x, "material library", False)
                                                  for x in data["material_libraries"]),
                         source=source)
    try:
        att.check(n_vertices, name)
    except MeshError as exc:
        raise SessionError(f"the mesh attributes are invalid: {exc}") from None
    if att.polygon_material is not None and (att.polygon_material.shape != att.counts.shape or (
            att.polygon_material.size and att.polygon_material.max() >= len(att.materials))):
        raise SessionError("the mesh's polygon materials do not match its polygons and materials")
    return att
