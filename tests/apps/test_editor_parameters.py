"""The panel's blend and constraint widgets come from the components' declared parameters.

:mod:`sdeform_apps.editor.parameters` is Open3D-free: these tests check the
schema-to-widget step and the way back (widget values to the settings the
Document is given), for the installed components and for a third-party one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import sdeform
from sdeform.shapes import block
from sdeform_apps.editor.parameters import NUMBER_EDIT_RANGE, edited_parameters, parameter_fields, shown_values


def _doc(plugins=()):
    return sdeform.Document(block(), plugins=plugins)


def _installed():
    doc = _doc()
    for registry, kind in ((doc.components.blend_schemes, "blend scheme"), (doc.components.constraints, "constraint")):
        for name in registry:
            yield f"{kind} {name!r}", registry.get(name)


def test_every_installed_setting_gets_one_widget_with_the_declared_default():
    seen = set()
    for owner, component in _installed():
        fields = parameter_fields(component, owner)
        assert [f.name for f in fields] == [p.name for p in component.parameters], owner
        for field, parameter in zip(fields, component.parameters):
            assert field.default == parameter.default  # read from the plugin, not copied
            assert field.widget == {bool: "check", int: "int", float: "float"}.get(
                parameter.kind, "choice" if parameter.choices else "text")
            assert parameter.help in field.tooltip and parameter.describe() in field.tooltip
            seen.add((owner, field.name, field.widget))
    # The settings the old panel hard-coded, and the ones it could not show.
    assert {("blend scheme 'gaussian'", "sigma_scale", "float"), ("blend scheme 'rings'", "max_rings", "int"),
            ("blend scheme 'rings'", "sigma", "float"), ("constraint 'rigid-segments'", "tangent_scale", "float"),
            ("constraint 'self-intersection'", "mode", "choice")} <= seen


def test_number_limits_are_the_range_the_component_accepts():
    """Both limits validate; just past them (an excluded minimum included) the component refuses."""
    checked = 0
    for owner, component in _installed():
        for field in parameter_fields(component, owner):
            if field.widget not in ("int", "float"):
                continue
            low, high = field.limits
            step = 1.0 if field.widget == "int" else None
            for value in (low, high):
                value = int(value) if field.widget == "int" else value
                assert component.validate(**{field.name: value})[field.name] == value, (owner, field.name, value)
            below = low - step if step else math.nextafter(low, -math.inf)
            if low > NUMBER_EDIT_RANGE[0]:
                with pytest.raises(sdeform.SdeformError):
                    component.validate(**{field.name: int(below) if step else below})
            checked += 1
    assert checked >= 4


def test_choices_become_a_combo_with_the_declared_choices():
    doc = _doc()
    component = doc.components.constraints.get("self-intersection")
    (field,) = parameter_fields(component, "constraint 'self-intersection'")
    assert field.widget == "choice" and field.choices == tuple(component.parameters[0].choices)
    assert field.default in field.choices and field.limits is None


class _ThirdPartyBlend:
    """A blend scheme as a third-party plugin would declare it, with every kind of setting."""

    name = "test-falloff"
    version = "1.0"
    parameters = (sdeform.Parameter("radius", float, 0.25, help="reach in mesh radii", minimum=0.0,
                                    above_minimum=True, maximum=4.0),
                  sdeform.Parameter("steps", int, 3, minimum=1, maximum=12),
                  sdeform.Parameter("smooth", bool, True),
                  sdeform.Parameter("profile", str, "cosine", choices=("cosine", "linear")),
                  sdeform.Parameter("label", str, "joint"))

    def validate(self, **params):
        return sdeform.check_parameters(f"blend scheme {self.name!r}", self.parameters, params)

    def precompute(self, context, radius=0.25, steps=3, smooth=True, profile="cosine", label="joint"):
        return np.where(context.allowed, 1.0, 0.0)


class _Plugin:
    """Registers the third-party blend and one without declared parameters."""

    __name__ = "test_editor_third_party"

    @staticmethod
    @sdeform.hookimpl
    def sdeform_blend_schemes():
        bare = type("BareBlend", (), {"name": "test-bare", "version": "1.0",
                                      "validate": lambda self, **p: dict(p),
                                      "precompute": lambda self, context, **p: context.allowed * 1.0})
        return [_ThirdPartyBlend(), bare()]


def test_a_third_party_scheme_gets_widgets_for_its_own_settings():
    doc = _doc(plugins=[_Plugin()])
    registry = doc.components.blend_schemes
    fields = parameter_fields(registry.get("test-falloff"), "blend scheme 'test-falloff'")
    assert [(f.name, f.widget) for f in fields] == [("radius", "float"), ("steps", "int"), ("smooth", "check"),
                                                    ("profile", "choice"), ("label", "text")]
    radius, steps = fields[0], fields[1]
    assert radius.limits[0] > 0.0 and radius.limits[1] == 4.0 and radius.label == "radius"
    assert steps.limits == (1.0, 12.0)
    # A component that declares nothing shows nothing (and is not an error).
    assert parameter_fields(registry.get("test-bare"), "blend scheme 'test-bare'") == ()


def test_widget_values_round_trip_through_the_document():
    doc = _doc(plugins=[_Plugin()])
    (cid,) = doc.add_handle("polyline", points=[[-1.5, 0.0, 0.0], [0.0, 0.0, 0.0], [1.5, 0.0, 0.0]])
    component = doc.components.blend_schemes.get("test-falloff")
    fields = parameter_fields(component, "blend scheme 'test-falloff'")
    settings = edited_parameters(fields, {"radius": 0.5, "steps": 7.0, "smooth": False, "profile": "linear",
                                          "label": "knee"})
    assert type(settings["steps"]) is int  # a number edit reports floats; the schema says int
    doc.set_blend(cid, "test-falloff", **settings)
    scheme, stored = doc.curves[cid].blend
    assert scheme == "test-falloff"
    shown = shown_values(component, fields, dict(stored))
    assert {name: value.value for name, value in shown.items()} == settings
    assert not any(value.auto for value in shown.values())


def test_a_derived_setting_is_automatic_until_set_by_hand():
    """rings' sigma defaults to None: derived from max_rings unless the user sets it."""
    doc = _doc()
    (cid,) = doc.add_handle("polyline", points=[[-1.5, 0.0, 0.0], [0.0, 0.0, 0.0], [1.5, 0.0, 0.0]])
    rings = doc.components.blend_schemes.get("rings")
    fields = parameter_fields(rings, "blend scheme 'rings'")
    sigma = next(f for f in fields if f.name == "sigma")
    assert sigma.derived

    doc.set_blend(cid, "rings", **edited_parameters(fields, {"max_rings": 10, "sigma": 1.0}, auto={"sigma"}))
    stored = dict(doc.curves[cid].blend[1])
    shown = shown_values(rings, fields, stored)
    assert shown["sigma"].auto and shown["sigma"].value == rings.validate(max_rings=10)["sigma"]
    # Changing max_rings with sigma automatic derives sigma again (the old panel's behaviour).
    doc.set_blend(cid, "rings", **edited_parameters(fields, {"max_rings": 12, "sigma": shown["sigma"].value},
                                                    auto={"sigma"}))
    assert dict(doc.curves[cid].blend[1])["sigma"] == rings.validate(max_rings=12)["sigma"]
    # A sigma set by hand stays, and is shown as such.
    doc.set_blend(cid, "rings", **edited_parameters(fields, {"max_rings": 12, "sigma": 2.0}))
    shown = shown_values(rings, fields, dict(doc.curves[cid].blend[1]))
    assert not shown["sigma"].auto and shown["sigma"].value == 2.0 and shown["max_rings"].value == 12


