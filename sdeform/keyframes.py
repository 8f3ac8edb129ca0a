"""Keyframes: the curves' pose at a time, and the spline over time between poses (docs/animation.md).

A key holds, for every curve there was when it was set, the curve's
editable parameters (a :class:`CurvePose`: control points, twist and its
spreads, scale and its spreads, roll), never the mesh's vertices. Between
keys each parameter follows a C1 cubic Hermite spline through the keys of
its curve:

* tangents at interior keys are the non-uniform Catmull-Rom ones (the slopes
  of the two neighbouring intervals, each weighted by the other interval's
  length), so unevenly spaced keys move at an even pace through each key;
* tangents at the first and last key are zero: motion eases out of the
  first pose and into the last one, as Blender's default keys do;
* a channel (one coordinate, one twist, ...) that turns at a key (its value
  there is above or below both neighbours) or holds (equals one of them) has
  a zero tangent there, as Blender's auto-clamped keys do: a pose keyed twice
  holds still between the two keys instead of drifting past them, and a
  channel never overshoots the extreme it turns at;
* before the first key and after the last one the pose is held.

Control points are interpolated as bones: the first point, each bone's
direction (the vector to the next point) and each bone's length in log
space, so a bone turned between keys swings round its joint at its length
instead of cutting the corner. Twist and roll are interpolated as they are
stored (angles in radians, additive: a 350 degree turn stays a turn, never
folded to -10); scales and spreads, which are positive factors, are
interpolated in log space (halfway between 1 and 4 is 2), so they stay
positive. A child curve's control points are in its own space (its
parent's joint frame), so a limb's pose is interpolated relative to its
parent, like bones' local transforms.

Everything is written as key value plus offset, so at a key time the pose
is that key's, bit for bit, and keys that are all equal give exactly that
value at every time.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Iterable, Mapping

import numpy as np

from .skeleton import Curve

__all__ = ["CURVE_POSE_FIELDS", "CurvePose", "Pose", "hermite_offset", "key_at", "pose_at", "track_weights"]

#: The fields of a curve a key stores, in this order (the curve's editable pose).
CURVE_POSE_FIELDS = ("control_points", "twist", "twist_spread", "scale", "scale_spread", "roll")
#: Fields interpolated in log space (positive factors).
LOG_FIELDS = frozenset({"twist_spread", "scale", "scale_spread"})


def _frozen(value) -> np.ndarray:
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and not value.flags.writeable:
        return value
    arr = np.array(value, dtype=np.float64)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class CurvePose:
    """One curve's editable parameters at a key: what :meth:`Curve.replace` takes back.

    Arrays are read-only float64: control_points (k, 3), twist (k,),
    twist_spread (k,), scale (k, 3), scale_spread (k,); roll is a float.
    """

    control_points: np.ndarray
    twist: np.ndarray
    twist_spread: np.ndarray
    scale: np.ndarray
    scale_spread: np.ndarray
    roll: float

    def __post_init__(self):
        for name in CURVE_POSE_FIELDS[:-1]:
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        object.__setattr__(self, "roll", float(self.roll))

    @classmethod
    def of(cls, curve: Curve) -> "CurvePose":
        """The pose ``curve`` has now (its arrays shared: they are read-only)."""
        return cls(**{name: getattr(curve, name) for name in CURVE_POSE_FIELDS})

    @property
    def n_points(self) -> int:
        return self.control_points.shape[0]

    def fields(self) -> dict:
        """Field name -> value, for ``curve.replace(**pose.fields())``."""
        return {name: getattr(self, name) for name in CURVE_POSE_FIELDS}

    def same_as(self, other: "CurvePose") -> bool:
        """True if every field is bit-identical (shapes included)."""
        return all(_same(getattr(self, n), getattr(other, n)) for n in CURVE_POSE_FIELDS)

    def on(self, curve: Curve) -> Curve:
        """``curve`` posed like this; the curve itself if it already is (so cached set-ups stay valid)."""
        if CurvePose.of(curve).same_as(self):
            return curve
        return curve.replace(**self.fields())


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and a.tobytes() == b.tobytes()
    return np.float64(a).tobytes() == np.float64(b).tobytes()


class Pose(Mapping):
    """A key's content: curve id -> :class:`CurvePose`, in id order (immutable)."""

    __slots__ = ("_curves",)

    def __init__(self, curves: Mapping[int, CurvePose] | Iterable[tuple[int, CurvePose]] = ()):
        items = dict(curves)
        self._curves = MappingProxyType(dict(sorted(items.items())))

    @classmethod
    def of(cls, curves: Iterable[Curve]) -> "Pose":
        """The pose of these curves as they are now."""
        return cls({c.id: CurvePose.of(c) for c in curves})

    def __getitem__(self, curve_id: int) -> CurvePose:
        return self._curves[curve_id]

    def __iter__(self):
        return iter(self._curves)

    def __len__(self) -> int:
        return len(self._curves)

    def same_as(self, other: "Pose | None") -> bool:
        """True if ``other`` holds the same curves with bit-identical values."""
        return other is not None and list(self) == list(other) and all(
            self[cid].same_as(other[cid]) for cid in self)

    def __repr__(self) -> str:
        return f"Pose(curves {list(self._curves)})"


