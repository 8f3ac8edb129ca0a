"""Reading and writing mesh files through the plugins' hooks."""

from __future__ import annotations

import os

from .errors import MeshError
from .fileio import checked_regular_file, file_path
from .mesh import Mesh
from .pluginmanager import default_plugin_manager


def load_mesh(path, plugin_manager=None) -> Mesh:
    """Read a mesh file (.ply .obj .off .stl .glb .gltf with the built-in reader).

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


def write_mesh(plugin_manager, path, vertices, faces) -> None:
    """Write a triangle mesh through the ``sdeform_write_mesh`` hook."""
    path = file_path(path, MeshError)
    pm = plugin_manager or default_plugin_manager()
    if not pm.hook.sdeform_write_mesh(path=path, vertices=vertices, faces=faces):
        raise MeshError(f"{path}: no plugin writes {os.path.splitext(path)[1] or '(no suffix)'!r} files")
