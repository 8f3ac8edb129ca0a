"""Session files: a Document with its full undo history, saved atomically and reopened exactly.

A session is one msgpack map (DESIGN 5, field by field in docs/session-format.md)::

    {"magic": "sdeform-session", "format_version": 1, "sha256": <32 bytes>, "payload": <bytes>}

``payload`` is two msgpack objects back to back: a table of byte blobs
(array data, each stored once however often it is referenced) and the map of
writer, plugin components, rest mesh, document state and history. The SHA-256
covers every byte of it, so any flipped or missing byte is caught before
anything is decoded.
Reopening builds a Document from the rest mesh and replays the history
through the same command classes, checking that the replay reproduces the
saved state; nothing in a file can run code (no pickle, no eval, no msgpack
extension types) and every size is checked before it is allocated.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import os
import reprlib
import secrets
import stat
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator

import msgpack
import numpy as np

from .commands import (CORE_COMMANDS, AddHandle, DeleteCurve, EditCurve, SetLinks, _decode_links, _encode_links,
                       decode_curve, encode_curve)
from .errors import MeshError, SdeformError, SessionError
from .history import Command, Macro
from .mesh import Mesh
from .pluginmanager import collect_components, get_plugin_manager
from .serial import decode_array, encode_array
from .skeleton import Curve

MAGIC = "sdeform-session"
#: The format version this module writes. Older versions are read through MIGRATIONS.
FORMAT_VERSION = 1
#: MIGRATIONS[v] turns the payload map of format version v into one of version v + 1.
MIGRATIONS: dict[int, Callable[[dict], dict]] = {}

#: Arrays of at least this many bytes are stored once in the blob table and referenced.
BLOB_MIN_BYTES = 128
#: Deepest nesting of data a command may hold when saved, and of macros when read.
MAX_DEPTH = 48
#: Arrays may reference blobs up to this many times the payload size in total.
MAX_EXPANSION = 8

_CONTAINER_KEYS = ("magic", "format_version", "sha256", "payload")
_PAYLOAD_KEYS = {"writer", "components", "mesh", "state", "history"}
_STATE_KEYS = {"next_id", "settings", "curves", "links"}
_KINDS = {"handle source": "handle_sources", "blend scheme": "blend_schemes",
          "constraint": "constraints", "command": "commands"}
_COMPONENT_KEYS = {"kind", "name", "plugin", "version", "distribution", "distribution_version"}
_CURVE_FIELDS = [f.name for f in dataclasses.fields(Curve)]


class SessionWarning(UserWarning):
    """A session opened, but with something the user should know (e.g. a plugin version changed)."""


# --------------------------------------------------------------------------- saving


def save_session(doc, path, mark_clean: bool = True) -> None:
    """Write ``doc`` to ``path`` atomically; on success mark it clean (saved).

    The bytes go to a temporary file in the same folder, are flushed and
    fsynced, then renamed over ``path``. On any failure the temporary file
    is removed, the old file is left byte-identical and the document,
    including its clean index, is unchanged. ``mark_clean=False`` writes
    without touching the dirty flag (an autosave).
    """
    data = dumps_session(doc, mark_clean=mark_clean)
    target = os.path.realpath(os.fspath(path))  # write beside a symlink's target, keep the link
    folder, base = os.path.split(target)
    if os.path.isdir(target):
        raise SessionError(f"{path}: is a folder, not a session file")
    tmp = os.path.join(folder, f".{base}.{secrets.token_hex(6)}.tmp")
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except OSError:
        mode = None
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
    except OSError as exc:
        raise SessionError(f"{path}: cannot write a session in {folder}: {exc.strerror or exc}") from None
    try:
        with open(fd, "wb", closefd=True) as f:
            if mode is not None:
                os.chmod(tmp, mode)
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise SessionError(f"{path}: saving failed, the previous file is untouched: {exc}") from exc
        raise
    _fsync_folder(folder)
    if mark_clean:
        doc.history.set_clean()


def _fsync_folder(folder: str) -> None:
    """Make the rename itself durable where the platform allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def dumps_session(doc, mark_clean: bool = True) -> bytes:
    """The session file bytes of ``doc`` (deterministic: same document, same bytes).

    The file's clean index is the current index if the bytes are a save
    (``mark_clean``), else the document's own clean index (an autosave).
    """
    from . import __version__

    history = doc.history
    if history._macro:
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
    return {"next_id": int(doc._next_id), "settings": {"n_frames": int(doc.n_frames)},
            "curves": [encode_curve(c) for c in doc._curves.values()], "links": _encode_links(doc._links)}


