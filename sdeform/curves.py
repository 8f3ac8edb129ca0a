"""Catmull-Rom and cubic Hermite curves through control points (thesis appendix A).

A uniform Catmull-Rom curve is the cubic Hermite curve whose tangent at each
control point is half the chord between its neighbours (ends duplicated), so
both share one evaluator. Global ``t`` in [0, 1] spans all n points:
segment ``s = min(floor((n-1) t), n-2)``, local ``t' = (n-1) t - s``
(docs/math.md, Curves: the thesis' A.10 indexes one segment too far, missing t=1).
"""

from __future__ import annotations

import numpy as np

from .errors import CurveError


def check_control_points(points, what: str = "control points") -> np.ndarray:
    """Return ``points`` as a (k, 3) float64 array, k >= 2, finite, or raise CurveError."""
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise CurveError(f"{what} must be numbers, got {points!r}") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise CurveError(f"{what} must be a (k, 3) array, got shape {p.shape}")
    if p.shape[0] < 2:
        raise CurveError(f"a curve needs at least 2 {what}, got {p.shape[0]}")
    if not np.isfinite(p).all():
        raise CurveError(f"{what} contain non-finite coordinates")
    return p


def catmull_rom_tangents(points: np.ndarray) -> np.ndarray:
    """(k, 3) tangents dP/dt' of the uniform Catmull-Rom curve, ends duplicated."""
    p = np.asarray(points, dtype=np.float64)
    padded = np.concatenate([p[:1], p, p[-1:]])
    return 0.5 * (padded[2:] - padded[:-2])


def segment_parameters(n_points: int, t) -> tuple[np.ndarray, np.ndarray]:
    """Segment index (m,) and local parameter (m,) in [0, 1] for global t (m,)."""
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    scaled = (n_points - 1) * t
    seg = np.minimum(np.floor(scaled).astype(np.int64), n_points - 2)
    return seg, scaled - seg


def hermite_basis(n_points: int, t) -> tuple:
    """(segment (m,), position weights (4, m, 1), derivative weights (4, m, 1)) of a Hermite spline
    through ``n_points`` points at global parameters t (m,): what :func:`hermite_evaluate` needs,
    the same for every curve with this many points and parameters (a frame field caches it)."""
    seg, s = segment_parameters(n_points, t)
    s = s[:, None]
    s2, s3 = s * s, s * s * s
    d00 = 6 * s2 - 6 * s
    weights = np.stack([2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2])
    derivatives = np.stack([d00, 3 * s2 - 4 * s + 1, -d00, 3 * s2 - 2 * s])
    for a in (seg, weights, derivatives):
        a.flags.writeable = False
    return seg, weights, derivatives


def hermite_evaluate(basis: tuple, points, tangents) -> tuple[np.ndarray, np.ndarray]:
    """Positions (m, 3) and derivatives d/dt (m, 3) of the Hermite spline with this ``basis``
    (:func:`hermite_basis`) through ``points`` (k, 3) with ``tangents`` (k, 3)."""
    p = np.asarray(points, dtype=np.float64)
    m = np.asarray(tangents, dtype=np.float64)
    seg, (h00, h10, h01, h11), (d00, d10, d01, d11) = basis
    p0, p1, m0, m1 = p[seg], p[seg + 1], m[seg], m[seg + 1]
    pos = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
    der = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) * (p.shape[0] - 1)
    return pos, der


def hermite_curve(points, tangents, t) -> tuple[np.ndarray, np.ndarray]:
    """Positions (m, 3) and derivatives d/dt (m, 3) of a C1 Hermite spline.

    Parameters
    ----------
    points : (k, 3) float
        Control points the curve passes through, at t = i / (k-1).
    tangents : (k, 3) float
        Derivatives with respect to the local segment parameter at each point.
    t : (m,) float
        Global parameters in [0, 1].
    """
    return hermite_evaluate(hermite_basis(np.asarray(points).shape[0], t), points, tangents)


def catmull_rom(points, t) -> tuple[np.ndarray, np.ndarray]:
    """Positions (m, 3) and derivatives (m, 3) of the uniform Catmull-Rom curve at t (m,)."""
    p = check_control_points(points)
    return hermite_curve(p, catmull_rom_tangents(p), t)


def arc_length(points) -> np.ndarray:
    """(m,) cumulative length along a polyline (m, d) (thesis algorithm 4, unnormalised)."""
    p = np.asarray(points, dtype=np.float64)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def resample_polyline(points, n: int) -> np.ndarray:
    """(n, d) points at equal arc length along the polyline ``points`` (k, d), ends kept."""
    p = np.asarray(points, dtype=np.float64)
    cum = arc_length(p)
    if cum[-1] == 0:
        return np.repeat(p[:1], n, axis=0)
    targets = np.linspace(0.0, cum[-1], n)
    return np.stack([np.interp(targets, cum, p[:, i]) for i in range(p.shape[1])], axis=1)
