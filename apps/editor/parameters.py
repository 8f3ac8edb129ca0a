"""The side panel's widgets for a component's settings, read from its declared parameters.

Every blend scheme and constraint declares its settings as a tuple of
:class:`sdeform.Parameter` (``component.parameters``: name, kind, default,
range, choices, help), so the panel never copies a plugin's defaults and a
third-party scheme with its own settings gets widgets too (docs/plugins.md).
This module turns such a schema into widget descriptions and widget values
back into the settings to pass to ``set_blend`` / ``set_constraint``; the
Open3D widgets that show them are in :mod:`parameter_widgets`. No Open3D
import here, so the mapping is tested without a window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import sdeform

#: The range an Open3D NumberEdit has when nothing narrower is set; an open bound gets this one.
NUMBER_EDIT_RANGE = (-2e9, 2e9)

#: Widget kinds: a number edit (integer or decimal), a combo box, a check box, a text field.
WIDGETS = ("int", "float", "choice", "check", "text")


@dataclass(frozen=True)
class ParameterField:
    """One widget of a component's settings.

    ``limits`` are the inclusive bounds of a number edit (an excluded minimum
    becomes the next allowed value), None for other widgets. A ``default`` of
    None marks a setting the component derives from the others (``derived``):
    the panel offers an *auto* box that passes None to let it do so.
    """

    name: str
    label: str
    widget: str
    default: Any
    limits: tuple[float, float] | None = None
    choices: tuple = ()
    tooltip: str = ""

    @property
    def derived(self) -> bool:
        return self.default is None


@dataclass(frozen=True)
class ShownValue:
    """What a widget shows: the value (None: not known) and, for a derived setting, whether it is automatic."""

    value: Any
    auto: bool = False


def parameter_fields(component: Any, owner: str) -> tuple[ParameterField, ...]:
    """The widgets for ``component``'s declared ``parameters``, in declaration order.

    A component without a ``parameters`` attribute has no settings to show.
    ``owner`` names the component in errors ("blend scheme 'rings'"); an entry
    that is not a :class:`sdeform.Parameter`, or has a kind the editor cannot
    edit, raises :class:`sdeform.PluginError`.
    """
    schema = getattr(component, "parameters", None)
    if schema is None:
        return ()
    if isinstance(schema, (str, bytes)) or not hasattr(schema, "__iter__"):
        raise sdeform.PluginError(f"{owner}: parameters must be a tuple of sdeform.Parameter, got {schema!r}")
    fields = []
    for parameter in schema:
        if not isinstance(parameter, sdeform.Parameter):
            raise sdeform.PluginError(f"{owner}: parameters must be sdeform.Parameter entries, got {parameter!r}")
        fields.append(_field(parameter, owner))
    return tuple(fields)


def _field(parameter: sdeform.Parameter, owner: str) -> ParameterField:
    kind = parameter.kind
    label = parameter.name.replace("_", " ")
    tooltip = f"{parameter.help} ({parameter.describe()})" if parameter.help else parameter.describe()
    if kind is bool:  # before int: bool is an int subclass
        return ParameterField(parameter.name, label, "check", parameter.default, tooltip=tooltip)
    if kind is str:
        widget = "choice" if parameter.choices else "text"
        return ParameterField(parameter.name, label, widget, parameter.default, choices=tuple(parameter.choices),
                              tooltip=tooltip)
    if kind not in (int, float):
        raise sdeform.PluginError(f"{owner}: parameter {parameter.name!r} has kind {kind!r}; "
                                  "the editor edits float, int, bool and str settings")
    low = NUMBER_EDIT_RANGE[0] if parameter.minimum is None else float(parameter.minimum)
    high = NUMBER_EDIT_RANGE[1] if parameter.maximum is None else float(parameter.maximum)
    if parameter.minimum is not None and parameter.above_minimum:
        # A number edit clamps to inclusive limits: the smallest value the component accepts.
        low = math.floor(low) + 1.0 if kind is int else math.nextafter(low, math.inf)
    if kind is int:
        low, high = float(math.ceil(low)), float(math.floor(high))
    if low > high:
        raise sdeform.PluginError(f"{owner}: parameter {parameter.name!r} allows no value "
                                  f"({parameter.describe()})")
    return ParameterField(parameter.name, label, "int" if kind is int else "float", parameter.default,
                          limits=(low, high), tooltip=tooltip)


def shown_values(component: Any, fields: tuple[ParameterField, ...],
                 stored: Mapping[str, Any] | None) -> dict[str, ShownValue]:
    """What each widget shows for the settings ``stored`` on a curve (None or missing: defaults).

    A derived setting (default None) is automatic when its stored value is
    what the component derives from the other stored settings (its
    ``validate`` with that setting left out); the number shown is then the
    derived value.
    """
    stored = dict(stored or {})
    shown = {}
    for field in fields:
        value = stored.get(field.name)
        if not field.derived:
            shown[field.name] = ShownValue(field.default if value is None else value)
            continue
        others = {f.name: stored[f.name] for f in fields if f.name in stored and f.name != field.name}
        derived = _derive(component, field.name, others)
        auto = value is None or (derived is not None and derived == value)
        shown[field.name] = ShownValue(derived if value is None else value, auto)
    return shown


def _derive(component: Any, name: str, others: Mapping[str, Any]) -> Any:
    validate = getattr(component, "validate", None)
    if validate is None:
        return None
    try:
        return validate(**others, **{name: None}).get(name)
    except sdeform.SdeformError:  # stored settings the installed version refuses: nothing to derive
        return None


def edited_parameters(fields: tuple[ParameterField, ...], values: Mapping[str, Any],
                      auto: frozenset[str] | set[str] = frozenset()) -> dict[str, Any]:
    """The settings to pass to ``set_blend`` / ``set_constraint`` for the widgets' ``values``.

    Numbers are converted to the field's kind (a number edit reports floats);
    a derived setting whose *auto* box is ticked (in ``auto``) is passed as
    None so the component derives it. A field without a value is left out
    (the component's default applies).
    """
    out = {}
    for field in fields:
        if field.derived and field.name in auto:
            out[field.name] = None
            continue
        value = values.get(field.name)
        if value is None:
            continue
        if field.widget == "int":
            value = int(round(float(value)))
        elif field.widget == "float":
            value = float(value)
        elif field.widget == "check":
            value = bool(value)
        out[field.name] = value
    return out
