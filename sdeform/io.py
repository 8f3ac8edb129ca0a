"""Reading and writing mesh files through the plugins' hooks."""

from __future__ import annotations

import logging
import os
from typing import NamedTuple

import numpy as np

from .attributes import carry_normals, normal_transforms, polygon_vertex_normals
from .errors import MeshError
from .fileio import checked_regular_file, file_path
from .mesh import Mesh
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
    """The mesh at ``positions`` with its normals posed, for an export.

    Positions identical to the rest give ``mesh`` itself (an unedited export
    writes every attribute unchanged). Otherwise the file's own normals are
    carried through the deformation: ``carried_directions(d)`` gives J d at
    every vertex (``Document.carried_directions``), a normal becomes
    cof(J) n, renormalised, and a normal at a vertex the pose leaves in place
    (J = I) keeps its bits. Without ``carried_directions`` or where a carried
    normal vanishes they are recomputed from the posed polygons.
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
    smooth = polygon_vertex_normals(positions, att.counts, att.corners)
    if carried_directions is None:
        cof = None
    else:
        basis = [np.tile(np.asarray(e, dtype=np.float32), (mesh.n_vertices, 1)) for e in np.eye(3)]
        J = np.stack([np.asarray(carried_directions(d), dtype=np.float64) for d in basis], axis=2)
        cof = normal_transforms(J)
    values = np.array(layer.values, dtype=np.float64)
    if cof is None:
        carried = smooth[vertex]
    else:
        carried = carry_normals(layer.values[rows], vertex, cof, smooth[vertex])
    # A row used at several vertices (a shared OBJ "vn") takes the mean of its carried directions.
    total = np.zeros_like(values)
    np.add.at(total, rows, carried)
    moved = np.zeros(len(values), dtype=bool)
    if cof is None:
        moved[rows] = True
    else:
        still = np.all(cof[vertex] == np.eye(3), axis=(1, 2))
        moved[rows[~still]] = True
    length = np.linalg.norm(total, axis=1)
    update = moved & (length > 0)
    values[update] = total[update] / length[update, None]
    return posed.with_attributes(att.replace(normals=layer.with_values(values)))
