"""The core's commands: add handle, delete curve, edits of a curve's fields, links, and keys."""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from .errors import CommandError, SessionError
from .history import Command
from .keyframes import CURVE_POSE_FIELDS, CurvePose, Pose
from .serial import decode_array, encode_array
from .skeleton import SCALE_AXES, Curve

#: Curve fields an EditCurve may change, with how they are stored.
_ARRAY_FIELDS = {"control_points": "<f8", "twist": "<f8", "twist_spread": "<f8",
                 "scale": "<f8", "scale_spread": "<f8"}
_PLAIN_FIELDS = {"roll", "blend", "constraints"}


def freeze_params(params: dict) -> tuple:
    """Parameters as a sorted tuple of (key, value) pairs: hashable, comparable."""
    return tuple(sorted((str(k), _plain(v)) for k, v in params.items()))


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return tuple(_plain(v) for v in value)
    return value


def _same_value(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b)
    if isinstance(a, tuple) and isinstance(b, tuple) and any(isinstance(x, np.ndarray) for x in a + b):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b))
    return a == b


def encode_value(value) -> Any:
    if isinstance(value, np.ndarray):
        return encode_array(value)
    if isinstance(value, tuple):
        return {"tuple": [encode_value(v) for v in value]}
    return value


def decode_value(value) -> Any:
    if isinstance(value, dict) and set(value) == {"tuple"}:
        return tuple(decode_value(v) for v in value["tuple"])
    if isinstance(value, dict):
        return decode_array(value, "command value")
    if isinstance(value, list):
        return tuple(decode_value(v) for v in value)
    return value


def decode_settings(value, field: str, what: str):
    """A curve's ``blend`` (one (name, parameters) pair) or ``constraints`` (a tuple of them) from a
    session; SessionError if it is not of that shape (the names are looked up before the values are
    checked)."""
    decoded = decode_value(value)
    settings = [decoded] if field == "blend" else decoded
    if not (isinstance(decoded, tuple) and all(isinstance(s, tuple) and len(s) == 2 and type(s[0]) is str
                                               for s in settings)):
        raise SessionError(f"{what} must be " + ("a (name, parameters) pair" if field == "blend"
                                                 else "(name, parameters) pairs"))
    return decoded


def encode_curve(curve: Curve) -> dict:
    """A msgpack-ready dict holding every field of ``curve``."""
    return {
        "id": curve.id, "kind": curve.kind, "roll": curve.roll, "n_frames": curve.n_frames,
        "source": curve.source, "blend": encode_value(curve.blend),
        "constraints": encode_value(curve.constraints),
        **{name: encode_array(getattr(curve, name)) for name in (
            "rest_control_points", "control_points", "twist", "twist_spread", "scale", "scale_spread")},
        "roi": encode_array(np.flatnonzero(curve.region == 1).astype("<i8")),
        "end": encode_array(np.flatnonzero(curve.region == 2).astype("<i8")),
        "fixed": encode_array(np.flatnonzero(curve.region == 3).astype("<i8")),
        "influence": None if curve.influence is None else encode_array(curve.influence),
        "posed_at": _encode_sparse(curve.posed_at), "held": _encode_sparse(curve.held),
    }


def _encode_sparse(value) -> dict | None:
    if value is None:
        return None
    indices, values = value
    return {"indices": encode_array(indices.astype("<i8")), "values": encode_array(values.astype("<f8"))}


def _decode_sparse(data, what: str, n_vertices: int) -> tuple | None:
    """``(indices, (a, 3) values)`` from a session, or None; SessionError on any fault."""
    if data is None:
        return None
    if not isinstance(data, dict) or set(data) != {"indices", "values"}:
        raise SessionError(f"curve {what} is not an encoded (indices, values) pair")
    indices = decode_array(data["indices"], f"curve {what} indices", dtype="<i8", ndim=1, max_items=n_vertices)
    values = decode_array(data["values"], f"curve {what} values", dtype="<f8", ndim=2, max_items=3 * n_vertices)
    if values.shape != (indices.shape[0], 3):
        raise SessionError(f"curve {what}: {indices.shape[0]} indices for values of shape {values.shape}")
    if indices.size and (indices.min() < 0 or indices.max() >= n_vertices):
        raise SessionError(f"curve {what} indices out of range [0, {n_vertices})")
    if np.unique(indices).size != indices.size:
        raise SessionError(f"curve {what} indices repeat")
    if not np.isfinite(values).all():
        raise SessionError(f"curve {what} holds non-finite values")
    return indices, values


