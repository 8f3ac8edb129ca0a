"""The per-frame sum of the curves' displacements, over only the vertices each curve moves.

Positions are ``rest + d_1 + d_2 + ...`` over the edited curves in id order
(docs/math.md, Composition and skeletons), each term added in float64 to the
running sum, so the result is a function of the state alone and undo is
bit-exact. A curve contributes only where its blend weights and influence do
not vanish (a linked child's vanish outside its limb) and its group moves at
all: its *support* (:class:`Support`, built once per binding and weights,
its rows in the binding's group order). Each frame a term is one small (G, 7, 3) matrix
change per group; one pass over the support computes its own displacement
``f @ D[g]`` times the weights, kept while the term's matrices do not change,
and one pass adds it, turned by a child's world map, into the sum
(compiled, ``sdeform._posesum_jit``, each pass cut into pieces that this
thread and a helper claim, :mod:`sdeform.threads`; the numpy functions here
are the reference and the fallback, to the bit).

Adding a zero changes nothing except ``-0.0 + 0.0``; the sum therefore starts
from ``rest + 0.0`` (no negative zeros), so a vertex skipped by a term and a
vertex the term adds zero to have the same bits, and :class:`PoseSum` may,
when only some terms changed, recompute only the vertices they can move (the
union of their supports, and every fixed addition) and keep the rest of the previous
result: the same additions, in the same order, as a full pass. In a full pass the terms after the
first that each cover less than half the mesh (a figure's limbs and seams) are added together, their
rows merged by vertex (:class:`Merged`), so each vertex is read and written once however many of
them cover it: the same additions in the same order. A result is written
into the memory of the one before the last when nothing outside the sum holds that
any more (brought up to date where the last pass changed it): no fresh pages and,
for a child's drag, no copy of the whole mesh.
"""

from __future__ import annotations

import itertools
import sys
from dataclasses import dataclass

import numpy as np

from . import threads
from .binding import Binding
from .compiled import sum_kernel

#: A partial update recomputes at most this fraction of the vertices; beyond it one full pass is cheaper.
PARTIAL_LIMIT = 0.5
#: A turn (a child's world map) whose entries are all below this keeps a sum of finite float32
#: displacements finite in float64 (3.4e38 * 3 * 1e200 terms' worth of headroom).
TURN_LIMIT = 1e100
#: Rows per chunk of the compiled pass (a run of one group's rows; a pass's pieces, shared between
#: threads by :mod:`sdeform.threads`, are whole chunks).
CHUNK = 2048


