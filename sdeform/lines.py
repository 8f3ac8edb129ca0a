"""Contours and suggestive contours of a mesh seen from a camera, and their chaining into lines.

Per view (DeCarlo et al. 2003; the tests of Rusinkiewicz' ``rtsc``), with v
the unit vector from a point to the camera eye (perspective), n the normal,
w the projection of v on the tangent plane and theta the angle between n
and v:

* **contours** are the zero crossings of n.v, kept where the radial
  curvature kappa_r (the normal curvature along w) is >= 0: the part of
  the contour generator a viewer can see (where kappa_r < 0 it lies
  behind the surface);
* **suggestive contours** are the zero crossings of kappa_r where the
  surface faces the viewer (n.v > 0) and the derivative of kappa_r along
  w is positive, above a threshold: with C the curvature derivative
  tensor and tau_r the radial torsion, the test is
  ``sin^2(theta) (sin(theta) C(w,w,w) - 2 cos(theta) tau_r^2) / cos(theta)
  > threshold / feature_size^2`` (rtsc's ``sctest`` with its extra
  sin^2 factor), so lines fade out where the surface turns away or the
  inflection is weak. ``feature_size`` (see :mod:`.curvature`) makes the
  threshold dimensionless: the same value works at any scale.

Values are computed per vertex and interpolated linearly along edges; each
face crossed by a zero set gives one segment, clipped to where its test
holds. Segments meet on shared mesh edges, which is how
:func:`chain_lines` links them into polylines (the thesis' algorithm 7,
done for all segments at once on the segment graph).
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
    sc_test : the suggestive-contour test numerator minus
        ``threshold * ndotv``: the test passes where ``sc_test >= 0`` and
        ``ndotv > 0``.
    """

    ndotv: np.ndarray
    kr: np.ndarray
    sc_test: np.ndarray


