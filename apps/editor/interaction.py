"""The editor's controller: modes, picking, and gestures turned into Document commands.

Nothing here imports Open3D, so every rule of the editor's behaviour is
unit-tested without a window. The window feeds :class:`Pointer` events and
key chords in; the controller edits the Document only through its public
methods and reports what must be redrawn.

A mouse gesture is one generator (napari's mouse-binding pattern): the code
before the first ``yield`` runs on press, the loop runs once per move, the
code after the loop on release. A control-point drag sends every move with
one drag token, so the whole drag is one undo step.
"""

from __future__ import annotations

import itertools
import secrets
from dataclasses import dataclass, field
from enum import Enum
from typing import Callable, Iterator

import numpy as np

import sdeform
from sdeform.skeleton import SCALE_AXES as FRAME_AXES

from .contours import ContourPreview, find_lines
from .keys import KEYMAP, Chord, action_for, shortcut_of  # noqa: F401  (re-exported)
from .gizmo import (SCALE_AXES, SCALE_LIMITS, Gizmo, axis_angle, bone_rotation, gizmo_for, pick_gizmo, scale_ratio,
                    screen_angle, twist_angle, unwrap, view_rotation)
from .picking import (PICK_TOLERANCE_PX, camera_from_matrices, clean_stroke, drag_target,  # noqa: F401
                      pick_sphere, pixel_radius)


class Mode(str, Enum):
    """What a left-drag in the view does."""

    CAMERA = "camera"  # orbit / pan / zoom only
    SKETCH = "sketch"  # draw a stroke: a new surface (or skeleton) curve
    EDIT = "edit"      # pick and drag control points
    LINK = "link"      # click two control points to link them


#: Fewest stroke samples (after dropping repeats) that make a handle.
MIN_STROKE_POINTS = 2


@dataclass(frozen=True)
class Pointer:
    """One mouse event in view pixels (origin top-left of the 3D view, y down)."""

    kind: str  # "press", "move" or "release"
    x: float
    y: float
    camera: sdeform.Camera
    shift: bool = False
    ctrl: bool = False
    alt: bool = False

    @property
    def pixel(self) -> np.ndarray:
        return np.array([self.x, self.y], dtype=np.float64)


@dataclass(frozen=True)
class Selection:
    """The selected curve and, optionally, one of its control points."""

    curve: int
    point: int | None = None


# -- what the library offers ---------------------------------------------------


def capabilities(doc: sdeform.Document) -> frozenset[str]:
    """Names of the features this Document's installed library and plugins support.

    The editor shows a control only when its feature is here, so a plugin
    or core method that is not installed never appears as a dead button.
    """
    found = set()
    sources = doc.components.handle_sources
    for name in ("sketch", "skeleton", "suggestive-contours", "polyline"):
        if name in sources:
            found.add(name)
    for method in ("link", "unlink", "merge_curves", "save"):
        if callable(getattr(doc, method, None)):
            found.add(method)
    if list(doc.components.blend_schemes):
        found.add("blend")
    if list(doc.components.constraints):
        found.add("constraints")
    if callable(getattr(sdeform, "open_session", None)):
        found.add("open_session")
    return frozenset(found)


# -- the controller ------------------------------------------------------------


def run_now(job: Callable[[], object], done: Callable[[object, BaseException | None], None],
            what: str = "") -> None:
    """Run a job synchronously (tests, and the default without a window); ``what`` names it."""
    try:
        result = job()
    except BaseException as exc:  # the window shows it; the document is unchanged
        done(None, exc)
        return
    done(result, None)


@dataclass
class Changes:
    """What the view must refresh after an event."""

    mesh: bool = False      # vertex positions changed
    curves: bool = False    # curves, control points or selection changed
    overlay: bool = False   # the stroke overlay changed
    panel: bool = False     # the side panel and title must be refreshed
    dragging: bool = False  # positions changed by a live drag (cheap path is fine)

    def __or__(self, other: "Changes") -> "Changes":
        return Changes(*(a or b for a, b in zip(vars(self).values(), vars(other).values())))

    @property
    def any(self) -> bool:
        return any(vars(self).values())


@dataclass
class _Pending:
    """The newest step of a drag, not applied yet: ``apply()`` makes the Document command."""

    apply: Callable[[], bool]
    token: str