def _encode_mesh(mesh: Mesh) -> dict:
    faces = mesh.faces
    small = mesh.n_vertices < 2**31
    return {"name": mesh.name, "vertices": encode_array(mesh.vertices.astype("<f8")),
            "faces": encode_array(faces.astype("<i4" if small else "<i8"))}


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


def _walk_commands(commands: Iterable[Command]) -> Iterator[Command]:
    """Every command, macros' children included, in order."""
    stack = list(reversed(list(commands)))
    while stack:
        command = stack.pop()
        yield command
        if isinstance(command, Macro):
            stack.extend(reversed(command.children))


def _curves_held(command: Command) -> list[Curve]:
    if isinstance(command, AddHandle):
        return list(command.curves)
    if isinstance(command, DeleteCurve):
        return [command.curve]
    return []


def _used_names(curves: Iterable[Curve], commands: Iterable[Command]) -> set[tuple[str, str]]:
    """(kind, name) of every component the curves and commands name."""
    used: set[tuple[str, str]] = set()
    blends, constraint_sets = [], []
    curves = list(curves)
    for command in _walk_commands(commands):
        if command.name not in CORE_COMMANDS and not isinstance(command, Macro):
            used.add(("command", command.name))
        curves.extend(_curves_held(command))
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


def _component_records(doc) -> list[dict]:
    """One record per component the document uses, with the plugin that provides it.

    A name no installed plugin provides (a curve's default blend scheme when
    that plugin is absent) is recorded with plugin ``None``: the writer did
    not have it either, so a reader need not.
    """
    distributions = _distributions(doc.plugin_manager)
    records = []
    for kind, name in sorted(_used_names(doc._curves.values(), doc.history.commands)):
        registry = getattr(doc.components, _KINDS[kind])
        plugin = registry.owners.get(name)
        dist = distributions.get(plugin, (None, None))
        records.append({"kind": kind, "name": name, "plugin": plugin,
                        "version": registry.version(name) if plugin else None,
                        "distribution": dist[0], "distribution_version": dist[1]})
    return records


def _distributions(pm) -> dict[str, tuple[str, str]]:
    """Plugin name -> (distribution name, version) for plugins registered through entry points."""
    from importlib import metadata

    from .pluginmanager import ENTRY_POINT_GROUP

    out = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(ep, "dist", None)
        if dist is not None and pm.get_plugin(ep.name) is not None:
            out.setdefault(ep.name, (str(dist.metadata["Name"]), str(dist.version)))
    return out


# --------------------------------------------------------------------------- reading the container


@dataclass
class SessionFile:
    """A checked, decoded session file, before its history is replayed.

    ``format_version`` is the version the file was written with (the payload
    has been migrated to ``FORMAT_VERSION``); ``state`` and ``history`` are the
    raw maps, their arrays still encoded.
    """

    name: str
    n_bytes: int
    format_version: int
    writer: dict
    components: list[dict]
    mesh: Mesh
    state: dict
    history: dict