# --------------------------------------------------------------------------- the spline over time


def _tangents(times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(n, ...) time derivatives at each key, per channel: non-uniform Catmull-Rom inside, zero at both
    ends and where the channel turns or holds (its slopes on the two sides differ in sign or one is 0)."""
    m = np.zeros_like(values)
    if times.size > 2:
        h = np.diff(times)
        slope = np.diff(values, axis=0) / h.reshape((-1,) + (1,) * (values.ndim - 1))
        h0 = h[:-1].reshape((-1,) + (1,) * (values.ndim - 1))
        h1 = h[1:].reshape(h0.shape)
        through = (h1 * slope[:-1] + h0 * slope[1:]) / (h0 + h1)
        m[1:-1] = np.where(slope[:-1] * slope[1:] > 0, through, 0.0)
    return m


def key_at(times: np.ndarray, t: float) -> int | None:
    """The key whose value the spline takes at t unchanged: t's own key, the first key before it, the
    last after it; None between keys."""
    if t <= times[0]:
        return 0
    if t >= times[-1]:
        return times.size - 1
    i = int(np.searchsorted(times, t, side="right")) - 1
    return i if t == times[i] else None


def hermite_offset(times: np.ndarray, values: np.ndarray, t: float) -> tuple[int, np.ndarray | None]:
    """(i, offset): the spline through ``values`` (n, ...) at ``times`` (n,) is ``values[i] + offset`` at t.

    ``offset`` is None when t is at or outside a key (the value is ``values[i]``
    exactly); it is made of differences of the values only, so equal values
    give a zero offset.
    """
    at = key_at(times, t)
    if at is not None:
        return at, None
    n = times.size
    i = int(np.searchsorted(times, t, side="right")) - 1
    h = times[i + 1] - times[i]
    s = (t - times[i]) / h
    s2, s3 = s * s, s * s * s
    h01, h10, h11 = -2 * s3 + 3 * s2, s3 - 2 * s2 + s, s3 - s2
    lo, hi = max(i - 1, 0), min(i + 3, n)  # the keys this segment's tangents see
    m = _tangents(times[lo:hi], values[lo:hi])
    m0, m1 = m[i - lo], m[i + 1 - lo]
    return i, h01 * (values[i + 1] - values[i]) + (h10 * h) * m0 + (h11 * h) * m1


def track_weights(times, t: float) -> np.ndarray:
    """(n,) the share of each key in the pose at t (they sum to 1; one-hot at a key).

    The spline applied to one-hot values: each key's weight rises from 0 to 1
    and falls back with the same ease between neighbouring keys (every
    channel of a one-hot key turns there, so its tangents are zero). The
    weights of morph targets that follow the keys' timing (docs/animation.md).
    """
    times = np.asarray(times, dtype=np.float64)
    eye = np.eye(times.size)
    i, offset = hermite_offset(times, eye, float(t))
    return eye[i] if offset is None else eye[i] + offset


def _field_track(poses: list[CurvePose], name: str) -> np.ndarray:
    values = np.stack([np.asarray(getattr(p, name), dtype=np.float64) for p in poses])
    return np.log(values) if name in LOG_FIELDS else values


def _points_at(times: np.ndarray, points: np.ndarray, t: float) -> np.ndarray:
    """(m, 3) control points at t from their keys ``points`` (k, m, 3), as bones: the first point and
    each bone's direction follow the spline, each bone's length its spline in log space.

    A bone turned between two keys swings round its joint at its length (a limb bent by 90 degrees
    is as long half-way), where a spline of the points alone would cut the corner and shorten it by
    up to cos(angle / 2). Written as the segment's first key plus offsets, so equal keys give their
    points exactly. A bone of zero length at some key follows the spline of its vector alone.
    """
    i, first = hermite_offset(times, points[:, 0], t)
    base = points[i]
    bones = np.diff(points, axis=1)  # (k, m - 1, 3)
    _, vector = hermite_offset(times, bones, t)
    vector = bones[i] + vector
    lengths = np.linalg.norm(bones, axis=2)  # (k, m - 1)
    sized = (lengths > 0).all(axis=0)
    if sized.any():
        _, log_offset = hermite_offset(times, np.log(np.where(sized, lengths, 1.0)), t)
        target = lengths[i] * np.exp(log_offset)
        now = np.linalg.norm(vector, axis=1)
        sized &= now > 1e-12 * np.maximum(target, 1e-300)
        factor = np.where(sized, target / np.where(sized, now, 1.0), 1.0)
        vector = vector * factor[:, None]
    moved = np.concatenate([first[None], np.cumsum(vector - bones[i], axis=0)]) if len(vector) else first[None]
    moved[1:] += first
    return base + moved


def pose_at(keys: Mapping[float, Pose], curves: Mapping[int, Curve], t: float,
            limits: Mapping[str, tuple[float, float]] | None = None) -> Pose:
    """The pose of ``curves`` at time t under ``keys`` (time -> Pose, in time order).

    Each curve follows the keys that hold it (a curve added after some keys
    were set is animated by the keys set since); a curve no key holds keeps
    its current values. ``limits`` (field -> (low, high)) clips interpolated
    twists, rolls, scales and spreads into the range a Document accepts (a
    spline may overshoot between keys).
    """
    times_all = np.fromiter(keys, dtype=np.float64, count=len(keys))
    poses = list(keys.values())
    out = {}
    for cid, curve in curves.items():
        held = [(time, pose[cid]) for time, pose in zip(times_all, poses)
                if cid in pose and pose[cid].n_points == curve.n_points]
        if not held:
            out[cid] = CurvePose.of(curve)
            continue
        times = np.array([h[0] for h in held])
        track = [h[1] for h in held]
        at = key_at(times, t)
        if at is not None:
            out[cid] = track[at]
            continue
        fields = {"control_points": _points_at(times, np.stack([p.control_points for p in track]), t)}
        for name in CURVE_POSE_FIELDS[1:]:
            values = _field_track(track, name)
            j, offset = hermite_offset(times, values, t)
            base = np.asarray(getattr(track[j], name), dtype=np.float64)
            value = base * np.exp(offset) if name in LOG_FIELDS else base + offset
            if limits is not None and name in limits:
                value = np.clip(value, *limits[name])
            fields[name] = value
        out[cid] = CurvePose(**fields)
    return Pose(out)
