"""Every hook an sdeform plugin can implement.

Plugins are modules (or objects) with functions marked ``@sdeform.hookimpl``
and registered under the entry-point group ``sdeform``. Components (handle
sources, blend schemes, constraints, commands) are *returned* by hooks once,
when a plugin manager is built; per-frame work goes through the components'
own methods, never through hooks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pluggy

if TYPE_CHECKING:  # pragma: no cover - typing only
    import argparse

    from .animation import Animation
    from .document import Document
    from .history import Command
    from .io import MeshFormat
    from .mesh import Mesh
    from .protocols import BlendScheme, Constraint, HandleSource

hookspec = pluggy.HookspecMarker("sdeform")


@hookspec
def sdeform_handle_sources() -> "list[HandleSource]":
    """Return the handle sources this plugin provides.

    Called once per plugin manager. A handle source turns a request (a stroke
    and a camera, 3D points, or a camera alone) into one or more
    :class:`~sdeform.protocols.HandleSpec`; ``Document.add_handle(name, ...)``
    finds it by its ``name``.

    :return: a list of objects following :class:`sdeform.protocols.HandleSource`.
    """


@hookspec
def sdeform_blend_schemes() -> "list[BlendScheme]":
    """Return the blend schemes this plugin provides.

    Called once per plugin manager. A blend scheme computes, when two control
    points are linked, the weights with which a curve's end motion spreads
    over the vertices around the link; ``Document.set_blend`` names it.

    :return: a list of objects following :class:`sdeform.protocols.BlendScheme`.
    """


@hookspec
def sdeform_constraints() -> "list[Constraint]":
    """Return the constraints this plugin provides.

    Called once per plugin manager. A constraint may reshape a curve (its
    tangents), adjust its frames, or veto an edit with a reason;
    ``Document.set_constraint`` names it.

    :return: a list of objects following :class:`sdeform.protocols.Constraint`.
    """


@hookspec
def sdeform_commands() -> "list[type[Command]]":
    """Return the command classes this plugin adds.

    Called once per plugin manager, so that sessions holding these commands
    in their history can be reopened: each class has a unique ``name`` and
    ``to_dict`` / ``from_dict``.

    :return: a list of :class:`sdeform.history.Command` subclasses.
    """


@hookspec(firstresult=True)
def sdeform_read_mesh(path: str) -> "Mesh | None":
    """Read the mesh file at ``path``, or return ``None`` if this plugin cannot.

    Called by :func:`sdeform.load_mesh` after it has checked that the file
    exists; the first plugin returning a mesh wins. Raise
    :class:`sdeform.MeshError` for a file of a known format that is broken.

    :param path: path of an existing file.
    :return: a :class:`sdeform.Mesh`, or ``None`` for a format it does not know.
    """


#: Version of the ``sdeform_write_mesh`` hook: 2 passes the mesh with its attributes (docs/plugins.md).
WRITE_MESH_HOOK_VERSION = 2


@hookspec(firstresult=True)
def sdeform_write_mesh(path: str, mesh: "Mesh", vertices: Any, faces: Any) -> "bool | None":
    """Write a mesh to ``path``, or return ``None`` if this plugin cannot.

    Called by ``Document.export_mesh`` and ``sdeform.io.write_mesh``; the
    first plugin returning ``True`` wins. Hook version 2: implement it as
    ``sdeform_write_mesh(path, mesh)`` and write ``mesh.vertices`` (posed
    positions) with ``mesh.attributes`` (polygons, texture coordinates, posed
    normals, colours, materials; ``None`` for a plain triangle mesh). An
    implementation of version 1, ``sdeform_write_mesh(path, vertices, faces)``,
    still works: it gets the positions and triangles, and a warning says the
    attributes were not written.

    :param path: destination path; its suffix names the format.
    :param mesh: the :class:`sdeform.Mesh` to write (positions and attributes).
    :param vertices: (n, 3) float64 positions (``mesh.vertices``; version 1).
    :param faces: (m, 3) int64 triangles (``mesh.faces``; version 1).
    :return: ``True`` once written, ``None`` for a format it does not know.
    """


@hookspec
def sdeform_mesh_formats() -> "list[MeshFormat]":
    """Declare the mesh file formats this plugin reads or writes.

    ``sdeform plugins`` lists them and ``sdeform export`` accepts the
    suffixes declared as written.

    :return: a list of :class:`sdeform.io.MeshFormat` (suffix, read, write, description).
    """


@hookspec
def sdeform_command_applied(document: "Document", command: "Command", direction: str) -> None:
    """Observe a change to a document.

    Called after a command is applied (``direction="do"``), undone
    (``"undo"``) or redone (``"redo"``). A UI subscribes here to refresh.

    :param document: the document that changed.
    :param command: the command that was applied, undone or redone.
    :param direction: ``"do"``, ``"undo"`` or ``"redo"``.
    """


@hookspec
def sdeform_cli_subcommands(subparsers: "argparse._SubParsersAction") -> None:
    """Add verbs to the ``sdeform`` command line.

    Called once when the CLI builds its parser. Add a parser with
    ``subparsers.add_parser(name)`` and set ``func`` with
    ``parser.set_defaults(func=callable)``; the callable gets the parsed
    arguments and returns an exit code.

    :param subparsers: the CLI's ``argparse`` subparsers object.
    """


@hookspec(firstresult=True)
def sdeform_write_animation(path: str, animation: "Animation") -> "bool | None":
    """Write a keyed animation to ``path``, or return ``None`` if this plugin cannot.

    Called by ``Document.export_animation``; the first plugin returning
    ``True`` wins. When none does, a mesh suffix becomes a numbered sequence
    through ``sdeform_write_mesh``. Write atomically (``sdeform.fileio.write_atomically``);
    raise :class:`sdeform.MeshError` for a file that cannot be written.

    :param path: destination path; its suffix names the format.
    :param animation: a :class:`sdeform.animation.Animation`: the rest mesh, the frames and their
        times, the key times, and iterators of the deformed positions and posed meshes at each
        frame and each key.
    :return: ``True`` once written, ``None`` for a format it does not know.
    """


@hookspec
def sdeform_animation_formats() -> "list[MeshFormat]":
    """Declare the animation formats this plugin writes through ``sdeform_write_animation``.

    ``sdeform plugins`` lists them; ``Document.export_animation`` names them when it refuses a suffix.

    :return: a list of :class:`sdeform.io.MeshFormat` (suffix, read, write, description).
    """
