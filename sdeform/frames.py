"""Frame fields along curves (thesis section 5.1, docs/math.md, Frames).

A frame field is K samples of a curve, each with an orthonormal frame
(u tangent, v, w = u x v). The rest curve gets a first frame from the world
axes; a deformed curve gets the rest first frame rotated onto its own first
tangent, then both are propagated along the curve by the double reflection
method (Wang et al. 2008), which approximates the rotation-minimizing frame
with a drift far below the projection method's. Twist, roll and scale are
applied on top, from per-control-point values.

The propagation is a recurrence over the K frames: compiled with numba
(``sdeform._frames_jit``, about 10 us for 200 frames), with the same loop in
plain Python floats as the reference and the fallback without numba (about
1 ms: numpy's per-call overhead on 3-vectors would cost more than the
arithmetic). Both give the same bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .compiled import frame_kernel
from .curves import hermite_basis, hermite_evaluate

#: Frames per curve where no count is given and none is derived (the thesis uses 200), and the
#: fewest the adaptive count gives.
DEFAULT_FRAMES = 200
#: The most frames the adaptive count gives (a curve 10x longer than its triangles are wide, and more).
MAX_ADAPTIVE_FRAMES = 2000


def adaptive_frame_count(curve_length: float, edge_length: float) -> int:
    """Frames for a curve of ``curve_length`` over triangles whose edges are ``edge_length`` long
    (the median under the curve): one frame per edge length along the curve (thesis 5.2: ideally
    every vertex lies on a frame's plane), at least ``DEFAULT_FRAMES``, at most
    ``MAX_ADAPTIVE_FRAMES`` (docs/math.md, Frame count)."""
    if not (edge_length > 0 and math.isfinite(edge_length) and math.isfinite(curve_length)):
        return DEFAULT_FRAMES
    return int(min(MAX_ADAPTIVE_FRAMES, max(DEFAULT_FRAMES, math.ceil(curve_length / edge_length) + 1)))


@dataclass(frozen=True)
class FrameField:
    """K frames along a curve.

    Attributes
    ----------
    t : (K,) float64 curve parameters.
    positions : (K, 3) float64 curve points p_k.
    u, v, w : (K, 3) float64 frame axes; u is the unit tangent. v and w may
        be scaled (non-unit) after :func:`twist_and_scale`.
    along : (K,) float64 scale of the u axis (scale along the curve), or None (1): frame k maps
        local (a, b, c) to ``positions[k] + a along[k] u[k] + b v[k] + c w[k]``. u itself stays the
        unit tangent (the normal of plane k).
    """

    t: np.ndarray
    positions: np.ndarray
    u: np.ndarray
    v: np.ndarray
    w: np.ndarray
    along: np.ndarray | None = None

    @property
    def u_axis(self) -> np.ndarray:
        """(K, 3) the frames' first axis as their linear maps have it: u times ``along``."""
        return self.u if self.along is None else self.u * self.along[:, None]

    @property
    def n_frames(self) -> int:
        return self.t.shape[0]


def sample_curve(control_points, tangents, n_frames: int = DEFAULT_FRAMES, compiled: bool | None = None):
    """Parameters (K,), positions (K, 3) and unit tangents (K, 3) of a Hermite curve.

    Where the derivative vanishes (coincident control points) the previous
    sample's tangent is kept, or the chord direction at the start. Compiled when numba is there
    (``sdeform._frames_jit.sample_hermite``: a drag event samples its curve once; numpy's dozen
    passes over 200 frames cost about 0.1 ms), the same bits as numpy, which takes the curves the
    compiled pass hands back (a vanishing derivative) and is the reference (``compiled=False``).
    """
    t, basis = _frame_basis(np.asarray(control_points).shape[0], int(n_frames))
    kernel = frame_kernel("sample_hermite", compiled)
    if kernel is not None:
        points = np.ascontiguousarray(control_points, dtype=np.float64)
        slopes = np.ascontiguousarray(tangents, dtype=np.float64)
        pos, unit = np.empty((t.shape[0], 3)), np.empty((t.shape[0], 3))
        if kernel(*basis, points, slopes, pos, unit):
            return t, pos, unit
    pos, der = hermite_evaluate(basis, control_points, tangents)
    length = np.linalg.norm(der, axis=1)
    scale = np.abs(pos).max() + 1.0
    good = length > 1e-12 * scale
    if not good.all():
        if not good.any():
            chord = np.asarray(control_points)[-1] - np.asarray(control_points)[0]
            if np.linalg.norm(chord) == 0:
                chord = np.array([1.0, 0.0, 0.0])
            der = np.broadcast_to(chord, der.shape).copy()
            length = np.linalg.norm(der, axis=1)
        else:
            idx = np.where(good, np.arange(len(t)), 0)
            np.maximum.accumulate(idx, out=idx)
            first = np.argmax(good)
            idx[: first] = first
            der, length = der[idx], length[idx]
    return t, pos, der / length[:, None]


@lru_cache(maxsize=64)
def _frame_basis(n_points: int, n_frames: int) -> tuple:
    """(t (K,), the Hermite basis at t) of K evenly spaced frames on a curve of ``n_points`` points:
    the same for every drag event of a curve (read-only arrays)."""
    t = np.linspace(0.0, 1.0, n_frames)
    t.flags.writeable = False
    return t, hermite_basis(n_points, t)


def first_frame_v(u0) -> np.ndarray:
    """The v axis of the first rest frame for unit tangent ``u0`` (docs/math.md, Frames).

    ``u0`` is projected on the world plane (XZ or XY) where its projection is
    longer, and that projection turned by 90 degrees inside the plane; the
    result is orthogonal to u0. (The thesis' test |x| > |y| fails for
    u0 = (0, 0, 1).)
    """
    x, y, z = (float(c) for c in u0)
    if x * x + z * z >= x * x + y * y:  # XZ projection (x, 0, z) turned: (-z, 0, x)
        v = np.array([-z, 0.0, x])
    else:  # XY projection (x, y, 0) turned: (-y, x, 0)
        v = np.array([-y, x, 0.0])
    return v / np.linalg.norm(v)


def cross3(a, b) -> np.ndarray:
    """The cross product of two 3-vectors: ``np.cross``'s bits (the same products and differences,
    in float64) without its axis handling, which costs about ten times the product for one pair."""
    a0, a1, a2 = (float(x) for x in a)
    b0, b1, b2 = (float(x) for x in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def rotate_onto(a, b, vector) -> np.ndarray:
    """``vector`` rotated by the smallest rotation taking unit a onto unit b."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    vector = np.asarray(vector, dtype=np.float64)
    if np.array_equal(a, b):
        return vector.copy()
    axis = cross3(a, b)
    s = np.linalg.norm(axis)
    c = float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return vector.copy()
        # Half turn about an axis orthogonal to a: reflect across a's line and flip.
        perp = first_frame_v(a)
        return 2 * np.dot(vector, perp) * perp - vector
    k = axis / s
    return vector * c + cross3(k, vector) * s + k * np.dot(k, vector) * (1 - c)


def propagate_frames(positions: np.ndarray, tangents: np.ndarray, v0,
                     compiled: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """v (K, 3) and w (K, 3) propagated from ``v0`` by double reflection.

    Parameters
    ----------
    positions : (K, 3) float64 curve samples.
    tangents : (K, 3) float64 unit tangents at the samples.
    v0 : (3,) a unit vector orthogonal to ``tangents[0]``.
    compiled : the numba loop (``sdeform._frames_jit``) when numba is there (None), or
        forced on (True) or off (False: the Python loop, the reference). Both give the same bits.
    """
    kernel = frame_kernel("propagate_from", compiled)
    if kernel is None:
        return _propagate_python(positions, tangents, v0)
    P = np.ascontiguousarray(positions, dtype=np.float64)
    T = np.ascontiguousarray(tangents, dtype=np.float64)
    V = np.empty_like(T)
    V[0] = _first_normal(T[0].tolist(), v0)
    k = 0
    while True:
        k = kernel(P, T, V, k)
        if k < 0:
            break
        V[k] = first_frame_v(T[k])  # tangent turned onto the previous v: keep going from any normal
    W = np.empty_like(V)
    frame_kernel("cross_rows")(T, V, W)  # np.cross(tangents, V)'s bits
    return V, W


def _first_normal(t0: list, v0) -> list:
    """``v0`` made orthogonal to the unit ``t0`` and unit, in plain floats."""
    r = [float(c) for c in v0]
    d = r[0] * t0[0] + r[1] * t0[1] + r[2] * t0[2]
    r = [r[0] - d * t0[0], r[1] - d * t0[1], r[2] - d * t0[2]]
    n = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    return [r[0] / n, r[1] / n, r[2] / n]


def _propagate_python(positions: np.ndarray, tangents: np.ndarray, v0) -> tuple[np.ndarray, np.ndarray]:
    """:func:`propagate_frames` as a loop over the K frames in plain Python floats (the reference)."""
    P = positions.tolist()
    T = tangents.tolist()
    K = len(P)
    V = [None] * K
    V[0] = _first_normal(T[0], v0)
    for k in range(K - 1):
        x0, x1, ti, tj, ri = P[k], P[k + 1], T[k], T[k + 1], V[k]
        # Reflection 1 across the bisector plane of x0, x1.
        a = [x1[0] - x0[0], x1[1] - x0[1], x1[2] - x0[2]]
        c1 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
        if c1 > 1e-200:  # guard: 2/c1 must not overflow (or go denormal)
            f = 2.0 / c1 * (a[0] * ri[0] + a[1] * ri[1] + a[2] * ri[2])
            rl = [ri[0] - f * a[0], ri[1] - f * a[1], ri[2] - f * a[2]]
            f = 2.0 / c1 * (a[0] * ti[0] + a[1] * ti[1] + a[2] * ti[2])
            tl = [ti[0] - f * a[0], ti[1] - f * a[1], ti[2] - f * a[2]]
        else:
            rl, tl = ri, ti
        # Reflection 2 takes the reflected tangent onto the next tangent.
        b = [tj[0] - tl[0], tj[1] - tl[1], tj[2] - tl[2]]
        c2 = b[0] * b[0] + b[1] * b[1] + b[2] * b[2]
        if c2 > 1e-200:
            f = 2.0 / c2 * (b[0] * rl[0] + b[1] * rl[1] + b[2] * rl[2])
            r = [rl[0] - f * b[0], rl[1] - f * b[1], rl[2] - f * b[2]]
        else:
            r = list(rl)
        # Re-orthonormalise against the tangent to stop round-off drift.
        d = r[0] * tj[0] + r[1] * tj[1] + r[2] * tj[2]
        r = [r[0] - d * tj[0], r[1] - d * tj[1], r[2] - d * tj[2]]
        n = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        if n < 1e-12:  # tangent turned onto the previous v: keep going from any normal
            r = first_frame_v(tj).tolist()
            n = 1.0
        V[k + 1] = [r[0] / n, r[1] / n, r[2] / n]
    v = np.array(V)
    w = np.cross(tangents, v)
    return v, w


def rest_frames(control_points, tangents, n_frames: int = DEFAULT_FRAMES) -> FrameField:
    """Frame field of a rest curve, first frame from the world axes."""
    t, pos, u = sample_curve(control_points, tangents, n_frames)
    v, w = propagate_frames(pos, u, first_frame_v(u[0]))
    return FrameField(t, pos, u, v, w)


def transported_frames(control_points, tangents, rest: FrameField) -> FrameField:
    """Frame field of a deformed curve, first frame carried over from ``rest``.

    The rest first frame is rotated by the rotation taking the rest first
    tangent onto the deformed one (thesis figure 5.4), then propagated.
    """
    t, pos, u = sample_curve(control_points, tangents, rest.n_frames)
    v0 = rotate_onto(rest.u[0], u[0], rest.v[0])
    v, w = propagate_frames(pos, u, v0)
    return FrameField(t, pos, u, v, w)


def interpolate_values(values, spreads, n_points: int, t) -> np.ndarray:
    """(K,) sum of per-control-point values spread linearly along the curve.

    Control point i (at t = i / (n-1)) contributes ``values[i]`` at its own
    parameter, falling linearly to zero ``spreads[i]`` control points away
    on either side (thesis 5.3).
    """
    pos = np.asarray(t) * (n_points - 1)
    out = np.zeros_like(pos)
    for i in np.flatnonzero(np.asarray(values) != 0):
        out += values[i] * np.clip(1.0 - np.abs(pos - i) / spreads[i], 0.0, None)
    return out


def twist_and_scale(frames: FrameField, angles, scale_v, scale_w) -> FrameField:
    """Frames with v, w turned about u by ``angles`` (K,) and scaled by (K,) factors."""
    angles = np.asarray(angles)
    if not angles.any() and np.all(scale_v == 1) and np.all(scale_w == 1):
        return frames
    c = np.cos(angles)[:, None]
    s = np.sin(angles)[:, None]
    v = (c * frames.v + s * frames.w) * np.asarray(scale_v)[:, None]
    w = (c * frames.w - s * frames.v) * np.asarray(scale_w)[:, None]
    return FrameField(frames.t, frames.positions, frames.u, v, w, frames.along)


#: Samples per segment for the mean of a factor spread along the curve (midpoint rule: the mean
#: of 2^t over a segment to 1e-6).
ALONG_SAMPLES = 256


def segment_means(log_values, spreads, n_points: int) -> np.ndarray:
    """(k-1,) the mean over each segment between control points of exp(the log values spread along
    the curve as :func:`interpolate_values` spreads them)."""
    offsets = (np.arange(ALONG_SAMPLES) + 0.5) / ALONG_SAMPLES
    t = (np.arange(n_points - 1)[:, None] + offsets[None, :]).ravel() / (n_points - 1)
    values = np.exp(interpolate_values(log_values, spreads, n_points, t))
    return values.reshape(n_points - 1, ALONG_SAMPLES).mean(axis=1)


def stretch_polygon(points, factors, anchor_end: bool = False) -> np.ndarray:
    """(k, 3) control points with each segment j grown by ``factors[j]``, about the first point, or
    the last with ``anchor_end`` (docs/math.md, Scale along the curve). Points before the first
    factor that is not 1 (after the last, with ``anchor_end``) keep their bits."""
    points = np.asarray(points, dtype=np.float64)
    steps = (np.asarray(factors) - 1.0)[:, None] * np.diff(points, axis=0)
    return points + _cumulative(steps, anchor_end)


def unstretch_polygon(stretched, factors, anchor_end: bool = False) -> np.ndarray:
    """The inverse of :func:`stretch_polygon`: the points that ``factors`` stretch to ``stretched``."""
    stretched = np.asarray(stretched, dtype=np.float64)
    steps = (1.0 / np.asarray(factors) - 1.0)[:, None] * np.diff(stretched, axis=0)
    return stretched + _cumulative(steps, anchor_end)


def _cumulative(steps: np.ndarray, anchor_end: bool) -> np.ndarray:
    """(k, 3) shift of each point: the steps before it, or minus those after it with ``anchor_end``."""
    shift = np.zeros((steps.shape[0] + 1, 3))
    if anchor_end:
        shift[:-1] = -np.cumsum(steps[::-1], axis=0)[::-1]
    else:
        shift[1:] = np.cumsum(steps, axis=0)
    return shift
