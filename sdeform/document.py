"""The Document: a rest mesh, its curves and the history that edits them."""

from __future__ import annotations

import logging
import time
import weakref
from contextlib import contextmanager
from typing import Any, Iterable, Mapping

import numpy as np

from .animation import export_animation
from .commands import (AddHandle, DeleteCurve, DeleteKey, EditCurve, MoveKey, SetKey, SetLinks, freeze_params,
                       merge_curve_data, sum_offsets)
from .deformer import Deformer, along_stretch, hanging_by_end
from .errors import CommandError, HandleError, KeyframeError, MeshError, PluginError, SdeformError
from .curves import catmull_rom_tangents
from .frames import (DEFAULT_FRAMES, FrameField, adaptive_frame_count, cross3, rotate_onto, sample_curve,
                     stretch_polygon, unstretch_polygon)
from .blending import frame_index
from .history import Command, CommandStack
from .io import posed_mesh, write_mesh
from .keyframes import Pose, pose_at
from .mesh import Mesh, differing_rows
from .pluginmanager import call_observers, components_of, default_plugin_manager, get_plugin_manager
from .session_writer import save_session
from .skeleton import SCALE_COLUMNS, Curve, attachments, normalise_link
from .state import DocumentState
from .protocols import ROI, HandleSpec
from .validation import (LIMITS, MAX_ID, MIN_KEY_GAP, check_drag, check_id, check_label, check_mesh_scale,
                         check_n_frames, check_number, check_state, check_time, check_transition,
                         component_culprit, plugin_failure)

log = logging.getLogger(__name__)


def _as_point(value, what: str) -> np.ndarray:
    if isinstance(value, (str, bytes, dict)):
        raise CommandError(f"{what} must be 3 numbers, got {value!r}")
    try:
        p = np.asarray(value, dtype=np.float64).reshape(3)
    except (TypeError, ValueError, OverflowError):
        raise CommandError(f"{what} must be 3 numbers, got {value!r}") from None
    if np.asarray(value).dtype.kind not in "iuf":
        raise CommandError(f"{what} must be 3 numbers, got {value!r}")
    if not np.isfinite(p).all():
        raise CommandError(f"{what} must be finite, got {p.tolist()}")
    return p


#: Edges the adaptive frame count measures at most (every k-th of the mesh's, in their order).
EDGE_SAMPLE = 16384


