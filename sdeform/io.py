"""Reading and writing mesh files through the plugins' hooks."""

from __future__ import annotations

import logging
import os
from typing import NamedTuple

import numpy as np

from .attributes import carry_normals, normal_transforms, turned_onto
from .errors import MeshError
from .fileio import checked_regular_file, file_path
from .mesh import Mesh, normalised, vertex_normals
from .pluginmanager import default_plugin_manager

log = logging.getLogger(__name__)


class MeshFormat(NamedTuple):
    """A mesh file format a plugin declares through ``sdeform_mesh_formats``."""

    suffix: str  # ".obj", lower case
    read: bool
    write: bool
    description: str = ""


def load_mesh(path, plugin_manager=None) -> Mesh:
    """Read a mesh file (.ply .obj .off .stl .glb .gltf with the built-in reader).

    The mesh keeps what the file holds besides positions (``Mesh.attributes``:
    polygons, texture coordinates, normals, colours, materials) for exports.
    Raises :class:`MeshError` for a missing file, one that is not a regular
    file (a folder, device, pipe or socket) or is larger than
    ``sdeform.fileio.MAX_FILE_BYTES``, an unknown format or a broken file,
    naming the path.
    """
    checked_regular_file(path, MeshError, what="mesh file")  # a device or pipe never ends or blocks
    path = os.fsdecode(os.fspath(path))
    pm = plugin_manager or default_plugin_manager()
    mesh = pm.hook.sdeform_read_mesh(path=path)
    if mesh is None:
        raise MeshError(f"{path}: unknown mesh format {os.path.splitext(path)[1] or '(no suffix)'!r}")
    return mesh


def mesh_formats(plugin_manager=None) -> list[tuple[MeshFormat, str]]:
    """Every (format, plugin name) the plugins declare, in the order they are tried."""
    return declared_formats("sdeform_mesh_formats", plugin_manager)


def declared_formats(hook: str, plugin_manager=None) -> list[tuple[MeshFormat, str]]:
    """Every (format, plugin name) the plugins return from the declaring ``hook``, in the order they are tried."""
    pm = plugin_manager or default_plugin_manager()
    out = []
    for impl in getattr(pm.hook, hook).get_hookimpls()[::-1]:
        for fmt in impl.function() or ():
            out.append((MeshFormat(*fmt), impl.plugin_name))
    return out


def old_style_writers(plugin_manager=None) -> list[str]:
    """Plugins whose ``sdeform_write_mesh`` takes (path, vertices, faces): hook version 1."""
    pm = plugin_manager or default_plugin_manager()
    return [impl.plugin_name for impl in pm.hook.sdeform_write_mesh.get_hookimpls() if "mesh" not in impl.argnames]


def write_mesh(plugin_manager, path, mesh: Mesh) -> None:
    """Write ``mesh`` (positions and attributes) through the ``sdeform_write_mesh`` hook.

    Writers of hook version 2 take ``(path, mesh)``; a plugin still on
    version 1 ``(path, vertices, faces)`` gets the triangles, and a warning
    says that its format drops the attributes.
    """
    path = file_path(path, MeshError)
    pm = plugin_manager or default_plugin_manager()
    hook = pm.hook.sdeform_write_mesh
    for impl in hook.get_hookimpls()[::-1]:  # pluggy's order: last registered first
        kwargs = {"path": path, "mesh": mesh, "vertices": mesh.vertices, "faces": mesh.faces}
        args = {name: kwargs[name] for name in impl.argnames if name in kwargs}
        missing = [name for name in impl.argnames if name not in kwargs]
        if missing:
            raise MeshError(f"plugin {impl.plugin_name!r}: its sdeform_write_mesh takes {missing}, "
                            "which the hook does not pass (see docs/plugins.md, mesh writers)")
        result = _call_writer(impl, args, path)
        if result:
            if "mesh" not in impl.argnames and mesh.attributes is not None:
                log.warning("plugin %r wrote %s through the old hook sdeform_write_mesh(path, vertices, faces): "
                            "triangles only, the mesh's polygons and attributes are not written",
                            impl.plugin_name, path)
            return
    raise MeshError(f"{path}: no plugin writes {os.path.splitext(path)[1] or '(no suffix)'!r} files")


def _call_writer(impl, args: dict, path: str):
    from .errors import SdeformError
    from .validation import plugin_failure

    try:
        return impl.function(**args)
    except SdeformError:
        raise
    except Exception as exc:  # a plugin's bug: named
        raise plugin_failure(exc, f"the mesh writer for {path}", impl.plugin_name, "sdeform_write_mesh") from None


def posed_mesh(mesh: Mesh, positions: np.ndarray, carried_directions=None) -> Mesh:
    """The mesh at ``positions`` with its normals posed, for an export (docs/mesh-formats.md, "Posed normals").

    Positions identical to the rest give ``mesh`` itself (an unedited export
    writes every attribute unchanged). Otherwise the file's own normals are
    carried through the deformation and then turned with the surface:
    ``carried_directions(d)`` gives J d at every vertex
    (``Document.carried_directions``); a normal n becomes cof(J) n (which
    follows the pose's rotations and twists exactly), and is then turned by the
    smallest rotation that takes the carried rest surface normal onto the posed
    surface's (which adds what the frames' derivative leaves out, such as the
    tilt of a tapered cross-section). Each keeps its length (unit normals stay
    unit), and a normal at a vertex whose Jacobian is the identity and whose
    surface normal is unchanged keeps its bits. Without ``carried_directions``
    only the surface's turn is applied.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if positions is mesh.vertices or np.array_equal(positions, mesh.vertices):
        return mesh
    posed = mesh.with_vertices(positions)
    att = mesh.attributes
    if att is None or att.normals is None:
        return posed
    layer = att.normals
    if layer.index is None:  # per vertex
        vertex = np.arange(mesh.n_vertices)
        rows = vertex
    else:  # per corner: each normal row is carried at the vertices of the corners that use it
        used = layer.index >= 0
        rows, vertex = layer.index[used], att.corners[used]
    rest_surface = mesh.vertex_normals[vertex]
    surface = vertex_normals(positions, mesh.faces, mesh.vertex_faces)[vertex]
    normals = normalised(layer.values[rows])
    still = (surface == rest_surface).all(axis=1)
    if carried_directions is not None:
        basis = [np.tile(np.asarray(e, dtype=np.float32), (mesh.n_vertices, 1)) for e in np.eye(3)]
        J = np.stack([np.asarray(carried_directions(d), dtype=np.float64) for d in basis], axis=2)
        cof = normal_transforms(J)
        normals = carry_normals(normals, vertex, cof, surface)
        rest_surface = carry_normals(rest_surface, vertex, cof, surface)
        still &= np.all(cof[vertex] == np.eye(3), axis=(1, 2))
    carried = turned_onto(rest_surface, surface, normals)
    # A row used at several vertices (a shared OBJ "vn") takes the mean of its posed directions.
    values = np.array(layer.values, dtype=np.float64)
    total = np.zeros_like(values)
    np.add.at(total, rows, carried)
    moved = np.zeros(len(values), dtype=bool)
    moved[rows[~still]] = True
    length = np.linalg.norm(total, axis=1)
    source_length = np.linalg.norm(values, axis=1)  # a file's normals need not be unit: their length is kept
    update = moved & (length > 0) & (source_length > 0)
    values[update] = total[update] * (source_length[update] / length[update])[:, None]
    return posed.with_attributes(att.replace(normals=layer.with_values(values)))