def test_missing_stored_settings_show_the_declared_defaults():
    doc = _doc()
    gaussian = doc.components.blend_schemes.get("gaussian")
    fields = parameter_fields(gaussian, "blend scheme 'gaussian'")
    shown = shown_values(gaussian, fields, None)
    assert {name: value.value for name, value in shown.items()} == {p.name: p.default for p in gaussian.parameters}


@pytest.mark.parametrize("schema, message", [
    (("radius",), "must be sdeform.Parameter"),
    ("radius", "must be a tuple of sdeform.Parameter"),
    ((sdeform.Parameter("points", list, None),), "has kind"),
    ((sdeform.Parameter("steps", int, 1, minimum=1, maximum=1, above_minimum=True),), "allows no value"),
])
def test_a_bad_schema_is_a_plugin_error_naming_the_component(schema, message):
    component = type("Broken", (), {"name": "broken", "parameters": schema})()
    with pytest.raises(sdeform.PluginError, match=rf"blend scheme 'broken'.*{message}"):
        parameter_fields(component, "blend scheme 'broken'")



def test_no_editor_module_names_a_components_setting():
    """The editor learns settings from the schemas only: no parameter name is spelled out in its source."""
    from pathlib import Path

    from sdeform_apps.editor.state import TOOL_SETTINGS

    editor = Path(__file__).resolve().parents[2] / "apps" / "editor"
    # "mode" is self-intersection's setting and also the editor's own word for its tool mode.
    names = {p.name for _, component in _installed() for p in component.parameters} - set(TOOL_SETTINGS)
    assert {"sigma_scale", "max_rings"} <= names
    found = [(path.name, name) for path in editor.glob("*.py") for name in names
             if f'"{name}"' in path.read_text(encoding="utf-8") or f"'{name}'" in path.read_text(encoding="utf-8")]
    assert not found, found
