"""The plugin manager: built-in and third-party plugins, loaded the same way."""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Iterable

import pluggy

from . import hookspecs
from .errors import PluginError

#: The entry-point group every plugin (built-in or not) registers under.
ENTRY_POINT_GROUP = "sdeform"

hookimpl = pluggy.HookimplMarker("sdeform")


def get_plugin_manager(plugins: Iterable[Any] = (), entry_points: bool = True) -> pluggy.PluginManager:
    """Return a fresh plugin manager with the entry-point plugins and ``plugins``.

    Each call builds a new manager (no global state), so every Document and
    test has its own. A plugin that fails to import, or implements a hook
    that does not exist, raises :class:`PluginError` naming it.
    """
    pm = pluggy.PluginManager("sdeform")
    pm.add_hookspecs(hookspecs)
    if entry_points:
        for ep in _entry_points():
            if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
                continue
            try:
                plugin = ep.load()
            except Exception as exc:  # any import failure is the plugin's
                raise PluginError(f"plugin {ep.name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}") from exc
            _register(pm, plugin, ep.name)
    for plugin in plugins:
        _register(pm, plugin, getattr(plugin, "__name__", None) or type(plugin).__name__)
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginError(f"plugin {exc.plugin!r}: {exc}") from exc
    return pm


def _entry_points():
    eps = metadata.entry_points()
    selected = eps.select(group=ENTRY_POINT_GROUP) if hasattr(eps, "select") else eps.get(ENTRY_POINT_GROUP, [])
    seen = {}
    for ep in selected:  # the same distribution may be visible twice (editable + site)
        seen.setdefault(ep.name, ep)
    return sorted(seen.values(), key=lambda ep: ep.name)


def _register(pm: pluggy.PluginManager, plugin: Any, name: str | None) -> None:
    try:
        pm.register(plugin, name=name)
    except ValueError as exc:
        raise PluginError(f"plugin {name!r} is already registered: {exc}") from exc
    except pluggy.PluginValidationError as exc:
        raise PluginError(f"plugin {name!r} is invalid: {exc}") from exc


@dataclass
class Registry:
    """Components of one kind by unique name, with the plugin that provided each."""

    kind: str
    items: dict[str, Any] = field(default_factory=dict)
    owners: dict[str, str] = field(default_factory=dict)

    def add(self, component: Any, plugin: str) -> None:
        name = getattr(component, "name", None)
        if not isinstance(name, str) or not name:
            raise PluginError(f"plugin {plugin!r} returned a {self.kind} without a name: {component!r}")
        if name in self.items:
            raise PluginError(
                f"{self.kind} name {name!r} is provided by both plugin {self.owners[name]!r} and plugin {plugin!r}"
            )
        self.items[name] = component
        self.owners[name] = plugin

    def get(self, name: str) -> Any:
        try:
            return self.items[name]
        except KeyError:
            known = ", ".join(sorted(self.items)) or "none"
            raise PluginError(f"unknown {self.kind} {name!r}; installed: {known}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.items

    def __iter__(self):
        return iter(sorted(self.items))

    def version(self, name: str) -> str:
        return str(getattr(self.items[name], "version", "0"))


@dataclass
class Components:
    """Every component the loaded plugins provide, by kind."""

    handle_sources: Registry
    blend_schemes: Registry
    constraints: Registry
    commands: Registry

    def describe(self) -> list[tuple[str, str, str, str]]:
        """Rows (kind, name, plugin, version) of every component, sorted."""
        rows = []
        for reg in (self.handle_sources, self.blend_schemes, self.constraints, self.commands):
            for name in reg:
                rows.append((reg.kind, name, reg.owners[name], reg.version(name)))
        return rows


def collect_components(pm: pluggy.PluginManager) -> Components:
    """Call every component hook of every plugin, naming the plugin on failure."""
    comps = Components(
        Registry("handle source"), Registry("blend scheme"), Registry("constraint"), Registry("command")
    )
    for hook_name, registry in (
        ("sdeform_handle_sources", comps.handle_sources),
        ("sdeform_blend_schemes", comps.blend_schemes),
        ("sdeform_constraints", comps.constraints),
        ("sdeform_commands", comps.commands),
    ):
        hook = getattr(pm.hook, hook_name)
        for impl in reversed(hook.get_hookimpls()):  # registration order
            try:
                result = impl.function()
            except Exception as exc:
                raise PluginError(f"plugin {impl.plugin_name!r} failed in {hook_name}: {type(exc).__name__}: {exc}") from exc
            for component in result or ():
                registry.add(component, impl.plugin_name)
    return comps


def call_observers(pm: pluggy.PluginManager, **kwargs) -> None:
    """Run ``sdeform_command_applied``; an observer that raises is reported by name."""
    for impl in reversed(pm.hook.sdeform_command_applied.get_hookimpls()):
        try:
            impl.function(**{k: kwargs[k] for k in impl.argnames})
        except Exception as exc:
            raise PluginError(
                f"plugin {impl.plugin_name!r} failed in sdeform_command_applied: {type(exc).__name__}: {exc}"
            ) from exc