@dataclass
class Controller:
    """Turns modes, clicks, drags and keys into Document commands.

    Parameters
    ----------
    doc : the Document being edited.
    point_radius : world radius of the drawn control-point spheres (picking uses it).
    run_job : ``run_job(job, done, what=...)`` runs ``job()`` and calls ``done(result, error)``;
        the window passes one that runs jobs on a worker thread.
    """

    doc: sdeform.Document
    point_radius: float = 0.01
    run_job: Callable = run_now
    mode: Mode = Mode.SKETCH
    skeleton: bool = False
    n_points: int = 6
    n_frames: int = 0  # frames per new curve; 0: derived from the triangles under it (the library's default)
    spread: float = 1.0
    show_roi: bool = False
    selection: Selection | None = None
    link_first: tuple[int, int] | None = None
    last_link: tuple | None = None  # the two (curve, point) ends of the last link made here
    stroke: list = field(default_factory=list)
    message: str = ""
    error: BaseException | None = None
    busy: bool = False
    on_error: Callable[[str, BaseException], None] | None = None
    on_changes: Callable[[Changes], None] | None = None
    after_add: Callable[[sdeform.Document], None] | None = None  # runs in the job (e.g. bind caches)
    _gesture: Iterator | None = None
    _event: Pointer | None = None
    _pending: _Pending | None = None
    active_part: str | None = None  # the gizmo part being dragged
    contours: ContourPreview | None = None  # suggestive-contour lines shown, not curves yet
    _tokens: Iterator[int] = field(default_factory=lambda: itertools.count(1))
    # Drag tokens are saved with the session: a new run's tokens must never equal an earlier
    # run's, or its first drag would merge into a saved drag of the same point left on top.
    _token_run: str = field(default_factory=lambda: secrets.token_hex(4))
    _history_before: tuple | None = None  # (commands, index, clean index) when the gesture began
    _applied_drag: str | None = None  # token of the drag in progress once a move of it was applied

    # -- state queries ---------------------------------------------------------

    @property
    def features(self) -> frozenset[str]:
        return capabilities(self.doc)

    def control_points(self) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """All control points (k, 3) where they are posed, and their (curve id, index) labels, in curve order."""
        points, labels = [], []
        for cid, curve in self.doc.curves.items():
            points.append(self.doc.posed_control_points(cid))
            labels.extend((cid, i) for i in range(curve.n_points))
        if not points:
            return np.zeros((0, 3)), []
        return np.concatenate(points), labels

    def pick(self, camera: sdeform.Camera, pixel) -> tuple[int, int] | None:
        """The (curve id, control point index) under ``pixel``, or None."""
        points, labels = self.control_points()
        index = pick_sphere(camera, points, self.point_radius, pixel)
        return None if index is None else labels[index]

    @property
    def dragging(self) -> bool:
        return self._gesture is not None

    def hint(self) -> str:
        """One line telling the user what the current mode does."""
        if self.contours is not None:
            return ("Lines: click a line to drop it (grey) or bring it back; then Make curves from lines, "
                    "or Discard lines")
        skeleton = "skeleton" in self.features and self.skeleton
        return {
            Mode.CAMERA: "Camera: drag or middle-drag to orbit, Shift+drag or right-drag to pan, wheel to zoom",
            Mode.SKETCH: ("Sketch: drag over the model to draw a " + ("skeleton" if skeleton else "surface")
                          + " curve (Shift+drag: " + ("surface" if skeleton else "skeleton") + ")"
                          if "skeleton" in self.features else
                          "Sketch: drag over the model to draw a surface curve"),
            Mode.EDIT: "Edit: drag a point to turn its bone (Shift: stretch); white ring turns, yellow twists, dots scale",
            Mode.LINK: ("Link: click a control point, then one on another curve"
                        if self.link_first is None else
                        f"Link: now click the control point to link with curve {self.link_first[0]} "
                        f"point {self.link_first[1]}"),
        }[self.mode]

    # -- mode and selection ----------------------------------------------------

    def set_mode(self, mode: Mode | str) -> Changes:
        mode = Mode(mode)
        if mode is self.mode:
            return Changes()
        self.cancel()
        self.mode = mode
        self.link_first = None
        self.message = ""
        return Changes(panel=True, curves=True)

    def select(self, selection: Selection | None) -> Changes:
        if selection is not None and selection.curve not in self.doc.curves:
            selection = None
        if selection == self.selection:
            return Changes()
        self.selection = selection
        return Changes(curves=True, panel=True, mesh=self.show_roi)

    def _validate_selection(self) -> None:
        """Drop a selection whose curve or point an undo removed."""
        sel = self.selection
        if sel is None:
            return
        curve = self.doc.curves.get(sel.curve)
        if curve is None:
            self.selection = None
        elif sel.point is not None and sel.point >= curve.n_points:
            self.selection = Selection(sel.curve, None)

    # -- pointer gestures ------------------------------------------------------

    def pointer(self, event: Pointer) -> tuple[bool, Changes]:
        """Feed one pointer event; returns (consumed, changes).

        Events the controller does not consume belong to the camera.
        """
        if event.kind == "press":
            if self.busy or event.alt or self.mode is Mode.CAMERA:
                return False, Changes()
            if self.contours is not None:  # while lines are shown, a click drops one or brings it back
                return True, self._toggle_line(event)
            gesture = {Mode.SKETCH: self._sketch_gesture, Mode.EDIT: self._edit_gesture,
                       Mode.LINK: self._link_gesture}[self.mode]()
            hist = self.doc.history
            self._history_before = (list(hist.commands), hist.index, hist.clean_index)
            self._event, self._gesture = event, gesture
            return True, self._step()
        if self._gesture is None:
            return False, Changes()
        self._event = event
        return True, self._step()

    def _step(self) -> Changes:
        try:
            changes = next(self._gesture) or Changes()
        except StopIteration as stop:
            self._gesture = None
            changes = stop.value or Changes()
        except sdeform.SdeformError as exc:
            self._gesture = None
            changes = self._report(exc)
        if self._event.kind == "release" and self._gesture is not None:
            self._gesture.close()
            self._gesture = None
        return changes

    def _report(self, exc: BaseException) -> Changes:
        self.error = exc
        self.message = str(exc)
        if self.on_error is not None:
            self.on_error("The edit was refused", exc)
        return Changes(panel=True, curves=True, mesh=True)

    def _sketch_gesture(self):
        self.stroke = [(self._event.x, self._event.y)]
        camera = self._event.camera  # the stroke is read in the camera it was drawn in
        skeleton = self.skeleton != self._event.shift
        yield Changes(overlay=True)
        while self._event.kind == "move":
            self.stroke.append((self._event.x, self._event.y))
            yield Changes(overlay=True)
        stroke = clean_stroke(self.stroke + [(self._event.x, self._event.y)])
        self.stroke = []
        if len(stroke) < MIN_STROKE_POINTS:
            self.message = "Stroke too short: drag across the model"
            return Changes(overlay=True, panel=True)
        self.create_from_stroke(stroke, camera, skeleton)
        return Changes(overlay=True, panel=True)

    def create_from_stroke(self, stroke: np.ndarray, camera: sdeform.Camera, skeleton: bool = False) -> None:
        """Make a surface (or skeleton) curve from a stroke; runs as a job."""
        source = "skeleton" if skeleton and "skeleton" in self.features else "sketch"
        if source not in self.features:
            self.message = "No sketch handle source is installed"
            return
        # Both stroke sources take the panel's control-point count (a skeleton curve may get
        # fewer: a slab with no vertex of the region gives no point).
        self.add_handle(source, stroke=np.asarray(stroke, dtype=np.float64), camera=camera,
                        n_points=int(self.n_points))

    def add_handle(self, source: str, **params) -> None:
        """Create curves with a handle source (as a job) and select the first one."""
        doc, n_frames = self.doc, (int(self.n_frames) or None)
        self.busy = True
        self.message = f"Creating {source} curve..."

        after = self.after_add

        def job():
            ids = doc.add_handle(source, n_frames=n_frames, **params)
            if after is not None:
                after(doc)
            return ids

        def done(ids, error):
            self.busy = False
            if error is not None:
                changes = self._report(error)
            else:
                self.message = f"Added curve {', '.join(map(str, ids))}"
                self.selection = Selection(ids[0], None)
                changes = Changes(mesh=True, curves=True, panel=True)
            if self.on_changes is not None:
                self.on_changes(changes)

        self.run_job(job, done, what=f"Creating {source} curve")

    # -- suggestive-contour lines before they are curves ------------------------

    def find_contours(self, camera: sdeform.Camera) -> None:
        """Find the suggestive-contour lines seen in ``camera`` (a job) and show them."""
        if "suggestive-contours" not in self.features:
            self.message = "No suggestive-contours handle source is installed"
            return
        doc = self.doc
        self.busy = True
        self.message = "Finding suggestive contours..."

        def done(preview, error):
            self.busy = False
            if error is not None:
                changes = self._report(error)
            else:
                self.contours = preview
                self.message = (f"{len(preview.lines)} lines: click a line to drop it or bring it back, then "
                                "make curves from the rest")
                changes = Changes(curves=True, panel=True)
            if self.on_changes is not None:
                self.on_changes(changes)

        self.run_job(lambda: find_lines(doc, camera), done, what="Finding suggestive contours")

    def _toggle_line(self, event: Pointer) -> Changes:
        index = self.contours.line_at(event.camera, event.pixel)
        if index is None:
            self.message = "Click on a line to drop it or bring it back"
            return Changes(panel=True)
        self.contours.toggle(index)
        kept = len(self.contours.kept)
        self.message = f"Line {index} {'dropped' if index in self.contours.dropped else 'back'}: {kept} kept"
        return Changes(curves=True, panel=True)

    def make_contour_curves(self) -> Changes:
        """One curve per shown line not dropped, from the camera the lines were found in (one undo step)."""
        preview = self.contours
        if preview is None:
            return Changes()
        if not preview.kept:
            self.message = "Every line is dropped: bring one back, or discard the lines"
            return Changes(panel=True)
        self.contours = None
        self.add_handle("suggestive-contours", camera=preview.camera, exclude=sorted(preview.dropped))
        return Changes(curves=True, panel=True)

    def discard_contours(self) -> Changes:
        """Hide the shown lines without making curves."""
        if self.contours is None:
            return Changes()
        self.contours = None
        self.message = "Lines discarded"
        return Changes(curves=True, panel=True)

    def gizmo(self, camera: sdeform.Camera) -> Gizmo | None:
        """The gizmos of the selected control point in ``camera`` (None outside Edit mode or without one)."""
        sel = self.selection
        if self.mode is not Mode.EDIT or sel is None or sel.point is None or sel.curve not in self.doc.curves:
            return None
        return gizmo_for(self.doc, sel.curve, sel.point, camera)

    def _edit_gesture(self):
        event = self._event
        gizmo = self.gizmo(event.camera)
        part = None if gizmo is None else pick_gizmo(gizmo, event.camera, event.pixel)
        if part is not None:
            return (yield from self._gizmo_drag(gizmo, part))
        hit = self.pick(event.camera, event.pixel)
        if hit is None:
            changes = self.select(None)
            yield changes
            while self._event.kind == "move":
                yield Changes()
            return Changes()
        curve_id, index = hit
        changes = self.select(Selection(curve_id, index))
        anchor = np.array(self.doc.posed_control_points(curve_id)[index])
        # Keep the grab offset: the point does not jump to the cursor on the first move.
        anchor_pixel = event.camera.project(anchor[None])[0][0]
        offset = anchor_pixel - event.pixel
        token = self._token("drag")
        camera = event.camera
        # A bone's end point turns about its joint (length kept); Shift, or the first
        # point (no joint before it), stretches: the point moves freely.
        stretch = event.shift or index == 0
        doc = self.doc

        def pending_for(target):
            if stretch:
                return lambda: doc.move_control_points(curve_id, {index: target}, drag=token)

            def turn():
                posed = doc.posed_control_points(curve_id)
                rotation = bone_rotation(posed[index - 1], posed[index], target)
                if np.allclose(rotation, np.eye(3), atol=1e-12):
                    return False
                return doc.rotate_joint(curve_id, index - 1, rotation, drag=token)
            return turn

        yield changes
        moved = False
        while self._event.kind == "move":
            self._pending = _Pending(pending_for(drag_target(camera, anchor, self._event.pixel + offset)), token)
            moved = True
            yield Changes()
        if moved:
            self._pending = _Pending(pending_for(drag_target(camera, anchor, self._event.pixel + offset)), token)
        return self._end_drag(moved)

    def _token(self, kind: str) -> str:
        """A drag token no other drag of this or any earlier run has used."""
        return f"{kind}-{self._token_run}-{next(self._tokens)}"

    def _gizmo_drag(self, gizmo: Gizmo, part: str):
        """A drag of a gizmo part: the rotate ring, the twist ring or a scale handle."""
        sel = self.selection
        cid, index = sel.curve, sel.point
        camera, press = self._event.camera, self._event.pixel
        token = self._token(part)
        doc, spread = self.doc, self.spread
        curve = doc.curves[cid]
        self.active_part = part
        if part == "rotate":
            start = screen_angle(camera, gizmo.center, press)
            state = {"applied": 0.0, "last": start}

            def pending_for(pixel):
                def turn():
                    angle = unwrap(screen_angle(camera, gizmo.center, pixel), state["last"])
                    state["last"] = angle
                    step = (angle - start) - state["applied"]
                    if abs(step) < 1e-12:
                        return False
                    state["applied"] += step
                    return doc.rotate_joint(cid, index, view_rotation(camera, step), drag=token)
                return turn
        elif part == "twist":
            start_twist = float(curve.twist[index])

            def pending_for(pixel):
                angle = start_twist + twist_angle(gizmo, camera, pixel, press)
                return lambda: doc.set_twist(cid, index, angle, spread=spread, drag=token)
        else:
            axis = SCALE_AXES[part]
            start_v, start_w, start_u = (float(x) for x in curve.scale[index])

            def pending_for(pixel):
                ratio = float(np.clip(scale_ratio(gizmo, part, camera, pixel, press), *SCALE_LIMITS))

                def scale():
                    lo, hi = SCALE_LIMITS
                    if axis == "both" and start_v != start_w:
                        a = doc.set_scale(cid, index, float(np.clip(start_v * ratio, lo, hi)), spread=spread,
                                          axis="v", drag=token)
                        b = doc.set_scale(cid, index, float(np.clip(start_w * ratio, lo, hi)), spread=spread,
                                          axis="w", drag=token)
                        return a or b
                    start = {"both": start_v, "v": start_v, "w": start_w, "u": start_u}[axis]
                    return doc.set_scale(cid, index, float(np.clip(start * ratio, lo, hi)), spread=spread,
                                         axis=axis, drag=token)
                return scale
        yield Changes(curves=True)
        moved = False
        while self._event.kind == "move":
            self._pending = _Pending(pending_for(self._event.pixel), token)
            moved = True
            yield Changes()
        if moved:
            self._pending = _Pending(pending_for(self._event.pixel), token)
        self.active_part = None
        return self._end_drag(moved)

    def _end_drag(self, moved: bool) -> Changes:
        changes = self.flush() | Changes(mesh=moved, curves=True, panel=True)
        self._applied_drag = None
        changes.dragging = False  # the drag is over: the view may take the exact path now
        return changes

    def flush(self) -> Changes:
        """Apply the latest pending drag step (the window calls this once per frame).

        Moves arriving faster than the display are coalesced: only the
        newest target is applied, with the drag's token, so the undo step is
        the same whichever moves were skipped.
        """
        pending, self._pending = self._pending, None
        if pending is None:
            return Changes()
        try:
            changed = pending.apply()
        except sdeform.SdeformError as exc:
            return self._report(exc)
        if changed and self._gesture is not None:
            self._applied_drag = pending.token
        return Changes(mesh=changed, curves=changed, dragging=changed, panel=changed)

    def _link_gesture(self):
        event = self._event
        hit = self.pick(event.camera, event.pixel)
        yield Changes()
        while self._event.kind == "move":
            yield Changes()
        if hit is None:
            self.link_first = None
            return self.select(None) | Changes(panel=True)
        if "link" not in self.features:
            self.message = "Linking is not available in this version of sdeform"
            return Changes(panel=True)
        if self.link_first is None or self.link_first[0] == hit[0]:
            self.link_first = hit
            return self.select(Selection(*hit)) | Changes(panel=True)
        first, self.link_first = self.link_first, None
        try:
            self.doc.link(first, hit)
        except sdeform.SdeformError as exc:
            return self._report(exc)
        self.last_link = (first, hit)
        self.message = self._link_message(first, hit)
        return self.select(Selection(*hit)) | Changes(mesh=True, curves=True, panel=True)

    def _link_message(self, first, second) -> str:
        """Which curve the new link hangs from which: the click order does not decide it, so say so
        when it went against it (a new user sketching limbs before the body got a rig upside down)."""
        from sdeform.skeleton import attachments

        pair = {first[0], second[0]}
        found = next((a for a in attachments(self.doc.curves, self.doc.links) if {a.child, a.parent} == pair), None)
        if found is None:  # the link closes a cycle: it carries nothing
            return (f"Linked curve {first[0]} point {first[1]} with curve {second[0]} point {second[1]} "
                    "(it closes a loop: it carries nothing)")
        text = f"Linked: curve {found.child} now hangs from curve {found.parent} at its point {found.parent_index}"
        if found.child != first[0]:
            text += " (between two end points, the curve made later hangs: sketch the trunk before the limbs)"
        return text

    def cancel(self) -> Changes:
        """Abandon the current gesture (Escape): a stroke is dropped, a drag is undone.

        A drag's applied moves are one merged undo step, so undoing it once puts the
        document back where the drag started (positions bit-identical); then the history
        is put back as it was, as Blender cancels a transform: no redo step of the
        abandoned drag, and the redo steps and the saved mark the drag's first move had
        dropped are back.
        """
        changes = Changes()
        if self._gesture is not None:
            self._gesture.close()
            self._gesture = None
            self._pending = None
            self.active_part = None
            if self.stroke:
                self.stroke = []
                changes = changes | Changes(overlay=True)
            if self._applied_drag is not None:
                self.doc.undo()
                self.doc.history.reset(*self._history_before)
                self._validate_selection()
                changes = changes | Changes(mesh=True, curves=True, panel=True)
        self._applied_drag = None
        self.link_first = None
        return changes

    # -- panel edits (sliders and buttons) -------------------------------------

    def _needs_point(self) -> Selection | None:
        sel = self.selection
        if sel is None or sel.point is None:
            self.message = "Select a control point first (Edit mode, click a sphere)"
            return None
        return sel

    def _command(self, run: Callable[[Selection], bool]) -> Changes:
        """Run one Document command on the selected point (one undo step); report a refusal."""
        sel = self._needs_point()
        if sel is None:
            return Changes(panel=True)
        try:
            changed = run(sel)
        except sdeform.SdeformError as exc:
            return self._report(exc)
        return Changes(mesh=changed, curves=changed, panel=True)

    def set_position(self, axis: int, value: float) -> Changes:
        """Put the selected control point's posed coordinate ``axis`` (0 x, 1 y, 2 z) at ``value``."""
        def run(sel):
            target = np.array(self.doc.posed_control_points(sel.curve)[sel.point])
            target[axis] = value
            return self.doc.move_control_points(sel.curve, {sel.point: target})
        return self._command(run)

    def set_twist(self, degrees: float) -> Changes:
        """Twist at the selected control point, in degrees."""
        return self._command(lambda sel: self.doc.set_twist(sel.curve, sel.point, np.radians(degrees),
                                                            spread=self.spread))

    def set_scale(self, factor: float, axis: str = "both") -> Changes:
        """Scale at the selected control point along ``axis``: the cross-section (both, v or w) or
        along the curve (u)."""
        return self._command(lambda sel: self.doc.set_scale(sel.curve, sel.point, factor, spread=self.spread,
                                                            axis=axis))

    def turn(self, axis, degrees: float) -> Changes:
        """Turn the curve beyond the selected point about it by ``degrees`` about ``axis`` (a 3-vector)."""
        if not np.isfinite(degrees) or degrees == 0:
            return Changes()
        return self._command(lambda sel: self.doc.rotate_joint(sel.curve, sel.point,
                                                               axis_angle(axis, np.radians(degrees))))

    def selected_values(self) -> dict | None:
        """The selected control point's values as the Document holds them now (None without one).

        ``position`` (posed), ``twist`` (degrees), ``scale_v``, ``scale_w``, ``scale_u`` (along).
        """
        sel = self.selection
        if sel is None or sel.point is None or sel.curve not in self.doc.curves:
            return None
        curve = self.doc.curves[sel.curve]
        return {"position": np.array(self.doc.posed_control_points(sel.curve)[sel.point]),
                "twist": float(np.degrees(curve.twist[sel.point])),
                **{f"scale_{axis}": float(curve.scale[sel.point, column]) for column, axis in enumerate(FRAME_AXES)}}

    # -- history -----------------------------------------------------------------

    def history_entries(self) -> list[str]:
        """One line per history step, numbered as everywhere in the editor: step n is the state after
        n commands ("0  Original mesh", "1  Add sketch handle", ...); :meth:`jump_to` goes to one."""
        hist = self.doc.history
        return ["0  Original mesh"] + [f"{n}  {command.label}" for n, command in enumerate(hist.commands, start=1)]

    def jump_to(self, step: int) -> Changes:
        """Undo or redo until ``step`` commands are applied (a click in the history panel)."""
        hist = self.doc.history
        if self.dragging or not 0 <= step <= len(hist.commands) or step == hist.index:
            return Changes()
        while hist.index > step and self.doc.undo() is not None:
            pass
        while hist.index < step and self.doc.redo() is not None:
            pass
        self._validate_selection()
        self.message = f"History: step {hist.index} of {len(hist.commands)}"
        return Changes(mesh=True, curves=True, panel=True)

    def set_constraint(self, name: str, enabled: bool, **params) -> Changes:
        """Switch a constraint on the selected curve on (with ``params``, else its defaults) or off."""
        sel = self.selection
        if sel is None:
            self.message = "Select a curve first"
            return Changes(panel=True)
        try:
            changed = self.doc.set_constraint(sel.curve, name, enabled=enabled, **params)
        except sdeform.SdeformError as exc:
            return self._report(exc)
        return Changes(mesh=changed, curves=changed, panel=True)

    def set_blend(self, scheme: str, **params) -> Changes:
        sel = self.selection
        if sel is None:
            self.message = "Select a curve first"
            return Changes(panel=True)
        try:
            changed = self.doc.set_blend(sel.curve, scheme, **params)
        except sdeform.SdeformError as exc:
            return self._report(exc)
        return Changes(mesh=changed, panel=True)

    # -- actions (keys, menus, buttons) ----------------------------------------

    def perform(self, action: str) -> Changes | None:
        """Run a document action by name; None if the action belongs to the window."""
        if action.startswith("mode_"):
            return self.set_mode(action[5:])
        handler = {
            "undo": self.undo, "redo": self.redo, "delete_curve": self.delete_curve,
            "cancel": self.cancel, "toggle_skeleton": self.toggle_skeleton,
            "toggle_roi": self.toggle_roi, "merge_curves": self.merge_selected,
        }.get(action)
        return None if handler is None else handler()

    def _history_step(self, step: str) -> Changes:
        if self.dragging:
            return Changes()
        command = getattr(self.doc, step)()
        if command is None:
            self.message = f"Nothing to {step}"
            return Changes(panel=True)
        self._validate_selection()
        self.message = f"{step.capitalize()}: {command.label} (now at step {self.doc.history.index})"
        return Changes(mesh=True, curves=True, panel=True)

    def undo(self) -> Changes:
        return self._history_step("undo")

    def redo(self) -> Changes:
        return self._history_step("redo")

    def delete_curve(self) -> Changes:
        sel = self.selection
        if sel is None:
            self.message = "Select a curve to delete"
            return Changes(panel=True)
        self.doc.delete_curve(sel.curve)
        self.selection = None
        self.message = f"Deleted curve {sel.curve}"
        return Changes(mesh=True, curves=True, panel=True)

    def merge_selected(self) -> Changes:
        """Merge the two curves of the last link made in Link mode into one."""
        if "merge_curves" not in self.features:
            self.message = "Merging is not available in this version of sdeform"
            return Changes(panel=True)
        link = self.last_link
        if link is None or link[0][0] not in self.doc.curves or link[1][0] not in self.doc.curves:
            self.message = "Merge: first link two curves in Link mode (4), then Merge"
            return Changes(panel=True)
        try:
            merged = self.doc.merge_curves(link[0][0], link[1][0])
        except sdeform.SdeformError as exc:
            return self._report(exc)
        self.last_link = None
        self.selection = Selection(int(merged), None) if merged is not None else None
        self._validate_selection()
        self.message = f"Merged curves {link[0][0]} and {link[1][0]}"
        return Changes(mesh=True, curves=True, panel=True)

    def toggle_skeleton(self) -> Changes:
        self.skeleton = not self.skeleton
        return Changes(panel=True)

    def toggle_roi(self) -> Changes:
        self.show_roi = not self.show_roi
        return Changes(mesh=True, panel=True)


def window_title(path: str | None, dirty: bool, app: str = "sdeform editor") -> str:
    """"horse.sdeform* - sdeform editor": the file name with an unsaved-changes mark."""
    import os

    name = os.path.basename(path) if path else "untitled"
    return f"{name}{'*' if dirty else ''} - {app}"
