"""Writing session files: a Document with its full undo history, as bytes and atomically on disk.

A session is one msgpack map (field by field in docs/session-format.md)::

    {"magic": "sdeform-session", "format_version": 1, "sha256": <32 bytes>, "payload": <bytes>}

``payload`` is two msgpack objects back to back: a table of byte blobs
(array data, each stored once however often it is referenced) and the map of
writer, plugin components, rest mesh, document state and history. The SHA-256
covers every byte of it, so any flipped or missing byte is caught before
anything is decoded. Writing needs only the Document's public state, so this
module sits below the Document (``Document.save`` uses it); reading
(:mod:`sdeform.session`) builds Documents and sits above it.
"""

from __future__ import annotations

import hashlib
import logging
import time
from importlib import metadata
from typing import Callable, Iterable, Iterator

import msgpack
import numpy as np

from .commands import CORE_COMMANDS, AddHandle, DeleteCurve, EditCurve, encode_curve, encode_links, encode_pose
from .attributes import encode_attributes
from .errors import SessionError
from .fileio import write_bytes_atomically
from .history import Command, Macro
from .mesh import Mesh
from .pluginmanager import ENTRY_POINT_GROUP
from .serial import encode_array
from .skeleton import Curve
from .version import __version__

log = logging.getLogger(__name__)

__all__ = ["BLOB_MIN_BYTES", "FORMAT_VERSION", "KINDS", "MAGIC", "MAX_DEPTH", "MAX_EXPANSION", "MIGRATIONS",
           "commands_in", "curves_held", "dumps_session", "encode_state", "save_session", "used_names"]

MAGIC = "sdeform-session"
#: The format version this module writes. Older versions are read through MIGRATIONS.
#: Version 2: a child curve's control points and edits are in its own space, the one its
#: parent's joint frame carries (docs/skeletons.md); the fields are those of version 1.
#: Version 3: a curve made on a posed figure records the pose it was bound on (``posed_at``) and
#: the offsets that keep what it took over in place (``held``); both None otherwise.
#: Version 4: keyframes (docs/animation.md): the state holds ``keys`` and the history may hold
#: set-key, delete-key and move-key commands.
#: Version 5: a curve's scale is (k, 3), the factors of v, w and u (along the curve; docs/math.md, Scale).
FORMAT_VERSION = 5


def _from_version_1(payload: dict) -> dict:
    """Version 1 to 2: the same fields. A child's control points were already stored relative to its
    parent at rest; version 2 turns the child's own edits with its parent, so a version-1 file with
    links opens with the composed pose (the reader warns)."""
    return payload


def _from_version_2(payload: dict) -> dict:
    """Version 2 to 3: every curve was bound to the rest mesh, so each curve record (in the state and
    in the core commands of the history) gains ``posed_at`` and ``held`` as None: key sets stay exact."""
    def curve(record):
        if isinstance(record, dict):
            record.setdefault("posed_at", None)
            record.setdefault("held", None)

    def command(entry, depth=0):
        if not (isinstance(entry, dict) and isinstance(entry.get("data"), dict)) or depth > MAX_DEPTH:
            return
        data = entry["data"]
        if entry.get("name") == "add-handle" and isinstance(data.get("curves"), list):
            for record in data["curves"]:
                curve(record)
        elif entry.get("name") == "delete-curve":
            curve(data.get("curve"))
        elif entry.get("name") == "macro" and isinstance(data.get("children"), list):
            for child in data["children"]:
                command(child, depth + 1)

    state, history = payload.get("state"), payload.get("history")
    if isinstance(state, dict) and isinstance(state.get("curves"), list):
        for record in state["curves"]:
            curve(record)
    if isinstance(history, dict) and isinstance(history.get("commands"), list):
        for entry in history["commands"]:
            command(entry)
    return payload


def _from_version_3(payload: dict) -> dict:
    """Version 3 to 4: files before keyframes had none; the state gains an empty ``keys`` list."""
    state = payload.get("state")
    if isinstance(state, dict):
        state.setdefault("keys", [])
    return payload


