"""The ``sdeform`` command line: demo, plugins, and verbs from app modules and plugins."""

from __future__ import annotations

import argparse
import importlib
import sys

import sdeform

#: App modules that add verbs; each has ``add_subcommands(subparsers)``.
APP_MODULES = ["sdeform_apps.demo", "sdeform_apps.session_cli"]


def cmd_plugins(args) -> int:
    """List every loaded component with its plugin and version."""
    pm = sdeform.get_plugin_manager()
    from sdeform.pluginmanager import collect_components

    rows = collect_components(pm).describe()
    readers = [impl.plugin_name for impl in pm.hook.sdeform_read_mesh.get_hookimpls()]
    width = max([len(r[1]) for r in rows] + [4])
    print(f"{'kind':<14} {'name':<{width}} {'plugin':<30} version")
    for kind, name, plugin, version in rows:
        print(f"{kind:<14} {name:<{width}} {plugin:<30} {version}")
    for plugin in readers:
        print(f"{'mesh reader':<14} {'-':<{width}} {plugin:<30} -")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sdeform", description="Pose 3D scans with sketched curves.")
    parser.add_argument("--version", action="version", version=f"sdeform {sdeform.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("plugins", help="list the loaded plugin components")
    p.set_defaults(func=cmd_plugins)
    for name in APP_MODULES:
        importlib.import_module(name).add_subcommands(sub)
    sdeform.get_plugin_manager().hook.sdeform_cli_subcommands(subparsers=sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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