#: The keys of a curve record, exactly (docs/session-format.md).
CURVE_KEYS = frozenset({"id", "kind", "source", "rest_control_points", "control_points", "twist", "twist_spread",
                        "scale", "scale_spread", "roll", "n_frames", "roi", "end", "fixed", "influence", "blend",
                        "constraints", "posed_at", "held"})


def exact_keys(data, keys, what: str) -> dict:
    """``data`` if it is a map with exactly ``keys``; SessionError naming the missing and unknown ones."""
    if not isinstance(data, dict):
        raise SessionError(f"{what} must be a map, got {type(data).__name__}")
    if set(data) != set(keys):
        missing, extra = sorted(set(keys) - set(data)), sorted(map(str, set(data) - set(keys)))
        raise SessionError(f"{what} must hold exactly {sorted(keys)} (missing {missing}, unknown {extra})")
    return data


#: Regions decoded from the same index bytes are one array: a curve held by the saved state, the
#: command that made it and the one that deleted it costs its (n,) region once (docs/reliability.md).
_REGIONS: "weakref.WeakValueDictionary[tuple, np.ndarray]" = weakref.WeakValueDictionary()


def _region_key(data: dict, n_vertices: int):
    """The encoded roi, end and fixed arrays of a curve record as a hashable key, or None."""
    key = [n_vertices]
    for field in ("roi", "end", "fixed"):
        enc = data[field]
        if not (isinstance(enc, dict) and set(enc) == {"dtype", "shape", "data"} and type(enc["data"]) is bytes
                and type(enc["dtype"]) is str and type(enc["shape"]) is list
                and all(type(x) is int for x in enc["shape"])):
            return None
        key.append((enc["dtype"], tuple(enc["shape"]), enc["data"]))
    return tuple(key)


def decode_curve(data: dict, n_vertices: int) -> Curve:
    """The Curve in ``data``, its structure checked (values are checked by :mod:`sdeform.validation`)."""
    exact_keys(data, CURVE_KEYS, "a curve record")
    try:
        arrays = {}
        for name in ("rest_control_points", "control_points", "twist", "twist_spread", "scale", "scale_spread"):
            arrays[name] = decode_array(data[name], f"curve {name}", dtype="<f8")
        k = arrays["rest_control_points"].shape[0] if arrays["rest_control_points"].ndim else 0
        shapes = {"rest_control_points": (k, 3), "control_points": (k, 3), "twist": (k,),
                  "twist_spread": (k,), "scale": (k, len(SCALE_AXES)), "scale_spread": (k,)}
        for name, shape in shapes.items():
            if arrays[name].shape != shape:
                raise SessionError(f"curve {name} has shape {arrays[name].shape}, expected {shape}")
            arrays[name].flags.writeable = False
        key = _region_key(data, n_vertices)
        region = None if key is None else _REGIONS.get(key)
        for name, label in (("roi", 1), ("end", 2), ("fixed", 3)) if region is None else ():
            if name == "roi":
                region = np.zeros(n_vertices, dtype=np.int8)
            idx = decode_array(data[name], f"curve {name}", dtype="<i8", ndim=1, max_items=n_vertices)
            if idx.size and (idx.min() < 0 or idx.max() >= n_vertices):
                raise SessionError(f"curve {name} indices out of range [0, {n_vertices})")
            if idx.size > 1 and not (np.diff(idx) > 0).all():
                raise SessionError(f"curve {name} indices must be strictly increasing")
            if (region[idx] != 0).any():
                raise SessionError(f"curve {name} indices repeat vertices of another label (a vertex has one label)")
            region[idx] = label
        if region.flags.writeable:
            region.flags.writeable = False
            if key is not None:
                _REGIONS[key] = region
        kind, source, roll, n_frames, cid = (data[k] for k in ("kind", "source", "roll", "n_frames", "id"))
        for key, value, kinds in (("id", cid, int), ("kind", kind, str), ("source", source, str),
                                  ("roll", roll, float), ("n_frames", n_frames, int)):
            if type(value) is not kinds:
                raise SessionError(f"curve {key} must be {kinds.__name__}, got {type(value).__name__}")
        influence = data["influence"]
        if influence is not None:
            influence = decode_array(influence, "curve influence", dtype="<f8", ndim=1, max_items=n_vertices)
            influence.flags.writeable = False
        posed_at = _decode_sparse(data["posed_at"], "pose", n_vertices)
        held = _decode_sparse(data["held"], "held offsets", n_vertices)
        return Curve(id=cid, kind=kind, region=region, roll=roll, n_frames=n_frames, influence=influence,
                     posed_at=posed_at, held=held, source=source,
                     blend=decode_settings(data["blend"], "blend", "curve blend"),
                     constraints=decode_settings(data["constraints"], "constraints", "curve constraints"), **arrays)
    except (KeyError, TypeError, ValueError) as exc:
        raise SessionError(f"curve record is malformed: {type(exc).__name__}: {exc}") from None


