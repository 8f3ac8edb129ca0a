"""Screenshots of the real editor window for docs/editor.md (run by hand, not by pytest).

    SDEFORM_MODELS=/work/shared/models .venv/bin/python tests/apps/make_editor_pictures.py

Drives the editor on horse.ply under a private Xvfb with xdotool (the window tests'
kit, editor_window_kit.py) and writes, cropped and small:

* docs/images/editor-camera.png, -sketch.png, -edit.png, -link.png: one per mode (an
  orbited view; a skeleton stroke being drawn down the near foreleg; the leg linked to
  a body curve, bent at the knee; the first point of a link picked), the model cropped,
  and docs/images/editor-roi.png (R: the regions of interest);
* docs/images/editor-gizmo-rotate.png, -twist.png, -scale.png: each gizmo part while
  it is dragged (the dragged part orange).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
sys.path[:0] = [str(HERE), str(REPO / "tests"), str(REPO / "tests" / "scenes")]

import sdeform  # noqa: E402
from editor_window_kit import SCREEN, Editor, camera_of, ring_sweep, twist_ring_grab  # noqa: E402
from sdeform_apps.editor import gizmo as gz  # noqa: E402
from sdeform_test_support import model_path  # noqa: E402

import horse_walk as hw  # noqa: E402
from editor_window_kit import carried_stroke as _carried, set_view as _set_view  # noqa: E402

OUT = REPO / "docs" / "images"


_LAST: dict = {}  # the screen before the change being photographed


def _mark(editor: Editor, work: Path) -> None:
    """Remember the settled screen now, before an action: its picture must differ from this one
    (the window presents seconds late under load, so a settled screen can still be the old one)."""
    _LAST["image"] = editor.screenshot(work / "before.png")


def _count(image, colour: str) -> int:
    """Pixels of a colour family in an (h, w, 3) 0-255 image: "green" (links), "orange" (the part
    in hand, the selected point), "yellow" (the twist ring)."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    mask = {"green": (g > 140) & (g > r + 60) & (g > b + 50),
            "orange": (r > 200) & (g > 70) & (g < 170) & (b < 80),
            "yellow": (r > 200) & (g > 180) & (b < 90)}[colour]
    return int(mask.sum())


def _shoot(editor: Editor, work: Path, name: str, box, width: int | None = None, shows=None) -> None:
    """Crop ``box`` = (x, y, w, h) screen pixels of the settled screen into docs/images/``name``
    (scaled down to ``width`` pixels if given), once it differs from the screen before the
    action and ``shows(crop)`` holds (the window presents seconds late under load)."""
    shot = work / f"{name}.full.png"
    x, y, w, h = (int(round(v)) for v in box)
    previous = _LAST.get("image")

    def changed(image):
        moved = previous is None or int((np.abs(image - previous).max(axis=2) > 30).sum()) > 300
        return moved and (shows is None or shows(image[y:y + h, x:x + w]))

    image = editor.screenshot(shot, until=changed)
    if not changed(image):
        raise SystemExit(f"{name}: the window shows no change since the last picture (it stopped presenting)")
    _LAST["image"] = image
    args = ["convert", str(shot), "-crop", f"{w}x{h}+{x}+{y}", "+repage"]
    if width is not None and width < w:
        args += ["-resize", f"{width}x"]
    subprocess.run(args + ["-strip", str(OUT / name)], check=True)
    print("wrote", OUT / name)


def _model_box(editor: Editor, mesh, margin: float = 30.0):
    """Screen box round the model as the editor's current camera shows it, inside the view."""
    events = [e for e in editor.events() if e["event"] in ("camera", "camera_step")]
    camera = camera_of(events[-1])
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
    px = camera.project(corners)[0]
    x0, y0 = np.maximum(px.min(axis=0) - margin, 0)
    x1, y1 = np.minimum(px.max(axis=0) + margin, [camera.width, camera.height])
    return editor.origin[0] + x0, editor.origin[1] + y0, x1 - x0, y1 - y0