@dataclass(eq=False)
class Support:
    """The rows of a binding a curve moves (weights, influence and group not zero), in its group order.

    Attributes
    ----------
    vertices : (m,) int64 vertex of each row.
    features : (7, m) float32 their binding features, by column (the compiled pass vectorises over rows).
    groups : (m,) int32 their groups.
    chunks : (c, 3) int64 (group, first row, end row) runs of at most ``CHUNK`` rows of one group.
    scale : (m,) float32 influence, or None.
    weights : (m,) float32 blend weights, or None.
    slots : (n,) int32 row of each vertex, -1 outside (built on first use; 4 bytes a vertex).
    ascending : ((m,) vertices ascending, (m,) their rows), built on first use: the order sums walk.
    """

    vertices: np.ndarray
    features: np.ndarray
    groups: np.ndarray
    chunks: np.ndarray
    scale: np.ndarray | None
    weights: np.ndarray | None
    slots: np.ndarray | None = None
    ascending: tuple | None = None

    def slot_map(self, n: int) -> np.ndarray:
        if self.slots is None:
            slots = np.full(n, -1, dtype=np.int32)
            slots[self.vertices] = np.arange(self.vertices.size, dtype=np.int32)
            self.slots = slots
        return self.slots

    def vertex_order(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(the support's vertices ascending, the row of each)."""
        if self.ascending is None:
            slots = self.slot_map(n)
            vertices = np.flatnonzero(slots >= 0)
            self.ascending = (vertices, slots[vertices])
        return self.ascending


def restrict(binding: Binding, weights: np.ndarray | None, influence: np.ndarray | None) -> Support:
    """The :class:`Support` of a curve bound by ``binding`` with these blend ``weights`` and
    ``influence`` ((n,) each, or None)."""
    keep = binding.groups != binding.identity_group  # sorted (group) order
    if weights is not None:
        keep &= weights[binding.order] != 0
    if influence is not None:
        keep &= influence[binding.order] != 0
    rows = np.flatnonzero(keep)
    every = rows.size == keep.size  # (a binding over the whole mesh, unweighted: its own arrays, no copies)
    vertices = binding.order if every else binding.order[rows]
    by_column = binding.features.T  # (7, n), C-contiguous: the binding stores its features by column
    bounds = np.searchsorted(rows, binding.bounds)
    chunks = [(g, lo, min(lo + CHUNK, e)) for g, (s, e) in enumerate(zip(bounds[:-1].tolist(), bounds[1:].tolist()))
              for lo in range(s, e, CHUNK)]
    scale = None if influence is None else influence[vertices].astype(np.float32)
    return Support(vertices, np.ascontiguousarray(by_column if every else by_column[:, rows]),
                   binding.groups if every else binding.groups[rows],
                   np.array(chunks, dtype=np.int64).reshape(-1, 3), scale,
                   None if weights is None else np.ascontiguousarray(weights[vertices], dtype=np.float32))


def matrix_change(binding: Binding, matrices: np.ndarray) -> np.ndarray:
    """(G, 7, 3) float32 change of every group's matrix from rest, as ``displace_sorted`` forms it (a
    change beyond float32 becomes infinite, and the sum says so: ``PoseSum.finite``)."""
    with np.errstate(over="ignore"):
        return np.ascontiguousarray(matrices - binding.rest_matrices, dtype=np.float32)


# -- the numpy reference: the compiled kernels' arithmetic, operation for operation --------------

def displacement_numpy(support: Support, delta: np.ndarray) -> np.ndarray:
    """(m, 3) float32 weighted displacement of every row of the support."""
    f = support.features
    D = delta[support.groups]
    d = f[0, :, None] * D[:, 0]
    for j in range(1, 7):
        d = d + f[j, :, None] * D[:, j]
    if support.scale is not None:
        d *= support.scale[:, None]
    if support.weights is not None:
        d *= support.weights[:, None]
    return np.ascontiguousarray(d)


def _turned_numpy(own: np.ndarray, rows: np.ndarray, turn: np.ndarray | None) -> np.ndarray:
    o = own[rows].astype(np.float64)
    if turn is None:
        return o
    return np.stack([turn[i, 0] * o[:, 0] + turn[i, 1] * o[:, 1] + turn[i, 2] * o[:, 2] for i in range(3)], axis=1)


def add_own_numpy(out, targets, rows, own, turn) -> None:
    """``out[targets[i]] += turn @ own[rows[i]]`` (no turn when None)."""
    out[targets] += _turned_numpy(own, rows, turn)


def add_own_at_slots_numpy(out, slots, own, turn) -> None:
    """``out[v] += turn @ own[slots[v]]`` where ``slots[v] >= 0``."""
    at = np.flatnonzero(slots >= 0)
    out[at] += _turned_numpy(own, slots[at], turn)


def set_own_numpy(out, start, slots, own, turn) -> None:
    """``out = start``, then ``out[v] += turn @ own[slots[v]]`` where ``slots[v] >= 0``."""
    out[:] = start
    at = np.flatnonzero(slots >= 0)
    out[at] += _turned_numpy(own, slots[at], turn)


# -- the passes, compiled when numba is there -----------------------------------------------------

_NO_TURN = np.eye(3)


def _turn_arguments(turn: np.ndarray | None) -> tuple:
    """(turn, use it) as the compiled kernels take them."""
    return (_NO_TURN, False) if turn is None else (np.ascontiguousarray(turn, dtype=np.float64), True)


def _in_pieces(kernel, sliced: tuple, shared: tuple, before: tuple = ()) -> None:
    """``kernel(*before, *sliced, *shared)`` over pieces of the rows of the ``sliced`` arrays (each
    cut the same way), shared with a helper thread (:mod:`sdeform.threads`)."""
    threads.run_pieces(kernel, [(*before, *(a[lo:hi] for a in sliced), *shared)
                                for lo, hi in threads.bounds(sliced[0].shape[0])])


def displacement(support: Support, delta: np.ndarray, compiled: bool | None = None) -> tuple[np.ndarray, bool]:
    """((m, 3) float32 the weighted displacement of every row of the support (a row's three together:
    the sums gather one row per vertex), whether every one is finite)."""
    kernel = sum_kernel("displace_chunks", compiled)
    if kernel is None:
        own = displacement_numpy(support, delta)
        return own, bool(np.isfinite(own).all())
    empty = np.zeros(0, dtype=np.float32)
    out = np.empty((support.vertices.size, 3), dtype=np.float32)
    chunks = support.chunks
    rest = (support.features, delta, empty if support.scale is None else support.scale,
            empty if support.weights is None else support.weights, support.scale is not None,
            support.weights is not None, out)
    cuts = [np.searchsorted(chunks[:, 1], lo) for lo, _ in threads.bounds(out.shape[0])] + [chunks.shape[0]]
    pieces = [(chunks[a:b], *rest) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
    finite = threads.run_pieces(kernel, pieces)
    return out, all(finite)


def add_own(out: np.ndarray, targets: np.ndarray, rows: np.ndarray, own: np.ndarray, turn: np.ndarray | None,
            compiled: bool | None = None) -> None:
    """``out[targets[i]] += turn @ own[rows[i]]`` (out (p, 3) float64, own (m, 3) float32, turn (3, 3)
    float64 or None for none)."""
    kernel = sum_kernel("add_own", compiled)
    if kernel is None:
        add_own_numpy(out, targets, rows, own, turn)
    else:
        _in_pieces(kernel, (targets, rows), (own, *_turn_arguments(turn)), before=(out,))


def add_own_at_slots(out: np.ndarray, slots: np.ndarray, own: np.ndarray, turn: np.ndarray | None,
                     compiled: bool | None = None) -> None:
    """``out[v] += turn @ own[slots[v]]`` at every vertex v with ``slots[v] >= 0`` (out (n, 3) float64)."""
    kernel = sum_kernel("add_own_at_slots", compiled)
    if kernel is None:
        add_own_at_slots_numpy(out, slots, own, turn)
    else:
        _in_pieces(kernel, (out, slots), (own, *_turn_arguments(turn)))


def set_own(out: np.ndarray, start: np.ndarray, slots: np.ndarray, own: np.ndarray, turn: np.ndarray | None,
            compiled: bool | None = None) -> None:
    """``out = start`` plus ``turn @ own[slots[v]]`` at every vertex v with ``slots[v] >= 0``."""
    kernel = sum_kernel("set_own", compiled)
    if kernel is None:
        set_own_numpy(out, start, slots, own, turn)
    else:
        _in_pieces(kernel, (out, start, slots), (own, *_turn_arguments(turn)))


def copy_rows(out: np.ndarray, source: np.ndarray, vertices: np.ndarray, compiled: bool | None = None) -> None:
    """``out[v] = source[v]`` for every v of ``vertices`` (out, source (n, 3) float64)."""
    kernel = sum_kernel("copy_rows", compiled)
    if kernel is None:
        out[vertices] = source[vertices]
    else:
        _in_pieces(kernel, (vertices,), (), before=(out, source))


@dataclass(eq=False)
class Merged:
    """The rows of several supports (a full pass's terms after its first) as one list of *entries*
    ascending by vertex and, at a vertex, in the terms' order (the sum's), so that one pass adds them
    all (``add_merged``): each vertex's positions read and written once, in order, where term by term
    each support's vertices were walked apart (a root's drag at 691,858 vertices: nine terms after
    the first, 680,000 rows; docs/benchmarks.md).

    Each term's own displacement is gathered into ``own`` in its vertices' ascending order (its block
    ``starts[k]:starts[k + 1]``), again only when that term's own displacement changed.

    Attributes
    ----------
    supports : the terms' supports, in order.
    targets : (e,) int32 the vertex of each entry.
    terms : (e,) int16 the term (0 for the first merged) of each entry.
    rows : (e,) int32 the row of ``own`` each entry adds.
    starts : (k + 1,) int64 each term's first row of ``own``.
    own : (e, 3) float32 the terms' own displacements, each in its vertices' order
        (:meth:`Support.vertex_order`).
    filled : the own displacement each block was gathered from (compared by identity), or None.
    """

    supports: tuple
    targets: np.ndarray
    terms: np.ndarray
    rows: np.ndarray
    starts: np.ndarray
    own: np.ndarray
    filled: list

    @classmethod
    def of(cls, supports: tuple, n: int) -> "Merged":
        """The entries of ``supports`` over a mesh of ``n`` vertices (a counting sort: each support's
        vertices are distinct, and are placed in its order after the terms before it)."""
        sizes = [s.vertices.size for s in supports]
        starts = np.zeros(len(supports) + 1, dtype=np.int64)
        np.cumsum(sizes, out=starts[1:])
        count = np.zeros(n, dtype=np.int64)
        for s in supports:
            count[s.vertices] += 1
        first = np.cumsum(count) - count  # each vertex's first entry
        del count
        size = int(starts[-1])
        targets = np.empty(size, dtype=np.int32)
        terms = np.empty(size, dtype=np.int16)
        rows = np.empty(size, dtype=np.int32)
        for k, s in enumerate(supports):
            vertices = s.vertex_order(n)[0]  # ascending: the order of the term's block
            at = first[vertices]
            targets[at] = vertices
            terms[at] = k
            rows[at] = np.arange(starts[k], starts[k + 1], dtype=np.int32)
            first[vertices] += 1
        return cls(tuple(supports), targets, terms, rows, starts, np.empty((size, 3), dtype=np.float32),
                   [None] * len(supports))

    def fill(self, owns: list, gather, n: int) -> None:
        """Gather each term's own displacement into its block where it changed (``gather``:
        ``gather_rows``; ``n`` vertices)."""
        for k, (support, own) in enumerate(zip(self.supports, owns)):
            if self.filled[k] is not own:
                block = self.own[self.starts[k]:self.starts[k + 1]]
                _in_pieces(gather, (block, support.vertex_order(n)[1]), (own,))
                self.filled[k] = own

    def pieces(self) -> list[tuple[int, int]]:
        """Entry ranges for the threads, cut between vertices (a vertex's entries in one piece: its
        additions in order, and no two threads writing one vertex)."""
        cuts = [lo for lo, _ in threads.bounds(self.targets.size)]
        cuts = sorted({int(np.searchsorted(self.targets, self.targets[c])) for c in cuts if c < self.targets.size})
        cuts.append(self.targets.size)
        return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def add_merged(out: np.ndarray, merged: Merged, owns: list, turns: list, compiled: bool | None = None) -> None:
    """``out[v] +=`` each merged term's ``turn @ own`` at its vertices, term after term at each vertex:
    the sum ``add_own`` makes term by term, in one pass (compiled), the same bits."""
    kernel = sum_kernel("add_merged", compiled)
    if kernel is None:
        n = out.shape[0]
        for support, own, turn in zip(merged.supports, owns, turns):
            add_own_numpy(out, *support.vertex_order(n), own, turn)
        return
    merged.fill(owns, sum_kernel("gather_rows", compiled), out.shape[0])
    stacked = np.empty((len(turns), 3, 3))
    for k, turn in enumerate(turns):
        stacked[k] = _NO_TURN if turn is None else turn
    threads.run_pieces(kernel, [(out, merged.targets[a:b], merged.terms[a:b], merged.rows[a:b], merged.own, stacked)
                                for a, b in merged.pieces()])


@dataclass(frozen=True, eq=False)
class Term:
    """One term of the sum: a curve's own (or its share on its children's joint seams): its support,
    its (G, 7, 3) float32 matrix changes and, for a child curve, the turn (3, 3) of its world map.

    The term adds ``turn @ (its own displacement)``: the own displacement, one (m, 3) float32 pass
    over the features, is kept while the matrices do not change (a parent's drag moves its children
    by their turns alone), and the turn costs one small product per row."""

    curve_id: int
    support: Support
    delta: np.ndarray
    turn: np.ndarray | None = None

    def same_motion(self, other: "Term") -> bool:
        """Whether the two terms displace the same bits (the same delta, turns of the same bits: equal
        values are not enough, ``-0.0`` and ``0.0`` turn a displacement into zeros of either sign)."""
        if self.delta is not other.delta:
            return False
        if self.turn is None or other.turn is None:
            return self.turn is other.turn
        return self.turn is other.turn or self.turn.tobytes() == other.turn.tobytes()


class PoseSum:
    """``rest + 0.0 + the terms in order + the additions``: the deformed positions, recomputed only where
    the terms that changed since the last call can move vertices."""

    def __init__(self, rest: np.ndarray, compiled: bool | None = None):
        self.rest = rest
        self.start = rest + 0.0  # no negative zeros: see the module docstring
        self.start.flags.writeable = False
        self.compiled = compiled
        self._terms: tuple = ()
        self._additions: tuple = ()
        self._result: np.ndarray | None = None
        self._dirty_sets: dict = {}
        self._plans: dict = {}
        self._flats: dict = {}
        self._owns: dict = {}  # id(support) -> (support, delta, (m, 3) float32 own displacement, finite)
        self._finite_additions: dict = {}  # id(displacement) -> (displacement, every value finite)
        self._merged: dict = {}  # the last full pass's runs of narrow terms after its first, merged
        self._spares: list = []  # results written earlier, whose memory the next one may reuse (_buffer)
        self._before: np.ndarray | None = None  # the result before the last one
        self._changed_last: np.ndarray | None = None  # where the last result differs from it (None: anywhere)
        self.finite = True

    def positions(self, terms: list[Term], additions: list) -> np.ndarray:
        """(n, 3) float64 read-only positions for ``terms`` (in order) and ``additions`` ((vertices (s,),
        displacement (s, 3) float64) each, added last, in order)."""
        changed = self._changed(terms)
        vertices = None if changed is None else self._dirty(changed, additions)
        if vertices is None:
            result = self._full(terms)
        else:
            result = self._buffer()
            if result is self._before and self._changed_last is not None:
                # it holds the result before the last one: bring it up to the last where that changed
                # and the partial pass will not write (a child's drag: nowhere, the same support)
                if self._changed_last is not vertices:
                    copy_rows(result, self._result, self._changed_last, compiled=self.compiled)
            else:
                np.copyto(result, self._result)
            self._partial(result, terms, vertices)
        flat = result.reshape(-1)
        for idx, disp in additions:  # their vertices are among the partial pass's
            flat[self._flat(idx)] += disp.reshape(-1)
        result.flags.writeable = False
        self.finite = self._all_finite(terms, additions)
        self._before, self._changed_last = self._result, vertices
        self._terms, self._additions, self._result = tuple(terms), tuple(additions), result
        if len(self._owns) > len(terms):  # keep only the current terms' own displacements
            current = {id(t.support) for t in terms}
            self._owns = {k: v for k, v in self._owns.items() if k in current}
        return result

    def _all_finite(self, terms: list[Term], additions: list) -> bool:
        """Whether every coordinate of the sum is finite, from its inputs alone: the start is (a mesh's
        vertices are checked), so the float64 sum is when every own displacement (float32, at most
        3.4e38) is and every turn is finite and below ``TURN_LIMIT``, and every addition is finite."""
        for t in terms:
            if not self._owns[id(t.support)][3]:
                return False
            if t.turn is not None and not all(abs(x) < TURN_LIMIT for x in t.turn.ravel().tolist()):
                return False  # (a NaN fails the comparison; nine numbers: faster in Python than in numpy)
        found = {}
        for _, disp in additions:
            known = self._finite_additions.get(id(disp))
            if known is None or known[0] is not disp:
                known = (disp, bool(np.isfinite(disp).all()))
            found[id(disp)] = known
            if not known[1]:
                return False
        self._finite_additions = found
        return True

    def _changed(self, terms: list[Term]) -> list[Term] | None:
        """The terms that differ from the last call's (same curves, same supports), or None if a full
        pass is needed."""
        old = self._terms
        if self._result is None or len(old) != len(terms):
            return None
        changed = []
        for a, b in zip(old, terms):
            if a.curve_id != b.curve_id or a.support is not b.support:
                return None
            if not a.same_motion(b):
                changed.append(b)
        return changed

    def _dirty(self, changed: list[Term], additions: list) -> np.ndarray | None:
        """Sorted vertices to recompute: the changed terms' supports and every addition, old and new;
        None if a full pass is cheaper."""
        objects = tuple(t.support for t in changed) + tuple(idx for idx, _ in additions) \
            + tuple(idx for idx, _ in self._additions)
        key = tuple(map(id, objects))
        found = self._dirty_sets.get(key)
        if found is not None and all(a is b for a, b in zip(found[0], objects)):
            return found[1]
        parts = [t.support.vertices for t in changed] + [idx for idx, _ in additions] + \
                [idx for idx, _ in self._additions]
        n = self.rest.shape[0]
        if any(p.size > PARTIAL_LIMIT * n for p in parts):
            vertices = None  # the union is larger still
        else:  # the union by a mask: numpy's unique (a hash table in numpy 2) took 1.2 s for 10^6
            union = np.zeros(n, dtype=bool)
            for p in parts:
                union[p] = True
            vertices = np.flatnonzero(union)
            if vertices.size > PARTIAL_LIMIT * n:
                vertices = None
        if len(self._dirty_sets) > 64:
            self._dirty_sets.clear()
            self._plans.clear()
        self._dirty_sets[key] = (objects, vertices)  # the objects kept alive: their ids stay theirs
        return vertices

    def _full(self, terms: list[Term]) -> np.ndarray:
        if not terms:
            return self.rest.copy()
        n = self.rest.shape[0]
        result = self._buffer()
        first = terms[0]
        set_own(result, self.start, first.support.slot_map(n), self._own(first), first.turn, compiled=self.compiled)
        # the terms after the first: each run of terms over less than half the mesh in one merged pass,
        # a term over more by its slot map (no lists: 38 bytes a row merged, its vertex order included;
        # 4 bytes a vertex so)
        runs = [(narrow, list(run)) for narrow, run in
                itertools.groupby(terms[1:], key=lambda t: 2 * t.support.vertices.size <= n)]
        keys = {tuple(id(t.support) for t in run) for narrow, run in runs if narrow}
        self._merged = {k: m for k, m in self._merged.items() if k in keys}  # the others' memory goes first
        for narrow, run in runs:
            if narrow:
                add_merged(result, self._merged_of(tuple(t.support for t in run)), [self._own(t) for t in run],
                           [t.turn for t in run], compiled=self.compiled)
            else:
                for t in run:
                    self._add(result, t)
        return result

    def _merged_of(self, supports: tuple) -> Merged:
        """The :class:`Merged` entries of these supports (kept from the last full pass: a drag repeats it)."""
        key = tuple(map(id, supports))
        found = self._merged.get(key)
        if found is None or any(a is not b for a, b in zip(found.supports, supports)):
            found = self._merged[key] = Merged.of(supports, self.rest.shape[0])
        return found

    def _buffer(self) -> np.ndarray:
        """(n, 3) float64 memory for the next result: the result before the last one when nothing but
        this sum holds it any more (CPython's reference count: no caller's variable, view or
        buffer), else a new array, kept with the last result for the next call.

        A new array is fresh pages the kernel zeroes on first touch: at 2,767,426 vertices (66 MB)
        that was a fifth of a drag event (21 ms against 17 ms with the memory reused)."""
        for b in self._spares:
            # held by the list, ``b``, the call's argument and, the result before the last, ``_before``
            if b is not self._result and sys.getrefcount(b) == 3 + (b is self._before):
                b.flags.writeable = True
                return b
        b = np.empty_like(self.start)
        self._spares = [x for x in self._spares if x is self._result] + [b]  # one held elsewhere is its holder's
        return b

    def _partial(self, result: np.ndarray, terms: list[Term], vertices: np.ndarray) -> None:
        """Write the sum at ``vertices`` (sorted) into ``result``: the full pass's additions there, in
        its order, each term's straight into the vertices it moves."""
        copy_rows(result, self.start if terms else self.rest, vertices, compiled=self.compiled)
        for t in terms:
            self._add(result, t, *self._plan(t.support, vertices))

    def _add(self, out: np.ndarray, term: Term, targets: np.ndarray | None = None,
             rows: np.ndarray | None = None) -> None:
        """``out[targets[i]] +=`` the term's displacement of support row ``rows[i]`` (every row into
        its vertex when ``targets`` is None)."""
        n = self.rest.shape[0]
        if targets is None and 2 * term.support.vertices.size > n:  # most of the mesh: walk the slot map
            add_own_at_slots(out, term.support.slot_map(n), self._own(term), term.turn, compiled=self.compiled)
            return
        if targets is None:
            targets, rows = term.support.vertex_order(n)
        add_own(out, targets, rows, self._own(term), term.turn, compiled=self.compiled)

    def _own(self, term: Term) -> np.ndarray:
        """(m, 3) the term's own displacement, recomputed only when its delta changes."""
        found = self._owns.get(id(term.support))
        if found is None or found[0] is not term.support or found[1] is not term.delta:
            found = (term.support, term.delta, *displacement(term.support, term.delta, compiled=self.compiled))
            self._owns[id(term.support)] = found
        return found[2]

    def _flat(self, vertices: np.ndarray) -> np.ndarray:
        """(3v,) indices of the coordinates of ``vertices`` in the flattened positions: numpy's 1-D
        fancy indexing is several times faster than its row indexing of an (n, 3) array."""
        found = self._flats.get(id(vertices))
        if found is None or found[0] is not vertices:
            if len(self._flats) > 64:
                self._flats.clear()
            flat = (3 * np.asarray(vertices, dtype=np.int64)[:, None] + np.arange(3)).ravel()
            found = self._flats[id(vertices)] = (vertices, flat)
        return found[1]

    def _plan(self, support: Support, vertices: np.ndarray):
        """(vertices, their rows of the support) of the ``vertices`` the support holds, ascending."""
        key = (id(support), id(vertices))
        found = self._plans.get(key)
        if found is not None and found[0] is support and found[1] is vertices:
            return found[2]
        slots = support.slot_map(self.rest.shape[0])[vertices]
        at = np.flatnonzero(slots >= 0)
        plan = (vertices[at], slots[at])
        self._plans[key] = (support, vertices, plan)
        return plan