@dataclass(frozen=True, eq=False)
class Lines:
    """Line segments, one per face a line crosses.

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


def _sc_test(c, ndotv, u, v, threshold: float, index=None) -> np.ndarray:
    """The suggestive-contour test minus ``threshold * ndotv`` (``ndotv, u, v`` given at ``index``)."""
    k1, k2, dc = c.k1, c.k2, c.dcurv
    if index is not None:
        k1, k2, dc = k1[index], k2[index], dc[index]
    u2, v2 = u * u, v * v
    P, Q, S, T = dc[:, 0], dc[:, 1], dc[:, 2], dc[:, 3]
    # sin^3(theta) C(w, w, w) for the unit projected view direction w
    test = u2 * (u * P + 3.0 * v * Q) + v2 * (3.0 * u * S + v * T)
    sin2 = u2 + v2
    dk = k2 - k1
    torsion = np.divide(dk * dk * u2 * v2, sin2, out=np.zeros_like(sin2), where=sin2 > 1e-300)
    test -= 2.0 * ndotv * torsion
    test -= (float(threshold) / c.feature_size ** 2) * ndotv
    return test


def view_terms(mesh, eye, threshold: float = DEFAULT_THRESHOLD) -> ViewTerms:
    """n.v, kappa_r sin^2(theta) and the suggestive-contour test at every vertex, seen from ``eye``."""
    eye = np.asarray(getattr(eye, "eye", eye), dtype=np.float64).reshape(3)
    topo = _topology(mesh)
    rows, _ = _raw_terms(topo, eye)
    everything = np.arange(topo.n)
    ndotv, u, v, kr = _unit_terms(topo, rows, eye, everything)
    return ViewTerms(ndotv, kr, _sc_test(topo.curvature, ndotv, u, v, threshold))


def _sign_code(ndotv: np.ndarray, kr: np.ndarray) -> np.ndarray:
    """int8 per vertex: bits 0/1 for n.v > 0 / < 0, bits 2/3 for kappa_r > 0 / < 0."""
    code = (ndotv > 0).view(np.int8).copy()
    code |= (ndotv < 0).view(np.int8) << 1
    code |= (kr > 0).view(np.int8) << 2
    code |= (kr < 0).view(np.int8) << 3
    return code


def _positive_part(g1: np.ndarray, g2: np.ndarray, strict: bool):
    """[lo, hi] of s in [0, 1] where g1 + s (g2 - g1) >= 0 (> 0 if strict); lo > hi if empty."""
    ok1 = g1 > 0 if strict else g1 >= 0
    ok2 = g2 > 0 if strict else g2 >= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.clip(g1 / (g1 - g2), 0.0, 1.0)
    lo = np.where(ok1, 0.0, np.where(ok2, z, 1.0))
    hi = np.where(ok2, 1.0, np.where(ok1, z, 0.0))
    return lo, hi


def _face_segments(topo: _Topology, faces: np.ndarray, F: np.ndarray, val: np.ndarray, tests):
    """Zero-crossing segments of ``val`` (given at the corners F (k, 3) of ``faces``), clipped to the tests.

    ``tests`` is a list of ((k, 3) corner values, strict) pairs; a segment
    keeps the part where every test is >= 0 (> 0 if strict). Returns
    (segments (s, 2, 3), faces (s,), edge keys (s, 2)).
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
    lo = np.zeros(len(keep))
    hi = np.ones(len(keep))
    for values, strict in tests:
        tf = values.ravel()
        ta = tf[ka]
        g1 = ta + w1 * (tf[kb] - ta)
        g2 = ta + w2 * (tf[kc] - ta)
        l, h = _positive_part(g1, g2, strict)
        np.maximum(lo, l, out=lo)
        np.minimum(hi, h, out=hi)
    alive = np.flatnonzero(hi > lo)
    lo, hi, w1, w2 = lo[alive], hi[alive], w1[alive], w2[alive]
    Ff = F.ravel()
    ia, ib, ic = Ff[ka[alive]], Ff[kb[alive]], Ff[kc[alive]]
    X = topo.vertices
    A = X[ia]
    p1 = A + w1[:, None] * (X[ib] - A)
    d = A + w2[:, None] * (X[ic] - A)
    d -= p1
    seg = np.empty((len(alive), 2, 3))
    seg[:, 0] = p1 + lo[:, None] * d
    seg[:, 1] = p1 + hi[:, None] * d
    n = topo.n
    key_ab = np.minimum(ia, ib) * n + np.maximum(ia, ib)
    key_ac = np.minimum(ia, ic) * n + np.maximum(ia, ic)
    keys = np.stack([np.where(lo == 0.0, key_ab, -1), np.where(hi == 1.0, key_ac, -1)], axis=1)
    return seg, faces[keep[alive]].astype(np.int64), keys.astype(np.int64)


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
        faces_c = np.flatnonzero((acc & 3) == 3)
        F_c = topo.faces[faces_c]
        alive = kr_sign[F_c].max(axis=1) >= 0  # kappa_r interpolates the corners: all negative, no visible contour
        faces_c, F_c = faces_c[alive], F_c[alive]
    if suggestive:
        faces_s = np.flatnonzero((acc & 13) == 13)  # kappa_r changes sign, some corner faces the viewer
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
        parts.append((0, _face_segments(topo, faces_c, F_c, ndotv[F_c], [(kr[F_c], False)])))
    if suggestive:
        test = np.empty(topo.n)
        test[idx] = _sc_test(topo.curvature, ndotv_i, u_i, v_i, threshold, idx)
        test_F = test[F_s]
        alive = test_F.max(axis=1) >= 0  # the test interpolates the corners: all negative, no line
        faces_s, F_s, test_F = faces_s[alive], F_s[alive], test_F[alive]
        parts.append((1, _face_segments(topo, faces_s, F_s, kr[F_s], [(test_F, False), (ndotv[F_s], True)])))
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
