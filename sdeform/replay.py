"""Rebuilding a Document from a checked session: decode the commands, check every value, replay.

Used by :mod:`sdeform.session`; see docs/session-format.md ("Opening: what is
checked"). Nothing here reads files: it takes a :class:`SessionFile` whose
container, checksum and structure were already checked. The history is
replayed on document states (commands are functions from state to state),
so no Document exists until the replay has proved consistent; the Document
is then built with the final state and the history.
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
import time
import reprlib
import warnings
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np

from .commands import (CORE_COMMANDS, KEY_COMMANDS, AddHandle, DeleteCurve, EditCurve, SetLinks, decode_curve,
                       decode_links, decode_pose)
from .document import Document
from .errors import SdeformError, SessionError
from .history import Command, Macro
from .pluginmanager import components_of, default_plugin_manager, get_plugin_manager
from .session_writer import KINDS, MAX_DEPTH, commands_in, curves_held, used_names
from .skeleton import Curve
from .state import DocumentState
from .validation import MAX_ID, check_curve, check_transition

log = logging.getLogger(__name__)

if TYPE_CHECKING:  # pragma: no cover
    from .session import SessionFile

_CURVE_FIELDS = [f.name for f in dataclasses.fields(Curve)]


class SessionWarning(UserWarning):
    """A session opened, but with something the user should know (e.g. a plugin version changed)."""


def build_document(session: SessionFile, plugins: Iterable[Any] = (), plugin_manager=None, deform: bool = True):
    """Check components and commands, replay the history, and build the Document it leads to."""
    plugins = list(plugins)
    if plugin_manager is None:
        plugin_manager = get_plugin_manager(plugins) if plugins else default_plugin_manager()
    pm = plugin_manager
    started = time.perf_counter()
    try:
        components = components_of(pm)
        recorded = _check_installed(session.components, components)
        n = session.mesh.n_vertices
        bounds = session.mesh.bounding_sphere
        state_curves = _decode_state_curves(session.state, n, bounds, components)
        state_links = _checked_links(session.state["links"], "state links")
        state_keys = _decode_state_keys(session.state["keys"])
        commands = [_decode_command(c, components, n, f"history step {i + 1}", 0, bounds)
                    for i, c in enumerate(session.history["commands"])]
        next_id = session.state["next_id"]
        if not 1 <= next_id <= MAX_ID + 1:
            raise SessionError(f"state next_id {next_id} is outside [1, {MAX_ID + 1}]")
        for kind, name in sorted(used_names(state_curves, commands)):
            if (kind, name) not in recorded and name not in getattr(components, KINDS[kind]):
                raise SessionError(f"the session uses {kind} {name!r}, which no installed plugin provides")
        index = session.history["index"]
        state = _replay(n, commands, index, state_curves, state_links, next_id, bounds, components, state_keys)
        del state_curves  # the replayed curves are the history's: share their regions, drop these
        if session.format_version < 2 and (state_links or any(isinstance(c, SetLinks) for c in commands_in(commands))):
            warnings.warn(f"{session.name} was saved with session format version {session.format_version}, before "
                          "linked curves composed like bones: its linked pose now follows the new composition "
                          "(docs/skeletons.md) and may differ from what was saved; saving writes version 2",
                          SessionWarning, stacklevel=3)
        try:
            doc = Document(session.mesh, plugin_manager=pm, n_frames=session.state["settings"]["n_frames"])
            doc.restore(state)
        except SdeformError as exc:
            raise SessionError(str(exc)) from None
        doc.history.reset(commands, index, clean_index=index)
        if deform:
            try:
                positions = doc.positions
            except Exception as exc:  # a deformer or constraint failure on a checked state
                raise SessionError(f"the saved pose cannot be deformed: {type(exc).__name__}: {exc}") from None
            if not doc.deformer.is_finite(positions):
                raise SessionError("the saved pose deforms to non-finite positions")
    except SessionError as exc:
        raise SessionError(f"{session.name}: {exc}") from None
    log.debug("opened %s: %d curves, %d history steps replayed, %.1f ms", session.name, len(doc.curves),
              len(commands), 1e3 * (time.perf_counter() - started))
    return doc


def _check_installed(records: list[dict], components) -> set[tuple[str, str]]:
    """(kind, name) of the records; SessionError listing every recorded component not installed."""
    missing, seen = [], set()
    for r in records:
        seen.add((r["kind"], r["name"]))
        if r["plugin"] is None:
            continue
        registry = getattr(components, KINDS[r["kind"]])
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


def _decode_state_curves(state: dict, n_vertices: int, bounds, components) -> list[Curve]:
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
        _check_curve(curve, f"state curve {curve.id}", bounds, n_vertices, components)
        curves.append(curve)
    ids = [c.id for c in curves]
    if ids != sorted(set(ids)):
        raise SessionError(f"state curve ids {ids} are not unique and increasing")
    return curves


def _check_curve(curve: Curve, where: str, bounds, n_vertices: int, components=None) -> None:
    """The shared check of every field (sdeform.validation), as a SessionError naming ``where``."""
    try:
        check_curve(curve, n_vertices, bounds, components)
    except SdeformError as exc:
        raise SessionError(f"{where}: {exc}") from None


def _decode_state_keys(records: list) -> dict:
    """time -> Pose of the state's key records (their values are checked when the replay reaches them)."""
    keys = {}
    for i, record in enumerate(records):
        if not isinstance(record, dict) or set(record) != {"time", "curves"} or type(record["time"]) is not float:
            raise SessionError(f"state key {i + 1} must hold exactly a float time and its curves")
        if keys and record["time"] <= max(keys):
            raise SessionError(f"state key times must increase, {record['time']!r} follows {max(keys)!r}")
        keys[record["time"]] = decode_pose(record["curves"], f"state key {i + 1}")
    return keys


