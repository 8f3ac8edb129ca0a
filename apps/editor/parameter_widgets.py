"""Open3D widgets for one component's settings, built from its :class:`~.parameters.ParameterField` list."""

from __future__ import annotations

from typing import Any, Callable

import open3d.visualization.gui as gui

from .parameters import ParameterField, ShownValue, edited_parameters


class ParameterGroup:
    """A two-column grid (label, widget) editing one blend scheme's or constraint's settings.

    A number edit per numeric setting, clamped to its limits; a combo box per
    setting with choices; a check box per yes/no setting; a text field
    otherwise. A setting the component derives (default None) gets an *auto*
    box beside its number. Every change calls ``on_edit(settings)`` with all
    the group's settings, ready for ``set_blend`` / ``set_constraint``.

    A derived value the user set by hand may equal what the component would
    derive, and then the stored settings cannot tell the two apart; so the
    group remembers, per curve, which *auto* boxes the user unticked.

    Parameters
    ----------
    fields : what to edit (:func:`~.parameters.parameter_fields`).
    em : the theme's font size, for spacing.
    on_edit : called with the settings after the user changed one.
    """

    def __init__(self, fields: tuple[ParameterField, ...], em: float, on_edit: Callable[[dict], None]):
        self.fields = fields
        self.on_edit = on_edit
        self.widget = gui.VGrid(2, int(0.3 * em))
        self._inputs: dict[str, Any] = {}
        self._auto: dict[str, gui.Checkbox] = {}
        self._manual: dict[object, set[str]] = {}  # shown key (curve id) -> derived settings set by hand
        self._key = None
        self._updating = False
        for field in fields:
            label = gui.Label(field.label)
            label.tooltip = field.tooltip
            self.widget.add_child(label)
            self.widget.add_child(self._build(field, em))

    @property
    def empty(self) -> bool:
        return not self.fields

    def _build(self, field: ParameterField, em: float):
        if field.widget in ("int", "float"):
            edit = gui.NumberEdit(gui.NumberEdit.INT if field.widget == "int" else gui.NumberEdit.DOUBLE)
            edit.set_limits(*field.limits)
            edit.set_on_value_changed(lambda value: self._changed())
            control = edit
        elif field.widget == "choice":
            control = gui.Combobox()
            for choice in field.choices:
                control.add_item(str(choice))
            control.set_on_selection_changed(lambda text, index: self._changed())
        elif field.widget == "check":
            control = gui.Checkbox("")
            control.set_on_checked(lambda on: self._changed())
        else:
            control = gui.TextEdit()
            control.set_on_value_changed(lambda text: self._changed())
        control.tooltip = field.tooltip
        self._inputs[field.name] = control
        if not field.derived:
            return control
        row = gui.Horiz(int(0.3 * em))
        row.add_child(control)
        auto = gui.Checkbox("auto")
        auto.tooltip = "let the component derive it: " + field.tooltip
        auto.set_on_checked(lambda on, n=field.name: self._auto_checked(n, on))
        self._auto[field.name] = auto
        row.add_child(auto)
        return row

    def show(self, shown: dict[str, ShownValue], enabled: bool, key=None) -> None:
        """Show these values (of the curve ``key``); the widgets take input only when ``enabled``."""
        self._key = key
        manual = self._manual.get(key, set())
        self._updating = True
        try:
            for field in self.fields:
                control = self._inputs[field.name]
                value = shown.get(field.name, ShownValue(field.default))
                auto = self._auto.get(field.name)
                is_auto = auto is not None and value.auto and field.name not in manual
                if auto is not None:
                    auto.checked = is_auto
                    auto.enabled = enabled
                control.enabled = enabled and not is_auto
                if value.value is not None:
                    _set_value(control, field, value.value)
        finally:
            self._updating = False

    def settings(self) -> dict:
        """The group's settings as the widgets hold them (automatic ones as None)."""
        values = {field.name: _get_value(self._inputs[field.name], field) for field in self.fields}
        auto = {name for name, box in self._auto.items() if box.checked}
        return edited_parameters(self.fields, values, auto)

    def forget(self, key) -> None:
        """Drop what the user set by hand for the curve ``key`` (its settings start over from defaults)."""
        self._manual.pop(key, None)

    def _auto_checked(self, name: str, on: bool) -> None:
        if self._updating:
            return
        manual = self._manual.setdefault(self._key, set())
        if on:
            manual.discard(name)
        else:
            manual.add(name)
        self._changed()

    def _changed(self) -> None:
        if self._updating:
            return
        self.on_edit(self.settings())


def _set_value(control, field: ParameterField, value) -> None:
    if field.widget == "int":
        control.int_value = int(value)
    elif field.widget == "float":
        control.double_value = float(value)
    elif field.widget == "choice":
        if value in field.choices:
            control.selected_index = field.choices.index(value)
    elif field.widget == "check":
        control.checked = bool(value)
    else:
        control.text_value = str(value)


def _get_value(control, field: ParameterField):
    if field.widget == "int":
        return control.int_value
    if field.widget == "float":
        return control.double_value
    if field.widget == "choice":
        return field.choices[control.selected_index] if 0 <= control.selected_index < len(field.choices) else None
    if field.widget == "check":
        return control.checked
    return control.text_value
