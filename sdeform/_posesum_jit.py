"""The per-frame kernel of :mod:`sdeform.posesum`, compiled with numba.

One pass over a curve's support rows: each row's displacement ``f @ D[g]``
(its 7 features times its group's 7 x 3 matrix change, equation 5.5 of the
thesis through ``binding.group_matrices``), times its influence and blend
weight, added in float64 to its vertex's running sum. The arithmetic is
:func:`sdeform.posesum.add_term_numpy`'s, operation for operation (float32
products summed over the features in order, no fused multiply-add), so the
two give the same bits; rows are independent (each writes its own vertex),
so the thread count does not change the result either.

Compiled on first use and cached on disk (``cache=True``).
"""

from __future__ import annotations

from numba import njit, prange


@njit(cache=True, parallel=True)
def add_term(out, targets, rows, features, groups, delta, scale, weights, use_scale, use_weights):
    """``out[targets[i]] += displacement of support row rows[i]``, for every i."""
    for i in prange(targets.shape[0]):
        r = rows[i]
        g = groups[r]
        f0, f1, f2, f3 = features[r, 0], features[r, 1], features[r, 2], features[r, 3]
        f4, f5, f6 = features[r, 4], features[r, 5], features[r, 6]
        x = f0 * delta[g, 0, 0] + f1 * delta[g, 1, 0] + f2 * delta[g, 2, 0] + f3 * delta[g, 3, 0] \
            + f4 * delta[g, 4, 0] + f5 * delta[g, 5, 0] + f6 * delta[g, 6, 0]
        y = f0 * delta[g, 0, 1] + f1 * delta[g, 1, 1] + f2 * delta[g, 2, 1] + f3 * delta[g, 3, 1] \
            + f4 * delta[g, 4, 1] + f5 * delta[g, 5, 1] + f6 * delta[g, 6, 1]
        z = f0 * delta[g, 0, 2] + f1 * delta[g, 1, 2] + f2 * delta[g, 2, 2] + f3 * delta[g, 3, 2] \
            + f4 * delta[g, 4, 2] + f5 * delta[g, 5, 2] + f6 * delta[g, 6, 2]
        if use_scale:
            s = scale[r]
            x, y, z = x * s, y * s, z * s
        if use_weights:
            w = weights[r]
            x, y, z = x * w, y * w, z * w
        t = targets[i]
        out[t, 0] += x
        out[t, 1] += y
        out[t, 2] += z
