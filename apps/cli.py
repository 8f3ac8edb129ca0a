"""The ``sdeform`` command line: demo, plugins, and verbs from app modules and plugins."""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

import sdeform
from sdeform.pluginmanager import components_of

#: App modules that add verbs; each has ``add_subcommands(subparsers)``.
APP_MODULES = ["sdeform_apps.demo", "sdeform_apps.session_cli"]


def cmd_plugins(args) -> int:
    """List every loaded component with its plugin and version, and the settings each takes."""
    pm = sdeform.default_plugin_manager()
    components = components_of(pm)
    rows = components.describe()
    readers = [impl.plugin_name for impl in pm.hook.sdeform_read_mesh.get_hookimpls()]
    width = max([len(r[1]) for r in rows] + [4])
    print(f"{'kind':<14} {'name':<{width}} {'plugin':<30} version")
    for kind, name, plugin, version in rows:
        print(f"{kind:<14} {name:<{width}} {plugin:<30} {version}")
        for parameter in components.parameters(kind, name):
            default = "derived" if parameter.default is None else repr(parameter.default)
            print(f"{'':<14}   {parameter.name} = {default}: {parameter.describe()}"
                  + (f"; {parameter.help}" if parameter.help else ""))
    for plugin in readers:
        print(f"{'mesh reader':<14} {'-':<{width}} {plugin:<30} -")
    return 0


def configure_logging(verbose: bool = False, quiet: bool = False) -> None:
    """Diagnostics of the ``sdeform`` loggers to stderr: warnings by default, debug with
    ``verbose``, errors only with ``quiet``."""
    level = logging.DEBUG if verbose else logging.ERROR if quiet else logging.WARNING
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("sdeform: %(levelname)s: %(name)s: %(message)s"))
    for name in ("sdeform", "sdeform_builtins", "sdeform_apps"):
        logger = logging.getLogger(name)
        logger.handlers[:] = [handler]
        logger.setLevel(level)
        logger.propagate = False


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
    sdeform.default_plugin_manager().hook.sdeform_cli_subcommands(subparsers=sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(verbose=args.verbose, quiet=args.quiet)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except sdeform.SdeformError as exc:
        print(f"sdeform: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
