"""Contours and suggestive contours of a mesh seen from a camera, and their chaining into lines.

Per view, the definitions and default tests of rtsc 1.6 (Rusinkiewicz and
DeCarlo's real-time suggestive contours; DeCarlo et al. 2003), with v the
unit vector from a point to the camera eye (perspective), n the normal,
(u, v) = (v.e1, v.e2) its components along the principal directions,
sin^2 = u^2 + v^2 and kappa_r sin^2 = k1 u^2 + k2 v^2:

* **contours** are the zero crossings of n.v, kept where kappa_r >= 0
  (rtsc's ``test_c``: where kappa_r < 0 the contour generator lies behind
  the surface); no back-face culling;
* **suggestive contours** are the zero crossings of kappa_r, kept where
  ``num / den > 0`` (num and den of the same sign, rtsc's ``test_sc``:
  D_w kappa_r sin(theta) / cos(theta) above the threshold) with C = (P, Q,
  S, T) the curvature derivative tensor, tau_r = (k2 - k1) u v / sin^2,
  ``num = (u^2 (u P + 3 v Q) + v^2 (3 u S + v T)) / sin^2 - 2 (n.v) tau_r^2
  - (threshold / feature_size^2) (n.v)`` and ``den = n.v``, in faces not culled as back faces (culled: every corner has
  n.v <= 0). ``feature_size`` (see :mod:`.curvature`) makes the threshold
  dimensionless: the same value works at any scale.

Values are computed per vertex and interpolated linearly along edges (rtsc's
default, no Hermite interpolation); each face crossed by a zero set gives
its segment, clipped to where the test holds (one or two pieces, as rtsc
draws them). Pieces end on shared mesh edges, which is how
:func:`chain_lines` links them into polylines (the thesis' algorithm 7,
done for all segments at once on the segment graph). rtsc's fading (on by
default) only sets a line's opacity from num/den: it selects nothing.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from .curvature import curvature

__all__ = ["Lines", "Polyline", "ViewTerms", "extract_lines", "view_terms", "chain_lines", "DEFAULT_THRESHOLD",
           "KINDS"]

#: rtsc's default suggestive-contour threshold (``sug_thresh``), in units of 1 / feature_size^2.
DEFAULT_THRESHOLD = 0.01
#: Line kinds, in the order of their integer codes.
KINDS = ("contour", "suggestive")


@dataclass(frozen=True)
class ViewTerms:
    """Per-vertex view-dependent quantities (all (n,) float64).

    ndotv : n.v, cosine of the angle between normal and view vector.
    kr : kappa_r sin^2(theta), the radial curvature times the squared
        length of w (its zero set is kappa_r's, and it stays finite).
    sc_num : the suggestive-contour test's numerator (threshold included);
        its denominator is ``ndotv``, and the test passes where the two have
        the same sign (rtsc's ``(num >= 0) == (den >= 0)``).
    """

    ndotv: np.ndarray
    kr: np.ndarray
    sc_num: np.ndarray


@dataclass(frozen=True, eq=False)
class Lines:
    """Line segments, one per face a line crosses (two where its test holds at both ends but not between).

    Attributes
    ----------
    segments : (s, 2, 3) float64 end points.
    faces : (s,) int64 face each segment lies in.
    kind : (s,) str, ``"contour"`` or ``"suggestive"``.
    edge_keys : (s, 2) int64 mesh edge each end point lies on, as
        ``min(i, j) * n_vertices + max(i, j)``, or -1 for an end inside the
        face (where the line's test stops it).
    """

    segments: np.ndarray
    faces: np.ndarray
    kind: np.ndarray
    edge_keys: np.ndarray

    def __len__(self) -> int:
        return len(self.faces)

    def of_kind(self, kind: str) -> "Lines":
        """The segments of one kind."""
        keep = self.kind == kind
        return Lines(self.segments[keep], self.faces[keep], self.kind[keep], self.edge_keys[keep])


@dataclass(frozen=True, eq=False)
class Polyline:
    """One chained line.

    Attributes
    ----------
    points : (p, 3) float64 vertices of the polyline (p = segments + 1;
        for a closed line the last point repeats the first).
    faces : (p - 1,) int64 face of each segment, in order.
    kind : ``"contour"`` or ``"suggestive"``.
    closed : True if the line is a loop.
    """

    points: np.ndarray
    faces: np.ndarray
    kind: str
    closed: bool
    length: float = field(default=0.0)

    @property
    def midpoint(self) -> np.ndarray:
        """(3,) the point halfway along the line's arc length."""
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        half = 0.5 * cum[-1]
        return np.array([np.interp(half, cum, self.points[:, i]) for i in range(3)])


class _Topology:
    """Per-mesh arrays for the per-view path.

    corners : (3, m) int32 face corners as rows (three 1-D gathers per view).
    frames : (3n, 4) normals, pdir1, pdir2 stacked, with minus their dot
        products with the vertex positions in the last column: one product
        with (eye, 1) gives the unnormalised n.v, pdir1.v, pdir2.v of every vertex.
    """

    def __init__(self, mesh):
        c = curvature(mesh)
        f = mesh.faces
        self.curvature = c
        self.corners = np.ascontiguousarray(f.T, dtype=np.int32 if mesh.n_vertices < 2 ** 31 else np.int64)
        self.frames = np.ascontiguousarray(np.concatenate([c.frame_stack, -c.frame_offsets[:, None]], axis=1))
        self.vertices = mesh.vertices
        self.faces = f
        self.n = mesh.n_vertices


_TOPOLOGY: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _topology(mesh) -> _Topology:
    topo = _TOPOLOGY.get(mesh)
    if topo is None:
        topo = _TOPOLOGY[mesh] = _Topology(mesh)
    return topo


def _raw_terms(topo: _Topology, eye: np.ndarray):
    """Unnormalised (n.v, pdir1.v, pdir2.v) rows (3, n) and kappa_r |v|^2 sin^2 (n,): signs at every vertex.

    Scaling by 1/|v| changes no sign, so deciding which faces a line
    crosses needs no square root per vertex: that is done at the crossing
    faces' corners only (:func:`_unit_terms`).
    """
    c = topo.curvature
    raw = topo.frames @ np.append(eye, 1.0)
    rows = raw.reshape(3, topo.n)
    kr = c.k1 * rows[1]
    kr *= rows[1]
    t = c.k2 * rows[2]
    t *= rows[2]
    kr += t
    return rows, kr


def _unit_terms(topo: _Topology, rows: np.ndarray, eye: np.ndarray, index: np.ndarray):
    """(ndotv, u, v, kr) at vertices ``index``, with v the unit vector to the eye."""
    d = topo.vertices[index] - eye
    inv = 1.0 / np.sqrt(np.maximum(np.einsum("ij,ij->i", d, d), 1e-300))
    ndotv, u, v = rows[0, index] * inv, rows[1, index] * inv, rows[2, index] * inv
    c = topo.curvature
    return ndotv, u, v, c.k1[index] * u * u + c.k2[index] * v * v


def _sc_numerator(c, ndotv, u, v, threshold: float, index=None) -> np.ndarray:
    """rtsc's suggestive-contour test numerator at vertices ``index`` (``ndotv, u, v`` given there).

    ``C(w,w,w) sin^3 / sin^2 - 2 (n.v) tau_r^2 - (threshold / feature_size^2) (n.v)``
    with tau_r = (k2 - k1) u v / sin^2; where the view runs along the normal
    (sin^2 = 0, w undefined) only the threshold term is left.
    """
    k1, k2, dc = c.k1, c.k2, c.dcurv
    if index is not None:
        k1, k2, dc = k1[index], k2[index], dc[index]
    u2, v2 = u * u, v * v
    P, Q, S, T = dc[:, 0], dc[:, 1], dc[:, 2], dc[:, 3]
    cubic = u2 * (u * P + 3.0 * v * Q) + v2 * (3.0 * u * S + v * T)
    sin2 = u2 + v2
    csc2 = np.divide(1.0, sin2, out=np.zeros_like(sin2), where=sin2 > 1e-300)
    torsion = (k2 - k1) * u * v * csc2
    num = cubic * csc2
    num -= 2.0 * ndotv * torsion * torsion
    num -= (float(threshold) / c.feature_size ** 2) * ndotv
    return num


def view_terms(mesh, eye, threshold: float = DEFAULT_THRESHOLD) -> ViewTerms:
    """n.v, kappa_r sin^2(theta) and the suggestive-contour test numerator at every vertex, seen from ``eye``."""
    eye = np.asarray(getattr(eye, "eye", eye), dtype=np.float64).reshape(3)
    topo = _topology(mesh)
    rows, _ = _raw_terms(topo, eye)
    everything = np.arange(topo.n)
    ndotv, u, v, kr = _unit_terms(topo, rows, eye, everything)
    return ViewTerms(ndotv, kr, _sc_numerator(topo.curvature, ndotv, u, v, threshold))


def _sign_code(ndotv: np.ndarray, kr: np.ndarray) -> np.ndarray:
    """int8 per vertex: bits 0/1 for n.v > 0 / < 0, bits 2/3 for kappa_r > 0 / < 0."""
    code = (ndotv > 0).view(np.int8).copy()
    code |= (ndotv < 0).view(np.int8) << 1
    code |= (kr > 0).view(np.int8) << 2
    code |= (kr < 0).view(np.int8) << 3
    return code


def _valid_pieces(n1, n2, d1, d2):
    """Where num/den >= 0 along segments, rtsc's way: ((lo1, hi1), (lo2, hi2)) in s in [0, 1].

    num and den are linear from (n1, d1) at s = 0 to (n2, d2) at s = 1; a
    point is valid when they have the same sign (``(num >= 0) == (den >= 0)``),
    so validity flips where either crosses zero: the valid part is [0, a]
    and [b, 1] when the start is valid, [a, b] when it is not (a <= b the
    crossings, 1 where there is none). An empty piece has lo >= hi.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        zn = np.where((n1 >= 0) != (n2 >= 0), n1 / (n1 - n2), 1.0)
        zd = np.where((d1 >= 0) != (d2 >= 0), d1 / (d1 - d2), 1.0)
    a, b = np.minimum(zn, zd), np.maximum(zn, zd)
    start_valid = (n1 >= 0) == (d1 >= 0)
    first = (np.where(start_valid, 0.0, a), np.where(start_valid, a, b))
    second = (np.where(start_valid, b, 1.0), np.where(start_valid, 1.0, 0.0))  # empty if the start is not valid
    return first, second


def _face_segments(topo: _Topology, faces: np.ndarray, F: np.ndarray, val: np.ndarray, num: np.ndarray,
                   den: np.ndarray | None):
    """Zero-crossing segments of ``val`` (given at the corners F (k, 3) of ``faces``), kept where num/den >= 0.

    ``num`` and ``den`` are (k, 3) corner values (``den`` None: 1). A face's
    segment runs from edge a-b to edge a-c (a the corner whose sign differs);
    each face gives up to two pieces. Returns (segments (s, 2, 3), faces (s,),
    edge keys (s, 2)).
    """
    # The odd corner a: the only positive one, or the only non-positive one.
    pos = (val > 0).view(np.int8)
    count = pos[:, 0] + pos[:, 1] + pos[:, 2]
    where_pos = pos[:, 1] + 2 * pos[:, 2]  # the positive corner's index if count == 1
    odd = np.where(count == 1, where_pos, 3 - where_pos).astype(np.int64)
    neg = (val < 0).view(np.int8)
    keep = np.flatnonzero(((count == 1) | (count == 2)) & ((neg[:, 0] | neg[:, 1] | neg[:, 2]) > 0))
    # Flat corner indices of the odd corner a and the two others b, c.
    base = keep * 3
    odd = odd[keep]
    ka = base + odd
    kb = base + (odd + 1) % 3
    kc = base + (odd + 2) % 3
    vf = val.ravel()
    va, vb, vc = vf[ka], vf[kb], vf[kc]
    w1 = va / (va - vb)  # along a -> b
    w2 = va / (va - vc)  # along a -> c

    def at_ends(values):
        f = values.ravel()
        t = f[ka]
        return t + w1 * (f[kb] - t), t + w2 * (f[kc] - t)

    n1, n2 = at_ends(num)
    d1, d2 = at_ends(den) if den is not None else (np.ones_like(n1), np.ones_like(n1))
    (lo1, hi1), (lo2, hi2) = _valid_pieces(n1, n2, d1, d2)
    first, second = np.flatnonzero(hi1 > lo1), np.flatnonzero(hi2 > lo2)  # the second piece is rare
    rows = np.concatenate([first, second])
    lo = np.concatenate([lo1[first], lo2[second]])
    hi = np.concatenate([hi1[first], hi2[second]])
    w1, w2 = w1[rows], w2[rows]
    Ff = F.ravel()
    ia, ib, ic = Ff[ka[rows]], Ff[kb[rows]], Ff[kc[rows]]
    X = topo.vertices
    A = X[ia]
    p1 = A + w1[:, None] * (X[ib] - A)
    d = A + w2[:, None] * (X[ic] - A)
    d -= p1
    seg = np.empty((len(rows), 2, 3))
    seg[:, 0] = p1 + lo[:, None] * d
    seg[:, 1] = p1 + hi[:, None] * d
    n = topo.n
    key_ab = np.minimum(ia, ib) * n + np.maximum(ia, ib)
    key_ac = np.minimum(ia, ic) * n + np.maximum(ia, ic)
    keys = np.stack([np.where(lo == 0.0, key_ab, -1), np.where(hi == 1.0, key_ac, -1)], axis=1)
    return seg, faces[keep[rows]].astype(np.int64), keys.astype(np.int64)


def extract_lines(mesh, camera, threshold: float = DEFAULT_THRESHOLD, contours: bool = True,
                  suggestive: bool = True) -> Lines:
    """Contour and suggestive-contour segments of ``mesh`` seen from ``camera`` (its eye).

    Parameters
    ----------
    mesh : sdeform.Mesh.
    camera : sdeform.Camera (only ``eye`` is used: the lines depend on where
        the camera is, not on where it looks) or a (3,) eye point.
    threshold : suggestive-contour threshold in units of 1 / feature_size^2
        (rtsc's ``sug_thresh``, default 0.01); larger keeps only strong
        inflections, 0 keeps every zero crossing of kappa_r with a positive
        derivative.
    contours, suggestive : which kinds to extract.
    """
    eye = np.asarray(getattr(camera, "eye", camera), dtype=np.float64).reshape(3)
    topo = _topology(mesh)
    rows, kr_sign = _raw_terms(topo, eye)
    code = _sign_code(rows[0], kr_sign)
    corners = topo.corners
    acc = code.take(corners[0])
    acc |= code.take(corners[1])
    acc |= code.take(corners[2])
    parts = []
    F_c = F_s = np.zeros((0, 3), np.int64)
    if contours:
        faces_c = np.flatnonzero((acc & 3) == 3)  # n.v changes sign (no back-face culling)
        F_c = topo.faces[faces_c]
        alive = kr_sign[F_c].max(axis=1) > 0  # rtsc's quick reject: kappa_r <= 0 at every corner
        faces_c, F_c = faces_c[alive], F_c[alive]
    if suggestive:
        faces_s = np.flatnonzero((acc & 13) == 13)  # kappa_r changes sign; not culled (some corner n.v > 0)
        F_s = topo.faces[faces_s]
    # Unit-vector terms at the crossing faces' vertices only, each vertex once.
    used = np.zeros(topo.n, dtype=bool)
    used[F_c.ravel()] = True
    used[F_s.ravel()] = True
    idx = np.flatnonzero(used)
    ndotv_i, u_i, v_i, kr_i = _unit_terms(topo, rows, eye, idx)
    ndotv, kr = np.empty(topo.n), np.empty(topo.n)
    ndotv[idx], kr[idx] = ndotv_i, kr_i
    if contours:
        parts.append((0, _face_segments(topo, faces_c, F_c, ndotv[F_c], kr[F_c], None)))
    if suggestive:
        num = np.empty(topo.n)
        num[idx] = _sc_numerator(topo.curvature, ndotv_i, u_i, v_i, threshold, idx)
        num_F, den_F = num[F_s], ndotv[F_s]
        # rtsc's quick reject: num/den <= 0 at every corner with the same signs of num and den throughout
        fails = (((num_F <= 0) & (den_F >= 0)).all(axis=1)) | (((num_F >= 0) & (den_F <= 0)).all(axis=1))
        alive = ~fails
        faces_s, F_s, num_F, den_F = faces_s[alive], F_s[alive], num_F[alive], den_F[alive]
        parts.append((1, _face_segments(topo, faces_s, F_s, kr[F_s], num_F, den_F)))
    if not parts:
        return Lines(np.zeros((0, 2, 3)), np.zeros(0, np.int64), np.zeros(0, dtype="<U10"), np.zeros((0, 2), np.int64))
    segments = np.concatenate([p[1][0] for p in parts])
    faces = np.concatenate([p[1][1] for p in parts])
    keys = np.concatenate([p[1][2] for p in parts])
    kind = np.concatenate([np.full(len(p[1][1]), KINDS[p[0]], dtype="<U10") for p in parts])
    return Lines(segments, faces, kind, keys)


# -- chaining (thesis algorithm 7) --------------------------------------------------


@dataclass(frozen=True, eq=False)
class Chains:
    """Segments grouped into chains: ``order[offsets[i]:offsets[i+1]]`` are chain i's segments in order.

    ``entry[j]`` is the end (0 or 1) of segment ``order[j]`` where the chain
    arrives; ``closed``, ``length`` and ``kind`` are per chain.
    """

    order: np.ndarray
    entry: np.ndarray
    offsets: np.ndarray
    closed: np.ndarray
    length: np.ndarray
    kind: np.ndarray


def chain_segments(lines: Lines) -> Chains:
    """Link segments that meet on a mesh edge (same kind) into ordered chains, all at once.

    Two segments are linked when an end point of each lies on the same mesh
    edge and no third segment end lies there (a non-manifold edge breaks a
    line). Chains are the connected components of that graph; each is
    ordered by breadth-first distance from one of its ends (for a loop,
    from its lowest segment, after cutting one of its links).
    """
    S = len(lines)
    if S == 0:
        z = np.zeros(0, np.int64)
        return Chains(z, z, np.zeros(1, np.int64), np.zeros(0, bool), np.zeros(0), np.zeros(0, dtype="<U10"))
    kind_code = (lines.kind == KINDS[1]).astype(np.int64)
    keys = lines.edge_keys
    end_key = np.where(keys >= 0, keys * 2 + kind_code[:, None], -1).ravel()  # (2S,)
    end_id = np.arange(2 * S)
    valid = end_key >= 0
    ek, eid = end_key[valid], end_id[valid]
    order = np.argsort(ek, kind="stable")
    ek, eid = ek[order], eid[order]
    uniq, start, counts = np.unique(ek, return_index=True, return_counts=True)
    pairs = start[counts == 2]
    a_end, b_end = eid[pairs], eid[pairs + 1]
    partner = np.full(2 * S, -1, dtype=np.int64)  # end -> linked segment
    partner[a_end] = b_end // 2
    partner[b_end] = a_end // 2
    partner = partner.reshape(S, 2)
    self_link = partner == np.arange(S)[:, None]
    partner[self_link] = -1
    degree = (partner >= 0).sum(axis=1)
    a_seg, b_seg = a_end // 2, b_end // 2
    keep = a_seg != b_seg
    a_seg, b_seg, a_e, b_e = a_seg[keep], b_seg[keep], a_end[keep] % 2, b_end[keep] % 2
    graph = sp.coo_matrix((np.ones(len(a_seg)), (a_seg, b_seg)), shape=(S, S)).tocsr()
    n_comp, comp = csgraph.connected_components(graph, directed=False)
    # Start of each chain: its lowest segment with an unlinked end, else (a loop) its lowest segment.
    big = np.iinfo(np.int64).max
    idx = np.arange(S)
    open_start = np.full(n_comp, big)
    np.minimum.at(open_start, comp[degree < 2], idx[degree < 2])
    any_start = np.full(n_comp, big)
    np.minimum.at(any_start, comp, idx)
    closed = open_start == big
    start = np.where(closed, any_start, open_start)
    # Cut each loop at its start: drop the link on the start's end 1.
    cut = np.zeros(len(a_seg), dtype=bool)
    loop_start = start[closed]
    if loop_start.size:
        is_loop_start = np.zeros(S, dtype=bool)
        is_loop_start[loop_start] = True
        cut = (is_loop_start[a_seg] & (a_e == 1)) | (is_loop_start[b_seg] & (b_e == 1))
    cut_graph = sp.coo_matrix((np.ones(int((~cut).sum())), (a_seg[~cut], b_seg[~cut])), shape=(S, S)).tocsr()
    cut_graph = cut_graph + cut_graph.T
    # Breadth-first distance from the starts: one super-node joined to every start.
    extra = sp.coo_matrix((np.ones(n_comp), (np.full(n_comp, S), start)), shape=(S + 1, S + 1)).tocsr()
    full = sp.bmat([[cut_graph, None], [None, sp.csr_matrix((1, 1))]]).tocsr() + extra
    dist = csgraph.dijkstra(full, directed=True, indices=S, unweighted=True)[:S]
    seq = np.lexsort((dist, comp))
    comp_sorted = comp[seq]
    offsets = np.searchsorted(comp_sorted, np.arange(n_comp + 1))
    # Entry end of each segment: the end linked to its predecessor; for a start, its free (or cut) end.
    prev = np.full(S, -1, dtype=np.int64)
    same = comp_sorted[1:] == comp_sorted[:-1]
    prev[1:][same] = seq[:-1][same]
    entry = np.where(partner[seq, 0] == prev, 0, 1)
    first = prev < 0
    first_seg = seq[first]
    free_end = np.where(partner[first_seg, 0] < 0, 0, np.where(partner[first_seg, 1] < 0, 1, 0))
    entry[first] = np.where(closed[comp_sorted[first]], 1, free_end)
    seg_len = np.linalg.norm(lines.segments[:, 1] - lines.segments[:, 0], axis=1)
    length = np.add.reduceat(seg_len[seq], offsets[:-1]) if S else np.zeros(0)
    kinds = lines.kind[seq[offsets[:-1]]]
    return Chains(seq, entry.astype(np.int64), offsets.astype(np.int64), closed, length, kinds)


def chain_lines(lines: Lines, min_length: float = 0.0) -> list[Polyline]:
    """The chained polylines of ``lines`` at least ``min_length`` long, longest first."""
    chains = chain_segments(lines)
    out = []
    picked = np.flatnonzero(chains.length >= min_length)
    picked = picked[np.argsort(-chains.length[picked], kind="stable")]
    for i in picked:  # one iteration per kept line
        s, e = chains.offsets[i], chains.offsets[i + 1]
        segs = chains.order[s:e]
        entry = chains.entry[s:e]
        ends = lines.segments[segs]
        rows = np.arange(len(segs))
        points = np.concatenate([ends[:1, entry[0]], ends[rows, 1 - entry]])
        out.append(Polyline(points, lines.faces[segs], str(chains.kind[i]), bool(chains.closed[i]),
                            float(chains.length[i])))
    return out
