"""The deformer: positions of the mesh as a pure function of its curves.

Setup (rest frames, binding) is cached per curve and redone only when the
curve's rest shape, region, ownership, frame count or shape constraints
change; the per-frame path (current frames, group matrices, one product per
group) is redone only for curves whose edits changed.

Composition (docs/math.md, Composition and skeletons): positions = rest + the sum over curves of each
curve's displacement, summed in curve-id order so the result is a
deterministic function of the state (undo is bit-exact). The sum itself is
:mod:`sdeform.posesum`'s: each curve adds only where its blend weights do not
vanish, and a drag recomputes only the vertices the changed curves move. A child curve (one
linked by an end to a control point of a parent) keeps its control points in
the space its parent's frame at the joint carries: its whole displacement
is turned by the linear part of that frame's motion (composed up the chain
of ancestors), so the parent's motion and the child's own edit compose
exactly, in either order, like bones.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .blending import CurveBlend, compute_blends, frame_index
from .binding import Binding, bind_vertices, direction_features, group_matrices
from .curves import catmull_rom_tangents
from .frames import (FrameField, interpolate_values, rest_frames, segment_means, stretch_polygon, transported_frames,
                     twist_and_scale)
from .mesh import Mesh, fitted_rotations
from .posesum import PoseSum, Support, Term, matrix_change, restrict
from .protocols import PosedCurve
from .skeleton import Curve, attachments


@dataclass(eq=False)
class _Setup:
    refs: tuple  # the objects the setup was built from, compared by identity
    owner_key: tuple
    owned: np.ndarray
    rest: FrameField
    binding: Binding
    vertices: np.ndarray | None = None  # the positions it was bound to (the rest mesh's, or a pose's)
    radii: np.ndarray | None = None  # circles of influence, computed on first use
    directions: tuple | None = None  # (rest directions, their derivative features), on first use
    support: tuple | None = None  # (weights, influence, posesum.Support) the last term used
    direction_support: tuple | None = None  # (rest directions, that support, it with direction features)


@dataclass(eq=False)
class _Pose:
    curve: Curve
    setup: _Setup
    frames: FrameField
    anchor_end: bool = False  # scaled along about its last frame (it hangs from its parent by its end)
    turn: bytes | None = None  # the turn (world map's L) of the curve's last term
    weights: np.ndarray | None = None  # the blend weights of the curve's last term
    delta: np.ndarray | None = None  # (G, 7, 3) float32 group matrix changes
    matrices: np.ndarray | None = None  # (G, 7, 3) float64 group matrices of ``frames`` (a parent's drag
    # changes its children's turns, not their frames)


_NO_BLEND = CurveBlend((), None)

#: Curves whose binding before the current one is kept: a link is tried before it is made, and undo
#: and redo go back and forth, so a curve's set-up often returns to the one before (52 bytes a vertex).
KEPT_SETUPS = 4


def _same(a: tuple, b: tuple) -> bool:
    """Element-wise identity (equality for plain values) of two key tuples."""
    return len(a) == len(b) and all(
        x is y or (not isinstance(x, (np.ndarray, _Pose)) and type(x) is type(y) and x == y)
        for x, y in zip(a, b)
    )


def along_stretch(curve: Curve) -> tuple[np.ndarray, np.ndarray] | None:
    """How ``curve``'s scale along itself stretches it, or None where it has none: (k-1,) the factor
    of each segment (the mean of the spread factor over it) and (k,) the factor at each control
    point (docs/math.md, Scale along the curve)."""
    if not curve.scales_along:
        return None
    log_u, n = np.log(curve.scale[:, 2]), curve.n_points
    at_points = np.exp(interpolate_values(log_u, curve.scale_spread, n, np.arange(n) / (n - 1)))
    return segment_means(log_u, curve.scale_spread, n), at_points


def hanging_by_end(curves: list[Curve], links) -> set[int]:
    """Ids of the curves scaled along the curve that hang from a parent by their last control point:
    they scale along about that joint, not about their start (docs/math.md, Scale along the curve)."""
    along = {c.id for c in curves if c.scales_along}
    if not along or not links:
        return set()
    return {a.child for a in attachments({c.id: c for c in curves}, links)
            if a.child in along and a.child_end == "end"}


class Deformer:
    """Deforms one rest mesh by a set of curves.

    Parameters
    ----------
    mesh : the rest mesh.
    constraint_lookup : callable name -> Constraint component, for curves
        that carry constraints.
    """

    def __init__(self, mesh: Mesh, constraint_lookup: Callable | None = None):
        self.mesh = mesh
        self._lookup = constraint_lookup
        self._setups: dict[int, _Setup] = {}
        self._previous: dict[int, _Setup] = {}  # a curve's binding before its current one (oldest first)
        self._poses: dict[int, _Pose] = {}
        self._owner_key = None
        self._owner = None
        self._result_key = None
        self._result = None
        self._blends: dict = {}
        self._blend_memo: list = []  # [(key, blends)], newest first
        self._seams: dict = {}
        self._seam_directions: dict = {}
        self._blend_cache: dict = {}
        self._geometries: dict = {}  # curve id -> (its posed_at values, the mesh as it was bound)
        self._held_turns: dict = {}  # curve id -> (its held offsets, the rotations they stand for)
        self._world: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._current: dict[int, Curve] = {}  # the curves of the last positions(), to bind on demand
        self.scheme_lookup: Callable | None = None
        self._sum: PoseSum | None = None
        self._transported: dict = {}  # curve id -> (rest frames, (control points' bytes, constraints), frames)
        self._direction_sum: tuple | None = None  # (rest directions, the PoseSum of their carried values)
        self._world_key = None
        self._attachments: tuple | None = None  # ((links, (curve id, points) each), their attachments)
        # curve id -> ((its twist and scale arrays, frames' t, roll), their values there, whether they turn or scale)
        self._twists: dict = {}
        self._own_maps: dict = {}  # (parent id, frame) -> (rest frames, frames, L, t) of the last call
        self._last_call = None  # ((curves, links), result) of the last call
        self._finite = None  # (a result, whether every coordinate of it is finite) when known from its inputs

    # -- setup ---------------------------------------------------------------

    def _constraints(self, curve: Curve):
        if not curve.constraints or self._lookup is None:
            return []
        return [(self._lookup(name), dict(params)) for name, params in curve.constraints]

    def tangents(self, curve: Curve, points: np.ndarray) -> np.ndarray:
        """(k, 3) Hermite tangents of the curve through ``points`` after constraints."""
        tangents = catmull_rom_tangents(points)
        for constraint, params in self._constraints(curve):
            reshape = getattr(constraint, "tangents", None)
            if reshape is not None:
                tangents = reshape(points, tangents, **params)
        return tangents

    def owners(self, curves: list[Curve]) -> np.ndarray:
        """(n,) id of the curve owning each vertex (-1 for none): the latest ROI wins."""
        key = tuple((c.id, c.region) for c in curves)
        old = self._owner_key

        def flat(pairs):
            return tuple(x for pair in pairs for x in pair)

        if old is None or not _same(flat(key), flat(old)):
            ids = [c.id for c in curves]
            if old is not None and len(key) > len(old) and ids == sorted(ids) \
                    and _same(flat(key[:len(old)]), flat(old)) and (not old or ids[len(old)] > old[-1][0]):
                # curves added after the last ones (a new curve): the later ROIs win on the old owners
                owner = self._owner.copy()
                added = curves[len(old):]
            else:
                owner = np.full(self.mesh.n_vertices, -1, dtype=np.int64)
                added = sorted(curves, key=lambda c: c.id)
            for c in added:
                owner[c.region == 1] = c.id
            self._owner_key, self._owner = key, owner
        return self._owner

    def blends(self, curves: list[Curve], links, owner: np.ndarray) -> dict:
        """Carried sets and end weights of every curve (cached on links and rest data: the last two,
        as a link is tried on the pose before it is made)."""
        key = (self._owner_key, frozenset(links),
               tuple(x for c in curves for x in (c.id, c.blend, c.rest_control_points, c.region)))
        for i, (old, blends) in enumerate(self._blend_memo):
            if key[0] is old[0] and key[1] == old[1] and _same(key[2], old[2]):
                break
        else:
            blends = {} if not links else compute_blends(
                self.mesh, {c.id: c for c in curves}, links, owner, self.scheme_lookup, self._blend_cache,
                self.geometry)
            i = None
        if i is not None:
            del self._blend_memo[i]
        self._blend_memo.insert(0, (key, blends))
        del self._blend_memo[2:]
        self._blends = blends
        return blends

    def setup(self, curve: Curve, owner: np.ndarray, carried: tuple = ()) -> _Setup:
        """Rest frames and binding of ``curve`` (cached)."""
        shaping = tuple((n, p) for n, p in curve.constraints
                        if getattr(self._lookup(n) if self._lookup else None, "tangents", None) is not None)
        refs = (curve.rest_control_points, curve.region, curve.n_frames, shaping,
                None if curve.posed_at is None else curve.posed_at[1],
                tuple(k for k, _ in carried), *(idx for _, idx in carried))
        # FIXED (3) vertices fall in the identity group: neither ROI nor a side.
        current = self._setups.get(curve.id)
        owned = None
        for cached in (current, self._previous.get(curve.id)):
            if cached is None:
                continue
            fits, owned = self._fits(cached, curve, refs, owner, owned)
            if fits:
                if cached is not current:  # back to the binding before (a link tried and undone, an undo)
                    self._keep_previous(curve.id, current)
                    self._setups[curve.id] = cached
                    self._poses.pop(curve.id, None)
                return cached
        if owned is None:
            owned = (curve.region == 1) & (owner == curve.id)
        rest_pts = curve.rest_control_points
        vertices = self.bind_positions(curve, carried)
        # The same rest points, frame count and shaping constraints: the same rest frames, and the
        # binding before is a start (what changed is which vertices it owns or carries; the rows
        # that keep their group and position keep their features, the same bits as from scratch).
        base = next((c for c in (current, self._previous.get(curve.id))
                     if c is not None and c.refs[0] is refs[0] and _same(c.refs[2:4], refs[2:4])), None)
        if base is not None:
            rest = base.rest
            binding = bind_vertices(vertices, rest, np.flatnonzero(owned), curve.start_side, curve.end_side, carried,
                                    previous=(base.binding, base.vertices, base.owned))
        else:
            rest = rest_frames(rest_pts, self.tangents(curve, rest_pts), curve.n_frames)
            binding = bind_vertices(vertices, rest, np.flatnonzero(owned), curve.start_side, curve.end_side,
                                    carried)
        setup = _Setup(refs, self._owner_key, owned, rest, binding, vertices=vertices)
        self._keep_previous(curve.id, current)
        self._setups[curve.id] = setup
        self._poses.pop(curve.id, None)
        return setup

    def _fits(self, cached: _Setup, curve: Curve, refs: tuple, owner: np.ndarray, owned):
        """(True if ``cached`` is the binding ``refs`` and ``owner`` ask for, the owned mask if computed)."""
        fixed = 5  # refs before the carried sets
        if not _same(cached.refs, refs):
            if _same(cached.refs[:fixed], refs[:fixed]) and len(cached.refs) == len(refs) \
                    and all(np.array_equal(a, b) for a, b in zip(cached.refs[fixed:], refs[fixed:])):
                cached.refs = refs  # new blends carry the same vertices (a link elsewhere): no rebinding
            else:
                return False, owned
        if cached.owner_key is self._owner_key:
            return True, owned
        if owned is None:
            owned = (curve.region == 1) & (owner == curve.id)
        if np.array_equal(owned, cached.owned):
            cached.owner_key = self._owner_key
            return True, owned
        return False, owned

    def _keep_previous(self, curve_id: int, setup: _Setup | None) -> None:
        """Keep the binding a curve had before its newest one (the last ``KEPT_SETUPS`` of them)."""
        self._previous.pop(curve_id, None)
        if setup is not None:
            self._previous[curve_id] = setup
            while len(self._previous) > KEPT_SETUPS:
                del self._previous[next(iter(self._previous))]

    def geometry(self, curve: Curve) -> Mesh:
        """The mesh as ``curve`` was bound: the rest mesh, or the pose it was made on (cached)."""
        if curve.posed_at is None:
            return self.mesh
        cache = self._geometries
        hit = cache.get(curve.id)
        if hit is None or hit[0] is not curve.posed_at[1]:
            indices, positions = curve.posed_at
            vertices = np.array(self.mesh.vertices)
            vertices[indices] = positions
            hit = (curve.posed_at[1], self.mesh.with_vertices(vertices))
            cache[curve.id] = hit
        return hit[1]

    def bind_positions(self, curve: Curve, carried: tuple = ()) -> np.ndarray:
        """(n, 3) the positions ``curve`` is bound to: the rest mesh's, or for a curve made on a
        posed figure the pose it was made on (``curve.posed_at``). The vertices its frames carry
        for its children are bound at rest either way: a child's displacement is turned by the
        carrying frame and added to rest (``world = L (rest + own) + t``), so they must be too."""
        rest = self.mesh.vertices
        if curve.posed_at is None:
            return rest
        vertices = self.geometry(curve).vertices  # the rest mesh with posed_at put in (read-only)
        if not carried:
            return vertices
        vertices = np.array(vertices)
        for _, idx in carried:
            vertices[idx] = rest[idx]
        vertices.flags.writeable = False
        return vertices

    # -- per frame -----------------------------------------------------------

    def frames(self, curve: Curve, rest: FrameField, anchor_end: bool = False) -> FrameField:
        """Current frames of ``curve``: through its control points stretched along the curve (about
        its first point, or its last with ``anchor_end``), transported, rolled, twisted, scaled
        (across, and along: ``FrameField.along``), constrained."""
        pts = curve.control_points
        stretch = along_stretch(curve)
        if stretch is None and (pts is curve.rest_control_points or np.array_equal(pts, curve.rest_control_points)):
            frames = rest  # exactly: an unedited curve displaces by exactly zero
        elif stretch is None:
            frames = self._transported_frames(curve, rest)
        else:  # each segment's chord times its factor, each tangent times its point's: a segment whose
            # factors are all 1 keeps its shape, bit for bit
            tangents = self.tangents(curve, pts) * stretch[1][:, None]
            frames = transported_frames(stretch_polygon(pts, stretch[0], anchor_end), tangents, rest)
        n = curve.n_points
        # a control point's drag keeps the twist and scale arrays: their values along the curve too
        fields = (curve.twist, curve.twist_spread, curve.scale, curve.scale_spread, frames.t, curve.roll)
        found = self._twists.get(curve.id)
        if found is None or found[0][5] != curve.roll or not all(a is b for a, b in zip(found[0][:5], fields)):
            log_scale = np.log(curve.scale)
            scales = [np.exp(interpolate_values(log_scale[:, i], curve.scale_spread, n, frames.t))
                      for i in range(3 if stretch is not None else 2)]  # v, w (and u: along the curve)
            values = [curve.roll + interpolate_values(curve.twist, curve.twist_spread, n, frames.t), *scales]
            for v in values:
                v.flags.writeable = False
            turns = bool(values[0].any()) or not all(np.all(s == 1) for s in scales[:2])
            self._twists[curve.id] = found = (fields, values, turns)
        (angles, sv, sw, *stretched), turns = found[1], found[2]
        if turns:  # (twist_and_scale's own test of the values, once per twist and scale arrays)
            frames = twist_and_scale(frames, angles, sv, sw)
        if stretch is not None:
            frames = replace(frames, along=stretched[0])
        for constraint, params in self._constraints(curve):
            adjust = getattr(constraint, "adjust_frames", None)
            if adjust is not None:
                frames = adjust(frames, rest, self.radii(curve), **params)
        return frames

    def _transported_frames(self, curve: Curve, rest: FrameField) -> FrameField:
        """The curve's rest frames transported along its control points, before any twist or scale:
        kept for the curve's last control points, so that a joint's turn, which asks for the frames it
        will give to work out its twist (``Document.rotate_joint``), and the positions then computed
        with that twist transport them once."""
        pts = curve.control_points
        key = (pts.tobytes(), curve.constraints)
        hit = self._transported.get(curve.id)
        if hit is not None and hit[0] is rest and hit[1] == key:
            return hit[2]
        frames = transported_frames(pts, self.tangents(curve, pts), rest)
        self._transported[curve.id] = (rest, key, frames)
        return frames

    def radii(self, curve: Curve) -> np.ndarray:
        """(K,) radius of each plane's circle of influence (thesis 5.5): the largest
        distance from p_k of the bound vertices of slab k projected on pi_k."""
        setup = self._setups[curve.id]
        if setup.radii is not None:  # a per-vertex pass: once per binding, not per frame
            return setup.radii
        b = setup.binding
        K = b.n_frames
        s, e = b.bounds[1], b.bounds[K]
        rho = np.hypot(b.features[s:e, 1], b.features[s:e, 2])
        radii = np.zeros(K)
        np.maximum.at(radii, b.groups[s:e] - 1, rho)
        radii.flags.writeable = False
        setup.radii = radii
        return radii

    def pose(self, curve: Curve, setup: _Setup, anchor_end: bool = False) -> _Pose:
        """Current frames of ``curve`` (cached); its term of the sum comes with :meth:`positions`."""
        cached = self._poses.get(curve.id)
        if cached is not None and cached.curve is curve and cached.setup is setup \
                and cached.anchor_end == anchor_end:
            return cached
        pose = _Pose(curve, setup, self.frames(curve, setup.rest, anchor_end), anchor_end)
        self._poses[curve.id] = pose
        return pose

    def positions(self, curves: list[Curve], links=frozenset()) -> np.ndarray:
        """(n, 3) deformed positions for these curves and links (a cached, read-only array)."""
        call = (tuple(curves), links)
        last = self._last_call
        if last is not None and last[0][1] == links and len(last[0][0]) == len(curves) \
                and all(a is b for a, b in zip(last[0][0], call[0])):
            return last[1]  # the same curve objects (immutable) and links: a document asks often per event
        curves = sorted(curves, key=lambda c: c.id)
        rest = self.mesh.vertices
        if not curves:
            return rest
        owner = self.owners(curves)
        for cid in list(self._setups):
            if cid not in {c.id for c in curves}:
                self._keep_previous(cid, self._setups.pop(cid))  # a redo finds it again
                self._poses.pop(cid, None)
        blends = self.blends(curves, links, owner)
        none = _NO_BLEND
        self._current = {c.id: c for c in curves}
        # A curve at rest, unlinked and unconstrained displaces nothing: its set-up (a binding over
        # every vertex, 52 bytes each) waits until it is edited or asked for (_bound).
        linked = {j[0] for link in links for j in link}
        by_end = hanging_by_end(curves, links)
        poses = [self.pose(c, self.setup(c, owner, blends.get(c.id, none).carried), c.id in by_end)
                 if c.id in self._setups or c.id in linked or c.constraints or c.is_edited else None
                 for c in curves]
        weights = [blends.get(c.id, none).weights for c in curves]
        world_key = (links, tuple(poses))
        if self._world_key is None or not (world_key[0] == self._world_key[0]
                                           and _same(world_key[1], self._world_key[1])):
            self._world = self._world_maps(curves, links, {c.id: p for c, p in zip(curves, poses)})
            self._world_key = world_key
        turns = [self._world.get(c.id, (None,))[0] for c in curves]
        key = tuple(poses) + tuple(weights) + tuple(None if L is None else L.tobytes() for L in turns) \
            + tuple(None if c.held is None else c.held[1] for c in curves)
        if self._result_key is not None and _same(key, self._result_key):
            self._last_call = (call, self._result)
            return self._result
        terms, seams = [], []
        for c, p, w, L in zip(curves, poses, weights, turns):  # id order: the sum is a function of the state
            if p is None or p.frames is self._setups[c.id].rest:
                continue  # an unedited curve displaces nothing, exactly
            terms.append(self._term(c, p, w, L))
            seam = self.seam(c, blends.get(c.id, none), p, L)
            if seam is not None:
                seams.append(seam)
        terms += seams  # a parent's share on its children's joint seams, after every curve's own term
        additions = [(c.held[0], c.held[1] if L is None else c.held[1] @ L.T)  # what curves made on a posed
                     for c, L in zip(curves, turns) if c.held is not None]   # figure keep of that pose
        if not terms and not additions:
            summed, finite = rest, True  # a mesh's vertices are finite (Mesh checks them)
        else:
            if self._sum is None:
                self._sum = PoseSum(rest)
            summed = self._sum.positions(terms, additions)
            finite = self._sum.finite
        result = self._adjust_positions(curves, poses, summed)
        self._finite = (result, finite) if result is summed else None  # a constraint's result: checked on demand
        self._result_key, self._result = key, result
        self._last_call = (call, result)
        return result

    def is_finite(self, positions: np.ndarray) -> bool:
        """Whether every coordinate of ``positions`` is finite: known from the sum's inputs for the
        array :meth:`positions` last returned (no pass over the mesh per event), checked otherwise."""
        known = self._finite
        if known is not None and positions is known[0]:
            return known[1]
        return bool(np.isfinite(positions).all())

    def _adjust_positions(self, curves: list[Curve], poses: list[_Pose], result: np.ndarray) -> np.ndarray:
        """``result`` after the ``adjust_positions`` of every posed curve's constraints, in curve-id order
        (a function of the state, like the sum)."""
        for c, pose in zip(curves, poses):
            if pose is None or pose.frames is self._setups[c.id].rest:
                continue
            setup = self._setups[c.id]
            for constraint, params in self._constraints(c):
                adjust = getattr(constraint, "adjust_positions", None)
                if adjust is None:
                    continue
                found = self._world.get(c.id)
                world = (np.eye(3), np.zeros(3)) if found is None else found
                joints = np.array([frame_index(c, i) for i in range(c.n_points)], dtype=np.int64)
                posed = PosedCurve(c, setup.binding, setup.vertices, setup.rest, pose.frames, world,
                                   self.radii(c), joints)
                result = adjust(result, posed, **params)
        if not result.flags.writeable:
            return result
        result.flags.writeable = False
        return result

    def _term(self, curve: Curve, pose: _Pose, weights, turn) -> Term:
        """The curve's term of the sum: its support (cached on its binding, weights and influence), its
        matrix changes (cached on its pose) and its world map's turn (a child's; None for a root)."""
        setup = self._setups[curve.id]
        support = setup.support
        if support is None or support[0] is not weights or support[1] is not curve.influence:
            setup.support = support = (weights, curve.influence, restrict(setup.binding, weights, curve.influence))
        if pose.delta is None:
            pose.delta = matrix_change(setup.binding, self._matrices(pose))
        pose.turn = None if turn is None else turn.tobytes()
        pose.weights = weights
        return Term(curve.id, support[2], pose.delta, turn)

    @staticmethod
    def _matrices(pose: _Pose) -> np.ndarray:
        """(G, 7, 3) the group matrices of the pose's frames, with its binding's carried groups (cached)."""
        if pose.matrices is None:
            pose.matrices = group_matrices(pose.frames, pose.setup.binding.carried_frames)
        return pose.matrices

    def directions(self, curves: list[Curve], rest_directions: np.ndarray, links=frozenset()) -> np.ndarray:
        """(n, 3) float32 rest directions carried through the current deformation.

        Each vertex's ``d`` becomes ``J d``, the derivative of its deformed
        position along d (blend weights held fixed), summed over curves like
        the displacements and through the same per-group products: what
        shading normals need during a drag without recomputing them from the
        triangles. Not renormalised. Curves without an edit leave d exactly;
        pass the same ``rest_directions`` array each time (its derivative
        features are cached per binding, the result per pose).
        """
        self.positions(curves, links)
        found = self._direction_sum
        if found is None or found[0] is not rest_directions:
            found = self._direction_sum = (rest_directions, PoseSum(np.asarray(rest_directions, dtype=np.float64)))
        blends = self._blends if links else {}
        terms, seams = [], []
        for c in sorted(curves, key=lambda c: c.id):  # the order of the positions' sum
            pose = self._poses.get(c.id)
            if pose is None or pose.frames is self._setups[c.id].rest:
                continue  # at rest: J = I
            L = self._world.get(c.id, (None,))[0]
            terms.append(Term(c.id, self._direction_support(self._setups[c.id], rest_directions), pose.delta, L))
            seam = self._seam_directions_term(c, blends.get(c.id), rest_directions, L)
            if seam is not None:
                seams.append(seam)
        additions = []
        for c in curves:  # what curves made on a posed figure keep of that pose's turn of each vertex
            if c.held is not None:
                idx = c.held[0]
                d = np.asarray(rest_directions, dtype=np.float32)[idx]
                turned = (np.einsum("mij,mj->mi", self.held_rotations(c), d) - d).astype(np.float64)
                L = self._world.get(c.id, (None,))[0]
                additions.append((idx, turned if L is None else turned @ L.T))
        if not terms and not additions:
            return np.array(rest_directions, dtype=np.float32)
        return found[1].positions(terms + seams, additions).astype(np.float32)

    def _direction_support(self, setup: _Setup, rest_directions: np.ndarray) -> Support:
        """The support of the curve's last term with its rows' direction features (cached)."""
        weights, influence, support = setup.support
        cached = setup.direction_support
        if cached is None or cached[0] is not rest_directions or cached[1] is not support:
            moved = replace(setup.binding, features=self._direction_features(setup, rest_directions))
            cached = setup.direction_support = (rest_directions, support, restrict(moved, weights, influence))
        return cached[2]

    def _seam_directions_term(self, curve: Curve, blend: CurveBlend | None, rest_directions: np.ndarray,
                              turn) -> Term | None:
        """The directions' term of the curve's share on its children's joint seams, or None."""
        cached = self._seams.get(curve.id)
        if blend is None or blend.seam is None or cached is None:
            return None
        _, rest, binding, support, last = cached
        key = self._seam_directions.get(curve.id)
        if key is None or key[0] is not support or key[1] is not rest_directions:
            feats = direction_features(binding, rest, np.asarray(rest_directions)[blend.seam])
            local = restrict(replace(binding, features=feats), blend.seam_share, None)
            key = (support, rest_directions, replace(local, vertices=blend.seam[local.vertices]))
            self._seam_directions[curve.id] = key  # setup: once per seam binding
        return Term(curve.id, key[2], last[1], turn)

    def held_rotations(self, curve: Curve) -> np.ndarray:
        """(b, 3, 3) float32 how the pose a curve was made on turned each vertex it holds (fitted to
        the vertex's ring, rest to pose; cached): what its held offsets do to directions."""
        hit = self._held_turns.get(curve.id)
        if hit is None or hit[0] is not curve.held[1]:
            turns = fitted_rotations(self.mesh.vertex_adjacency, self.mesh.vertices, self.geometry(curve).vertices,
                                     curve.held[0]).astype(np.float32)
            hit = (curve.held[1], turns)
            self._held_turns[curve.id] = hit
        return hit[1]

    def prepare_directions(self, curves: list[Curve], rest_directions: np.ndarray, links=frozenset()) -> None:
        """Bind the curves and build their derivative features now (once per binding), so
        the first :meth:`directions` of a drag costs no more than the next ones."""
        self.positions(curves, links)
        for c in curves:
            self._direction_features(self._bound(c.id), rest_directions)

    @staticmethod
    def _direction_features(setup: _Setup, rest_directions: np.ndarray) -> np.ndarray:
        if setup.directions is None or setup.directions[0] is not rest_directions:
            setup.directions = (rest_directions, direction_features(setup.binding, setup.rest, rest_directions))
        return setup.directions[1]

    def seam(self, curve: Curve, blend: CurveBlend, pose: _Pose, turn) -> Term | None:
        """The term of the parent's slab deformation on its children's joint seams (weighted by the
        seam's share, turned by the curve's world map like its own term), or None without a seam."""
        if blend.seam is None:
            return None
        rest = self._setups[curve.id].rest
        cached = self._seams.get(curve.id)
        if cached is None or cached[0] is not blend or cached[1] is not rest:
            empty = np.zeros(0, dtype=np.int64)
            binding = bind_vertices(self._setups[curve.id].vertices[blend.seam], rest, np.arange(blend.seam.size),
                                    empty, empty)
            local = restrict(binding, blend.seam_share, None)  # rows over the seam's own numbering
            support = replace(local, vertices=blend.seam[local.vertices])
            cached = (blend, rest, binding, support, None)
        blend_, rest_, binding, support, last = cached
        if last is None or last[0] is not pose.frames:
            # the seam's groups are the curve's first K + 2 (no carried ones): the same matrices
            last = (pose.frames, matrix_change(binding, self._matrices(pose)[:rest.n_frames + 2]))
            cached = (blend_, rest_, binding, support, last)
        self._seams[curve.id] = cached
        return Term(curve.id, support, last[1], turn)

    def _bound(self, curve_id: int) -> _Setup:
        """The set-up of a curve of the last :meth:`positions`, built now if it waited (a curve at rest)."""
        if curve_id not in self._setups or curve_id not in self._poses:
            curve = self._current[curve_id]
            carried = self._blends.get(curve_id, _NO_BLEND).carried if self._blends else ()
            self.pose(curve, self.setup(curve, self._owner, carried))
        return self._setups[curve_id]

    def frame_field(self, curve: Curve) -> FrameField:
        """The current frame field of a curve of the last :meth:`positions`."""
        self._bound(curve.id)
        return self._poses[curve.id].frames

    def rest_frame_field(self, curve_id: int) -> FrameField:
        """The rest frame field of a curve of the last :meth:`positions`."""
        return self._bound(curve_id).rest

    def binding(self, curve_id: int) -> Binding:
        """The binding of a curve of the last :meth:`positions`."""
        return self._bound(curve_id).binding

    def blend(self, curve_id: int) -> CurveBlend | None:
        """What the links give a curve (carried sets, end weights), or None if it has no links."""
        return self._blends.get(curve_id)

    def _world_maps(self, curves: list[Curve], links, poses: dict) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """(L, t) of every child curve: the affine map ``y -> L y + t`` from its own space to the world.

        A child's space is the one its parent's frame at the joint carries:
        the map of that frame from rest to now, composed with the parent's own
        map. Curves without a parent are in the world already (no entry).
        """
        if not links:
            return {}
        by_id = {c.id: c for c in curves}
        shape = (links, tuple((c.id, c.n_points) for c in curves))  # all the attachments depend on
        if self._attachments is None or self._attachments[0] != shape:
            self._attachments = (shape, attachments(by_id, links))
        parent: dict = {}
        for a in self._attachments[1]:
            parent.setdefault(a.child, a)  # a curve linked to two parents hangs from the first, as it is carried
        world: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        last, maps = self._own_maps, {}

        def own_map(a) -> tuple[np.ndarray, np.ndarray]:
            """The motion of the parent's frame at the joint of attachment ``a``, rest to now (kept while
            the parent's frames stand: a root's drag turns its children, not its grandchildren's joints)."""
            rest, now = self._setups[a.parent].rest, poses[a.parent].frames
            if now is rest:  # an unedited parent carries exactly nothing
                return np.eye(3), np.zeros(3)
            k = frame_index(by_id[a.parent], a.parent_index)
            found = last.get((a.parent, k))
            if found is None or found[0] is not rest or found[1] is not now:
                before = np.stack([rest.u[k], rest.v[k], rest.w[k]], axis=1)
                after = np.stack([now.u_axis[k], now.v[k], now.w[k]], axis=1)
                L = after @ before.T
                found = (rest, now, L, now.positions[k] - L @ rest.positions[k])
            maps[(a.parent, k)] = found
            return found[2], found[3]

        for top in parent:
            chain = []  # top, its parent, ... up to a resolved curve or a root (a cycle stops at its length)
            cid = top
            while cid in parent and cid not in world and len(chain) <= len(by_id):
                chain.append(cid)
                cid = parent[cid].parent
            up = world.get(cid)
            for cid in reversed(chain):  # from the root's side down
                L, t = own_map(parent[cid])
                if up is not None:
                    L, t = up[0] @ L, up[0] @ t + up[1]
                world[cid] = up = (L, t)
        self._own_maps = maps
        return world

    def world_map(self, curve_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(L (3, 3), t (3,)) taking a curve's own space (its control points, frames) to the world.

        The identity for a curve without a parent; for a child, the motion of
        its parent's frame at the joint, composed up the chain. Valid after
        :meth:`positions`.
        """
        found = self._world.get(curve_id)
        return (np.eye(3), np.zeros(3)) if found is None else (found[0].copy(), found[1].copy())