def read_session(path) -> SessionFile:
    """Read and check a session file without building a Document (for ``sdeform info``)."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except IsADirectoryError:
        raise SessionError(f"{path}: is a folder, not a session file") from None
    except OSError as exc:
        raise SessionError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return parse_session(data, path)


def parse_session(data: bytes, name: str = "<session>") -> SessionFile:
    """Check and decode session bytes; SessionError naming ``name`` and the fault."""
    try:
        version, payload_bytes = _open_container(data)
        payload = _migrate(_unpack_payload(payload_bytes), version)
        writer = _field(payload, "writer", dict, "payload")
        for key in ("name", "version"):
            _field(writer, key, str, "writer")
        components = _check_components(_field(payload, "components", list, "payload"))
        mesh = _decode_mesh(_field(payload, "mesh", dict, "payload"))
        state = _field(payload, "state", dict, "payload")
        history = _field(payload, "history", dict, "payload")
        _check_state_keys(state)
        _check_history_keys(history)
    except SessionError as exc:
        raise SessionError(f"{name}: {exc}") from None
    return SessionFile(name, len(data), version, writer, components, mesh, state, history)


def _open_container(data: bytes) -> tuple[int, bytes]:
    """Format version and payload bytes of a container whose checksum matches."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise SessionError(f"session data must be bytes, got {type(data).__name__}")
    data = bytes(data)
    prefix = msgpack.packb({"magic": MAGIC, "format_version": 0, "sha256": b"", "payload": b""})[:len(MAGIC) + 8]
    if not data.startswith(prefix):
        if len(data) < len(prefix) and prefix.startswith(data):
            raise SessionError(f"the file is truncated ({len(data)} bytes)")
        raise SessionError(f"not an sdeform session (the file does not start with the {MAGIC!r} header)")
    container = _unpack(data, "file", max_array=0, max_map=len(_CONTAINER_KEYS), max_str=64)
    if not isinstance(container, dict) or tuple(container) != _CONTAINER_KEYS:
        raise SessionError(f"the file header must hold exactly {', '.join(_CONTAINER_KEYS)}")
    if container["magic"] != MAGIC:
        raise SessionError(f"not an sdeform session (magic {container['magic']!r})")
    version = container["format_version"]
    if type(version) is not int or version < 1:
        raise SessionError(f"format version {version!r} is not a valid version")
    if version > FORMAT_VERSION:
        raise SessionError(f"the file has session format version {version}, newer than version {FORMAT_VERSION} "
                           "that this sdeform reads; update sdeform to open it")
    digest, payload = container["sha256"], container["payload"]
    if not isinstance(digest, bytes) or len(digest) != 32 or not isinstance(payload, bytes):
        raise SessionError("the file header's checksum or payload is malformed")
    if hashlib.sha256(payload).digest() != digest:
        raise SessionError("checksum mismatch: the file is corrupt (changed or damaged since it was saved)")
    return version, payload


def _unpack(data: bytes, what: str, max_array: int, max_map: int, max_str: int):
    try:
        return msgpack.unpackb(data, raw=False, strict_map_key=True, use_list=True, max_bin_len=len(data),
                               max_str_len=max_str, max_array_len=max_array, max_map_len=max_map,
                               max_ext_len=0, ext_hook=_refuse_ext)
    except SessionError:
        raise
    except msgpack.ExtraData:
        raise SessionError(f"the {what} has extra bytes after its end") from None
    except Exception as exc:  # msgpack raises ValueError, FormatError, StackError, UnicodeDecodeError, ...
        raise _malformed(what, exc) from None


def _malformed(what: str, exc: Exception) -> SessionError:
    kind = "is truncated" if isinstance(exc, msgpack.OutOfData) or "insufficient" in str(exc).lower() \
        else "is not valid msgpack"
    return SessionError(f"the {what} {kind} ({type(exc).__name__}: {exc})")


