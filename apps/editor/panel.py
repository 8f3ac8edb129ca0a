"""The editor's side panel: its widgets, their refresh from the editor state, and their callbacks.

The panel edits only through the controller it finds in the shared
:class:`~.state.EditorState`, and hands what changed to the ``apply``
callable it was built with (the window redraws). Blend and constraint
settings get widgets from the components' declared parameters
(:mod:`parameters`), never from defaults copied here.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

import open3d.visualization.gui as gui

import sdeform
from sdeform.skeleton import SCALE_AXES

from .gizmo import SCALE_LIMITS
from .interaction import Changes, Mode, shortcut_of
from .parameter_widgets import ParameterGroup
from .parameters import parameter_fields, shown_values
from .state import EditorState

#: Axes the panel's Turn button turns about: the view axis or a world axis.
TURN_AXES = ("View", "X", "Y", "Z")

Apply = Callable[[Changes | None], None]


class Panel:
    """The side panel: mode, new-curve settings, the selection's twist, scale, constraints and blend.

    Parameters
    ----------
    em : the theme's font size (spacing and width).
    state : the editor state it shows and edits through.
    apply : ``apply(changes)`` redraws what an edit changed (None: nothing).
    perform : ``perform(action)`` runs a named action (undo, delete_curve, ...) as a key would.
    camera : returns the view's current camera (for the contours button).
    """

    def __init__(self, em: float, state: EditorState, apply: Apply, perform: Callable[[str], None],
                 camera: Callable[[], sdeform.Camera]):
        self.state = state
        self.apply = apply
        self.perform = perform
        self.camera = camera
        self.width = int(20 * em)
        self._updating = False
        self._modes: list[Mode] = []
        margin = int(0.6 * em)
        panel = gui.ScrollableVert(int(0.4 * em), gui.Margins(margin, margin, margin, margin))
        self.widget = panel

        # First in the panel, so text put here is drawn (ImGui culls what is scrolled out of
        # view): the window's start-up warm-up text goes here (EditorWindow).
        self.info_label = gui.Label("")
        panel.add_child(self.info_label)
        panel.add_child(gui.Label("Mode"))
        self.mode_radio = gui.RadioButton(gui.RadioButton.VERT)
        self.mode_radio.set_on_selection_changed(self._on_mode_radio)
        panel.add_child(self.mode_radio)
        self.skeleton_check = gui.Checkbox("Skeleton curve (K, or Shift+drag)")
        self.skeleton_check.set_on_checked(self._on_skeleton)
        panel.add_child(self.skeleton_check)

        grid = gui.VGrid(2, int(0.3 * em))
        self.points_edit = _row(grid, "Control points", gui.NumberEdit(gui.NumberEdit.INT), (2, 32),
                                lambda value: self._set_tool("n_points", int(value)))
        self.frames_edit = _row(grid, "Frames K (0 = auto)", gui.NumberEdit(gui.NumberEdit.INT), (0, 4000),
                                lambda value: self._set_tool("n_frames", int(value)))
        panel.add_child(grid)

        panel.add_fixed(int(0.5 * em))
        self.selection_label = gui.Label("No curve selected")
        panel.add_child(self.selection_label)
        grid = gui.VGrid(2, int(0.3 * em))
        self.position_edits = [
            _row(grid, f"Position {name}", gui.NumberEdit(gui.NumberEdit.DOUBLE), (-1e9, 1e9),
                 lambda value, a=axis: self._on_value(lambda ctl: ctl.set_position(a, float(value))))
            for axis, name in enumerate("XYZ")]
        self.twist_edit = _row(grid, "Twist (deg)", gui.NumberEdit(gui.NumberEdit.DOUBLE), (-3600.0, 3600.0),
                               lambda value: self._on_value(lambda ctl: ctl.set_twist(float(value))))
        self.scale_edits = {
            axis: _row(grid, f"Scale {axis}" + (" (along)" if axis == "u" else ""), gui.NumberEdit(gui.NumberEdit.DOUBLE),
                       SCALE_LIMITS, lambda value, a=axis: self._on_value(lambda ctl: ctl.set_scale(float(value), axis=a)))
            for axis in SCALE_AXES}
        self.spread_edit = _row(grid, "Spread (points)", gui.NumberEdit(gui.NumberEdit.DOUBLE), (0.25, 32.0),
                                lambda value: self._set_tool("spread", float(value)))
        for edit in self.position_edits + [self.twist_edit, *self.scale_edits.values()]:
            edit.decimal_precision = 4
        panel.add_child(grid)
        row = gui.Horiz(int(0.3 * em))
        row.add_child(gui.Label("Turn"))
        self.turn_edit = gui.NumberEdit(gui.NumberEdit.DOUBLE)
        self.turn_edit.set_limits(-360.0, 360.0)
        self.turn_edit.double_value = 15.0
        row.add_child(self.turn_edit)
        row.add_child(gui.Label("deg about"))
        self.turn_axis = gui.Combobox()
        for name in TURN_AXES:
            self.turn_axis.add_item(name)
        row.add_child(self.turn_axis)
        self.turn_button = _button(row, "Turn", self._on_turn)
        panel.add_child(row)

        self.constraints = ConstraintControls(em, state, apply)
        panel.add_child(self.constraints.widget)
        self.blend = BlendControls(em, state, apply)
        panel.add_child(self.blend.widget)

        self.roi_check = gui.Checkbox("Show regions of interest (R)")
        self.roi_check.set_on_checked(self._on_roi)
        panel.add_child(self.roi_check)

        row = gui.Horiz(int(0.3 * em))
        self.delete_button = _button(row, "Delete curve", lambda: self.perform("delete_curve"))
        self.merge_button = _button(row, "Merge", lambda: self.perform("merge_curves"))
        panel.add_child(row)
        self.contours_button = _button(panel, "Find suggestive contours in this view", self._on_contours)
        row = gui.Horiz(int(0.3 * em))
        self.make_lines_button = _button(row, "Make curves from lines", self._on_make_lines)
        self.discard_lines_button = _button(row, "Discard lines", self._on_discard_lines)
        panel.add_child(row)

        panel.add_fixed(int(0.5 * em))
        row = gui.Horiz(int(0.3 * em))
        self.undo_button = _button(row, "Undo", lambda: self.perform("undo"))
        self.redo_button = _button(row, "Redo", lambda: self.perform("redo"))
        panel.add_child(row)
        panel.add_child(gui.Label("History (click a step to go there)"))
        self.history_list = gui.ListView()
        self.history_list.set_max_visible_items(8)
        self.history_list.set_on_selection_changed(self._on_history)
        panel.add_child(self.history_list)
        self._history_shown: list[str] = []

    def show_info(self, text: str) -> None:
        """Put ``text`` in the line at the bottom of the panel."""
        self.info_label.text = text

    def refresh(self) -> None:
        """Show the state: the mode, the tool settings, the selection and the undo labels."""
        ctl = self.state.controller
        self._updating = True
        try:
            features = ctl.features if ctl else frozenset()
            modes = [Mode.CAMERA, Mode.SKETCH, Mode.EDIT] + ([Mode.LINK] if "link" in features else [])
            self._modes = modes
            self.mode_radio.set_items([f"{m.value.capitalize()} ({shortcut_of('mode_' + m.value)})" for m in modes])
            if ctl is None:
                return
            self.mode_radio.selected_index = modes.index(ctl.mode) if ctl.mode in modes else 0
            self.skeleton_check.visible = "skeleton" in features
            self.skeleton_check.checked = ctl.skeleton
            self.points_edit.int_value = ctl.n_points
            self.frames_edit.int_value = ctl.n_frames
            self.spread_edit.double_value = ctl.spread
            self.roi_check.checked = ctl.show_roi
            values = ctl.selected_values()
            has_point = values is not None
            if not has_point:  # disabled fields show the neutral values, not the last point's
                values = {"position": (0.0, 0.0, 0.0), "twist": 0.0, **{f"scale_{a}": 1.0 for a in SCALE_AXES}}
            for edit, value in zip(self.position_edits, values["position"]):
                edit.double_value = float(value)
            self.twist_edit.double_value = values["twist"]
            for axis, edit in self.scale_edits.items():
                edit.double_value = values[f"scale_{axis}"]
            for edit in self.position_edits + [self.twist_edit, *self.scale_edits.values()]:
                edit.enabled = has_point
            self.turn_button.enabled = has_point
            sel = ctl.selection
            if sel is None:
                self.selection_label.text = "No curve selected"
            else:
                curve = ctl.doc.curves[sel.curve]
                point = "" if sel.point is None else f", point {sel.point} (0-{curve.n_points - 1})"
                self.selection_label.text = (f"Curve {sel.curve} ({curve.kind}){point}\n"
                                             f"ROI {curve.roi.size:,} vertices")
            self.delete_button.enabled = sel is not None
            self.merge_button.visible = "merge_curves" in features
            self.merge_button.enabled = ctl.last_link is not None
            self.contours_button.visible = "suggestive-contours" in features
            shown = ctl.contours is not None
            self.contours_button.enabled = not shown
            self.make_lines_button.visible = self.discard_lines_button.visible = shown
            if shown:
                self.make_lines_button.text = f"Make curves from {len(ctl.contours.kept)} lines"
            self.constraints.refresh()
            self.blend.refresh()
            hist = ctl.doc.history
            self.undo_button.text = f"Undo {hist.undo_label}" if hist.undo_label else "Undo"
            self.redo_button.text = f"Redo {hist.redo_label}" if hist.redo_label else "Redo"
            self.undo_button.enabled = bool(hist.undo_label)
            self.redo_button.enabled = bool(hist.redo_label)
            entries = ctl.history_entries()
            if entries != self._history_shown:
                self._history_shown = entries
                self.history_list.set_items(entries)
            self.history_list.selected_index = hist.index
        finally:
            self._updating = False

    # -- callbacks -------------------------------------------------------------

    def _controller(self):
        """The controller a user's widget change goes to; None while the panel itself sets values."""
        return None if self._updating else self.state.controller

    def _on_mode_radio(self, index: int) -> None:
        ctl = self._controller()
        if ctl is not None:
            self.apply(ctl.set_mode(self._modes[index]))

    def _on_skeleton(self, on: bool) -> None:
        ctl = self._controller()
        if ctl is not None and ctl.skeleton != on:
            self.apply(ctl.toggle_skeleton())

    def _on_roi(self, on: bool) -> None:
        ctl = self._controller()
        if ctl is not None and ctl.show_roi != on:
            self.apply(ctl.toggle_roi())

    def _set_tool(self, name: str, value) -> None:
        """A new-curve setting (control points, frames, spread): no command, the controller keeps it."""
        ctl = self._controller()
        if ctl is not None:
            setattr(ctl, name, value)

    def _on_value(self, edit: Callable) -> None:
        """A number typed into a field of the selected point: one command, one undo step."""
        ctl = self._controller()
        if ctl is not None:
            self.apply(edit(ctl))

    def _on_turn(self) -> None:
        ctl = self._controller()
        if ctl is None:
            return
        name = self.turn_axis.selected_text or TURN_AXES[0]
        axis = self.camera().basis[2] if name == "View" else np.eye(3)["XYZ".index(name)]
        self.apply(ctl.turn(axis, float(self.turn_edit.double_value)))

    def _on_history(self, text: str, double: bool) -> None:
        ctl = self._controller()
        if ctl is None:
            return
        step = int(text.split()[0])
        self.apply(ctl.jump_to(step))

    def _on_contours(self) -> None:
        ctl = self._controller()
        if ctl is not None:
            ctl.find_contours(self.camera())

    def _on_make_lines(self) -> None:
        ctl = self._controller()
        if ctl is not None:
            self.apply(ctl.make_contour_curves())

    def _on_discard_lines(self) -> None:
        ctl = self._controller()
        if ctl is not None:
            self.apply(ctl.discard_contours())


