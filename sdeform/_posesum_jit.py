"""The per-frame kernels of :mod:`sdeform.posesum`, compiled with numba.

A term of the sum is added in two passes. ``displace_chunks`` computes its
*own* displacement, every support row's ``f @ D[g]`` (its 7 features times
its group's 7 x 3 matrix change, equation 5.5 of the thesis through
``binding.group_matrices``) times its influence and blend weight, in runs of
rows of one group, so the group's 21 numbers stay in registers and the
products vectorise over rows (features stored by column), and stores each
row's three coordinates together ((m, 3): a sum gathers one row per vertex,
one cache line where three separate coordinate arrays cost three; at 691,858
vertices that halved ``set_own``), in the same loop (LLVM interleaves the
stores; computing by coordinate into a scratch block and storing its rows
after cost a third more at 691,858). ``add_own`` then
adds it, turned by a child's world map or not, to the running float64 sum
at its vertices, walking them in ascending order (sequential writes, the
rows read where they lie); ``set_own`` does the same for the first term of
a full pass, writing ``start + displacement`` so the sum needs no copy of
the start. A parent's drag changes its children's turns, not their own
displacements: those are kept and only ``add_own`` runs again.

The kernels index their (k, 3) arrays through flat views (``3 * v + i``):
numba's two-dimensional indexing made ``set_own`` a sixth to a quarter
slower (docs/benchmarks.md, eleventh session).

The arithmetic is :mod:`sdeform.posesum`'s numpy reference, operation for
operation (float32 products summed over the features in order, the turn's
products summed in float64 left to right; no fast-math, so no reassociation
and no fused multiply-add), so both give the same bits; rows are
independent (each writes its own vertex), so the thread count does not
change the result either: ``sdeform.posesum`` calls them on pieces (slices
of the rows or vertices) shared with a helper thread, and they release the
GIL (``nogil``) so that the pieces run at once. Compiled on first use and cached on disk
(``cache=True``).
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

#: How many vertices ahead the gathering passes ask for the row they will read (``_prefetch``):
#: a support's rows lie in group order, so a walk in vertex order reads from as many places as the
#: curve has groups, too many for the CPU to foresee; asked for early, the rows are there when read
#: (set_own at 691,858 vertices 3.4 -> 2.0 ms, at 2,767,426 17.5 -> 12.2 ms; 16 ahead gained
#: half of that, 256 and 1024 about the same). Each kernel writes its three lines out: through a
#: helper function (``inline="always"``) the pass was five to six times slower.
AHEAD = 256


@intrinsic
def _prefetch(typingctx, array, index):
    """Ask the CPU to bring the cache line of ``array[index]`` (1-D, a valid index) in, without
    waiting for it (``llvm.prefetch``: a read, kept in every cache level): nothing else changes."""
    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])
        pointer = cgutils.get_item_pointer(context, builder, array_type, view, [args[1]], wraparound=False)
        byte_pointer = ir.IntType(8).as_pointer()
        int32 = ir.IntType(32)
        function = builder.module.declare_intrinsic(
            "llvm.prefetch", [byte_pointer], ir.FunctionType(ir.VoidType(), [byte_pointer, int32, int32, int32]))
        builder.call(function, [builder.bitcast(pointer, byte_pointer), ir.Constant(int32, 0),
                                ir.Constant(int32, 3), ir.Constant(int32, 1)])
        return context.get_dummy_value()
    return types.void(array, index), codegen


@njit(cache=True, inline="always")
def _dot7(f0, f1, f2, f3, f4, f5, f6, r, d):
    """Row r's features times one column ``d`` (7 numbers) of its group's matrix change, summed over
    the features in order, in float32."""
    x = f0[r] * d[0]
    x = x + f1[r] * d[1]
    x = x + f2[r] * d[2]
    x = x + f3[r] * d[3]
    x = x + f4[r] * d[4]
    x = x + f5[r] * d[5]
    return x + f6[r] * d[6]


@njit(cache=True, inline="always")
def _row(f0, f1, f2, f3, f4, f5, f6, r, a, b, c):
    """Row r's displacement (x, y, z): its features times the group's matrix change by column
    (``a``, ``b``, ``c``)."""
    return (_dot7(f0, f1, f2, f3, f4, f5, f6, r, a), _dot7(f0, f1, f2, f3, f4, f5, f6, r, b),
            _dot7(f0, f1, f2, f3, f4, f5, f6, r, c))


@njit(cache=True)
def _displace_chunk(g, s, e, features, delta, scale, weights, use_scale, use_weights, flat):
    """``flat[3s:3e]`` = the displacements of rows s..e-1 (all of group g), weighted, a row's three
    together. Returns 1 if one of them is infinite or NaN (``x - x`` is 0 only for a finite x), else 0."""
    # 1-D slices, a flat output and no branch in the loop: LLVM vectorises the products over rows and
    # interleaves the three stores (indexing the 2-D arrays, or a test of use_scale per row, it does not)
    f0, f1, f2, f3 = features[0, s:e], features[1, s:e], features[2, s:e], features[3, s:e]
    f4, f5, f6 = features[4, s:e], features[5, s:e], features[6, s:e]
    a = (delta[g, 0, 0], delta[g, 1, 0], delta[g, 2, 0], delta[g, 3, 0], delta[g, 4, 0], delta[g, 5, 0], delta[g, 6, 0])
    b = (delta[g, 0, 1], delta[g, 1, 1], delta[g, 2, 1], delta[g, 3, 1], delta[g, 4, 1], delta[g, 5, 1], delta[g, 6, 1])
    c = (delta[g, 0, 2], delta[g, 1, 2], delta[g, 2, 2], delta[g, 3, 2], delta[g, 4, 2], delta[g, 5, 2], delta[g, 6, 2])
    out = flat[3 * s:3 * e]
    bad = 0
    if use_scale or use_weights:
        sc = scale[s:e] if use_scale else weights[s:e]
        we = weights[s:e] if use_scale and use_weights else sc
        for r in range(e - s):
            x, y, z = _row(f0, f1, f2, f3, f4, f5, f6, r, a, b, c)
            x, y, z = x * sc[r], y * sc[r], z * sc[r]
            if use_scale and use_weights:
                x, y, z = x * we[r], y * we[r], z * we[r]
            out[3 * r], out[3 * r + 1], out[3 * r + 2] = x, y, z
            bad |= (x - x != 0) | (y - y != 0) | (z - z != 0)
    else:
        for r in range(e - s):
            x, y, z = _row(f0, f1, f2, f3, f4, f5, f6, r, a, b, c)
            out[3 * r], out[3 * r + 1], out[3 * r + 2] = x, y, z
            bad |= (x - x != 0) | (y - y != 0) | (z - z != 0)
    return bad


@njit(cache=True, nogil=True)
def displace_chunks(chunks, features, delta, scale, weights, use_scale, use_weights, out):
    """``out[r]`` = the displacement of row r, for the rows of every chunk ((m, 3) float32, C order).
    Returns whether every one is finite."""
    flat = out.reshape(-1)
    bad = 0
    for c in range(chunks.shape[0]):
        bad |= _displace_chunk(chunks[c, 0], chunks[c, 1], chunks[c, 2], features, delta, scale, weights,
                               use_scale, use_weights, flat)
    return bad == 0


@njit(cache=True, inline="always")
def _add_row(out, v, own, r, turn, use_turn):
    """``out[v] += own[r]`` in float64, turned by ``turn`` if ``use_turn`` (``out`` and ``own`` flat)."""
    o0, o1, o2 = float(own[3 * r]), float(own[3 * r + 1]), float(own[3 * r + 2])
    if use_turn:
        out[3 * v] += turn[0, 0] * o0 + turn[0, 1] * o1 + turn[0, 2] * o2
        out[3 * v + 1] += turn[1, 0] * o0 + turn[1, 1] * o1 + turn[1, 2] * o2
        out[3 * v + 2] += turn[2, 0] * o0 + turn[2, 1] * o1 + turn[2, 2] * o2
    else:
        out[3 * v] += o0
        out[3 * v + 1] += o1
        out[3 * v + 2] += o2


@njit(cache=True, nogil=True)
def add_own(out, targets, rows, own, turn, use_turn):
    """``out[targets[i]] += own[rows[i]]``, turned by ``turn`` (3, 3) if ``use_turn``."""
    o, w = out.reshape(-1), own.reshape(-1)
    for i in range(targets.shape[0]):
        u = i + AHEAD
        if u < rows.shape[0] and rows[u] >= 0:
            _prefetch(w, 3 * rows[u])
        _add_row(o, targets[i], w, rows[i], turn, use_turn)


@njit(cache=True, nogil=True)
def add_own_at_slots(out, slots, own, turn, use_turn):
    """``out[v] += own[slots[v]]`` (turned if ``use_turn``) where ``slots[v] >= 0``: ``add_own`` over
    a support that covers most of the mesh, without its (m,) vertex and row lists (12 bytes a row)."""
    o, w = out.reshape(-1), own.reshape(-1)
    for v in range(slots.shape[0]):
        u = v + AHEAD
        if u < slots.shape[0] and slots[u] >= 0:
            _prefetch(w, 3 * slots[u])
        if slots[v] >= 0:
            _add_row(o, v, w, slots[v], turn, use_turn)


@njit(cache=True, nogil=True)
def set_own(out, start, slots, own, turn, use_turn):
    """``out[v] = start[v] + own[slots[v]]`` (turned if ``use_turn``) where ``slots[v] >= 0``,
    ``start[v]`` elsewhere: ``add_own`` on a copy of ``start``, in one pass."""
    o, st, w = out.reshape(-1), start.reshape(-1), own.reshape(-1)
    for v in range(slots.shape[0]):
        u = v + AHEAD
        if u < slots.shape[0] and slots[u] >= 0:
            _prefetch(w, 3 * slots[u])
        r = slots[v]
        if r < 0:
            o[3 * v] = st[3 * v]
            o[3 * v + 1] = st[3 * v + 1]
            o[3 * v + 2] = st[3 * v + 2]
            continue
        o0, o1, o2 = float(w[3 * r]), float(w[3 * r + 1]), float(w[3 * r + 2])
        if use_turn:
            o[3 * v] = st[3 * v] + (turn[0, 0] * o0 + turn[0, 1] * o1 + turn[0, 2] * o2)
            o[3 * v + 1] = st[3 * v + 1] + (turn[1, 0] * o0 + turn[1, 1] * o1 + turn[1, 2] * o2)
            o[3 * v + 2] = st[3 * v + 2] + (turn[2, 0] * o0 + turn[2, 1] * o1 + turn[2, 2] * o2)
        else:
            o[3 * v] = st[3 * v] + o0
            o[3 * v + 1] = st[3 * v + 1] + o1
            o[3 * v + 2] = st[3 * v + 2] + o2


@njit(cache=True, nogil=True)
def add_merged(out, targets, terms, rows, own, turns):
    """``out[targets[e]] += turns[terms[e]] @ own[rows[e]]`` for every entry e, in order: the terms
    after a full pass's first, their rows merged by vertex (``posesum.Merged``), so the positions are
    read and written once, ascending, however many terms cover a vertex. Every term has a turn here
    (the identity for one without: ``x * 1.0 + y * 0.0 + z * 0.0`` is ``x`` when finite, and adding
    a zero of either sign to a sum that is never ``-0.0`` changes nothing): no branch per entry."""
    o, w = out.reshape(-1), own.reshape(-1)
    for e in range(targets.shape[0]):
        v, t, r = targets[e], terms[e], rows[e]
        o0, o1, o2 = float(w[3 * r]), float(w[3 * r + 1]), float(w[3 * r + 2])
        o[3 * v] += turns[t, 0, 0] * o0 + turns[t, 0, 1] * o1 + turns[t, 0, 2] * o2
        o[3 * v + 1] += turns[t, 1, 0] * o0 + turns[t, 1, 1] * o1 + turns[t, 1, 2] * o2
        o[3 * v + 2] += turns[t, 2, 0] * o0 + turns[t, 2, 1] * o1 + turns[t, 2, 2] * o2


@njit(cache=True, nogil=True)
def gather_rows(out, rows, own):
    """``out[i] = own[rows[i]]`` ((m, 3) float32): a term's own displacement in its vertices' order."""
    o, w = out.reshape(-1), own.reshape(-1)
    for i in range(rows.shape[0]):
        u = i + AHEAD
        if u < rows.shape[0] and rows[u] >= 0:
            _prefetch(w, 3 * rows[u])
        r = rows[i]
        o[3 * i] = w[3 * r]
        o[3 * i + 1] = w[3 * r + 1]
        o[3 * i + 2] = w[3 * r + 2]


@njit(cache=True, nogil=True)
def copy_rows(out, source, vertices):
    """``out[v] = source[v]`` for every v of ``vertices`` ((n, 3) each): numpy's fancy indexing of the
    coordinates took 1.4 ms for a forearm's 51,000 vertices at 691,858, this 0.1 ms."""
    o, f = out.reshape(-1), source.reshape(-1)
    for i in range(vertices.shape[0]):
        v = vertices[i]
        o[3 * v] = f[3 * v]
        o[3 * v + 1] = f[3 * v + 1]
        o[3 * v + 2] = f[3 * v + 2]