def _from_version_4(payload: dict) -> dict:
    """Version 4 to 5: a curve's ``scale`` gains its u column (along the curve, docs/math.md, Scale).
    Every (k, 2) scale array of the state (curve and key records) and of the core commands of the
    history gets a column of ones: unscaled along, so a version-4 file deforms exactly as before."""
    def pad(value):
        if isinstance(value, dict) and set(value) == {"dtype", "shape", "data"} and value["dtype"] == "<f8" \
                and isinstance(value["shape"], list) and len(value["shape"]) == 2 and value["shape"][1] == 2 \
                and type(value["shape"][0]) is int and isinstance(value["data"], bytes) \
                and len(value["data"]) == 16 * value["shape"][0]:
            k = value["shape"][0]
            old = np.frombuffer(value["data"], dtype="<f8").reshape(k, 2)
            value["data"] = np.concatenate([old, np.ones((k, 1), dtype="<f8")], axis=1).astype("<f8").tobytes()
            value["shape"] = [k, 3]

    def walk(node, depth=0):
        if depth > MAX_DEPTH:
            return
        if isinstance(node, dict):
            if "scale" in node:
                pad(node["scale"])
            for key, value in node.items():
                if key != "scale":
                    walk(value, depth + 1)
        elif isinstance(node, list):
            for value in node:
                walk(value, depth + 1)

    def command(entry, depth=0):
        if not (isinstance(entry, dict) and isinstance(entry.get("data"), dict)) or depth > MAX_DEPTH:
            return
        if entry.get("name") == "macro" and isinstance(entry["data"].get("children"), list):
            for child in entry["data"]["children"]:
                command(child, depth + 1)
        elif entry.get("name") in CORE_COMMANDS:  # a plugin's command data is its own business
            walk(entry["data"])

    state, history = payload.get("state"), payload.get("history")
    if isinstance(state, dict):
        walk(state.get("curves"))
        walk(state.get("keys"))
    if isinstance(history, dict) and isinstance(history.get("commands"), list):
        for entry in history["commands"]:
            command(entry)
    return payload


#: MIGRATIONS[v] turns the payload map of format version v into one of version v + 1.
MIGRATIONS: dict[int, Callable[[dict], dict]] = {1: _from_version_1, 2: _from_version_2, 3: _from_version_3,
                                                 4: _from_version_4}

#: Arrays of at least this many bytes are stored once in the blob table and referenced.
BLOB_MIN_BYTES = 128
#: Arrays may reference blobs up to this many times the payload size in total.
MAX_EXPANSION = 8
#: Component kinds as sessions name them -> the Components registry attribute.
KINDS = {"handle source": "handle_sources", "blend scheme": "blend_schemes",
         "constraint": "constraints", "command": "commands"}
#: Deepest nesting of data a command may hold when saved, and of macros when read.
MAX_DEPTH = 48


def commands_in(commands: Iterable[Command]) -> Iterator[Command]:
    """Every command, macros' children included, in order."""
    stack = list(reversed(list(commands)))
    while stack:
        command = stack.pop()
        yield command
        if isinstance(command, Macro):
            stack.extend(reversed(command.children))


def curves_held(command: Command) -> list[Curve]:
    if isinstance(command, AddHandle):
        return list(command.curves)
    if isinstance(command, DeleteCurve):
        return [command.curve]
    return []


def used_names(curves: Iterable[Curve], commands: Iterable[Command]) -> set[tuple[str, str]]:
    """(kind, name) of every component the curves and commands name."""
    used: set[tuple[str, str]] = set()
    blends, constraint_sets = [], []
    curves = list(curves)
    for command in commands_in(commands):
        if command.name not in CORE_COMMANDS and not isinstance(command, Macro):
            used.add(("command", command.name))
        curves.extend(curves_held(command))
        if isinstance(command, EditCurve):
            for side in (command.old, command.new):
                if "blend" in side:
                    blends.append(side["blend"])
                if "constraints" in side:
                    constraint_sets.append(side["constraints"])
    for curve in curves:
        used.add(("handle source", curve.source))
        blends.append(curve.blend)
        constraint_sets.append(curve.constraints)
    used.update(("blend scheme", b[0]) for b in blends)
    used.update(("constraint", c[0]) for cs in constraint_sets for c in cs)
    used.discard(("handle source", ""))
    return used


# --------------------------------------------------------------------------- saving


def save_session(doc, path, mark_clean: bool = True) -> None:
    """Write ``doc`` to ``path`` atomically; on success mark it clean (saved).

    The bytes go to a temporary file in the same folder, are flushed and
    fsynced, then renamed over ``path`` (a symlink's target is replaced, the
    link kept). On any failure the temporary file is removed, the old file
    is left byte-identical and the document, including its clean index, is
    unchanged. ``mark_clean=False`` writes without touching the dirty flag
    (an autosave).
    """
    started = time.perf_counter()
    data = dumps_session(doc, mark_clean=mark_clean)
    write_bytes_atomically(path, data, SessionError)
    log.debug("saved %s: %d bytes, %d history steps, %.1f ms", path, len(data), len(doc.history.commands),
              1e3 * (time.perf_counter() - started))
    if mark_clean:
        doc.history.set_clean()


