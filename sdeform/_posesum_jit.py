"""The per-frame kernels of :mod:`sdeform.posesum`, compiled with numba.

Each adds a curve's term to the running sum: every support row's
displacement ``f @ D[g]`` (its 7 features times its group's 7 x 3 matrix
change, equation 5.5 of the thesis through ``binding.group_matrices``), times
its influence and blend weight, added in float64 to its vertex's sum. The
arithmetic is :func:`sdeform.posesum.add_term_numpy`'s, operation for
operation (float32 products summed over the features in order; no fast-math,
so no reassociation and no fused multiply-add), so all of them give the same
bits; rows are independent (each writes its own vertex), so the thread
count does not change the result either.

``add_chunks`` walks the support in runs of rows of one group, so the
group's 21 numbers stay in registers and the products vectorise over rows
(features stored by column); ``add_rows`` serves an arbitrary subset of rows
(a partial update). A child curve's term is its own displacement turned by
its world map: ``displace_chunks`` computes the first (kept while only the
turn changes: a parent's drag), ``add_turned`` adds the second. Compiled on
first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def _displace_chunk(g, s, e, features, delta, scale, weights, use_scale, use_weights, scratch):
    """``scratch[:, s:e]`` = the displacements of rows s..e-1 (all of group g), weighted."""
    # 1-D slices: LLVM vectorises the products over them (indexing the 2-D arrays it does not)
    f0, f1, f2, f3 = features[0, s:e], features[1, s:e], features[2, s:e], features[3, s:e]
    f4, f5, f6 = features[4, s:e], features[5, s:e], features[6, s:e]
    for k in range(3):
        d0, d1, d2, d3 = delta[g, 0, k], delta[g, 1, k], delta[g, 2, k], delta[g, 3, k]
        d4, d5, d6 = delta[g, 4, k], delta[g, 5, k], delta[g, 6, k]
        column = scratch[k, s:e]
        for r in range(e - s):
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


@njit(cache=True)
def add_chunks(out, vertices, chunks, features, delta, scale, weights, use_scale, use_weights, scratch):
    """``out[vertices[r]] += displacement of row r`` for the rows of every chunk (group, start, end)."""
    for c in range(chunks.shape[0]):
        g, s, e = chunks[c, 0], chunks[c, 1], chunks[c, 2]
        _displace_chunk(g, s, e, features, delta, scale, weights, use_scale, use_weights, scratch)
        for r in range(s, e):
            t = vertices[r]
            out[t, 0] += scratch[0, r]
            out[t, 1] += scratch[1, r]
            out[t, 2] += scratch[2, r]


@njit(cache=True)
def displace_chunks(chunks, features, delta, scale, weights, use_scale, use_weights, out):
    """``out[:, r]`` = the displacement of row r, for the rows of every chunk ((3, m) float32)."""
    for c in range(chunks.shape[0]):
        _displace_chunk(chunks[c, 0], chunks[c, 1], chunks[c, 2], features, delta, scale, weights,
                        use_scale, use_weights, out)


@njit(cache=True)
def add_turned(out, targets, rows, own, turn):
    """``out[targets[i]] += turn @ own[:, rows[i]]``, for every i (each sum in float64, left to right)."""
    for i in range(targets.shape[0]):
        r = rows[i]
        t = targets[i]
        o0, o1, o2 = float(own[0, r]), float(own[1, r]), float(own[2, r])
        out[t, 0] += turn[0, 0] * o0 + turn[0, 1] * o1 + turn[0, 2] * o2
        out[t, 1] += turn[1, 0] * o0 + turn[1, 1] * o1 + turn[1, 2] * o2
        out[t, 2] += turn[2, 0] * o0 + turn[2, 1] * o1 + turn[2, 2] * o2


@njit(cache=True)
def add_rows(out, targets, rows, groups, features, delta, scale, weights, use_scale, use_weights):
    """``out[targets[i]] += displacement of row rows[i]``, for every i."""
    for i in range(targets.shape[0]):
        r = rows[i]
        g = groups[r]
        t = targets[i]
        for k in range(3):
            d = features[0, r] * delta[g, 0, k]
            d = d + features[1, r] * delta[g, 1, k]
            d = d + features[2, r] * delta[g, 2, k]
            d = d + features[3, r] * delta[g, 3, k]
            d = d + features[4, r] * delta[g, 4, k]
            d = d + features[5, r] * delta[g, 5, k]
            d = d + features[6, r] * delta[g, 6, k]
            if use_scale:
                d = d * scale[r]
            if use_weights:
                d = d * weights[r]
            out[t, k] += d
