"""Opening session files: check every byte and value, then rebuild the Document with its history.

The file format and the writer are in :mod:`sdeform.session_writer` (and
docs/session-format.md). Reopening checks the container, checksum and
structure here, then (:mod:`sdeform.replay`) decodes the commands, replays
the history on document states, checks that the replay reproduces the saved
state, and builds the Document; nothing in a file can run code (no pickle,
no eval, no msgpack extension types) and every size is checked before it is
allocated.
"""

from __future__ import annotations

import hashlib
import os
import reprlib
from dataclasses import dataclass
from typing import Any, Iterable

import msgpack

from .errors import MeshError, SessionError
from .fileio import read_regular_file
from .attributes import decode_attributes
from .mesh import Mesh
from .replay import SessionWarning, build_document
from .serial import decode_array
from .session_writer import (FORMAT_VERSION, KINDS, MAGIC, MAX_EXPANSION, MIGRATIONS, dumps_session,
                             save_session)

__all__ = ["FORMAT_VERSION", "MIGRATIONS", "SessionFile", "SessionWarning", "dumps_session", "loads_session",
           "open_session", "parse_session", "read_session", "save_session"]

_CONTAINER_KEYS = ("magic", "format_version", "sha256", "payload")
_PAYLOAD_KEYS = {"writer", "components", "mesh", "state", "history"}
_STATE_KEYS = {"next_id", "settings", "curves", "links", "keys"}
_COMPONENT_KEYS = {"kind", "name", "plugin", "version", "distribution", "distribution_version"}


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
    """Read and check a session file without building a Document (for ``sdeform info``).

    Only a regular file of at most ``sdeform.fileio.MAX_FILE_BYTES`` is read
    (a device, pipe or socket would never end or would block).
    """
    data = read_regular_file(path, SessionError, what="session file")
    return parse_session(data, os.fsdecode(os.fspath(path)))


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
        if not isinstance(record["kind"], str) or record["kind"] not in KINDS:
            raise SessionError(f"component record has unknown kind {reprlib.repr(record['kind'])}")
        if not isinstance(record["name"], str) or any(
                record[k] is not None and not isinstance(record[k], str) for k in _COMPONENT_KEYS):
            raise SessionError(f"component {reprlib.repr(record['name'])} has a record with non-text fields")
    return records


def _decode_mesh(data: dict) -> Mesh:
    if set(data) - {"attributes"} != {"name", "vertices", "faces"} or not isinstance(data["name"], str):
        raise SessionError("the mesh must hold exactly name, vertices and faces, and may hold attributes")
    vertices = decode_array(data["vertices"], "mesh vertices", dtype="<f8", ndim=2)
    faces_dtype = data["faces"].get("dtype") if isinstance(data["faces"], dict) else None
    faces = decode_array(data["faces"], "mesh faces", dtype=faces_dtype if faces_dtype in ("<i4", "<i8") else "<i8",
                         ndim=2)
    if vertices.shape[1] != 3 or faces.shape[1] != 3:
        raise SessionError(f"mesh arrays have shapes {vertices.shape} and {faces.shape}; need (n, 3) and (m, 3)")
    attributes = None
    if "attributes" in data:
        attributes = decode_attributes(data["attributes"], vertices.shape[0], data["name"])
    try:
        return Mesh(vertices, faces, name=data["name"], attributes=attributes)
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
    _field(state, "keys", list, "state")
    settings = _field(state, "settings", dict, "state")
    if set(settings) != {"n_frames"}:
        raise SessionError("the state settings must hold exactly n_frames")
    if settings["n_frames"] is not None:  # None: each new curve's count derived from its triangles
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