def main() -> None:
    horse = sdeform.load_mesh(model_path(hw.MODEL))
    work = Path(tempfile.mkdtemp(prefix="editor-pictures-"))
    n = 230
    server = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    editor = Editor(f":{n}", work, str(model_path(hw.MODEL)))
    try:
        editor.wait_ready()
        def shot(name, shows=None):
            _shoot(editor, work, name, _model_box(editor, horse), 420, shows)

        camera = _set_view(editor, "right")
        editor.key("1")
        editor.state("Camera mode", mode="camera")
        editor.drag(np.array([[440.0, 350.0], [490.0, 365.0]]), press_event="navigate", release_event="navigate_end")
        editor.quiet("camera_step")
        shot("editor-camera.png")

        camera = _set_view(editor, "right")
        editor.key("2")
        editor.state("Sketch mode", mode="sketch")
        editor.action("k", "toggle_skeleton")
        stroke = _carried(horse, hw.STROKES["fore_right"].pixels, hw.cameras(horse)["right"], camera)
        _mark(editor, work)
        editor.drag(stroke, before_release=lambda: shot("editor-sketch.png"))
        state = editor.state("the foreleg", n_commands=1)
        stroke = _carried(horse, hw.STROKES["body"].pixels, hw.cameras(horse)["right"], camera)
        editor.drag(stroke)
        state = editor.state("the body", n_commands=2)
        leg, body = (state["posed"][str(c)] for c in (1, 2))
        px = lambda p: camera.project(np.asarray(p)[None])[0][0]  # noqa: E731

        editor.key("4")
        editor.state("Link mode", mode="link")
        _mark(editor, work)
        editor.click(px(leg[0]), release_event=None)
        editor.state("the leg's first point", selection=[1, 0])
        shot("editor-link.png", shows=lambda crop: _count(crop, "green") > 20)
        editor.click(px(body[-1]), release_event=None)
        editor.state("the link", n_commands=3)

        editor.key("3")
        editor.state("Edit mode", mode="edit")
        editor.click(px(leg[2]), release_event=None)
        gizmo = editor.wait_for(lambda e: e["event"] == "gizmo" and e["selection"] == [1, 2], "the knee's gizmo")
        centre = np.asarray(gizmo["center"])
        gizmo_box = (editor.origin[0] + centre[0] - 95, editor.origin[1] + centre[1] - 95, 190, 190)
        avoid = np.concatenate([list(gizmo["handles"].values()), gizmo["twist_ring"]])
        _mark(editor, work)
        editor.drag(ring_sweep(centre, gz.RING_PX, avoid, 60.0, margin=(camera.width, camera.height)),
                    before_release=lambda: _shoot(editor, work, "editor-gizmo-rotate.png", gizmo_box,
                                                   shows=lambda crop: _count(crop, "orange") > 500))
        editor.state("the knee bent", n_commands=4)
        shot("editor-edit.png")
        editor.action("r", "toggle_roi")
        editor.state("the regions of interest shown")
        shot("editor-roi.png")
        editor.action("r", "toggle_roi")
        editor.state("the regions of interest hidden")

        gizmo = editor.last("gizmo")
        _mark(editor, work)
        editor.drag(twist_ring_grab(gizmo),
                    before_release=lambda: _shoot(editor, work, "editor-gizmo-twist.png", gizmo_box,
                                                   shows=lambda crop: _count(crop, "yellow") < 40))
        editor.state("the twist", n_commands=5)

        gizmo = editor.last("gizmo")
        handle = np.asarray(gizmo["handles"]["scale_both"])
        _mark(editor, work)
        editor.drag(handle + np.linspace(0, 0.6, 8)[:, None] * (handle - np.asarray(gizmo["center"])),
                    before_release=lambda: _shoot(editor, work, "editor-gizmo-scale.png", gizmo_box))
        editor.state("the scale", n_commands=6)
    finally:
        editor.close()
        server.terminate()
    print("screenshots in", work, "(uncropped)")


if __name__ == "__main__":
    main()
