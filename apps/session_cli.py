"""CLI verbs on session files: ``sdeform info``, ``export``, ``export-animation``, ``render``.

``info`` reads and checks the file without replaying it, so it also works
(and says what is missing) when a plugin the session needs is not installed;
``export`` and ``render`` reopen the session and use its saved pose,
``export-animation`` its keys.
"""

from __future__ import annotations

import os

import sdeform
from sdeform.commands import decode_curve, decode_links
from sdeform.errors import PluginError, SdeformError, SessionError
from sdeform.io import mesh_formats
from sdeform.pluginmanager import components_of
from sdeform.replay import KINDS
from sdeform.session import read_session

from .terminal import printable

VIEWS = ("front", "side", "top", "iso")


def add_subcommands(subparsers) -> None:
    p = subparsers.add_parser("info", help="describe a session: mesh, curves, links, plugins, history")
    p.add_argument("session", help="a .sdeform session file")
    p.set_defaults(func=cmd_info)
    p = subparsers.add_parser("export", help="write the posed mesh of a session")
    p.add_argument("session", help="a .sdeform session file")
    p.add_argument("out", help="output mesh: OUT.obj, .ply, .glb, .gltf, .off, .stl "
                               "or another format a plugin writes (sdeform plugins lists them)")
    p.set_defaults(func=cmd_export)
    p = subparsers.add_parser("export-animation", help="write the keyed animation of a session (docs/animation.md)")
    p.add_argument("session", help="a .sdeform session file with keys")
    p.add_argument("out", help="OUT.glb or .gltf (morph targets), OUT.pc2 (point cache and its rest mesh), or a "
                               "mesh suffix for a numbered sequence: OUT_####.obj, .ply, ...")
    p.add_argument("--fps", type=float, default=24.0, help="frames per second (default 24); frame k is at k/fps s")
    p.add_argument("--start", type=float, default=None, help="first time in seconds (default 0)")
    p.add_argument("--end", type=float, default=None, help="last time in seconds (default: the last key)")
    p.add_argument("--baked", action="store_true", help="glTF: one morph target per frame (exact in-betweens) "
                                                        "instead of one per key")
    p.add_argument("--rest", default=None, help="PC2: where to write the rest mesh (default OUT.obj)")
    p.set_defaults(func=cmd_export_animation)
    p = subparsers.add_parser("render", help="render the posed mesh of a session to a PNG picture")
    p.add_argument("session", help="a .sdeform session file")
    p.add_argument("out", help="output picture, OUT.png")
    p.add_argument("--view", choices=VIEWS, default="front", help="camera direction (default: front)")
    p.add_argument("--width", type=int, default=1024, help="picture width in pixels (default 1024)")
    p.add_argument("--height", type=int, default=768, help="picture height in pixels (default 768)")
    p.add_argument("--no-curves", action="store_true", help="draw the mesh only, without curves and control points")
    p.set_defaults(func=cmd_render)


def _size(n_bytes: int) -> str:
    for unit in ("bytes", "kB", "MB", "GB"):
        if n_bytes < 1000 or unit == "GB":
            return f"{n_bytes:.0f} {unit}" if unit == "bytes" else f"{n_bytes:.1f} {unit}"
        n_bytes /= 1000
    return ""


def _installed():
    """The installed components, or None (and the reason) if the plugins fail to load."""
    try:
        return components_of(sdeform.default_plugin_manager()), ""
    except PluginError as exc:
        return None, str(exc)


