"""The editor's side panel and status line: widgets, their refresh, and their callbacks."""

from __future__ import annotations

import os
import time

import numpy as np
import open3d.visualization.gui as gui

from .interaction import Changes, Mode, shortcut_of, window_title

#: The one numeric parameter the panel offers per known blend scheme: (name, type, default, label).
BLEND_PARAMETERS = {"gaussian": ("sigma_scale", float, 1.0, "sigma scale"),
                    "rings": ("max_rings", int, 8, "max rings")}

#: Seconds without slider movement after which the next slider change is a new undo step.
SLIDER_GESTURE_GAP = 0.6


class PanelMixin:
    """Side panel of :class:`~.window.EditorWindow` (needs its window, controller, document)."""

    def _build_panel(self) -> None:
        em = self.window.theme.font_size
        self.panel_width = int(20 * em)
        panel = gui.ScrollableVert(int(0.4 * em), gui.Margins(int(0.6 * em), int(0.6 * em), int(0.6 * em), int(0.6 * em)))
        self.panel = panel

        panel.add_child(gui.Label("Mode"))
        self.mode_radio = gui.RadioButton(gui.RadioButton.VERT)
        self.mode_radio.set_on_selection_changed(self._on_mode_radio)
        panel.add_child(self.mode_radio)
        self.skeleton_check = gui.Checkbox("Skeleton curve (K, or Shift+drag)")
        self.skeleton_check.set_on_checked(lambda on: self._do(self._ctl_toggle_skeleton(on)))
        panel.add_child(self.skeleton_check)

        grid = gui.VGrid(2, int(0.3 * em))
        self.points_edit = gui.NumberEdit(gui.NumberEdit.INT)
        self.points_edit.set_limits(2, 32)
        self.points_edit.set_on_value_changed(self._on_points)
        grid.add_child(gui.Label("Control points"))
        grid.add_child(self.points_edit)
        self.frames_edit = gui.NumberEdit(gui.NumberEdit.INT)
        self.frames_edit.set_limits(8, 4000)
        self.frames_edit.set_on_value_changed(self._on_frames)
        grid.add_child(gui.Label("Frames K"))
        grid.add_child(self.frames_edit)
        panel.add_child(grid)

        panel.add_fixed(int(0.5 * em))
        self.selection_label = gui.Label("No curve selected")
        panel.add_child(self.selection_label)
        grid = gui.VGrid(2, int(0.3 * em))
        self.twist_slider = gui.Slider(gui.Slider.DOUBLE)
        self.twist_slider.set_limits(-180.0, 180.0)
        self.twist_slider.set_on_value_changed(self._on_twist)
        grid.add_child(gui.Label("Twist (deg)"))
        grid.add_child(self.twist_slider)
        self.scale_slider = gui.Slider(gui.Slider.DOUBLE)
        self.scale_slider.set_limits(0.2, 3.0)
        self.scale_slider.set_on_value_changed(self._on_scale)
        grid.add_child(gui.Label("Scale"))
        grid.add_child(self.scale_slider)
        self.spread_edit = gui.NumberEdit(gui.NumberEdit.DOUBLE)
        self.spread_edit.set_limits(0.25, 32.0)
        self.spread_edit.set_on_value_changed(self._on_spread)
        grid.add_child(gui.Label("Spread (points)"))
        grid.add_child(self.spread_edit)
        panel.add_child(grid)

        self.constraints_box = gui.Vert(int(0.2 * em))
        panel.add_child(self.constraints_box)
        self.constraint_checks: dict[str, gui.Checkbox] = {}
        self.blend_box = gui.Vert(int(0.2 * em))
        panel.add_child(self.blend_box)
        self.blend_combo = None

        self.roi_check = gui.Checkbox("Show regions of interest (R)")
        self.roi_check.set_on_checked(lambda on: self._do(self._ctl_toggle_roi(on)))
        panel.add_child(self.roi_check)

        row = gui.Horiz(int(0.3 * em))
        self.delete_button = gui.Button("Delete curve")
        self.delete_button.set_on_clicked(lambda: self._action("delete_curve"))
        row.add_child(self.delete_button)
        self.merge_button = gui.Button("Merge")
        self.merge_button.set_on_clicked(lambda: self._action("merge_curves"))
        row.add_child(self.merge_button)
        panel.add_child(row)
        self.contours_button = gui.Button("Suggestive contours from this view")
        self.contours_button.set_on_clicked(self._on_contours)
        panel.add_child(self.contours_button)

        panel.add_fixed(int(0.5 * em))
        self.undo_button = gui.Button("Undo")
        self.undo_button.set_on_clicked(lambda: self._action("undo"))
        panel.add_child(self.undo_button)
        self.redo_button = gui.Button("Redo")
        self.redo_button.set_on_clicked(lambda: self._action("redo"))
        panel.add_child(self.redo_button)
        self.info_label = gui.Label("")
        panel.add_child(self.info_label)
        self.window.add_child(panel)

    def _refresh_panel(self) -> None:
        ctl = self.controller
        self._updating_panel = True
        try:
            features = ctl.features if ctl else frozenset()
            modes = [Mode.CAMERA, Mode.SKETCH, Mode.EDIT] + ([Mode.LINK] if "link" in features else [])
            self._modes = modes
            self.mode_radio.set_items([f"{m.value.capitalize()} ({shortcut_of('mode_' + m.value)})" for m in modes])
            if ctl is not None:
                self.mode_radio.selected_index = modes.index(ctl.mode) if ctl.mode in modes else 0
                self.skeleton_check.visible = "skeleton" in features
                self.skeleton_check.checked = ctl.skeleton
                self.points_edit.int_value = ctl.n_points
                self.frames_edit.int_value = ctl.n_frames
                self.spread_edit.double_value = ctl.spread
                self.roi_check.checked = ctl.show_roi
                twist, scale = ctl.selected_twist_scale()
                self.twist_slider.double_value = twist
                self.scale_slider.double_value = scale
                sel = ctl.selection
                if sel is None:
                    self.selection_label.text = "No curve selected"
                else:
                    curve = ctl.doc.curves[sel.curve]
                    point = "" if sel.point is None else f", point {sel.point + 1} of {curve.n_points}"
                    self.selection_label.text = (f"Curve {sel.curve} ({curve.kind}){point}\n"
                                                 f"ROI {curve.roi.size:,} vertices")
                has_point = sel is not None and sel.point is not None
                self.twist_slider.enabled = has_point
                self.scale_slider.enabled = has_point
                self.delete_button.enabled = sel is not None
                self.merge_button.visible = "merge_curves" in features
                self.merge_button.enabled = ctl.last_link is not None
                self.contours_button.visible = "suggestive-contours" in features
                self._refresh_constraints(features, sel)
                self._refresh_blend(features, sel)
                hist = ctl.doc.history
                self.undo_button.text = f"Undo {hist.undo_label}" if hist.undo_label else "Undo"
                self.redo_button.text = f"Redo {hist.redo_label}" if hist.redo_label else "Redo"
                self.undo_button.enabled = bool(hist.undo_label)
                self.redo_button.enabled = bool(hist.redo_label)
                self.window.title = window_title(self.document.session_path or self.document.source_path,
                                                 ctl.doc.is_dirty)
            else:
                self.window.title = window_title(None, False)
        finally:
            self._updating_panel = False
        self._build_menus()
        self._set_status(ctl.message if ctl and ctl.message else None)
        self.window.set_needs_layout()

    def _refresh_blend(self, features, sel) -> None:
        ctl = self.controller
        if "blend" not in features:
            return
        schemes = list(ctl.doc.components.blend_schemes)
        if self.blend_combo is None:
            em = self.window.theme.font_size
            self.blend_box.add_child(gui.Label("Blend at linked ends"))
            row = gui.Horiz(int(0.3 * em))
            self.blend_combo = gui.Combobox()
            for name in schemes:
                self.blend_combo.add_item(name)
            self.blend_combo.set_on_selection_changed(lambda text, index: self._on_blend(new_scheme=True))
            row.add_child(self.blend_combo)
            self.blend_edit = gui.NumberEdit(gui.NumberEdit.DOUBLE)
            self.blend_edit.set_limits(0.05, 64.0)
            self.blend_edit.set_on_value_changed(lambda value: self._on_blend())
            row.add_child(self.blend_edit)
            self.blend_box.add_child(row)
            self.blend_label = gui.Label("")
            self.blend_box.add_child(self.blend_label)
        curve = ctl.doc.curves.get(sel.curve) if sel is not None else None
        self.blend_combo.enabled = curve is not None
        self.blend_edit.enabled = curve is not None
        if curve is None:
            return
        scheme, params = curve.blend
        if scheme in schemes:
            self.blend_combo.selected_index = schemes.index(scheme)
        spec = BLEND_PARAMETERS.get(scheme)
        self.blend_edit.visible = spec is not None
        if spec is not None:
            self.blend_edit.double_value = float(dict(params).get(spec[0], spec[2]))
            self.blend_label.text = f"({spec[3]})"
        else:
            self.blend_label.text = ""

    def _on_blend(self, new_scheme: bool = False) -> None:
        if self._updating_panel or self.controller is None or self.blend_combo is None:
            return
        scheme = self.blend_combo.selected_text
        spec = BLEND_PARAMETERS.get(scheme)
        value = None if spec is None else (spec[2] if new_scheme else spec[1](self.blend_edit.double_value))
        params = {} if spec is None else {spec[0]: value}
        self._do(self.controller.set_blend(scheme, **params))

    def _refresh_constraints(self, features, sel) -> None:
        if "constraints" in features and not self.constraint_checks:
            for name in self.controller.doc.components.constraints:
                check = gui.Checkbox(f"Constraint: {name}")
                check.set_on_checked(lambda on, n=name: self._do(self.controller.set_constraint(n, on)))
                self.constraints_box.add_child(check)
                self.constraint_checks[name] = check
        for name, check in self.constraint_checks.items():
            check.enabled = sel is not None
            curve = self.controller.doc.curves.get(sel.curve) if sel is not None else None
            check.checked = curve is not None and curve.constraint_params(name) is not None

    def _set_status(self, message: str | None) -> None:
        ctl = self.controller
        if ctl is None:
            self.status.text = message or "Open a mesh or a session (Ctrl+O)"
            return
        mesh = ctl.doc.mesh
        frame = float(np.median(self._frame_times)) if self._frame_times else 0.0
        text = (f"{os.path.basename(mesh.name)}: {mesh.n_vertices:,} vertices, {mesh.n_faces:,} faces  |  "
                f"update {self.view.last_update_ms:.1f} ms  |  frame {frame:.0f} ms  |  {message or ctl.hint()}")
        self.status.text = text

    def _do(self, changes: Changes | None) -> None:
        if changes is not None:
            self._apply(changes)

    def _ctl_toggle_skeleton(self, on: bool) -> Changes | None:
        if self._updating_panel or self.controller is None or self.controller.skeleton == on:
            return None
        return self.controller.toggle_skeleton()

    def _ctl_toggle_roi(self, on: bool) -> Changes | None:
        if self._updating_panel or self.controller is None or self.controller.show_roi == on:
            return None
        return self.controller.toggle_roi()

    def _on_mode_radio(self, index: int) -> None:
        if self._updating_panel or self.controller is None:
            return
        self._do(self.controller.set_mode(self._modes[index]))

    def _on_points(self, value) -> None:
        if self.controller is not None and not self._updating_panel:
            self.controller.n_points = int(value)

    def _on_frames(self, value) -> None:
        if self.controller is not None and not self._updating_panel:
            self.controller.n_frames = int(value)

    def _on_spread(self, value) -> None:
        if self.controller is not None and not self._updating_panel:
            self.controller.spread = float(value)

    def _slider_gesture(self) -> None:
        now = time.perf_counter()
        if now - self._last_slider > SLIDER_GESTURE_GAP:
            self.controller.end_slider()
        self._last_slider = now

    def _on_twist(self, value) -> None:
        if self.controller is None or self._updating_panel:
            return
        self._slider_gesture()
        self._do(self.controller.set_twist(float(value)))

    def _on_scale(self, value) -> None:
        if self.controller is None or self._updating_panel:
            return
        self._slider_gesture()
        self._do(self.controller.set_scale(float(value)))

    def _on_contours(self) -> None:
        ctl = self.controller
        if ctl is None or "suggestive-contours" not in ctl.features:
            return
        ctl.add_handle("suggestive-contours", camera=self.camera())