def _checked_links(records, where: str) -> frozenset:
    """Links from [curve, index, curve, index] records, each normalised (smaller joint first, two curves)."""
    if not isinstance(records, list):
        raise SessionError(f"{where} must be a list")
    for item in records:
        if not (isinstance(item, list) and len(item) == 4 and all(type(x) is int and 0 <= x < 2**53 for x in item)):
            raise SessionError(f"{where}: {reprlib.repr(item)} is not [curve, index, curve, index]")
        if not (item[0], item[1]) < (item[2], item[3]) or item[0] == item[2]:
            raise SessionError(f"{where}: link {item} must join two curves, smaller joint first")
    links = decode_links(records)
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
    return command


def _check_edit(command: EditCurve, where: str, bounds) -> None:
    """An EditCurve's drag token is what the Document stores (its values are checked once applied)."""
    if not (command.drag is None or type(command.drag) in (str, int)):
        raise SessionError(f"{where}: drag token must be text or an integer")


def _differs(a: Curve, b: Curve) -> str | None:
    """The first field in which two curves differ, or None."""
    for name in _CURVE_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if x is y:
            continue
        if name in ("posed_at", "held"):
            if (x is None) != (y is None) or (x is not None and not all(
                    p.shape == q.shape and np.array_equal(p, q) for p, q in zip(x, y))):
                return name
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray) and x.shape == y.shape
                    and np.array_equal(x, y)):
                return name
        elif type(x) is not type(y) or x != y:
            return name
    return None