class BlendControls:
    """The blend scheme at the selected curve's linked ends and that scheme's settings.

    Each installed scheme gets its own :class:`~.parameter_widgets.ParameterGroup`
    from its declared parameters; only the selected curve's scheme's group is shown.
    """

    def __init__(self, em: float, state: EditorState, apply: Apply):
        self.state = state
        self.apply = apply
        self.em = em
        self.widget = gui.Vert(int(0.2 * em))
        self._combo: gui.Combobox | None = None
        self._schemes: list[str] = []
        self._groups: dict[str, ParameterGroup] = {}
        self._problems: dict[str, str] = {}
        self._note: gui.Label | None = None
        self._updating = False

    def _build(self, registry) -> None:
        """Widgets for the installed schemes not seen yet (once per install, in practice)."""
        if self._combo is None:
            self.widget.add_child(gui.Label("Blend at linked ends"))
            self._combo = gui.Combobox()
            self._combo.set_on_selection_changed(lambda text, index: self._on_scheme(text))
            self.widget.add_child(self._combo)
            self._note = gui.Label("")
            self.widget.add_child(self._note)
        schemes = list(registry)
        if schemes != self._schemes:
            self._combo.clear_items()
            for name in schemes:
                self._combo.add_item(name)
            self._schemes = schemes
        for name in schemes:
            if name in self._groups or name in self._problems:
                continue
            try:
                fields = parameter_fields(registry.get(name), f"blend scheme {name!r}")
            except sdeform.PluginError as exc:  # a broken third-party schema: no widgets, say why
                self._problems[name] = str(exc)
                continue
            group = ParameterGroup(fields, self.em, lambda settings, n=name: self._on_settings(n, settings))
            self._groups[name] = group
            self.widget.add_child(group.widget)

    def refresh(self) -> None:
        ctl = self.state.controller
        if ctl is None or "blend" not in ctl.features:
            return
        registry = ctl.doc.components.blend_schemes
        self._updating = True
        try:
            self._build(registry)
            sel = ctl.selection
            curve = ctl.doc.curves.get(sel.curve) if sel is not None else None
            self._combo.enabled = curve is not None
            if curve is not None:
                scheme, params = curve.blend
                if scheme in self._schemes:
                    self._combo.selected_index = self._schemes.index(scheme)
            else:
                scheme, params = self._combo.selected_text, None
            for name, group in self._groups.items():
                group.widget.visible = name == scheme and not group.empty
                if name == scheme and not group.empty:
                    group.show(shown_values(registry.get(name), group.fields, dict(params or ())),
                               enabled=curve is not None, key=None if curve is None else curve.id)
            self._note.text = self._problems.get(scheme, "")
            self._note.visible = bool(self._note.text)
        finally:
            self._updating = False

    def _on_scheme(self, scheme: str) -> None:
        ctl = self.state.controller
        if self._updating or ctl is None:
            return
        group = self._groups.get(scheme)
        if group is not None and ctl.selection is not None:
            group.forget(ctl.selection.curve)
        self.apply(ctl.set_blend(scheme))  # the scheme's own defaults

    def _on_settings(self, scheme: str, settings: dict) -> None:
        ctl = self.state.controller
        if self._updating or ctl is None:
            return
        self.apply(ctl.set_blend(scheme, **settings))


