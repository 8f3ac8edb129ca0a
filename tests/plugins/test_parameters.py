"""Components declare their settings once (sdeform.Parameter); validate, create, the CLI and the editor read them."""

from __future__ import annotations

import inspect
import math

import pytest

import sdeform
from sdeform import CommandError, Parameter, check_parameters
from sdeform.pluginmanager import components_of

COMPONENTS = components_of(sdeform.default_plugin_manager())
SETTINGS = [(kind, name) for kind, registry in (("blend scheme", COMPONENTS.blend_schemes),
                                                ("constraint", COMPONENTS.constraints)) for name in registry]
SOURCES = list(COMPONENTS.handle_sources)


def test_every_builtin_component_declares_its_settings():
    for kind, registry in (("handle source", COMPONENTS.handle_sources), ("blend scheme", COMPONENTS.blend_schemes),
                           ("constraint", COMPONENTS.constraints)):
        for name in registry:
            params = COMPONENTS.parameters(kind, name)
            assert params, (kind, name)
            assert all(isinstance(p, Parameter) for p in params)
            assert len({p.name for p in params}) == len(params)


@pytest.mark.parametrize("kind, name", SETTINGS)
def test_validate_fills_in_exactly_the_declared_defaults(kind, name):
    registry = COMPONENTS.blend_schemes if kind == "blend scheme" else COMPONENTS.constraints
    component = registry.get(name)
    checked = component.validate()
    declared = {p.name: p.default for p in component.parameters}
    assert set(checked) == set(declared)
    for key, default in declared.items():
        if default is not None:
            assert checked[key] == default and type(checked[key]) is type(default)
        else:  # derived from the others, and itself a valid value
            assert component.parameters[[p.name for p in component.parameters].index(key)].check(checked[key], name)


@pytest.mark.parametrize("name", SOURCES)
def test_a_sources_declared_defaults_are_its_create_defaults(name):
    source = COMPONENTS.handle_sources.get(name)
    signature = inspect.signature(source.create).parameters
    for p in source.parameters:
        assert p.name in signature, (name, p.name)
        assert signature[p.name].default == p.default, (name, p.name)


@pytest.mark.parametrize("kind, name", SETTINGS)
def test_every_declared_bound_is_enforced(kind, name):
    registry = COMPONENTS.blend_schemes if kind == "blend scheme" else COMPONENTS.constraints
    component = registry.get(name)
    for p in component.parameters:
        bad = []
        if p.choices:
            bad.append("no-such-choice")
        if p.kind in (int, float):
            bad.append("text")
            if p.minimum is not None:
                bad.append(p.minimum if p.above_minimum else p.minimum - 1)
            if p.maximum is not None:
                bad.append(p.maximum * 2 + 1)
        if p.kind is float:
            bad.append(math.nan)
        for value in bad:
            with pytest.raises(CommandError, match=p.name):
                component.validate(**{p.name: value})


def test_check_parameters_refuses_unknown_names_and_wrong_types_and_fills_defaults():
    schema = (Parameter("radius", float, 0.5, minimum=0.0, above_minimum=True),
              Parameter("rings", int, 3, minimum=1, maximum=10),
              Parameter("mode", str, "a", choices=("a", "b")),
              Parameter("on", bool, True),
              Parameter("width", float, None, minimum=0.0))
    assert check_parameters("x", schema, {}) == {"radius": 0.5, "rings": 3, "mode": "a", "on": True, "width": None}
    assert check_parameters("x", schema, {"rings": 10, "width": 2})["width"] == 2.0
    for params, message in [({"radius": 0.0}, "radius must be a positive number"),
                            ({"rings": 2.5}, "rings must be a positive integer no larger than 10"),
                            ({"rings": True}, "rings must be"), ({"mode": "c"}, "mode must be 'a' or 'b'"),
                            ({"on": 1}, "on must be true or false"), ({"size": 1}, r"unknown parameters \['size'\]"),
                            ({"radius": math.inf}, "radius must be")]:
        with pytest.raises(CommandError, match=message):
            check_parameters("x", schema, params)


def test_the_cli_lists_each_setting_with_its_default(capsys):
    from sdeform_apps.cli import main

    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "max_rings = 8: a positive integer" in out
    assert "tangent_scale = 0.1" in out and "mode = 'rotate': 'rotate' or 'block'" in out