class AddHandle(Command):
    """Adds the curves a handle source made; undo removes them."""

    name = "add-handle"

    def __init__(self, source: str, curves: list[Curve]):
        self.source = source
        self.curves = list(curves)
        n = len(self.curves)
        self.label = f"Add {source} handle" + (f" ({n} curves)" if n > 1 else "")

    def apply(self, state):
        return state.with_curves(self.curves)

    def revert(self, state):
        return state.without_curves(c.id for c in self.curves)

    def is_noop(self) -> bool:
        return not self.curves

    def to_dict(self):
        return {"source": self.source, "curves": [encode_curve(c) for c in self.curves]}

    @classmethod
    def from_dict(cls, data, n_vertices: int = 0):
        exact_keys(data, {"source", "curves"}, "add-handle data")
        if type(data["source"]) is not str or type(data["curves"]) is not list or not data["curves"]:
            raise SessionError("add-handle data needs a source name and a non-empty list of curves")
        return cls(data["source"], [decode_curve(c, n_vertices) for c in data["curves"]])


class DeleteCurve(Command):
    """Removes a curve; undo puts the very same curve back."""

    name = "delete-curve"

    def __init__(self, curve: Curve):
        self.curve = curve
        self.label = f"Delete curve {curve.id}"

    def apply(self, state):
        return state.without_curves([self.curve.id])

    def revert(self, state):
        return state.with_curves([self.curve])

    def to_dict(self):
        return {"curve": encode_curve(self.curve)}

    @classmethod
    def from_dict(cls, data, n_vertices: int = 0):
        exact_keys(data, {"curve"}, "delete-curve data")
        return cls(decode_curve(data["curve"], n_vertices))


def _decode_field(key, value):
    """One edited field's value, of the type the Document gives it; SessionError otherwise."""
    if key in _ARRAY_FIELDS:
        arr = decode_array(value, f"edited {key}", dtype="<f8")
        arr.flags.writeable = False
        return arr
    if key == "roll":
        if type(value) is not float:
            raise SessionError(f"edited roll must be a float, got {type(value).__name__}")
        return value
    if key in _PLAIN_FIELDS:
        if not isinstance(value, dict) or set(value) != {"tuple"}:
            raise SessionError(f"edited {key} must be a tuple")
        return decode_settings(value, key, f"edited {key}")
    if key == "held":
        if value is None:
            return None
        if not isinstance(value, dict) or set(value) != {"tuple"} or not isinstance(value["tuple"], list) \
                or len(value["tuple"]) != 2:
            raise SessionError("edited held offsets must be an (indices, offsets) pair or nil")
        indices = decode_array(value["tuple"][0], "edited held indices", dtype="<i8", ndim=1)
        offsets = decode_array(value["tuple"][1], "edited held offsets", dtype="<f8", ndim=2)
        return indices, offsets
    raise SessionError(f"cannot edit curve field {key!r}")