def _unpack_payload(payload: bytes) -> Any:
    """The blob table, then the payload map with every blob reference replaced by its bytes.

    References are resolved while msgpack decodes (an object hook), with a
    budget: arrays may not expand to more than MAX_EXPANSION times the payload.
    """
    blobs: list = []
    budget = [MAX_EXPANSION * len(payload) + (1 << 20)]

    def resolve(obj: dict):
        if "blob" in obj and obj.keys() == {"dtype", "shape", "blob"}:
            i = obj.pop("blob")
            if type(i) is not int or not 0 <= i < len(blobs):
                raise SessionError(f"an array references blob {i!r}, but there are {len(blobs)} blobs")
            budget[0] -= len(blobs[i])
            if budget[0] < 0:
                raise SessionError("the arrays reference more blob bytes than a session may expand to")
            obj["data"] = blobs[i]
        return obj

    unpacker = msgpack.Unpacker(None, raw=False, strict_map_key=True, use_list=True,
                                max_buffer_size=max(len(payload), 1), max_bin_len=len(payload),
                                max_str_len=1 << 20, max_array_len=min(len(payload), 1 << 24),
                                max_map_len=1 << 20, max_ext_len=0, ext_hook=_refuse_ext, object_hook=resolve)
    try:
        unpacker.feed(payload)
        table = unpacker.unpack()
        if not isinstance(table, list) or not all(type(b) is bytes for b in table):
            raise SessionError("the payload's blob table must be a list of byte strings")
        blobs.extend(table)
        tree = unpacker.unpack()
        if unpacker.tell() != len(payload):
            raise SessionError("the payload has extra bytes after its end")
    except SessionError:
        raise
    except Exception as exc:
        raise _malformed("payload", exc) from None
    return tree


def _refuse_ext(code, data):
    raise SessionError(f"the file holds a msgpack extension type ({code}); sessions never do")


def _migrate(payload, version: int) -> dict:
    while version < FORMAT_VERSION:
        step = MIGRATIONS.get(version)
        if step is None:
            raise SessionError(f"no migration from session format version {version} to {version + 1}")
        if not isinstance(payload, dict):
            break
        payload = step(payload)
        version += 1
    if not isinstance(payload, dict) or set(payload) != _PAYLOAD_KEYS:
        got = sorted(payload) if isinstance(payload, dict) else type(payload).__name__
        raise SessionError(f"the payload must hold exactly {sorted(_PAYLOAD_KEYS)}, got {got}")
    return payload


def _field(container: dict, key: str, kind, where: str):
    if key not in container:
        raise SessionError(f"{where} has no {key!r}")
    value = container[key]
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        name = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
        raise SessionError(f"{where} {key!r} must be {name}, got {type(value).__name__}")
    return value


def _check_components(records: list) -> list[dict]:
    for record in records:
        if not isinstance(record, dict) or set(record) != _COMPONENT_KEYS:
            raise SessionError(f"a component record must hold exactly {sorted(_COMPONENT_KEYS)}")
        if not isinstance(record["kind"], str) or record["kind"] not in _KINDS:
            raise SessionError(f"component record has unknown kind {reprlib.repr(record['kind'])}")
        if not isinstance(record["name"], str) or any(
                record[k] is not None and not isinstance(record[k], str) for k in _COMPONENT_KEYS):
            raise SessionError(f"component {reprlib.repr(record['name'])} has a record with non-text fields")
    return records


def _decode_mesh(data: dict) -> Mesh:
    if set(data) != {"name", "vertices", "faces"} or not isinstance(data["name"], str):
        raise SessionError("the mesh must hold exactly name, vertices and faces")
    vertices = decode_array(data["vertices"], "mesh vertices", dtype="<f8", ndim=2)
    faces_dtype = data["faces"].get("dtype") if isinstance(data["faces"], dict) else None
    faces = decode_array(data["faces"], "mesh faces", dtype=faces_dtype if faces_dtype in ("<i4", "<i8") else "<i8",
                         ndim=2)
    if vertices.shape[1] != 3 or faces.shape[1] != 3:
        raise SessionError(f"mesh arrays have shapes {vertices.shape} and {faces.shape}; need (n, 3) and (m, 3)")
    try:
        return Mesh(vertices, faces, name=data["name"])
    except MeshError as exc:
        raise SessionError(f"the rest mesh is invalid: {exc}") from None


def _check_state_keys(state: dict) -> None:
    if set(state) != _STATE_KEYS:
        extra = sorted(set(state) - _STATE_KEYS)
        hint = f" (unknown {extra}: written by a newer sdeform?)" if extra else ""
        raise SessionError(f"the document state must hold exactly {sorted(_STATE_KEYS)}{hint}")
    _field(state, "next_id", int, "state")
    _field(state, "curves", list, "state")
    _field(state, "links", list, "state")
    settings = _field(state, "settings", dict, "state")
    if set(settings) != {"n_frames"}:
        raise SessionError("the state settings must hold exactly n_frames")
    n_frames = _field(settings, "n_frames", int, "settings")
    if not 2 <= n_frames <= 100000:
        raise SessionError(f"settings n_frames {n_frames} is out of range [2, 100000]")