class Document:
    """The only mutable object: a rest mesh, its curves and their history.

    Every change is a command on ``self.history``, so every change can be
    undone, redone and saved. ``positions`` is a pure function of the rest
    mesh and the state; undo returns bit-identical positions.

    Parameters
    ----------
    mesh : the rest mesh.
    plugins : extra plugin objects to register besides the entry points
        (the Document then has a plugin manager of its own).
    plugin_manager : a ready manager to use instead (default: the process's
        manager of the installed plugins, :func:`sdeform.default_plugin_manager`).
    n_frames : frames per new curve (K); None (the default) derives each new curve's count from the
        triangles under it (:func:`sdeform.frames.adaptive_frame_count`).
    """

    def __init__(self, mesh: Mesh, plugins: Iterable[Any] = (), plugin_manager=None,
                 n_frames: int | None = None):
        if not isinstance(mesh, Mesh):
            raise MeshError(f"Document needs a sdeform.Mesh, got {type(mesh).__name__}")
        try:
            check_mesh_scale(mesh)
        except CommandError as exc:
            raise MeshError(str(exc)) from None
        n_frames = None if n_frames is None else check_n_frames(n_frames)
        self.mesh = mesh
        plugins = list(plugins)
        if plugin_manager is None:
            plugin_manager = get_plugin_manager(plugins) if plugins else default_plugin_manager()
        self.plugin_manager = plugin_manager
        self.components = components_of(self.plugin_manager)
        self.n_frames = n_frames
        self._state = DocumentState(mesh.n_vertices)
        self.version = 0
        self._running = False  # inside _run: the document refuses re-entrant changes
        self._bounds = mesh.bounding_sphere
        # The history reaches the document through a weak reference: no cycle, so a document
        # nobody holds is freed at once (its arrays can be hundreds of MB), not at the next full
        # collection of Python's cycle collector.
        run = weakref.WeakMethod(self._run)
        self.history = CommandStack(lambda command, direction: run()(command, direction))
        self._posed = None  # (positions, the mesh posed there) for handle sources, while the pose stands
        self.deformer = Deformer(mesh, self.components.constraints.get)
        self.deformer.scheme_lookup = self.components.blend_schemes.get

    # -- state ---------------------------------------------------------------

    @property
    def state(self) -> DocumentState:
        """The current state (curves, links, next id): an immutable value, safe to keep."""
        return self._state

    def restore(self, state: DocumentState) -> None:
        """Make ``state`` the current state without recording a command.

        For tools that rebuild a document (reopening a session replays its
        history into a state, then restores it). Not undoable: the history
        is left as it is, so pair it with ``history.reset``. Positions are
        computed on their next use.
        """
        if not isinstance(state, DocumentState):
            raise CommandError(f"restore needs a DocumentState, got {type(state).__name__}")
        if state.n_vertices != self.mesh.n_vertices:
            raise CommandError(f"the state is for a mesh of {state.n_vertices} vertices, "
                               f"this document's has {self.mesh.n_vertices}")
        if self._running or self.history.in_macro:
            raise CommandError("cannot restore a state while a command or a grouped edit runs")
        check_state(state, self._bounds, self.components)
        self._state = state
        self.version += 1

    @property
    def curves(self) -> Mapping[int, Curve]:
        """Curves by id, in id order (a read-only view)."""
        return self._state.curves

    @property
    def positions(self) -> np.ndarray:
        """(n, 3) float64 deformed vertex positions (read-only)."""
        return self.deformer.positions(list(self._state.curves.values()), self._state.links)

    @property
    def links(self) -> frozenset:
        """Links as pairs ((curve id, index), (curve id, index)), smaller first."""
        return self._state.links

    def frame_field(self, curve_id: int):
        """The current FrameField of a curve, where it is posed (a child's carried by its parents).

        For a child curve the positions and axes are mapped by
        :meth:`world_map`; its own frames, in its own space, are what the
        deformer and constraints work with.
        """
        curve = self.curve(curve_id)
        self.positions
        own = self.deformer.frame_field(curve)
        L, t = self.deformer.world_map(curve.id)
        if np.array_equal(L, np.eye(3)) and not t.any():
            return own
        return FrameField(own.t, own.positions @ L.T + t, own.u @ L.T, own.v @ L.T, own.w @ L.T, own.along)

    def world_map(self, curve_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(L (3, 3), t (3,)): where a curve's own space is in the world, ``world = L @ own + t``.

        A curve's control points are stored in its own space: the world for a
        curve without a parent, and for a child the space its parent's frame
        at the joint carries (composed up the chain of parents), so a child
        keeps its pose relative to its parent like a bone. The identity for
        a curve with no parent.
        """
        curve = self.curve(curve_id)
        self.positions
        return self.deformer.world_map(curve.id)

    def carried_directions(self, rest_directions: np.ndarray) -> np.ndarray:
        """(n, 3) float32 per-vertex rest directions carried through the current pose.

        Each direction d at a vertex becomes J d, the derivative of the
        vertex's deformed position along d (blend weights held fixed): shading
        normals for a live view without recomputing them from the triangles
        (not renormalised). Pass the same array on every call: its per-binding
        features are cached (see :meth:`Deformer.directions`).
        """
        return self.deformer.directions(list(self._state.curves.values()), rest_directions, self._state.links)

    def prepare_directions(self, rest_directions: np.ndarray) -> None:
        """Bind every curve and build its direction features for ``rest_directions`` now."""
        self.deformer.prepare_directions(list(self._state.curves.values()), rest_directions, self._state.links)

    def blend_weights(self, curve_id: int) -> np.ndarray:
        """(n,) float64 share of a curve's motion each vertex takes (thesis figure 5.8).

        1 on the vertices it owns and on the sides of unlinked ends, the blend
        scheme's weight on the sides of linked ends, the joint share on the
        children it carries, 0 where it has no effect.
        """
        curve = self.curve(curve_id)
        self.positions
        b = self.deformer.binding(curve.id)
        moved = np.ones(self.mesh.n_vertices)
        moved[b.order[b.bounds[b.identity_group]:b.bounds[b.identity_group + 1]]] = 0.0
        blend = self.deformer.blend(curve.id)
        if blend is not None and blend.weights is not None:
            moved *= blend.weights
        if curve.influence is not None:
            moved *= curve.influence
        return moved

    def posed_control_points(self, curve_id: int) -> np.ndarray:
        """(k, 3) where a curve's control points are in the posed figure: drawn, picked and
        dragged there. A child's own control points carried by its parents (:meth:`world_map`),
        stretched by the curve's scale along itself (docs/math.md, Scale along the curve)."""
        curve = self.curve(curve_id)
        L, t = self.world_map(curve_id)
        points, stretch = curve.control_points, along_stretch(curve)
        if stretch is not None:
            points = stretch_polygon(points, stretch[0], self._anchored_at_end(curve))
        return points @ L.T + t

    def _anchored_at_end(self, curve: Curve) -> bool:
        return curve.id in hanging_by_end(list(self._state.curves.values()), self._state.links)

    def _own_points(self, curve: Curve, posed_points: np.ndarray, indices) -> np.ndarray:
        """(k, 3) the curve's own control points that put ``indices`` at ``posed_points`` in the posed
        figure and leave its other control points where they are seen (the inverse of
        :meth:`posed_control_points`)."""
        L, t = self.world_map(curve.id)
        identity = np.array_equal(L, np.eye(3)) and not t.any()
        points, stretch = np.array(curve.control_points), along_stretch(curve)
        if stretch is None:
            points[indices] = posed_points if identity else np.linalg.solve(L, (posed_points - t).T).T
            return points
        posed = self.posed_control_points(curve.id)
        posed[indices] = posed_points
        own = posed if identity else np.linalg.solve(L, (posed - t).T).T
        at_end = self._anchored_at_end(curve)
        own = unstretch_polygon(own, stretch[0], at_end)
        moved = np.asarray(indices, dtype=np.int64).reshape(-1)
        if moved.size:  # the points on the anchor's side of every moved one keep their bits
            keep = slice(moved.max() + 1, None) if at_end else slice(0, moved.min())
            own[keep] = curve.control_points[keep]
        return own

    def curve(self, curve_id) -> Curve:
        """The curve with this id; CommandError listing the ids there are."""
        return self._state.curve(check_id(curve_id))

    @property
    def can_undo(self) -> bool:
        return self.history.can_undo

    @property
    def can_redo(self) -> bool:
        return self.history.can_redo

    @property
    def is_dirty(self) -> bool:
        """True if the document changed since it was last saved or opened."""
        return not self.history.is_clean

    # -- every change goes through a command ----------------------------------

    def _run(self, command: Command, direction: str) -> None:
        """Apply or revert ``command``, deform, tell the observers: all of it or nothing.

        The history's runner, and the document's transaction: the new state
        is checked (:func:`sdeform.validation.check_transition`), deformed
        (a constraint may veto; every position must be finite) and observed;
        if any of it raises, state and version are put back and the history
        records nothing. Observers may not change the document (re-entrant
        calls are refused). When the history rolls back a failed push or
        grouped edit, observers hear an undo and their failures are logged.
        """
        if self._running:
            raise CommandError("cannot change the document while a command runs (an observer or plugin hook "
                               "called push, undo, redo or restore); change it after the command returns")
        rollback = self.history.rolling_back
        name = getattr(command, "name", "") or type(command).__name__
        before, version = self._state, self.version
        self._running = True
        try:
            try:
                after = command.revert(before) if direction == "undo" else command.apply(before)
            except Exception as exc:
                self._reraise(exc)
            if not isinstance(after, DocumentState):
                raise CommandError(f"command {name!r} returned {type(after).__name__} from "
                                   f"{'revert' if direction == 'undo' else 'apply'}, not the new DocumentState")
            check_transition(before, after, self._bounds, self.components)
            self._state = after
            try:
                positions = self.positions  # constraints may veto here; bindings are built here
            except Exception as exc:
                self._reraise(exc)
            if not self.deformer.is_finite(positions):
                raise CommandError(f"{command.label or name} would move vertices to non-finite positions")
            self.version += 1
            try:
                call_observers(self.plugin_manager, document=self, command=command, direction=direction)
            except SdeformError as exc:
                if not rollback:
                    raise
                log.warning("an observer failed while a failed edit was rolled back: %s", exc)
        except BaseException:
            self._state, self.version = before, version
            raise
        finally:
            self._running = False

    def _reraise(self, exc: Exception):
        """Raise ``exc`` as it should reach the user: a PluginError naming the plugin component whose
        code raised it, else unchanged (an SdeformError, or a bug in sdeform itself)."""
        culprit = None if isinstance(exc, SdeformError) else component_culprit(exc, self.components)
        if culprit is None:
            raise exc
        raise plugin_failure(exc, *culprit) from exc

    def push(self, command: Command) -> bool:
        """Apply a command and record it for undo; False if it changed nothing."""
        if not isinstance(command, Command):
            raise CommandError(f"push needs a sdeform.Command, got {type(command).__name__}")
        check_label(getattr(command, "label", ""), f"command {type(command).__name__} label")
        try:
            return self.history.push(command)
        except Exception as exc:
            self._reraise(exc)

    @contextmanager
    def macro(self, label: str):
        """``with doc.macro("Pose arm"):`` groups the edits inside into one undo step.

        If the block raises, its edits are rolled back and the state is the
        very one before the block (next curve id included).
        """
        label = check_label(label, "macro label")
        before = self._state
        try:
            with self.history.macro(label) as grouped:
                yield grouped
        except BaseException:
            if self._state is not before:  # reverted by value; this is the very state, next id included
                self._state = before
                self.version += 1
            raise

    def undo(self) -> Command | None:
        return self.history.undo()

    def redo(self) -> Command | None:
        return self.history.redo()

    # -- the public edits ----------------------------------------------------

    def add_handle(self, source: str, n_frames: int | None = None, **params) -> list[int]:
        """Create curves with the handle source ``source``; return their ids.

        ``params`` go to the source (e.g. ``points=`` for ``"polyline"``,
        ``stroke=`` and ``camera=`` for ``"sketch"``).
        """
        if not isinstance(source, str):
            raise HandleError(f"handle source must be a name, got {source!r}")
        K = self.n_frames if n_frames is None else check_n_frames(n_frames)  # None: each curve's own
        try:
            handle_source = self.components.handle_sources.get(source)
        except PluginError as exc:
            raise HandleError(str(exc)) from None
        started = time.perf_counter()
        before = self.positions
        posed = self._posed_mesh(before)
        try:
            specs = handle_source.create(posed, **params)
        except SdeformError:
            raise
        except TypeError as exc:  # unknown or missing parameters, or input of the wrong type
            raise HandleError(f"handle source {source!r}: {exc}") from None
        except Exception as exc:
            self._reraise(exc)
        if not isinstance(specs, (list, tuple)) or not all(isinstance(s, HandleSpec) for s in specs):
            raise PluginError(f"plugin {self.components.handle_sources.owners.get(source)!r}: handle source "
                              f"{source!r} create returned {type(specs).__name__}, not a list of HandleSpec")
        if not specs:
            raise HandleError(f"handle source {source!r} made no handle from this input")
        if self._state.next_id + len(specs) - 1 > MAX_ID:
            raise CommandError(f"curve ids are exhausted: the next id would be {self._state.next_id}, "
                               f"above {MAX_ID}")
        posed_at = None
        if posed is not self.mesh:
            moved = differing_rows(before, self.mesh.vertices)
            posed_at = (moved, before[moved])
        curves = []
        for i, spec in enumerate(specs):
            spec = spec.validate(self.mesh.n_vertices, source)
            blend = spec.params.pop("blend", ("gaussian", ()))
            curves.append(Curve.new(self._state.next_id + i, spec.control_points, spec.region, kind=spec.kind,
                                    n_frames=self._frame_count(spec) if K is None else K, source=source,
                                    blend=blend, influence=spec.influence, posed_at=posed_at))
        if posed_at is not None:
            curves[-1] = curves[-1].replace(held=self._held(curves, before))
        self.push(AddHandle(source, curves))
        log.debug("%s handle: curves %s bound in %.1f ms", source, [c.id for c in curves],
                  1e3 * (time.perf_counter() - started))
        return [c.id for c in curves]

    def _frame_count(self, spec: HandleSpec) -> int:
        """The adaptive frame count of a new curve: its rest length over the median length of the
        edges in its ROI (at rest: the binding is at rest), from every k-th edge of the mesh
        (``EDGE_SAMPLE`` of them at most)."""
        points = np.asarray(spec.control_points, dtype=np.float64)
        samples = sample_curve(points, catmull_rom_tangents(points), 4 * DEFAULT_FRAMES)[1]
        length = float(np.linalg.norm(np.diff(samples, axis=0), axis=1).sum())
        region = np.asarray(spec.region)
        edges = self.mesh.edges
        # a median needs no more; each end's column contiguous (numpy indexes by a strided array
        # several times slower: 1 ms of a whole-body stroke at 172,966 vertices)
        a, b = np.ascontiguousarray(edges[::max(1, len(edges) // EDGE_SAMPLE)].T)
        inside = (region[a] == ROI) & (region[b] == ROI)
        if not inside.any():
            return DEFAULT_FRAMES
        d = np.take(self.mesh.vertices, a[inside], axis=0) - np.take(self.mesh.vertices, b[inside], axis=0)
        return adaptive_frame_count(length, float(np.median(np.sqrt(np.einsum("ij,ij->i", d, d)))))

    def _posed_mesh(self, positions: np.ndarray) -> Mesh:
        """The mesh as posed now, for handle sources to cast strokes on and segment (the rest mesh if
        nothing moves; cached while the pose stands, so its ray-casting scene is built once)."""
        if positions is self.mesh.vertices or np.array_equal(positions, self.mesh.vertices):
            return self.mesh
        cached = self._posed
        if cached is None or cached[0] is not positions:
            cached = (positions, self.mesh.with_vertices(positions))
            self._posed = cached
        return cached[1]

    def _held(self, curves: list[Curve], before: np.ndarray) -> tuple:
        """What new curves made on a posed figure must add so that no vertex moves: ``before`` minus
        the positions with them added unedited (the vertices they take over lose their old owner's
        displacement), as ``(indices, offsets)`` where that is not zero."""
        state = self._state.with_curves(curves)
        after = self.deformer.positions(list(state.curves.values()), state.links)
        moved = differing_rows(before, after)  # finite positions: a difference is zero where they are equal
        return moved, before[moved] - after[moved]

    def delete_curve(self, curve_id: int) -> None:
        """Remove a curve and its links (one undoable step)."""
        curve = self.curve(curve_id)
        links = self._state.links
        mine = self._state.links_of(curve.id)
        if not mine:
            self.push(DeleteCurve(curve))
            return
        with self.macro(f"Delete curve {curve.id}"):
            self.push(SetLinks(links, links - mine, f"Unlink curve {curve.id}"))
            self.push(DeleteCurve(curve))

    def _joint(self, joint, what: str) -> tuple[int, int]:
        try:
            if not isinstance(joint, (tuple, list)):
                raise TypeError
            cid, index = joint
        except (TypeError, ValueError):
            raise CommandError(f"{what} must be (curve id, control point index), got {joint!r}") from None
        curve = self.curve(cid)
        return curve.id, self._index(curve, index)

    def link(self, a, b) -> bool:
        """Link control point ``a = (curve, index)`` to ``b`` (undoable).

        A link from a curve's end makes that curve a child of the other: the
        other's frame at the linked point carries it, and the blend scheme
        smooths the mesh around the joint (docs/skeletons.md).
        """
        a, b = self._joint(a, "first joint"), self._joint(b, "second joint")
        if a[0] == b[0]:
            raise CommandError(f"cannot link curve {a[0]} to itself")
        pair = normalise_link(a, b)
        links = self._state.links
        return self._relink(links | {pair}, f"Link {a} to {b}")

    def unlink(self, a, b) -> bool:
        """Remove the link between control points ``a`` and ``b`` (undoable)."""
        pair = normalise_link(self._joint(a, "first joint"), self._joint(b, "second joint"))
        links = self._state.links
        if pair not in links:
            raise CommandError(f"control points {pair[0]} and {pair[1]} are not linked")
        return self._relink(links - {pair}, f"Unlink {pair[0]} from {pair[1]}")

    def _relink(self, new_links: frozenset, label: str) -> bool:
        """Set the links, keeping every curve where it is posed (Blender's "keep offset").

        A curve whose parent changes gets a new own space (:meth:`world_map`); its control points
        are re-expressed in it, with the roll that keeps its frames, so its points and what it
        binds stay where they are seen. One undo step.
        """
        links = self._state.links
        if new_links == links:
            return False
        curves = list(self._state.curves.values())
        old_parents = {a.child: a for a in attachments(self._state.curves, links)}
        new_parents = {a.child: a for a in attachments(self._state.curves, new_links)}
        changed = [cid for cid in sorted(set(old_parents) | set(new_parents))
                   if old_parents.get(cid) != new_parents.get(cid)]
        seen = self.positions  # (the deformer's result is never changed in place: safe to keep)
        before = {cid: self.deformer.world_map(cid) for cid in changed}
        trial = self.deformer.positions(curves, new_links)
        after = {cid: self.deformer.world_map(cid) for cid in changed}
        moves = []
        for cid in changed:
            (Lb, tb), (La, ta) = before[cid], after[cid]
            if np.abs(Lb - La).max() <= 1e-12 and np.abs(tb - ta).max() <= 1e-12 * self.mesh.radius:
                continue  # the same space to rounding: nothing to keep
            # own_new = La^-1 (Lb own_old + tb - ta): the same world points in the new own space
            R_own = np.linalg.solve(La, Lb)
            t_own = np.linalg.solve(La, tb - ta)
            moves.append((cid, R_own, t_own))
        if not moves and np.array_equal(trial, seen):
            return self.push(SetLinks(links, new_links, label))  # nothing moves: one plain step
        with self.macro(label):
            self.push(SetLinks(links, new_links, label))
            for cid, R_own, t_own in moves:
                curve = self.curve(cid)
                points = curve.control_points @ R_own.T + t_own
                roll = curve.roll + _roll_correction(self, curve, R_own, points)
                self._edit(cid, f"Keep curve {cid} in place", control_points=points, roll=roll)
            if changed:  # what the new blend moved at once, the curve that changed parent holds back
                now = self.positions
                moved = differing_rows(seen, now)
                if moved.size:
                    cid = changed[0]
                    L, _ = self.world_map(cid)
                    own = np.linalg.solve(L, (seen[moved] - now[moved]).T).T
                    held = sum_offsets(self.curve(cid).held, (moved, own), self.mesh.n_vertices)
                    self._edit(cid, f"Keep curve {cid} in place", held=held)
        return True

    def merge_curves(self, a: int, b: int) -> int:
        """Join two curves that share an end into one; return the new curve's id (undoable)."""
        ca, cb = self.curve(a), self.curve(b)
        if ca.id == cb.id:
            raise CommandError(f"cannot merge curve {ca.id} with itself")
        if self._state.next_id > MAX_ID:
            raise CommandError(f"curve ids are exhausted: the next id would be {self._state.next_id}, "
                               f"above {MAX_ID}")
        links = self._state.links
        merged, remap = merge_curve_data(ca, cb, links, self._state.next_id, self.mesh.radius)
        new_links = set()
        for l in links:
            ends = [remap.get(j, j) for j in l]
            if ends[0][0] == ends[1][0]:
                continue  # the link between the two merged curves disappears
            new_links.add(normalise_link(*ends))
        with self.macro(f"Merge curves {ca.id} and {cb.id}"):
            self.push(SetLinks(links, frozenset(), "Unlink for merge"))
            self.push(DeleteCurve(cb))
            self.push(DeleteCurve(ca))
            self.push(AddHandle("merge", [merged]))
            self.push(SetLinks(frozenset(), frozenset(new_links), "Relink merged curve"))
        return merged.id

    def _edit(self, curve_id, label: str, drag=None, **new) -> bool:
        curve = self.curve(curve_id)
        old = {k: getattr(curve, k) for k in new}
        return self.push(EditCurve(curve.id, old, new, label, check_drag(drag)))

    def _index(self, curve: Curve, index) -> int:
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise CommandError(f"control point index must be an integer, got {index!r}")
        i = int(index)
        if not 0 <= i < curve.n_points:
            raise CommandError(f"curve {curve.id} has control points 0..{curve.n_points - 1}, not {index!r}")
        return i

    def move_control_points(self, curve_id: int, moves: Mapping[int, Any], drag: Any = None,
                            posed: bool = True) -> bool:
        """Move control points: ``moves`` maps index -> new (x, y, z).

        Positions are where the points are to be seen in the posed figure
        (``posed=True``, the default: a dragged point lands exactly under its
        target, whatever carries the curve), or in the curve's own space
        (``posed=False``: the values stored, as :attr:`Curve.control_points`
        holds them). The two differ only for a child curve (:meth:`world_map`).
        Calls with the same non-None ``drag`` token on the same curve merge
        into one undo step (one mouse drag).
        """
        curve = self.curve(curve_id)
        if not isinstance(moves, Mapping):
            raise CommandError(f"moves must map control point index -> new (x, y, z), got {moves!r}")
        if not isinstance(posed, bool):
            raise CommandError(f"posed must be True or False, got {posed!r}")
        drag = check_drag(drag)
        points = np.array(curve.control_points)
        targets = {self._index(curve, index): _as_point(value, f"new position of control point {index}")
                   for index, value in dict(moves).items()}
        if targets:
            indices = list(targets)
            given = np.array([targets[i] for i in indices])
            if posed:
                points = self._own_points(curve, given, indices)
            else:
                points[indices] = given
        return self._edit(curve.id, f"Move curve {curve.id}", drag, control_points=points)

    def transform_curve(self, curve_id: int, rotation, translation=(0.0, 0.0, 0.0), drag: Any = None) -> bool:
        """Move a whole handle rigidly: the mesh it binds moves by exactly this motion.

        ``rotation`` is a 3x3 rotation matrix and ``translation`` a vector,
        the motion ``x -> rotation @ x + translation`` of the posed figure.
        The curve's roll is updated so that the frames rotate with the curve
        (docs/math.md, Frames).
        """
        curve = self.curve(curve_id)
        R, t, drag = _rotation(rotation), _as_point(translation, "translation"), check_drag(drag)
        L, shift = self.world_map(curve.id)
        # The same motion in the curve's own space: L^-1 (R (L y + shift) + t - shift).
        R_own = np.linalg.solve(L, R @ L)
        t_own = np.linalg.solve(L, R @ shift + t - shift)
        if not _orthonormal(R_own):
            raise CommandError(f"curve {curve.id} is carried by a scaled parent frame: a rigid motion in the "
                               "world is not rigid in its own space; move its control points instead")
        points = curve.control_points @ R_own.T + t_own
        roll = curve.roll + _roll_correction(self, curve, R_own, points)
        return self._edit(curve.id, f"Transform curve {curve.id}", drag, control_points=points, roll=roll)

    def rotate_joint(self, curve_id: int, index: int, rotation, drag: Any = None) -> bool:
        """Turn a curve about one of its control points, as a bone turns about its joint (undoable).

        The control points after ``index`` turn rigidly by ``rotation`` (3x3,
        in the posed figure) about the posed point ``index``, so every bone
        length is kept; the curves linked beyond them, and the part of the
        mesh they carry, turn with them. At ``index`` 0 the whole curve turns
        (its frames too, see :meth:`transform_curve`). The rotation is applied
        to the current pose: a drag passes each event's increment with one
        ``drag`` token, and the steps merge into one undo step.
        """
        curve = self.curve(curve_id)
        i = self._index(curve, index)
        R, drag = _rotation(rotation), check_drag(drag)
        posed = self.posed_control_points(curve.id)
        pivot = posed[i]
        if i == 0:
            return self.transform_curve(curve.id, R, pivot - R @ pivot, drag=drag)
        turned = posed.copy()
        turned[i + 1:] = (posed[i + 1:] - pivot) @ R.T + pivot
        points = self._own_points(curve, turned[i + 1:], np.arange(i + 1, curve.n_points))
        twist = _twist_to_follow(self, curve, i, points, R)
        return self._edit(curve.id, f"Turn curve {curve.id} at point {i}", drag, control_points=points, twist=twist)

    def set_twist(self, curve_id: int, index: int, angle: float, spread: float = 1, drag: Any = None) -> bool:
        """Twist the frames at a control point by ``angle`` radians, spread over neighbours."""
        curve = self.curve(curve_id)
        i = self._index(curve, index)
        angle, spread = check_number(angle, "twist angle"), check_number(spread, "twist spread")
        if not spread > 0:
            raise CommandError(f"twist spread must be a positive number of control points, got {spread}")
        twist, spreads = np.array(curve.twist), np.array(curve.twist_spread)
        twist[i], spreads[i] = angle, spread
        return self._edit(curve.id, f"Twist curve {curve.id}", drag, twist=twist, twist_spread=spreads)

    def set_scale(self, curve_id: int, index: int, factor, spread: float = 1, axis: str = "both",
                  drag: Any = None) -> bool:
        """Scale the frames at a control point, spread over neighbours (undoable).

        ``axis``: "both" (the cross-section, v and w), "v", "w", "u" (along the curve: the
        limb gets longer, about the curve's start, or the joint it hangs from by its end) or
        "all" (u, v and w: a similarity; docs/math.md, Scale)."""
        curve = self.curve(curve_id)
        i = self._index(curve, index)
        factor, spread = check_number(factor, "scale factor"), check_number(spread, "scale spread")
        if not factor > 0:
            raise CommandError(f"scale factor must be a positive number, got {factor}")
        if not spread > 0:
            raise CommandError(f"scale spread must be a positive number of control points, got {spread}")
        columns = SCALE_COLUMNS.get(axis) if isinstance(axis, str) else None
        if columns is None:
            raise CommandError(f"scale axis must be one of {', '.join(map(repr, SCALE_COLUMNS))}, got {axis!r}")
        scale, spreads = np.array(curve.scale), np.array(curve.scale_spread)
        scale[i, columns] = factor
        spreads[i] = spread
        return self._edit(curve.id, f"Scale curve {curve.id}", drag, scale=scale, scale_spread=spreads)

    def set_constraint(self, curve_id: int, name: str, enabled: bool = True, **params) -> bool:
        """Switch a constraint on a curve on (with ``params``) or off (undoable)."""
        curve = self.curve(curve_id)
        if not isinstance(name, str):
            raise CommandError(f"constraint must be a name, got {name!r}")
        if not isinstance(enabled, bool):
            raise CommandError(f"enabled must be True or False, got {enabled!r}")
        constraint = self.components.constraints.get(name)
        entries = [(n, p) for n, p in curve.constraints if n != name]
        if enabled:
            checked = self._validated(constraint, params)
            entries.append((name, freeze_params(checked)))
        label = f"{'Enable' if enabled else 'Disable'} {name} on curve {curve.id}"
        return self._edit(curve.id, label, constraints=tuple(sorted(entries)))

    def set_blend(self, curve_id: int, scheme: str, **params) -> bool:
        """Choose the blend scheme (and its parameters) used at a curve's linked ends."""
        curve = self.curve(curve_id)
        if not isinstance(scheme, str):
            raise CommandError(f"blend scheme must be a name, got {scheme!r}")
        component = self.components.blend_schemes.get(scheme)
        checked = self._validated(component, params)
        return self._edit(curve.id, f"Blend curve {curve.id} with {scheme}", blend=(scheme, freeze_params(checked)))

    def _validated(self, component, params: dict) -> dict:
        """A component's checked parameters (its ``validate``; plugin failures named)."""
        if not hasattr(component, "validate"):
            return dict(params)
        try:
            checked = component.validate(**params)
        except TypeError as exc:
            raise CommandError(f"{component.name!r}: {exc}") from None
        except Exception as exc:
            self._reraise(exc)
        if not isinstance(checked, dict):
            raise PluginError(f"{component.name!r} validate returned {type(checked).__name__}, not a dict")
        return checked

    # -- keys: poses as time (docs/animation.md) ---------------------------------

    @property
    def keys(self) -> Mapping[float, Pose]:
        """Keyframes: time in seconds -> :class:`~sdeform.keyframes.Pose`, in time order (read-only)."""
        return self._state.keys

    def _key_near(self, time: float) -> float | None:
        """The time of the key within MIN_KEY_GAP of ``time``, or None."""
        for t in self._state.keys:
            if abs(t - time) < MIN_KEY_GAP:
                return t
        return None

    def _existing_key(self, time) -> float:
        t = check_time(time)
        found = self._key_near(t)
        if found is None:
            known = ", ".join(f"{k:g}" for k in self._state.keys) or "none"
            raise KeyframeError(f"no key at {t:g} s (keys at: {known})")
        return found

    def set_key(self, time) -> bool:
        """Key the curves' current pose at ``time`` seconds (undoable; False if that key is already this pose).

        Every curve's control points, twist, scale, their spreads and roll are
        stored, never the vertices. A key already at ``time`` (within 1e-6 s)
        is replaced.
        """
        t = check_time(time)
        if not self._state.curves:
            raise KeyframeError("nothing to key: the document has no curves")
        near = self._key_near(t)
        t = t if near is None else near
        return self.push(SetKey(t, self._state.keys.get(t), Pose.of(self._state.curves.values())))

    def delete_key(self, time) -> None:
        """Remove the key at ``time`` seconds (undoable); KeyframeError listing the keys if there is none."""
        t = self._existing_key(time)
        self.push(DeleteKey(t, self._state.keys[t]))

    def move_key(self, time, new_time, drag: Any = None) -> bool:
        """Move the key at ``time`` to ``new_time`` seconds (undoable; moves with one ``drag`` token merge).

        Refused if another key is at ``new_time``: delete it first.
        """
        t, new, drag = self._existing_key(time), check_time(new_time, "new key time"), check_drag(drag)
        other = self._key_near(new)
        if other is not None and other != t:
            raise KeyframeError(f"there is already a key at {other:g} s: delete it before moving the key at "
                                f"{t:g} s there")
        return self.push(MoveKey(t, new, self._state.keys[t], drag))

    def pose_at(self, time) -> Pose:
        """The curves' pose at ``time`` seconds: the keys' spline (docs/animation.md); the current pose
        for the curves no key holds (with no keys at all, the current pose)."""
        t = check_time(time)
        return pose_at(self._state.keys, self._state.curves, t, LIMITS)

    def positions_at(self, time) -> np.ndarray:
        """(n, 3) float64 positions of the mesh deformed by :meth:`pose_at` (a new array, the document
        unchanged)."""
        return np.array(self._posed_positions(self._curves_at(time), time))

    def mesh_at(self, time) -> Mesh:
        """The mesh posed at ``time`` with its attributes, normals carried through that pose (what an
        export of that frame writes; :func:`sdeform.io.posed_mesh`)."""
        curves = self._curves_at(time)
        positions = np.array(self._posed_positions(curves, time))
        links = self._state.links
        return posed_mesh(self.mesh, positions, lambda d: self.deformer.directions(curves, d, links))

    def _curves_at(self, time) -> list[Curve]:
        pose = self.pose_at(time)
        return [pose[cid].on(c) if cid in pose else c for cid, c in self._state.curves.items()]

    def _posed_positions(self, curves: list[Curve], time) -> np.ndarray:
        try:
            positions = self.deformer.positions(curves, self._state.links)
        except Exception as exc:
            if isinstance(exc, SdeformError):
                raise type(exc)(f"the pose at {float(time):g} s: {exc}") from None
            self._reraise(exc)
        if not self.deformer.is_finite(positions):
            raise KeyframeError(f"the pose at {float(time):g} s moves vertices to non-finite positions")
        return positions

    def apply_pose(self, time) -> bool:
        """Set the curves to their pose at ``time`` (one undo step): to edit a keyed pose, go to its
        time, edit, and :meth:`set_key` again. False if they are already in that pose."""
        pose = self.pose_at(time)
        with self.macro(f"Go to the pose at {float(time):g} s"):
            changed = False
            for cid in pose:
                fields = pose[cid].fields()
                changed |= self._edit(cid, f"Pose curve {cid} at {float(time):g} s", **fields)
        return changed

    def export_animation(self, path, fps: float = 24, start=None, end=None, baked: bool = False,
                         rest_path=None, progress=None) -> list[str]:
        """Write the keyed animation, sampled at ``fps`` from ``start`` to ``end`` seconds (docs/animation.md).

        The format comes from the suffix: ``.glb``/``.gltf`` (one morph target per key with an animation
        of their weights, or with ``baked`` one per frame), ``.pc2`` (a point cache, with its rest mesh
        at ``rest_path``, by default beside it as OBJ), or a mesh suffix such as ``.obj`` or ``.ply`` (a
        numbered sequence: ``pose_####.obj`` or ``pose.obj`` -> ``pose_0000.obj``, ...). ``progress``
        is called as ``progress(done, total)``. Returns the paths written.
        """
        return export_animation(self, path, fps=fps, start=start, end=end, baked=baked, rest_path=rest_path,
                                progress=progress)

    # -- files -----------------------------------------------------------------

    def save(self, path) -> None:
        """Save the session (rest mesh, curves, full undo history) to ``path`` atomically; marks it clean.

        See :func:`sdeform.session_writer.save_session`; reopen with :func:`sdeform.open_session`.
        """
        save_session(self, path)

    def export_mesh(self, path) -> None:
        """Write the posed mesh with the attributes it was read with to ``path`` (format from the suffix).

        Normals are carried through the pose (:func:`sdeform.io.posed_mesh`); docs/mesh-formats.md.
        """
        write_mesh(self.plugin_manager, path, posed_mesh(self.mesh, self.positions, self.carried_directions))


def _rotation(rotation) -> np.ndarray:
    """``rotation`` as a checked (3, 3) proper rotation matrix."""
    try:
        R = np.asarray(rotation, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise CommandError(f"rotation must be a finite 3x3 matrix, got {rotation!r}") from None
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise CommandError(f"rotation must be a finite 3x3 matrix, got shape {R.shape}")
    if not _orthonormal(R) or np.linalg.det(R) <= 0:
        raise CommandError("rotation must be a proper rotation matrix (orthonormal, det +1)")
    return R


_IDENTITY = np.eye(3)
#: What ``np.allclose(R @ R.T, I, atol=1e-9)`` allows each entry: atol + rtol |I| (rtol 1e-5).
_ORTHONORMAL_TOLERANCE = 1e-9 + 1e-5 * _IDENTITY


def _orthonormal(R: np.ndarray) -> bool:
    """``R @ R.T`` is the identity as ``np.allclose(..., atol=1e-9)`` says (the same test, without
    its general machinery: three of them an event of a drag)."""
    return bool((np.abs(R @ R.T - _IDENTITY) <= _ORTHONORMAL_TOLERANCE).all())


def _twist_to_follow(doc: Document, curve: Curve, index: int, new_points: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The twist that makes the frames at the control points after ``index`` turn by R, roll included.

    Frames are carried along the curve from its first one (rotation-minimising),
    so turning part of the curve turns their tangents but not, in general,
    their roll about them; twisting each control point after the joint by
    the missing angle makes what hangs there turn rigidly with the bone.

    The joint's own control point takes half the angle of the point after it:
    its frame turns by about half the bend (its tangent lies between the two
    bones), and twists spread linearly between control points, so the roll
    changes gently on both sides of the joint instead of ramping from zero
    at it. Frames after the joint's bone are unchanged by this (they take
    exactly the missing angle), and where the elbow's slab planes cross
    inside a thick forearm, vertices bound on either side of a crossing keep
    nearly the same roll (docs/skeletons.md: the armadillo's elbow squeezed
    to 0.25 with the ramp from zero, 0.45 elsewhere with half at the joint).
    """
    L, _ = doc.world_map(curve.id)
    R_own = np.linalg.solve(L, R @ L)
    now = doc.deformer.frame_field(curve)
    moved = doc.deformer.frames(curve.replace(control_points=new_points), doc.deformer.rest_frame_field(curve.id))
    twist = np.array(curve.twist)
    for j in range(index + 1, curve.n_points):
        k = frame_index(curve, j)
        target = R_own @ now.v[k]
        u, v = moved.u[k], moved.v[k]
        twist[j] += float(np.arctan2(np.dot(cross3(v, target), u), np.dot(v, target)))
    if index + 1 < curve.n_points and curve.twist_spread[index] <= 1:  # a wider spread would reach past the bone
        twist[index] += 0.5 * (twist[index + 1] - curve.twist[index + 1])
    return twist


def _roll_correction(doc: Document, curve: Curve, R: np.ndarray, new_points: np.ndarray) -> float:
    """The roll change that makes the new first frame R times the current one.

    The transported first frame only follows the first tangent, so a
    rotation with a component about it would be lost; this angle restores it.
    """
    doc.positions  # binds the curve
    rest = doc.deformer.rest_frame_field(curve.id)
    u_now = sample_curve(curve.control_points, doc.deformer.tangents(curve, curve.control_points), 2)[2][0]
    u_new = sample_curve(new_points, doc.deformer.tangents(curve, new_points), 2)[2][0]
    target = R @ rotate_onto(rest.u[0], u_now, rest.v[0])
    moved = rotate_onto(rest.u[0], u_new, rest.v[0])
    return float(np.arctan2(np.dot(cross3(moved, target), u_new), np.dot(moved, target)))
