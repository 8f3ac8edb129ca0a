"""The ``sdeform`` command line: demo, plugins, and verbs from app modules and plugins.

It never prints a traceback: an error is one line on stderr and a non-zero
exit status (1 for an error, 2 for a usage error, 130 for an interrupt); an
installed plugin that fails to load is one line of warning and is left out
(``--version`` and every verb still work); ``-v`` adds the traceback of an
unexpected error. Text from files is printed through
:func:`sdeform_apps.terminal.printable`.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import traceback

import sdeform
from sdeform.animation import animation_formats
from sdeform.io import mesh_formats, old_style_writers
from sdeform.pluginmanager import components_of, skip_broken_plugins

from .terminal import one_line, printable

log = logging.getLogger("sdeform_apps.cli")

#: App modules that add verbs; each has ``add_subcommands(subparsers)``.
APP_MODULES = ["sdeform_apps.demo", "sdeform_apps.session_cli"]


def cmd_plugins(args) -> int:
    """List every loaded component with its plugin and version, and the settings each takes."""
    pm = sdeform.default_plugin_manager()
    components = components_of(pm)
    rows = components.describe()
    formats = mesh_formats(pm)
    declared = {plugin for _, plugin in formats}
    readers = [impl.plugin_name for impl in pm.hook.sdeform_read_mesh.get_hookimpls() if impl.plugin_name not in declared]
    width = max([len(r[1]) for r in rows] + [4])
    print(f"{'kind':<14} {'name':<{width}} {'plugin':<30} version")
    for kind, name, plugin, version in rows:
        print(f"{kind:<14} {printable(name):<{width}} {printable(plugin):<30} {printable(version)}")
        for parameter in components.parameters(kind, name):
            default = "derived" if parameter.default is None else repr(parameter.default)
            print(printable(f"{'':<14}   {parameter.name} = {default}: {parameter.describe()}"
                            + (f"; {parameter.help}" if parameter.help else ""), limit=400))
    versions = {name: version for _, name, version in _plugin_versions(pm)}
    for fmt, plugin in formats:
        does = " and ".join(k for k, on in (("reads", fmt.read), ("writes", fmt.write)) if on)
        print(printable(f"{'mesh format':<14} {fmt.suffix:<{width}} {plugin:<30} {versions.get(plugin, '-')}", limit=400))
        print(printable(f"{'':<14}   {does}: {fmt.description}", limit=400))
    for fmt, plugin in animation_formats(pm):
        print(printable(f"{'animation':<14} {fmt.suffix:<{width}} {plugin:<30} {versions.get(plugin, '-')}", limit=400))
        print(printable(f"{'':<14}   writes: {fmt.description}", limit=400))
    for plugin in readers:
        print(f"{'mesh reader':<14} {'-':<{width}} {printable(plugin):<30} -")
    for plugin in old_style_writers(pm):
        if plugin not in declared:
            print(f"{'mesh writer':<14} {'?':<{width}} {printable(plugin):<30} -  (old write hook: formats undeclared)")
    return 0


def _plugin_versions(pm):
    """(plugin object, plugin name, distribution version or '-') of every registered plugin."""
    dists = {id(plugin): dist for plugin, dist in pm.list_plugin_distinfo()}
    for name, plugin in pm.list_name_plugin():
        dist = dists.get(id(plugin))
        yield plugin, name, getattr(dist, "version", None) or "-"


def configure_logging(verbose: bool = False, quiet: bool = False) -> None:
    """Diagnostics of the ``sdeform`` loggers to stderr: warnings by default, debug with
    ``verbose``, errors only with ``quiet``."""
    level = logging.DEBUG if verbose else logging.ERROR if quiet else logging.WARNING
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_OneLineFormatter("sdeform: %(levelname)s: %(name)s: %(message)s"))
    for name in ("sdeform", "sdeform_builtins", "sdeform_apps"):
        logger = logging.getLogger(name)
        logger.handlers[:] = [handler]
        logger.setLevel(level)
        logger.propagate = False


class _OneLineFormatter(logging.Formatter):
    """Log records as single safe lines (a plugin's message may hold newlines or escape sequences)."""

    def format(self, record: logging.LogRecord) -> str:
        return one_line(super().format(record))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sdeform", description="Pose 3D scans with sketched curves.")
    parser.add_argument("--version", action="version", version=f"sdeform {sdeform.__version__}")
    noise = parser.add_mutually_exclusive_group()
    noise.add_argument("-v", "--verbose", action="store_true", help="print diagnostics (timings, retries, plugins)")
    noise.add_argument("-q", "--quiet", action="store_true", help="print errors only")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("plugins", help="list the loaded plugin components")
    p.set_defaults(func=cmd_plugins)
    for name in APP_MODULES:
        importlib.import_module(name).add_subcommands(sub)
    try:
        pm = sdeform.default_plugin_manager()
    except sdeform.SdeformError as exc:  # a plugin broken beyond leaving it out
        log.warning("plugins not loaded, their verbs are missing: %s", exc)
        return parser
    for impl in pm.hook.sdeform_cli_subcommands.get_hookimpls():
        try:
            impl.function(subparsers=sub)
        except Exception as exc:  # one plugin's verbs missing, not the whole command line
            log.warning("plugin %r failed to add its verbs: %s: %s", impl.plugin_name, type(exc).__name__, exc)
    return parser


def main(argv=None) -> int:
    """Run the command line; return the exit status. Never raises, never prints a traceback."""
    argv = sys.argv[1:] if argv is None else list(argv)
    # Diagnostics while the parser is built (a broken plugin) follow -q/-v already.
    configure_logging(verbose="-v" in argv or "--verbose" in argv, quiet="-q" in argv or "--quiet" in argv)
    previous = skip_broken_plugins(True)
    try:
        return _run(argv)
    finally:
        skip_broken_plugins(previous)  # main() called in a process that is not the CLI leaves it as it was


def _run(argv: list) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        configure_logging(verbose=args.verbose, quiet=args.quiet)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        return int(args.func(args) or 0)
    except SystemExit as exc:  # argparse: --help, --version, a usage error
        return exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 2
    except sdeform.SdeformError as exc:
        return _fail(f"sdeform: error: {one_line(exc)}")
    except KeyboardInterrupt:
        return _fail("sdeform: interrupted", 130)
    except BrokenPipeError:  # the reader of our output went away (| head): not an error worth a message
        _silence_stdout()
        return 1
    except MemoryError:
        return _fail("sdeform: error: out of memory")
    except Exception as exc:  # a bug: one line, the traceback only with -v
        if "-v" in argv or "--verbose" in argv:
            traceback.print_exc()
        return _fail(f"sdeform: internal error: {type(exc).__name__}: {one_line(exc)} "
                     "(please report it; -v shows where)")


def _fail(message: str, status: int = 1) -> int:
    try:
        print(message, file=sys.stderr)
    except (OSError, ValueError):
        pass
    return status


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that flushing it at exit does not fail again."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