def _check_history_keys(history: dict) -> None:
    if set(history) != {"commands", "index", "clean_index"}:
        raise SessionError("the history must hold exactly commands, index and clean_index")
    n = len(_field(history, "commands", list, "history"))
    index = _field(history, "index", int, "history")
    if not 0 <= index <= n:
        raise SessionError(f"history index {index} is out of range [0, {n}]")
    clean = history["clean_index"]
    if clean is not None and (type(clean) is not int or not 0 <= clean <= n):
        raise SessionError(f"history clean index {clean!r} is out of range [0, {n}]")


# --------------------------------------------------------------------------- building the document


def open_session(path, plugins: Iterable[Any] = (), plugin_manager=None, deform: bool = True):
    """The Document saved in ``path``, history included, clean (not dirty).

    Raises :class:`SessionError` naming the file and what is wrong: corrupt,
    truncated, a newer format, an unknown command or a component no
    installed plugin provides (naming the plugin that did). With
    ``deform=True`` the saved pose is computed once, so a session that
    opens also deforms.
    """
    return build_document(read_session(path), plugins=plugins, plugin_manager=plugin_manager, deform=deform)


def loads_session(data: bytes, plugins: Iterable[Any] = (), plugin_manager=None, deform: bool = True,
                  name: str = "<session>"):
    """The Document held in session bytes (see :func:`open_session`)."""
    return build_document(parse_session(data, name), plugins=plugins, plugin_manager=plugin_manager, deform=deform)


def build_document(session: SessionFile, plugins: Iterable[Any] = (), plugin_manager=None, deform: bool = True):
    """Check components and commands, then replay the history on a new Document."""
    from .document import Document

    pm = plugin_manager if plugin_manager is not None else get_plugin_manager(plugins)
    try:
        components = collect_components(pm)
        recorded = _check_installed(session.components, components)
        n = session.mesh.n_vertices
        bounds = session.mesh.bounding_sphere
        state_curves = _decode_state_curves(session.state, n, bounds)
        state_links = _checked_links(session.state["links"], "state links")
        commands = [_decode_command(c, components, n, f"history step {i + 1}", 0, bounds)
                    for i, c in enumerate(session.history["commands"])]
        for kind, name in sorted(_used_names(state_curves, commands)):
            if (kind, name) not in recorded and name not in getattr(components, _KINDS[kind]):
                raise SessionError(f"the session uses {kind} {name!r}, which no installed plugin provides")
        doc = Document(session.mesh, plugin_manager=pm, n_frames=session.state["settings"]["n_frames"])
        _replay(doc, commands, session.history["index"], state_curves, state_links, session.state["next_id"])
        _check_params(doc, state_curves)
        if deform:
            try:
                positions = doc.positions
            except Exception as exc:  # a deformer or constraint failure on a checked state
                raise SessionError(f"the saved pose cannot be deformed: {type(exc).__name__}: {exc}") from None
            if not np.isfinite(positions).all():
                raise SessionError("the saved pose deforms to non-finite positions")
    except SessionError as exc:
        raise SessionError(f"{session.name}: {exc}") from None
    return doc


def _check_installed(records: list[dict], components) -> set[tuple[str, str]]:
    """(kind, name) of the records; SessionError listing every recorded component not installed."""
    missing, seen = [], set()
    for r in records:
        seen.add((r["kind"], r["name"]))
        if r["plugin"] is None:
            continue
        registry = getattr(components, _KINDS[r["kind"]])
        if r["name"] not in registry:
            dist = f", distribution {r['distribution']} {r['distribution_version'] or ''}".rstrip() \
                if r["distribution"] else ""
            missing.append(f"{r['kind']} {r['name']!r} (version {r['version']}) from plugin {r['plugin']!r}{dist}")
        elif r["version"] is not None and registry.version(r["name"]) != r["version"]:
            warnings.warn(f"{r['kind']} {r['name']!r} was saved with version {r['version']}, installed is "
                          f"{registry.version(r['name'])} (plugin {registry.owners[r['name']]!r})",
                          SessionWarning, stacklevel=4)
    if missing:
        raise SessionError("the session needs components that no installed plugin provides: "
                           + "; ".join(missing) + ". Install the plugin(s) to open it")
    return seen


