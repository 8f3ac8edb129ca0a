"""``sdeform-editor [MESH | SESSION]``: open the desktop editor."""

from __future__ import annotations

import argparse
import os
import sys

# The per-event products are small ((n, 7) @ (7, 3) per slab): BLAS threads only add
# synchronisation, which costs the most when the GUI and the renderer compete for cores.
# Set before numpy is imported (it is not, until main() runs).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sdeform-editor",
                                     description="Sketch, drag, twist and save curves on a 3D scan.")
    parser.add_argument("path", nargs="?", help="a mesh (.ply .obj .off .stl .glb) or a session (.sdeform)")
    parser.add_argument("--demo-block", action="store_true", help="start on the procedural block instead of a file")
    parser.add_argument("--save-as", metavar="PATH",
                        help="where Save (Ctrl+S) writes a document opened from a mesh, instead of asking")
    parser.add_argument("--size", default="1280x800", metavar="WxH", help="window size in pixels")
    parser.add_argument("--up", default="auto", metavar="AXIS",
                        help="the model's up axis: auto (guessed from its shape), +x, -x, +y, -y, +z or -z")
    parser.add_argument("--trace", metavar="PATH", help="append JSON lines of cameras, edits and timings to PATH")
    return parser


def _warm_up_in_background() -> None:
    """Let every component that compiles something (the self-intersection pass: numba, cached on
    disk after the first time) do it on a worker thread while the window opens, not on the first
    edit that needs it."""
    import threading

    import sdeform  # not at the top: numpy must see OPENBLAS_NUM_THREADS first
    from sdeform.pluginmanager import components_of

    def warm():
        components = components_of(sdeform.default_plugin_manager())
        for registry in (components.handle_sources, components.blend_schemes, components.constraints):
            for name in registry:
                warm_up = getattr(registry.get(name), "warm_up", None)
                if callable(warm_up):
                    warm_up()

    threading.Thread(target=warm, name="sdeform-jit-warm-up", daemon=True).start()


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    import faulthandler
    import signal

    if hasattr(signal, "SIGUSR1"):  # `kill -USR1 <pid>` prints every thread's stack (hang reports)
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    if args.up.lower() not in ("auto", "+x", "-x", "+y", "-y", "+z", "-z", "x", "y", "z"):
        print(f"sdeform-editor: error: --up must be auto, +x, -x, +y, -y, +z or -z, got {args.up!r}", file=sys.stderr)
        return 2
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"sdeform-editor: error: --size must be WxH, got {args.size!r}", file=sys.stderr)
        return 2

    import sdeform
    from sdeform.shapes import block
    import open3d.visualization.gui as gui

    from .state import OpenDocument, load_document
    from .window import EditorWindow

    document = None
    try:
        if args.demo_block:
            document = OpenDocument(sdeform.Document(block()), None, None)
        elif args.path:
            document = load_document(args.path)
    except sdeform.SdeformError as exc:
        print(f"sdeform-editor: error: {exc}", file=sys.stderr)
        return 1
    _warm_up_in_background()
    app = gui.Application.instance
    app.initialize()
    window = EditorWindow(document, save_as=args.save_as, size=(width, height), trace=args.trace, up=args.up)
    # The editor's own loop (see EditorWindow.loop_step): Open3D handles events and draws
    # in run_one_tick; the window applies coalesced input once per turn.
    import time

    while True:
        start = time.perf_counter()
        if not app.run_one_tick():
            break
        window.loop_step(time.perf_counter() - start)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