def cmd_info(args) -> int:
    """Print what a session holds, and whether its plugins are installed.

    Every text from the file (names, sources, plugins, versions) is printed
    through :func:`printable`, so escape sequences in it never reach the
    terminal. The file is checked before anything is printed.
    """
    info = read_session(args.session)
    mesh, state, history = info.mesh, info.state, info.history
    curves = []
    for k, record in enumerate(state["curves"]):
        try:
            curves.append(decode_curve(record, mesh.n_vertices))
        except SdeformError as exc:
            raise SessionError(f"{info.name}: curve record {k}: {exc}") from None
        except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:
            raise SessionError(f"{info.name}: curve record {k} is malformed ({type(exc).__name__}: {exc})") from None
    links = state["links"]
    try:
        decode_links(links)
    except SessionError as exc:
        raise SessionError(f"{info.name}: state links: {exc}") from None
    print(f"session   {printable(args.session, limit=4096)} ({_size(info.n_bytes)}, format version {info.format_version}, "
          f"written by {printable(info.writer['name'])} {printable(info.writer['version'])})")
    print(f"mesh      {printable(mesh.name)}: {mesh.n_vertices:,} vertices, {mesh.n_faces:,} faces")
    if mesh.attributes is not None:
        print(f"          {printable(mesh.attributes.describe(), limit=400)}")
    print(f"curves    {len(curves)}")
    for c in curves:
        constraints = ", ".join(printable(name) for name, _ in c.constraints) or "none"
        print(f"  {c.id:>4}  {printable(c.kind):<8}  from {printable(c.source or '?'):<20}  {c.n_points} control points  "
              f"ROI {c.roi.size:,} vertices  {'posed' if c.is_edited else 'at rest'}  "
              f"blend {printable(c.blend[0])}  constraints {constraints}")
    print(f"links     {len(links)}")
    for a_curve, a_index, b_curve, b_index in links:
        print(f"        curve {a_curve} point {a_index}  <->  curve {b_curve} point {b_index}")
    n, index = len(history["commands"]), history["index"]
    times = [record.get("time") for record in state["keys"] if isinstance(record, dict)]
    print(f"keys      {len(times)}" + (f" at {', '.join(f'{t:g}' for t in times if isinstance(t, float))} s"
                                       if times else ""))
    print(f"history   {n:,} steps, at step {index:,} ({n - index:,} to redo)")
    components, problem = _installed()
    print(f"plugins   {len(info.components)} components used"
          + (f" (plugins failed to load: {printable(problem, limit=400)})" if problem else ""))
    for r in info.components:
        if r["plugin"] is None:
            status = "not required"
        elif components is None:
            status = "unknown"
        else:
            registry = getattr(components, KINDS[r["kind"]])
            if r["name"] not in registry:
                status = "missing"
            elif registry.version(r["name"]) != r["version"]:
                status = f"installed, version {registry.version(r['name'])}"
            else:
                status = "installed"
        source = f"plugin {printable(r['plugin'])} {printable(r['version'])}" if r["plugin"] else "no plugin"
        if r["distribution"]:
            source += f" ({printable(r['distribution'])} {printable(r['distribution_version'])})"
        print(f"  {printable(r['kind']):<13}  {printable(r['name']):<22}  {source:<48}  {printable(status)}")
    return 0


def cmd_export(args) -> int:
    """Write the session's posed mesh; the format comes from the suffix."""
    suffix = os.path.splitext(args.out)[1].lower()
    writable = export_suffixes()
    if suffix not in writable:
        raise sdeform.MeshError(f"{args.out}: export writes {', '.join(writable)}, not {suffix or 'no suffix'!r}")
    doc = sdeform.open_session(args.session)
    doc.export_mesh(args.out)
    print(f"wrote {printable(args.out, limit=4096)} ({doc.mesh.n_vertices:,} vertices, {doc.mesh.n_faces:,} faces)")
    return 0


def cmd_export_animation(args) -> int:
    """Write the session's keyed animation, with a progress bar on stderr (when it is a terminal)."""
    from tqdm import tqdm

    doc = sdeform.open_session(args.session)
    with tqdm(desc="export", unit="frame", disable=None if not args.quiet else True, leave=False) as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

        written = doc.export_animation(args.out, fps=args.fps, start=args.start, end=args.end, baked=args.baked,
                                       rest_path=args.rest, progress=progress)
    keys = ", ".join(f"{t:g}" for t in doc.keys)
    shown = printable(written[0], limit=4096) + (f" ... {printable(written[-1], limit=4096)}" if len(written) > 2
                                                 else "".join(f", {printable(w, limit=4096)}" for w in written[1:]))
    print(f"wrote {shown} ({doc.mesh.n_vertices:,} vertices; keys at {keys} s; {args.fps:g} fps)")
    return 0


def export_suffixes() -> list[str]:
    """The suffixes ``export`` writes: every format a plugin declares writing (``sdeform_mesh_formats``)."""
    return list(dict.fromkeys(fmt.suffix.lower() for fmt, _ in mesh_formats() if fmt.write))


def cmd_render(args) -> int:
    """Render the session's posed mesh (and its curves) offscreen to a PNG, on the CPU (docs/pictures.md)."""
    if os.path.splitext(args.out)[1].lower() != ".png":
        raise SdeformError(f"{args.out}: render writes PNG pictures (OUT.png)")
    if args.width < 16 or args.height < 16:
        raise SdeformError(f"picture size {args.width}x{args.height} is too small (at least 16x16)")
    doc = sdeform.open_session(args.session)
    from sdeform_apps import pictures

    positions = doc.positions
    items = [pictures.MeshItem(positions, doc.mesh.faces)]
    if not args.no_curves:
        for cid in doc.curves:
            field = doc.frame_field(cid)
            items.append(pictures.LineItem(pictures.polyline_segments(field.positions)))
            items.append(pictures.MarkerItem(doc.posed_control_points(cid)))
    camera = pictures.camera_for(positions, view=args.view, width=args.width, height=args.height)
    pictures.render_meshes(items, camera, path=args.out)
    print(f"wrote {printable(args.out, limit=4096)} ({args.width}x{args.height}, {args.view} view)")
    return 0