def _decode_state_curves(state: dict, n_vertices: int, bounds) -> list[Curve]:
    curves = []
    for i, data in enumerate(state["curves"]):
        if not isinstance(data, dict):
            raise SessionError(f"state curve {i + 1} is not a map")
        try:
            curve = decode_curve(data, n_vertices)
        except SessionError:
            raise
        except Exception as exc:  # e.g. CurveError, OverflowError on absurd numbers
            raise SessionError(f"state curve {i + 1} is malformed: {type(exc).__name__}: {exc}") from None
        _check_curve(curve, f"state curve {curve.id}", bounds)
        curves.append(curve)
    ids = [c.id for c in curves]
    if ids != sorted(set(ids)):
        raise SessionError(f"state curve ids {ids} are not unique and increasing")
    return curves


def _check_curve(curve: Curve, where: str, bounds) -> None:
    if not 1 <= curve.id < 2**53:
        raise SessionError(f"{where}: id {curve.id} is out of range")
    for key in ("rest_control_points", "control_points", "twist", "twist_spread", "scale", "scale_spread", "roll"):
        _check_value(key, getattr(curve, key), where, bounds)
    _check_setting(curve.blend, f"{where} blend")
    constraints = curve.constraints
    if not isinstance(constraints, tuple):
        raise SessionError(f"{where}: constraints must be a list")
    for entry in constraints:
        _check_setting(entry, f"{where} constraint")


def _check_setting(value, where: str) -> None:
    """A (name, params) pair as freeze_params makes it."""
    if not (isinstance(value, tuple) and len(value) == 2 and isinstance(value[0], str)
            and isinstance(value[1], tuple)
            and all(isinstance(p, tuple) and len(p) == 2 and isinstance(p[0], str) for p in value[1])):
        raise SessionError(f"{where} must be (name, ((key, value), ...)), got {reprlib.repr(value)}")


def _checked_links(records, where: str) -> frozenset:
    """Links from [curve, index, curve, index] records, each normalised (smaller joint first, two curves)."""
    if not isinstance(records, list):
        raise SessionError(f"{where} must be a list")
    for item in records:
        if not (isinstance(item, list) and len(item) == 4 and all(type(x) is int and 0 <= x < 2**53 for x in item)):
            raise SessionError(f"{where}: {reprlib.repr(item)} is not [curve, index, curve, index]")
        if not (item[0], item[1]) < (item[2], item[3]) or item[0] == item[2]:
            raise SessionError(f"{where}: link {item} must join two curves, smaller joint first")
    links = _decode_links(records)
    if len(links) != len(records):
        raise SessionError(f"{where} repeat a link")
    return links


def _lookup(name: str, components) -> type:
    if name in CORE_COMMANDS:
        return CORE_COMMANDS[name]
    if name in components.commands:
        return components.commands.get(name)
    raise SessionError(f"unknown command {name!r}: no installed plugin provides it")


_ACCEPTS_N_VERTICES: dict[type, bool] = {}