class EditCurve(Command):
    """Changes some fields of one curve (points, twist, scale, roll, blend, constraints).

    Edits with the same drag token, curve and fields merge into one step.
    """

    name = "edit-curve"

    def __init__(self, curve_id: int, old: dict, new: dict, label: str, drag: Any = None):
        unknown = set(new) - set(_ARRAY_FIELDS) - _PLAIN_FIELDS - {"held"}
        if unknown or set(old) != set(new):
            raise CommandError(f"cannot edit curve fields {sorted(unknown or set(old) ^ set(new))}")
        self.curve_id = int(curve_id)
        self.old = dict(old)
        self.new = dict(new)
        self.label = label
        self.drag = drag

    def apply(self, state):
        return state.with_curve_fields(self.curve_id, **self.new)

    def revert(self, state):
        return state.with_curve_fields(self.curve_id, **self.old)

    def merge_key(self):
        if self.drag is None:
            return None
        return ("edit", self.curve_id, tuple(sorted(self.new)), self.label, self.drag)

    def merge(self, other: Command) -> bool:
        if not isinstance(other, EditCurve):
            return False
        self.new = dict(other.new)
        return True

    def is_noop(self) -> bool:
        return all(_same_value(self.old[k], self.new[k]) for k in self.new)

    def to_dict(self):
        drag = self.drag if isinstance(self.drag, (str, int)) or self.drag is None else repr(self.drag)
        return {"curve": self.curve_id, "label": self.label, "drag": drag,
                "old": {k: encode_value(v) for k, v in self.old.items()},
                "new": {k: encode_value(v) for k, v in self.new.items()}}

    @classmethod
    def from_dict(cls, data, n_vertices: int = 0):
        exact_keys(data, {"curve", "label", "drag", "old", "new"}, "edit-curve data")
        curve, label, drag = data["curve"], data["label"], data["drag"]
        if type(curve) is not int or type(label) is not str or not (drag is None or type(drag) in (str, int)):
            raise SessionError("edit-curve data needs an integer curve id, a text label and a text, integer "
                               "or nil drag token")
        if not isinstance(data["old"], dict) or not isinstance(data["new"], dict):
            raise SessionError("edit-curve old and new values must be maps")
        sides = [{k: _decode_field(k, v) for k, v in data[side].items()} for side in ("old", "new")]
        return cls(curve, sides[0], sides[1], label, drag)




def encode_links(links) -> list:
    """Links as sorted [curve, index, curve, index] records (how sessions store them)."""
    return [[int(a[0]), int(a[1]), int(b[0]), int(b[1])] for a, b in sorted(links)]


def decode_links(data) -> frozenset:
    """The links in [curve, index, curve, index] records; SessionError on a malformed record."""
    out = set()
    for item in data:
        if not (isinstance(item, (list, tuple)) and len(item) == 4 and all(type(x) is int for x in item)):
            raise SessionError(f"link record {item!r} is not four integers")
        out.add(((item[0], item[1]), (item[2], item[3])))
    return frozenset(out)


class SetLinks(Command):
    """Replaces the set of links between control points (link, unlink, relink)."""

    name = "set-links"

    def __init__(self, old, new, label: str):
        self.old = frozenset(old)
        self.new = frozenset(new)
        self.label = label

    def apply(self, state):
        return state.with_links(self.new)

    def revert(self, state):
        return state.with_links(self.old)

    def is_noop(self) -> bool:
        return self.old == self.new

    def to_dict(self):
        return {"old": encode_links(self.old), "new": encode_links(self.new), "label": self.label}

    @classmethod
    def from_dict(cls, data, n_vertices: int = 0):
        exact_keys(data, {"old", "new", "label"}, "set-links data")
        if type(data["label"]) is not str or type(data["old"]) is not list or type(data["new"]) is not list:
            raise SessionError("set-links data needs old and new link lists and a text label")
        return cls(decode_links(data["old"]), decode_links(data["new"]), data["label"])