def _check_before(state: DocumentState, command: Command, forward: bool, where: str) -> None:
    """The state is the one the command expects (core commands; plugins check themselves)."""
    curves = state.curves
    if isinstance(command, EditCurve):
        curve = curves.get(command.curve_id)
        if curve is None:
            raise SessionError(f"{where} edits curve {command.curve_id}, which does not exist there")
        expected = command.old if forward else command.new
        for key, value in expected.items():
            current = getattr(curve, key)
            if key == "held":
                same = (current is None) == (value is None) and (value is None or all(
                    a.shape == b.shape and np.array_equal(a, b) for a, b in zip(current, value)))
            else:
                same = np.array_equal(current, value) if isinstance(value, np.ndarray) else current == value
            if not same:
                raise SessionError(f"{where} expects curve {command.curve_id} {key} to be what it is not: "
                                   "the history is inconsistent")
    elif isinstance(command, (DeleteCurve, AddHandle)) and forward == isinstance(command, DeleteCurve):
        for curve in curves_held(command):
            present = curves.get(curve.id)
            field = "absent" if present is None else _differs(present, curve)
            if field:
                raise SessionError(f"{where} removes curve {curve.id}, which differs there ({field})")
    elif isinstance(command, SetLinks):
        if state.links != (command.old if forward else command.new):
            raise SessionError(f"{where} expects other links than there are: the history is inconsistent")
    elif isinstance(command, KEY_COMMANDS):
        problem = command.mismatch(state, forward)
        if problem:
            raise SessionError(f"{where} {problem}: the history is inconsistent")


def _run(state: DocumentState, command: Command, forward: bool, where: str, bounds=None,
         components=None) -> DocumentState:
    """The state after applying (``forward``) or reverting ``command``, each step checked."""
    if isinstance(command, Macro):
        children = list(enumerate(command.children))
        for j, child in (children if forward else reversed(children)):
            state = _run(state, child, forward, f"{where}, part {j + 1}", bounds, components)
        return state
    _check_before(state, command, forward, where)
    try:
        after = command.apply(state) if forward else command.revert(state)
    except SessionError:
        raise
    except Exception as exc:  # SdeformError from the state, anything from a plugin command
        action = "replay" if forward else "undo"
        raise SessionError(f"{where} ({command.name}) does not {action}: {type(exc).__name__}: {exc}") from None
    if not isinstance(after, DocumentState):
        raise SessionError(f"{where} ({command.name}) returned {type(after).__name__}, not a DocumentState")
    if bounds is not None:
        try:  # the same check the Document makes after each command: what it refuses, this refuses
            check_transition(state, after, bounds, components)
        except SdeformError as exc:
            raise SessionError(f"{where}: {exc}") from None
    return after


def _replay(n_vertices: int, commands: list[Command], index: int, state_curves: list[Curve],
            state_links: frozenset, next_id: int, bounds=None, components=None,
            state_keys: dict | None = None) -> DocumentState:
    """The state after commands[:index], checked against the saved one; the redo tail must replay too.

    Every core command is checked against the state it meets (an edit's old
    values are the curve's current ones), so the history also undoes
    exactly down to the rest mesh.
    """
    state = DocumentState(n_vertices)
    at_index = state
    for i, command in enumerate(commands):
        if i == index:
            at_index = state
        state = _run(state, command, True, f"history step {i + 1}", bounds, components)
    if index == len(commands):
        at_index = state
    highest = state.next_id
    replayed = list(at_index.curves.values())
    if [c.id for c in replayed] != [c.id for c in state_curves]:
        raise SessionError(f"replaying the history gives curves {[c.id for c in replayed]}, the saved state "
                           f"has {[c.id for c in state_curves]}")
    for mine, saved in zip(replayed, state_curves):
        field = _differs(mine, saved)
        if field:
            raise SessionError(f"replaying the history gives curve {mine.id} a different {field} than saved")
    if at_index.links != state_links:
        raise SessionError(f"replaying the history gives links {sorted(at_index.links)}, the saved state has "
                           f"{sorted(state_links)}")
    saved_keys = state_keys or {}
    if list(at_index.keys) != list(saved_keys) or not all(
            at_index.keys[t].same_as(saved_keys[t]) for t in saved_keys):
        raise SessionError(f"replaying the history gives keys at {list(at_index.keys)} s, the saved state has "
                           f"other keys (at {list(saved_keys)} s)")
    if next_id < highest:
        raise SessionError(f"state next_id {next_id} is below ids the history uses (up to {highest - 1})")
    return at_index.with_next_id(next_id)