def _decode_command(entry, components, n_vertices: int, where: str, depth: int, bounds) -> Command:
    if not isinstance(entry, dict) or set(entry) != {"name", "data"} or not isinstance(entry["name"], str) \
            or not isinstance(entry["data"], dict):
        raise SessionError(f"{where} must be a map of a command name and its data")
    name, data = entry["name"], entry["data"]
    if name == Macro.name:
        if depth >= MAX_DEPTH:
            raise SessionError(f"{where}: macros nested deeper than {MAX_DEPTH} levels")
        if set(data) != {"label", "children"} or not isinstance(data["label"], str) \
                or not isinstance(data["children"], list) or not data["children"]:
            raise SessionError(f"{where} is a malformed macro (needs a label and at least one child)")
        children = [_decode_command(c, components, n_vertices, f"{where}, part {j + 1}", depth + 1, bounds)
                    for j, c in enumerate(data["children"])]
        return Macro(data["label"], children)
    cls = _lookup(name, components)
    accepts = _ACCEPTS_N_VERTICES.get(cls)
    if accepts is None:
        try:
            params = inspect.signature(cls.from_dict).parameters.values()
            accepts = any(p.name == "n_vertices" or p.kind is p.VAR_KEYWORD for p in params)
        except (TypeError, ValueError):
            accepts = False
        _ACCEPTS_N_VERTICES[cls] = accepts
    try:
        command = cls.from_dict(data, n_vertices=n_vertices) if accepts else cls.from_dict(data)
    except SessionError as exc:
        raise SessionError(f"{where} ({name}): {exc}") from None
    except Exception as exc:  # a plugin's from_dict may raise anything on bad data
        raise SessionError(f"{where} ({name}) has malformed data: {type(exc).__name__}: {exc}") from None
    if not isinstance(command, Command):
        raise SessionError(f"{where} ({name}): from_dict returned {type(command).__name__}, not a Command")
    if isinstance(command, EditCurve):
        _check_edit(command, where, bounds)
    if isinstance(command, SetLinks):
        for side, links in (("old", command.old), ("new", command.new)):
            _checked_links([[*a, *b] for a, b in sorted(links)], f"{where} {side} links")
    for curve in _curves_held(command):
        _check_curve(curve, f"{where} ({name}) curve {curve.id}", bounds)
    return command


#: Ranges of the values a curve may hold in a session: far beyond any pose an artist makes
#: (a million times the model's size, a millionfold scale), near enough that deforming
#: stays finite. Points are relative to the mesh's bounding sphere (center, R).
_RANGES = {"twist": (-1e6, 1e6), "roll": (-1e6, 1e6), "twist_spread": (1e-6, 1e6),
           "scale": (1e-6, 1e6), "scale_spread": (1e-6, 1e6)}
_MAX_REACH = 1e6


def _check_value(key: str, value, where: str, bounds) -> None:
    """A curve field's value is a finite float64 array (or number) in its range."""
    if key == "roll":
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise SessionError(f"{where}: roll must be a number")
        value = np.float64(value)
    elif not isinstance(value, np.ndarray) or value.dtype != np.float64:
        raise SessionError(f"{where}: {key} must be a float64 array")
    if not np.isfinite(value).all():
        raise SessionError(f"{where}: {key} must be finite")
    if key in _RANGES:
        low, high = _RANGES[key]
        if value.size and (value.min() < low or value.max() > high):
            raise SessionError(f"{where}: {key} is outside [{low:g}, {high:g}]")
    else:  # control points
        center, radius = bounds
        if value.size and np.abs(value - center).max() > _MAX_REACH * max(radius, 1e-300):
            raise SessionError(f"{where}: {key} lie more than {_MAX_REACH:g} mesh radii from the mesh")


def _check_edit(command: EditCurve, where: str, bounds) -> None:
    """The values an EditCurve sets are what the Document's edits could have made."""
    if not (command.drag is None or isinstance(command.drag, (str, int))):
        raise SessionError(f"{where}: drag token must be text or an integer")
    for side in (command.old, command.new):
        for key, value in side.items():
            if key == "blend":
                _check_setting(value, f"{where} blend")
            elif key == "constraints":
                if not isinstance(value, tuple):
                    raise SessionError(f"{where}: constraints must be a list")
                for entry in value:
                    _check_setting(entry, f"{where} constraint")
            else:
                _check_value(key, value, where, bounds)


def _differs(a: Curve, b: Curve) -> str | None:
    """The first field in which two curves differ, or None."""
    for name in _CURVE_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if x is y:
            continue
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray) and x.shape == y.shape
                    and np.array_equal(x, y)):
                return name
        elif type(x) is not type(y) or x != y:
            return name
    return None