def _reversed(curve: Curve) -> dict:
    """Fields of ``curve`` with its control points in reverse order and sides swapped."""
    region = np.array(curve.region)
    start, end = region == 0, region == 2
    region[start], region[end] = 2, 0
    return {
        "rest_control_points": curve.rest_control_points[::-1], "control_points": curve.control_points[::-1],
        "twist": curve.twist[::-1], "twist_spread": curve.twist_spread[::-1], "scale": curve.scale[::-1],
        "scale_spread": curve.scale_spread[::-1], "region": region,
    }


def merge_curve_data(a: Curve, b: Curve, links, new_id: int, radius: float):
    """The curve joining ``a`` and ``b`` at a shared end, and the joint remap.

    The shared end is a link between an end of each, or end points that
    coincide at rest (within 1e-6 of the bounding radius). Control points,
    twist and scale are kept; coincident joint points are kept once; the
    roll and blend are the first curve's.
    """
    ends_a = {0: "start", a.n_points - 1: "end"}
    ends_b = {0: "start", b.n_points - 1: "end"}
    shared = None
    for (c1, i1), (c2, i2) in sorted(links):
        for (x, i), (y, j) in (((c1, i1), (c2, i2)), ((c2, i2), (c1, i1))):
            if x == a.id and y == b.id and i in ends_a and j in ends_b:
                shared = shared or (ends_a[i], ends_b[j])
    if shared is None:
        for i, ea in ends_a.items():
            for j, eb in ends_b.items():
                if shared is None and np.linalg.norm(a.rest_control_points[i] - b.rest_control_points[j]) <= 1e-6 * radius:
                    shared = (ea, eb)
    if shared is None:
        raise CommandError(f"curves {a.id} and {b.id} do not share an end: link an end of each, or make them meet")
    fa = _reversed(a) if shared[0] == "start" else {k: getattr(a, k) for k in _reversed(a)}
    fb = _reversed(b) if shared[1] == "end" else {k: getattr(b, k) for k in _reversed(b)}
    same = np.linalg.norm(fa["rest_control_points"][-1] - fb["rest_control_points"][0]) <= 1e-6 * radius
    skip = 1 if same else 0
    cat = {k: np.concatenate([fa[k], fb[k][skip:]]) for k in fa if k != "region"}
    ra, rb = fa["region"], fb["region"]
    region = np.full(ra.shape, 1, dtype=np.int8)
    roi = (ra == 1) | (rb == 1)
    region[~roi & (ra == 0)] = 0
    region[~roi & (rb == 2) & (ra != 0)] = 2
    region[(ra == 3) & (rb == 3)] = 3
    influence = None
    if a.influence is not None or b.influence is not None:
        ia = a.influence if a.influence is not None else (a.region != 3).astype(float)
        ib = b.influence if b.influence is not None else (b.region != 3).astype(float)
        influence = np.maximum(ia, ib)
    merged = Curve(id=new_id, kind=a.kind, region=region, roll=a.roll, n_frames=max(a.n_frames, b.n_frames),
                   blend=a.blend, constraints=a.constraints, source="merge", influence=influence,
                   posed_at=_same_pose(a, b), held=sum_offsets(a.held, b.held, region.shape[0]), **cat)
    remap = {}
    for i in range(a.n_points):
        remap[(a.id, i)] = (new_id, a.n_points - 1 - i if shared[0] == "start" else i)
    for j in range(b.n_points):
        k = b.n_points - 1 - j if shared[1] == "end" else j
        remap[(b.id, j)] = (new_id, a.n_points - skip + k if k >= skip else a.n_points - 1)
    return merged, remap


