"""A document's state: its curves, the links between their control points, the next curve id and the keys.

A :class:`DocumentState` never changes: each edit makes a new one, so a
command is a pair of functions from state to state (``apply`` and
``revert``), a failed edit cannot leave half a change behind, and replaying
a session needs no Document at all. The Document holds the current state
and deforms the mesh by it; the history holds the commands.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Iterable, Mapping

import numpy as np

from .errors import CommandError
from .keyframes import Pose
from .skeleton import Curve, normalise_link

__all__ = ["DocumentState", "Link"]

#: A link between two control points: ((curve id, index), (curve id, index)), the smaller joint first.
Link = tuple[tuple[int, int], tuple[int, int]]


_NO_KEYS: Mapping[float, Pose] = MappingProxyType({})


class DocumentState:
    """Curves by id (in id order), the links between their control points, the next free curve id, and
    the keyframes (time in seconds -> :class:`~sdeform.keyframes.Pose`, in time order).

    Parameters
    ----------
    n_vertices : vertices of the mesh the curves bind (every curve's region has this length).
    curves : the curves; ids must be unique.
    links : pairs of joints, each ((curve id, index), (curve id, index)).
    next_id : the id the next new curve gets; raised past every curve's id.
    keys : time -> Pose (docs/animation.md); their values are checked by :mod:`sdeform.validation`.
    """

    __slots__ = ("_n_vertices", "_curves", "_links", "_next_id", "_keys")

    def __init__(self, n_vertices: int, curves: Iterable[Curve] = (), links: Iterable[Link] = frozenset(),
                 next_id: int = 1, keys: Mapping[float, Pose] | None = None):
        by_id: dict[int, Curve] = {}
        for curve in curves:
            if not isinstance(curve, Curve):
                raise CommandError(f"a document holds Curve objects, got {type(curve).__name__}")
            if curve.id in by_id:
                raise CommandError(f"curve id {curve.id} already exists")
            if curve.region.shape != (n_vertices,):
                raise CommandError(f"curve {curve.id} region has {curve.region.shape[0]} entries, "
                                   f"the mesh has {n_vertices} vertices")
            by_id[curve.id] = curve
        self._n_vertices = int(n_vertices)
        self._curves = MappingProxyType(dict(sorted(by_id.items())))
        self._links = _checked_links(self._curves, links)
        self._next_id = max([int(next_id)] + [cid + 1 for cid in self._curves])
        self._keys = _checked_keys(keys)

    # -- reading ---------------------------------------------------------------

    @property
    def n_vertices(self) -> int:
        return self._n_vertices

    @property
    def curves(self) -> Mapping[int, Curve]:
        """Curves by id, in id order (read-only)."""
        return self._curves

    @property
    def links(self) -> frozenset:
        """Links as pairs ((curve id, index), (curve id, index)), smaller joint first."""
        return self._links

    @property
    def next_id(self) -> int:
        return self._next_id

    @property
    def keys(self) -> Mapping[float, Pose]:
        """Keyframes: time (seconds) -> Pose, in time order (read-only)."""
        return self._keys

    def curve(self, curve_id) -> Curve:
        """The curve with this id; CommandError listing the ids there are."""
        try:
            if isinstance(curve_id, bool) or not isinstance(curve_id, (int, np.integer)):
                raise TypeError  # no 3.5, True or "3": ids are integers
            return self._curves[int(curve_id)]
        except (KeyError, TypeError, ValueError):
            known = ", ".join(map(str, self._curves)) or "none"
            raise CommandError(f"no curve with id {curve_id!r} (curves: {known})") from None

    def links_of(self, curve_id: int) -> frozenset:
        """The links that have an end on this curve."""
        return frozenset(l for l in self._links if curve_id in (l[0][0], l[1][0]))

    # -- new states ------------------------------------------------------------

    def _with(self, curves=None, links=None, next_id=None, keys=None) -> "DocumentState":
        return DocumentState(self._n_vertices, self._curves.values() if curves is None else curves,
                             self._links if links is None else links,
                             self._next_id if next_id is None else next_id,
                             self._keys if keys is None else keys)

    def _extended(self, by_id: dict, added: list) -> "DocumentState":
        """This state's links with the curves ``by_id``: this state's (checked) and ``added``, checked here.

        Adding curves keeps every link valid, so a history of thousands of
        curves replays in time linear in its length, not quadratic.
        """
        top = self._next_id
        for curve in added:
            if not isinstance(curve, Curve):
                raise CommandError(f"a document holds Curve objects, got {type(curve).__name__}")
            if curve.id in by_id:
                raise CommandError(f"curve id {curve.id} already exists")
            if curve.region.shape != (self._n_vertices,):
                raise CommandError(f"curve {curve.id} region has {curve.region.shape[0]} entries, "
                                   f"the mesh has {self._n_vertices} vertices")
            by_id[curve.id] = curve
            top = max(top, int(curve.id) + 1)
        if added and any(c.id < last for c, last in zip(added, [max(self._curves, default=0)]
                                                              + [c.id for c in added])):
            by_id = dict(sorted(by_id.items()))
        state = DocumentState.__new__(DocumentState)
        state._n_vertices, state._curves = self._n_vertices, MappingProxyType(by_id)
        state._links, state._next_id, state._keys = self._links, top, self._keys
        return state

    def with_curves(self, curves: Iterable[Curve]) -> "DocumentState":
        """This state with ``curves`` added (their ids must be new)."""
        return self._extended(dict(self._curves), list(curves))

    def without_curves(self, curve_ids: Iterable[int]) -> "DocumentState":
        """This state without these curves, which must exist and have no links."""
        drop = set()
        for cid in curve_ids:
            curve = self.curve(cid)
            if self.links_of(curve.id):
                raise CommandError(f"curve {curve.id} still has links; unlink it first")
            drop.add(curve.id)
        return self._extended({cid: c for cid, c in self._curves.items() if cid not in drop}, [])

    def with_curve_fields(self, curve_id: int, **fields) -> "DocumentState":
        """This state with some fields of one curve replaced (``Curve.replace`` checks them)."""
        curve = self.curve(curve_id)
        changed = curve.replace(**fields)
        return self._with(curves=[changed if cid == curve.id else c for cid, c in self._curves.items()])

    def with_links(self, links: Iterable[Link]) -> "DocumentState":
        """This state with exactly these links (each joint must name an existing control point)."""
        return self._with(links=links)

    def with_next_id(self, next_id: int) -> "DocumentState":
        """This state with another next curve id (never below an id in use)."""
        return self._with(next_id=next_id)

    def with_key(self, time: float, pose: Pose | None) -> "DocumentState":
        """This state with the key at ``time`` set to ``pose`` (None: without a key there)."""
        keys = {t: p for t, p in self._keys.items() if t != time}
        if pose is not None:
            keys[float(time)] = pose
        return self._with(keys=MappingProxyType(dict(sorted(keys.items()))))

    def __repr__(self) -> str:
        return (f"DocumentState({len(self._curves)} curves {list(self._curves)}, {len(self._links)} links, "
                f"next id {self._next_id}, {len(self._keys)} keys)")


def _checked_keys(keys) -> Mapping[float, Pose]:
    """Keys as a read-only time -> Pose map in time order (their values are checked by validation)."""
    if keys is None or keys is _NO_KEYS:
        return _NO_KEYS
    if isinstance(keys, MappingProxyType) and list(keys) == sorted(keys) and all(
            type(t) is float and isinstance(p, Pose) for t, p in keys.items()):
        return keys
    out = {}
    for t, pose in dict(keys).items():
        if not isinstance(pose, Pose):
            raise CommandError(f"a key holds a Pose, got {type(pose).__name__}")
        out[float(t)] = pose
    return MappingProxyType(dict(sorted(out.items())))


def _checked_links(curves: Mapping[int, Curve], links: Iterable[Link]) -> frozenset:
    out = set()
    for link in links:
        try:
            a, b = link
            joints = [(int(a[0]), int(a[1])), (int(b[0]), int(b[1]))]
        except (TypeError, ValueError, IndexError):
            raise CommandError(f"a link must be two (curve id, control point index) pairs, got {link!r}") from None
        for cid, index in joints:
            curve = curves.get(cid)
            if curve is None:
                raise CommandError(f"link to curve {cid}, which does not exist")
            if not 0 <= index < curve.n_points:
                raise CommandError(f"link to control point {index} of curve {cid}, which has {curve.n_points}")
        if joints[0][0] == joints[1][0]:
            raise CommandError(f"cannot link curve {joints[0][0]} to itself")
        out.add(normalise_link(*joints))
    return frozenset(out)
