"""The per-frame kernels of :mod:`sdeform.posesum`, compiled with numba.

A term of the sum is added in two passes. ``displace_chunks`` computes its
*own* displacement, every support row's ``f @ D[g]`` (its 7 features times
its group's 7 x 3 matrix change, equation 5.5 of the thesis through
``binding.group_matrices``) times its influence and blend weight, in runs of
rows of one group, so the group's 21 numbers stay in registers and the
products vectorise over rows (features stored by column), and stores each
row's three coordinates together ((m, 3): a sum gathers one row per vertex,
one cache line where three separate coordinate arrays cost three; at 691,858
vertices that halved ``set_own``). ``add_own`` then
adds it, turned by a child's world map or not, to the running float64 sum
at its vertices, walking them in ascending order (sequential writes, the
rows read where they lie); ``set_own`` does the same for the first term of
a full pass, writing ``start + displacement`` so the sum needs no copy of
the start. A parent's drag changes its children's turns, not their own
displacements: those are kept and only ``add_own`` runs again.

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

import numpy as np
from numba import njit

#: The exponent field of a float32: all ones in an infinity or a NaN, and only there.
EXPONENT = 0x7F800000


@njit(cache=True)
def _displace_chunk(g, s, e, features, delta, scale, weights, use_scale, use_weights, scratch, bits, out):
    """``out[s:e]`` = the displacements of rows s..e-1 (all of group g), weighted: computed by
    coordinate in ``scratch`` (3, >= e - s), then stored a row's three together. Returns the
    largest exponent field (``bits``: ``scratch`` viewed as int32) of them: ``EXPONENT`` when
    one is infinite or NaN."""
    # 1-D slices: LLVM vectorises the products over them (indexing the 2-D arrays it does not)
    f0, f1, f2, f3 = features[0, s:e], features[1, s:e], features[2, s:e], features[3, s:e]
    f4, f5, f6 = features[4, s:e], features[5, s:e], features[6, s:e]
    m = e - s
    for k in range(3):
        d0, d1, d2, d3 = delta[g, 0, k], delta[g, 1, k], delta[g, 2, k], delta[g, 3, k]
        d4, d5, d6 = delta[g, 4, k], delta[g, 5, k], delta[g, 6, k]
        column = scratch[k, :m]
        for r in range(m):
            d = f0[r] * d0
            d = d + f1[r] * d1
            d = d + f2[r] * d2
            d = d + f3[r] * d3
            d = d + f4[r] * d4
            d = d + f5[r] * d5
            d = d + f6[r] * d6
            column[r] = d
        if use_scale:
            column *= scale[s:e]
        if use_weights:
            column *= weights[s:e]
    widest = 0
    for k in range(3):
        row = bits[k, :m]
        for r in range(m):  # an integer max: vectorised without reassociating any float
            widest = max(widest, row[r] & EXPONENT)
    for r in range(m):
        out[s + r, 0] = scratch[0, r]
        out[s + r, 1] = scratch[1, r]
        out[s + r, 2] = scratch[2, r]
    return widest


@njit(cache=True, nogil=True)
def displace_chunks(chunks, features, delta, scale, weights, use_scale, use_weights, out):
    """``out[r]`` = the displacement of row r, for the rows of every chunk ((m, 3) float32). Returns
    whether every one is finite."""
    longest = 0
    for c in range(chunks.shape[0]):
        longest = max(longest, chunks[c, 2] - chunks[c, 1])
    scratch = np.empty((3, longest), dtype=np.float32)
    bits = scratch.view(np.int32)
    widest = 0
    for c in range(chunks.shape[0]):
        widest = max(widest, _displace_chunk(chunks[c, 0], chunks[c, 1], chunks[c, 2], features, delta, scale,
                                             weights, use_scale, use_weights, scratch, bits, out))
    return widest != EXPONENT


@njit(cache=True, inline="always")
def _add_row(out, v, own, r, turn, use_turn):
    """``out[v] += own[r]`` in float64, turned by ``turn`` if ``use_turn``."""
    o0, o1, o2 = float(own[r, 0]), float(own[r, 1]), float(own[r, 2])
    if use_turn:
        out[v, 0] += turn[0, 0] * o0 + turn[0, 1] * o1 + turn[0, 2] * o2
        out[v, 1] += turn[1, 0] * o0 + turn[1, 1] * o1 + turn[1, 2] * o2
        out[v, 2] += turn[2, 0] * o0 + turn[2, 1] * o1 + turn[2, 2] * o2
    else:
        out[v, 0] += o0
        out[v, 1] += o1
        out[v, 2] += o2


@njit(cache=True, nogil=True)
def add_own(out, targets, rows, own, turn, use_turn):
    """``out[targets[i]] += own[rows[i]]``, turned by ``turn`` (3, 3) if ``use_turn``."""
    for i in range(targets.shape[0]):
        _add_row(out, targets[i], own, rows[i], turn, use_turn)


@njit(cache=True, nogil=True)
def add_own_at_slots(out, slots, own, turn, use_turn):
    """``out[v] += own[slots[v]]`` (turned if ``use_turn``) where ``slots[v] >= 0``: ``add_own`` over
    a support that covers most of the mesh, without its (m,) vertex and row lists (12 bytes a row)."""
    for v in range(out.shape[0]):
        if slots[v] >= 0:
            _add_row(out, v, own, slots[v], turn, use_turn)


@njit(cache=True, nogil=True)
def set_own(out, start, slots, own, turn, use_turn):
    """``out[v] = start[v] + own[slots[v]]`` (turned if ``use_turn``) where ``slots[v] >= 0``,
    ``start[v]`` elsewhere: ``add_own`` on a copy of ``start``, in one pass."""
    for v in range(out.shape[0]):
        r = slots[v]
        if r < 0:
            out[v, 0] = start[v, 0]
            out[v, 1] = start[v, 1]
            out[v, 2] = start[v, 2]
            continue
        o0, o1, o2 = float(own[r, 0]), float(own[r, 1]), float(own[r, 2])
        if use_turn:
            out[v, 0] = start[v, 0] + (turn[0, 0] * o0 + turn[0, 1] * o1 + turn[0, 2] * o2)
            out[v, 1] = start[v, 1] + (turn[1, 0] * o0 + turn[1, 1] * o1 + turn[1, 2] * o2)
            out[v, 2] = start[v, 2] + (turn[2, 0] * o0 + turn[2, 1] * o1 + turn[2, 2] * o2)
        else:
            out[v, 0] = start[v, 0] + o0
            out[v, 1] = start[v, 1] + o1
            out[v, 2] = start[v, 2] + o2


@njit(cache=True, nogil=True)
def add_merged(out, targets, terms, rows, own, turns):
    """``out[targets[e]] += turns[terms[e]] @ own[rows[e]]`` for every entry e, in order: the terms
    after a full pass's first, their rows merged by vertex (``posesum.Merged``), so the positions are
    read and written once, ascending, however many terms cover a vertex. Every term has a turn here
    (the identity for one without: ``x * 1.0 + y * 0.0 + z * 0.0`` is ``x`` when finite, and adding
    a zero of either sign to a sum that is never ``-0.0`` changes nothing): no branch per entry."""
    for e in range(targets.shape[0]):
        v, t, r = targets[e], terms[e], rows[e]
        o0, o1, o2 = float(own[r, 0]), float(own[r, 1]), float(own[r, 2])
        out[v, 0] += turns[t, 0, 0] * o0 + turns[t, 0, 1] * o1 + turns[t, 0, 2] * o2
        out[v, 1] += turns[t, 1, 0] * o0 + turns[t, 1, 1] * o1 + turns[t, 1, 2] * o2
        out[v, 2] += turns[t, 2, 0] * o0 + turns[t, 2, 1] * o1 + turns[t, 2, 2] * o2


@njit(cache=True, nogil=True)
def gather_rows(out, rows, own):
    """``out[i] = own[rows[i]]`` ((m, 3) float32): a term's own displacement in its vertices' order."""
    for i in range(rows.shape[0]):
        r = rows[i]
        out[i, 0] = own[r, 0]
        out[i, 1] = own[r, 1]
        out[i, 2] = own[r, 2]