def _same_pose(a: Curve, b: Curve):
    """The pose both curves were bound on; CommandError if they were made on different poses."""
    pa, pb = a.posed_at, b.posed_at
    if pa is None and pb is None:
        return None
    if pa is None or pb is None or not (np.array_equal(pa[0], pb[0]) and np.array_equal(pa[1], pb[1])):
        raise CommandError(f"curves {a.id} and {b.id} were made on different poses of the figure: their "
                           "rest shapes do not meet, so they cannot be merged")
    return pa


def sum_offsets(x, y, n_vertices: int):
    """Two sparse (indices, (a, 3) offsets) pairs added (None for none): held offsets combined."""
    if x is None or y is None:
        return x if y is None else y
    dense = np.zeros((n_vertices, 3))
    np.add.at(dense, x[0], x[1])
    np.add.at(dense, y[0], y[1])
    indices = np.union1d(x[0], y[0])
    return indices, dense[indices]


# --------------------------------------------------------------------------- keys


def encode_pose(pose: Pose) -> list:
    """A key's pose as msgpack-ready curve records ``{"id", control_points, twist, ..., roll}``, in id order."""
    return [{"id": int(cid), **{name: encode_array(value) if name != "roll" else float(value)
                                for name, value in pose[cid].fields().items()}} for cid in pose]


_POSE_SHAPES = {"control_points": (3,), "twist": (), "twist_spread": (), "scale": (len(SCALE_AXES),), "scale_spread": ()}


def decode_pose(data, what: str) -> Pose:
    """The Pose in curve records; SessionError on a malformed one (values are checked by validation)."""
    if type(data) is not list:
        raise SessionError(f"{what} must be a list of curve records")
    curves = {}
    for record in data:
        exact_keys(record, {"id", *CURVE_POSE_FIELDS}, f"a curve record of {what}")
        cid, roll = record["id"], record["roll"]
        if type(cid) is not int or type(roll) is not float:
            raise SessionError(f"{what}: a curve record needs an integer id and a float roll")
        if cid in curves:
            raise SessionError(f"{what}: curve {cid} appears twice")
        arrays = {name: decode_array(record[name], f"{what} curve {cid} {name}", dtype="<f8",
                                     ndim=1 + len(tail), max_items=1 << 24) for name, tail in _POSE_SHAPES.items()}
        k = arrays["control_points"].shape[0]
        for name, tail in _POSE_SHAPES.items():
            if arrays[name].shape != (k, *tail):
                raise SessionError(f"{what} curve {cid} {name} has shape {arrays[name].shape}, expected {(k, *tail)}")
        curves[cid] = CurvePose(roll=roll, **arrays)
    if list(curves) != sorted(curves):
        raise SessionError(f"{what}: curve records must be in id order")
    return Pose(curves)


def _key_time(value, what: str) -> float:
    if type(value) is not float:
        raise SessionError(f"{what} must be a float number of seconds, got {type(value).__name__}")
    return value


def _differs_from(state, time: float, pose: Pose | None) -> bool:
    """True if the key at ``time`` is not ``pose`` (None: there is no key there)."""
    held = state.keys.get(time)
    return (held is not None) if pose is None else not pose.same_as(held)


class SetKey(Command):
    """Sets the key at a time to the curves' pose (a new key, or one replaced); undo puts back the old one."""

    name = "set-key"

    def __init__(self, time: float, old: Pose | None, new: Pose):
        self.time, self.old, self.new = float(time), old, new
        self.label = f"{'Replace' if old is not None else 'Set'} key at {self.time:g} s"

    def apply(self, state):
        return state.with_key(self.time, self.new)

    def revert(self, state):
        return state.with_key(self.time, self.old)

    def is_noop(self) -> bool:
        return self.new.same_as(self.old)

    def mismatch(self, state, forward: bool) -> str | None:
        """Why ``state`` is not the one this command meets (replay checks it), or None."""
        if _differs_from(state, self.time, self.old if forward else self.new):
            return f"expects another key at {self.time!r} s than there is"
        return None

    def to_dict(self):
        return {"time": self.time, "old": None if self.old is None else encode_pose(self.old),
                "new": encode_pose(self.new)}

    @classmethod
    def from_dict(cls, data, n_vertices: int = 0):
        exact_keys(data, {"time", "old", "new"}, "set-key data")
        old = None if data["old"] is None else decode_pose(data["old"], "set-key old pose")
        return cls(_key_time(data["time"], "set-key time"), old, decode_pose(data["new"], "set-key new pose"))