def _check_before(doc, command: Command, forward: bool, where: str) -> None:
    """The document is in the state the command expects (core commands; plugins check themselves)."""
    if isinstance(command, EditCurve):
        curve = doc._curves.get(command.curve_id)
        if curve is None:
            raise SessionError(f"{where} edits curve {command.curve_id}, which does not exist there")
        expected = command.old if forward else command.new
        for key, value in expected.items():
            current = getattr(curve, key)
            same = np.array_equal(current, value) if isinstance(value, np.ndarray) else current == value
            if not same:
                raise SessionError(f"{where} expects curve {command.curve_id} {key} to be what it is not: "
                                   "the history is inconsistent")
    elif isinstance(command, (DeleteCurve, AddHandle)) and forward == isinstance(command, DeleteCurve):
        for curve in _curves_held(command):
            present = doc._curves.get(curve.id)
            field = "absent" if present is None else _differs(present, curve)
            if field:
                raise SessionError(f"{where} removes curve {curve.id}, which differs there ({field})")
    elif isinstance(command, SetLinks):
        if doc._links != (command.old if forward else command.new):
            raise SessionError(f"{where} expects other links than there are: the history is inconsistent")
    elif isinstance(command, Macro):
        return  # children are checked as they run


def _run(doc, command: Command, forward: bool, where: str) -> None:
    if isinstance(command, Macro):
        for j, child in (enumerate(command.children) if forward else reversed(list(enumerate(command.children)))):
            _run(doc, child, forward, f"{where}, part {j + 1}")
        return
    _check_before(doc, command, forward, where)
    try:
        command.apply(doc) if forward else command.revert(doc)
    except SessionError:
        raise
    except Exception as exc:  # SdeformError from the document, anything from a plugin command
        action = "replay" if forward else "undo"
        raise SessionError(f"{where} ({command.name}) does not {action}: {type(exc).__name__}: {exc}") from None


def _replay(doc, commands: list[Command], index: int, state_curves: list[Curve], state_links: frozenset,
            next_id: int) -> None:
    """Apply commands[:index]; check the redo tail replays too, then go back to the index.

    Every core command is checked against the state it meets (an edit's old
    values are the curve's current ones), so the history also undoes
    exactly down to the rest mesh.
    """
    at_index = doc._snapshot()
    for i, command in enumerate(commands):
        if i == index:
            at_index = doc._snapshot()
        _run(doc, command, True, f"history step {i + 1}")
    if index == len(commands):
        at_index = doc._snapshot()
    highest = doc._next_id
    doc._restore(at_index)
    replayed = list(doc._curves.values())
    if [c.id for c in replayed] != [c.id for c in state_curves]:
        raise SessionError(f"replaying the history gives curves {[c.id for c in replayed]}, the saved state "
                           f"has {[c.id for c in state_curves]}")
    for mine, saved in zip(replayed, state_curves):
        field = _differs(mine, saved)
        if field:
            raise SessionError(f"replaying the history gives curve {mine.id} a different {field} than saved")
    if doc._links != state_links:
        raise SessionError(f"replaying the history gives links {sorted(doc._links)}, the saved state has "
                           f"{sorted(state_links)}")
    if next_id < highest:
        raise SessionError(f"state next_id {next_id} is below ids the history uses (up to {highest - 1})")
    doc._next_id = next_id
    doc.history.commands = list(commands)
    doc.history.index = index
    doc.history.clean_index = index
    doc._changed()


def _check_params(doc, curves: list[Curve]) -> None:
    """Installed blend schemes and constraints accept the parameters the curves carry."""
    for curve in curves:
        settings = [("blend scheme", doc.components.blend_schemes, curve.blend)]
        settings += [("constraint", doc.components.constraints, c) for c in curve.constraints]
        for kind, registry, (name, params) in settings:
            if name not in registry or not hasattr(registry.get(name), "validate"):
                continue
            try:
                registry.get(name).validate(**dict(params))
            except Exception as exc:
                raise SessionError(f"curve {curve.id}: {kind} {name!r} refuses its saved parameters: {exc}") from None
