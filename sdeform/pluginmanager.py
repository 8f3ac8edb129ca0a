"""The plugin manager: built-in and third-party plugins, loaded the same way.

One manager per process holds the installed plugins
(:func:`default_plugin_manager`); a manager with extra plugins is an
explicit context of its own (:func:`get_plugin_manager`). Hooks are called
through pluggy; when an implementation raises, the error names its plugin.
"""

from __future__ import annotations

import logging
import threading
import weakref
from dataclasses import dataclass, field
from importlib import metadata
from typing import Any, Iterable

import pluggy

from . import hookspecs
from .errors import PluginError, first_frame_in

#: The entry-point group every plugin (built-in or not) registers under.
ENTRY_POINT_GROUP = "sdeform"

hookimpl = pluggy.HookimplMarker("sdeform")

log = logging.getLogger(__name__)


def get_plugin_manager(plugins: Iterable[Any] = (), entry_points: bool = True,
                       skip_broken: bool = False) -> pluggy.PluginManager:
    """Return a new plugin manager with the entry-point plugins and ``plugins``.

    Each call builds a new manager: an explicit context, e.g. a test that
    registers its own plugins. Everything else shares
    :func:`default_plugin_manager`. An entry-point plugin that fails to
    import, or implements a hook that does not exist, raises
    :class:`PluginError` naming it; with ``skip_broken`` it is left out
    instead, with a one-line warning on the ``sdeform.pluginmanager`` logger.
    """
    pm = pluggy.PluginManager("sdeform")
    pm.add_hookspecs(hookspecs)
    if entry_points:
        for ep in _entry_points():
            if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
                continue
            try:
                plugin = ep.load()
                _register(pm, plugin, ep.name)
            except Exception as exc:  # any import failure is the plugin's
                if isinstance(exc, PluginError):
                    message = str(exc)
                else:
                    message = f"plugin {ep.name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}"
                if not skip_broken:
                    raise PluginError(message) from exc
                log.warning("%s; skipped", " ".join(message.split()))
                pm.set_blocked(ep.name)
    for plugin in plugins:
        _register(pm, plugin, getattr(plugin, "__name__", None) or type(plugin).__name__)
    while True:
        try:
            pm.check_pending()
            break
        except pluggy.PluginValidationError as exc:
            name = pm.get_name(exc.plugin) if skip_broken else None
            if name is None or name not in {ep.name for ep in _entry_points()}:
                raise PluginError(f"plugin {exc.plugin!r}: {exc}") from exc
            log.warning("plugin %r: %s; skipped", name, " ".join(str(exc).split()))
            pm.unregister(exc.plugin)
            pm.set_blocked(name)
    log.debug("plugin manager with %d plugins: %s", len(pm.get_plugins()),
              ", ".join(sorted(n for n, _ in pm.list_name_plugin())))
    return pm


_DEFAULT_LOCK = threading.Lock()
_DEFAULT: dict[tuple, pluggy.PluginManager] = {}
_SKIP_BROKEN = [False]


def skip_broken_plugins(enabled: bool = True) -> bool:
    """Make :func:`default_plugin_manager` leave out (with a warning) installed plugins that fail to load;
    return the previous setting.

    For applications, such as the ``sdeform`` command line, that should keep
    working when one third-party plugin is broken; the library's default is
    to raise :class:`PluginError`.
    """
    previous, _SKIP_BROKEN[0] = _SKIP_BROKEN[0], bool(enabled)
    return previous


def default_plugin_manager() -> pluggy.PluginManager:
    """The process's plugin manager of the installed (entry-point) plugins.

    Built on first use and shared by every Document, ``load_mesh`` and app
    after that. A plugin installed or removed while the process runs (a
    new entry point in the ``sdeform`` group) gives a new manager on the next
    call; looking the entry points up costs a few milliseconds.
    """
    installed = (tuple((ep.name, ep.value) for ep in _entry_points()), _SKIP_BROKEN[0])
    with _DEFAULT_LOCK:
        pm = _DEFAULT.get(installed)
        if pm is None:
            _DEFAULT.clear()
            pm = _DEFAULT[installed] = get_plugin_manager(skip_broken=_SKIP_BROKEN[0])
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

    def parameters(self, kind: str, name: str) -> tuple:
        """The settings (``sdeform.Parameter``) a component declares; () if it declares none."""
        registry = {r.kind: r for r in (self.handle_sources, self.blend_schemes, self.constraints, self.commands)}
        return tuple(getattr(registry[kind].get(name), "parameters", ()) or ())

    def describe(self) -> list[tuple[str, str, str, str]]:
        """Rows (kind, name, plugin, version) of every component, sorted."""
        rows = []
        for reg in (self.handle_sources, self.blend_schemes, self.constraints, self.commands):
            for name in reg:
                rows.append((reg.kind, name, reg.owners[name], reg.version(name)))
        return rows


_COMPONENT_HOOKS = (("sdeform_handle_sources", "handle_sources"), ("sdeform_blend_schemes", "blend_schemes"),
                    ("sdeform_constraints", "constraints"), ("sdeform_commands", "commands"))


def collect_components(pm: pluggy.PluginManager) -> Components:
    """Call every component hook through pluggy, plugin by plugin, naming the plugin on failure."""
    comps = Components(
        Registry("handle source"), Registry("blend scheme"), Registry("constraint"), Registry("command")
    )
    plugins = pm.get_plugins()
    for hook_name, kind in _COMPONENT_HOOKS:
        registry = getattr(comps, kind)
        for impl in reversed(getattr(pm.hook, hook_name).get_hookimpls()):  # registration order
            # A caller that sees only this plugin's implementation: pluggy runs it (and any
            # hook wrappers), and the components it returns are known to come from it.
            only = pm.subset_hook_caller(hook_name, remove_plugins=[p for p in plugins if p is not impl.plugin])
            try:
                results = only()
            except Exception as exc:
                raise PluginError(f"plugin {impl.plugin_name!r} failed in {hook_name}: {type(exc).__name__}: {exc}") from exc
            for result in results:
                for component in result or ():
                    registry.add(component, impl.plugin_name)
    return comps


_COMPONENTS: "weakref.WeakKeyDictionary[pluggy.PluginManager, Components]" = weakref.WeakKeyDictionary()


def components_of(pm: pluggy.PluginManager) -> Components:
    """The components of a manager's plugins, collected once per manager."""
    comps = _COMPONENTS.get(pm)
    if comps is None:
        comps = _COMPONENTS[pm] = collect_components(pm)
    return comps


def call_observers(pm: pluggy.PluginManager, **kwargs) -> None:
    """Run ``sdeform_command_applied`` through pluggy; an observer that raises is reported by name."""
    hook = pm.hook.sdeform_command_applied
    try:
        hook(**kwargs)
    except Exception as exc:
        raise PluginError(f"plugin {_culprit(hook, exc)!r} failed in sdeform_command_applied: "
                          f"{type(exc).__name__}: {exc}") from exc


def _culprit(hook, exc: BaseException) -> str:
    """The name of the plugin whose implementation of ``hook`` raised ``exc`` (from its traceback)."""
    codes = {impl.function.__code__: impl.plugin_name for impl in hook.get_hookimpls()
             if hasattr(impl.function, "__code__")}
    return first_frame_in(exc, codes) or "unknown"