class DeleteKey(Command):
    """Removes the key at a time; undo puts the very same key back."""

    name = "delete-key"

    def __init__(self, time: float, pose: Pose):
        self.time, self.pose = float(time), pose
        self.label = f"Delete key at {self.time:g} s"

    def apply(self, state):
        return state.with_key(self.time, None)

    def revert(self, state):
        return state.with_key(self.time, self.pose)

    def mismatch(self, state, forward: bool) -> str | None:
        if _differs_from(state, self.time, self.pose if forward else None):
            return f"expects {'the deleted' if forward else 'no'} key at {self.time!r} s"
        return None

    def to_dict(self):
        return {"time": self.time, "pose": encode_pose(self.pose)}

    @classmethod
    def from_dict(cls, data, n_vertices: int = 0):
        exact_keys(data, {"time", "pose"}, "delete-key data")
        return cls(_key_time(data["time"], "delete-key time"), decode_pose(data["pose"], "delete-key pose"))


class MoveKey(Command):
    """Moves a key to another time (where there is no key). Moves with the same drag token merge."""

    name = "move-key"

    def __init__(self, old_time: float, new_time: float, pose: Pose, drag: Any = None):
        self.old_time, self.new_time, self.pose, self.drag = float(old_time), float(new_time), pose, drag
        self.label = f"Move key at {self.old_time:g} s to {self.new_time:g} s"

    def apply(self, state):
        return state.with_key(self.old_time, None).with_key(self.new_time, self.pose)

    def revert(self, state):
        return state.with_key(self.new_time, None).with_key(self.old_time, self.pose)

    def is_noop(self) -> bool:
        return self.old_time == self.new_time

    def merge_key(self):
        return None if self.drag is None else ("move-key", self.drag)

    def merge(self, other: Command) -> bool:
        if not isinstance(other, MoveKey) or other.old_time != self.new_time:
            return False
        self.new_time = other.new_time
        self.label = f"Move key at {self.old_time:g} s to {self.new_time:g} s"
        return True

    def mismatch(self, state, forward: bool) -> str | None:
        here, there = (self.old_time, self.new_time) if forward else (self.new_time, self.old_time)
        if _differs_from(state, here, self.pose) or (here != there and there in state.keys):
            return f"expects the moved key at {here!r} s and none at {there!r} s"
        return None

    def to_dict(self):
        drag = self.drag if isinstance(self.drag, (str, int)) or self.drag is None else repr(self.drag)
        return {"from": self.old_time, "to": self.new_time, "pose": encode_pose(self.pose), "drag": drag}

    @classmethod
    def from_dict(cls, data, n_vertices: int = 0):
        exact_keys(data, {"from", "to", "pose", "drag"}, "move-key data")
        drag = data["drag"]
        if not (drag is None or type(drag) in (str, int)):
            raise SessionError("move-key drag token must be text, an integer or nil")
        return cls(_key_time(data["from"], "move-key from"), _key_time(data["to"], "move-key to"),
                   decode_pose(data["pose"], "move-key pose"), drag)


#: Commands on keys: each says why a state is not the one it meets (``mismatch``).
KEY_COMMANDS = (SetKey, DeleteKey, MoveKey)

#: The commands the core itself defines, by name.
CORE_COMMANDS = {cls.name: cls for cls in (AddHandle, DeleteCurve, EditCurve, SetLinks, *KEY_COMMANDS)}