class ConstraintControls:
    """A check box per installed constraint and, while it is on for the selected curve, its settings."""

    def __init__(self, em: float, state: EditorState, apply: Apply):
        self.state = state
        self.apply = apply
        self.em = em
        self.widget = gui.Vert(int(0.2 * em))
        self._checks: dict[str, gui.Checkbox] = {}
        self._groups: dict[str, ParameterGroup] = {}
        self._updating = False

    def _build(self, registry) -> None:
        for name in registry:
            if name in self._checks:
                continue
            check = gui.Checkbox(f"Constraint: {name}")
            check.set_on_checked(lambda on, n=name: self._on_checked(n, on))
            self.widget.add_child(check)
            self._checks[name] = check
            try:
                fields = parameter_fields(registry.get(name), f"constraint {name!r}")
            except sdeform.PluginError as exc:
                check.tooltip = str(exc)
                continue
            if fields:
                group = ParameterGroup(fields, self.em, lambda settings, n=name: self._on_settings(n, settings))
                self._groups[name] = group
                self.widget.add_child(group.widget)

    def refresh(self) -> None:
        ctl = self.state.controller
        if ctl is None:
            return
        registry = ctl.doc.components.constraints
        self._updating = True
        try:
            if "constraints" in ctl.features:
                self._build(registry)
            sel = ctl.selection
            curve = ctl.doc.curves.get(sel.curve) if sel is not None else None
            for name, check in self._checks.items():
                params = curve.constraint_params(name) if curve is not None else None
                check.enabled = sel is not None
                check.checked = params is not None
                group = self._groups.get(name)
                if group is not None:
                    group.widget.visible = params is not None
                    if params is not None:
                        group.show(shown_values(registry.get(name), group.fields, params), enabled=True,
                                   key=curve.id)
        finally:
            self._updating = False

    def _on_checked(self, name: str, on: bool) -> None:
        ctl = self.state.controller
        if self._updating or ctl is None:
            return
        self.apply(ctl.set_constraint(name, on))  # switched on with the constraint's own defaults

    def _on_settings(self, name: str, settings: dict) -> None:
        ctl = self.state.controller
        if self._updating or ctl is None:
            return
        self.apply(ctl.set_constraint(name, True, **settings))


def _row(grid, label: str, widget, limits, on_change):
    """A labelled number edit or slider with its limits and callback, added to a two-column grid."""
    widget.set_limits(*limits)
    widget.set_on_value_changed(on_change)
    grid.add_child(gui.Label(label))
    grid.add_child(widget)
    return widget


def _button(parent, text: str, on_click):
    """A button with its callback, added to ``parent``."""
    button = gui.Button(text)
    button.set_on_clicked(on_click)
    parent.add_child(button)
    return button