def dumps_session(doc, mark_clean: bool = True) -> bytes:
    """The session file bytes of ``doc`` (deterministic: same document, same bytes).

    The file's clean index is the current index if the bytes are a save
    (``mark_clean``), else the document's own clean index (an autosave).
    """
    history = doc.history
    if history.in_macro:
        raise SessionError("cannot save in the middle of a grouped edit (macro); finish it first")
    commands = [_encode_command(doc, c, f"history step {i + 1}") for i, c in enumerate(history.commands)]
    payload = {
        "writer": {"name": "sdeform", "version": __version__},
        "components": _component_records(doc),
        "mesh": _encode_mesh(doc.mesh),
        "state": encode_state(doc),
        "history": {"commands": commands, "index": history.index,
                    "clean_index": history.index if mark_clean else history.clean_index},
    }
    blobs: list[bytes] = []
    payload = _extract_blobs(payload, blobs, {}, 0)
    try:
        packed = msgpack.packb(blobs, use_bin_type=True) + msgpack.packb(payload, use_bin_type=True)
    except (TypeError, ValueError, OverflowError) as exc:
        raise SessionError(f"cannot save: the document holds a value msgpack cannot store ({exc}); "
                           "plugin commands must return plain data from to_dict") from None
    header = {"magic": MAGIC, "format_version": FORMAT_VERSION, "sha256": hashlib.sha256(packed).digest(),
              "payload": packed}
    return msgpack.packb(header, use_bin_type=True)


def encode_state(doc) -> dict:
    """The document state map. A new kind of state (links, ...) is a new key and a new format version."""
    state = doc.state
    return {"next_id": int(state.next_id), "settings": {"n_frames": None if doc.n_frames is None else int(doc.n_frames)},
            "curves": [encode_curve(c) for c in state.curves.values()], "links": encode_links(state.links),
            "keys": [{"time": float(t), "curves": encode_pose(pose)} for t, pose in state.keys.items()]}

def _encode_mesh(mesh: Mesh) -> dict:
    faces = mesh.faces
    small = mesh.n_vertices < 2**31
    record = {"name": mesh.name, "vertices": encode_array(mesh.vertices.astype("<f8")),
              "faces": encode_array(faces.astype("<i4" if small else "<i8"))}
    if mesh.attributes is not None:  # what the mesh file held besides positions (docs/session-format.md)
        record["attributes"] = encode_attributes(mesh.attributes)
    return record


def _encode_command(doc, command: Command, where: str) -> dict:
    if isinstance(command, Macro):
        return {"name": Macro.name, "data": {"label": str(command.label), "children": [
            _encode_command(doc, c, f"{where}, part {j + 1}") for j, c in enumerate(command.children)]}}
    name = getattr(command, "name", "")
    if name not in CORE_COMMANDS and name not in doc.components.commands:
        raise SessionError(f"cannot save: {where} is a {type(command).__name__} named {name!r}, which no plugin "
                           "registers through sdeform_commands, so the session could not be reopened")
    data = command.to_dict()
    if not isinstance(data, dict):
        raise SessionError(f"cannot save: {where} ({name}) to_dict returned {type(data).__name__}, not a dict")
    return {"name": name, "data": data}


_ARRAY_KEYS = {"dtype", "shape", "data"}


def _extract_blobs(node, blobs: list, index: dict, depth: int):
    """A copy of ``node`` with every large encoded array's bytes moved to ``blobs`` (shared once)."""
    if depth > MAX_DEPTH:
        raise SessionError(f"cannot save: data nested deeper than {MAX_DEPTH} levels")
    kind = type(node)
    if kind is dict:
        data = node.get("data")
        if type(data) is bytes and len(data) >= BLOB_MIN_BYTES and node.keys() == _ARRAY_KEYS:
            i = index.get(data)
            if i is None:
                i = index[data] = len(blobs)
                blobs.append(data)
            return {"dtype": node["dtype"], "shape": node["shape"], "blob": i}
        return {k: v if type(v) in _SCALARS else _extract_blobs(v, blobs, index, depth + 1)
                for k, v in node.items()}
    if kind is list or kind is tuple:
        return [v if type(v) in _SCALARS else _extract_blobs(v, blobs, index, depth + 1) for v in node]
    return node


_SCALARS = {str, int, float, bool, type(None), bytes}


def _component_records(doc) -> list[dict]:
    """One record per component the document uses, with the plugin that provides it.

    A name no installed plugin provides (a curve's default blend scheme when
    that plugin is absent) is recorded with plugin ``None``: the writer did
    not have it either, so a reader need not.
    """
    distributions = _distributions(doc.plugin_manager)
    records = []
    for kind, name in sorted(used_names(doc.curves.values(), doc.history.commands)):
        registry = getattr(doc.components, KINDS[kind])
        plugin = registry.owners.get(name)
        dist = distributions.get(plugin, (None, None))
        records.append({"kind": kind, "name": name, "plugin": plugin,
                        "version": registry.version(name) if plugin else None,
                        "distribution": dist[0], "distribution_version": dist[1]})
    return records


def _distributions(pm) -> dict[str, tuple[str, str]]:
    """Plugin name -> (distribution name, version) for plugins registered through entry points."""
    out = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(ep, "dist", None)
        if dist is not None and pm.get_plugin(ep.name) is not None:
            out.setdefault(ep.name, (str(dist.metadata["Name"]), str(dist.version)))
    return out


