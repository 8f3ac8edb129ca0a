"""Screenshots of the real editor window for docs/editor.md (run by hand, not by pytest).

    SDEFORM_MODELS=/work/shared/models .venv/bin/python tests/apps/make_editor_pictures.py

Drives the editor on horse.ply under a private Xvfb with xdotool (the window tests'
kit, editor_window_kit.py) and writes, cropped and small:

* docs/images/editor-camera.png, -sketch.png, -edit.png, -link.png: one per mode, the
  3D view and the status line with the mode's hint;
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
from editor_window_kit import SCREEN, Editor, camera_of, ring_sweep  # noqa: E402
from sdeform_apps.editor import gizmo as gz  # noqa: E402
from sdeform_test_support import model_path  # noqa: E402

import horse_walk as hw  # noqa: E402
from editor_window_kit import carried_stroke as _carried, set_view as _set_view  # noqa: E402

OUT = REPO / "docs" / "images"


def _shoot(editor: Editor, work: Path, name: str, box, scale: float = 1.0) -> None:
    """Crop ``box`` = (x, y, w, h) screen pixels of the settled screen into docs/images/``name``."""
    shot = work / f"{name}.full.png"
    editor.screenshot(shot)
    x, y, w, h = (int(round(v)) for v in box)
    args = ["convert", str(shot), "-crop", f"{w}x{h}+{x}+{y}", "+repage"]
    if scale != 1.0:
        args += ["-resize", f"{int(scale * 100)}%"]
    subprocess.run(args + ["-colors", "192", str(OUT / name)], check=True)
    print("wrote", OUT / name)


def main() -> None:
    horse = sdeform.load_mesh(model_path(hw.MODEL))
    work = Path(tempfile.mkdtemp(prefix="editor-pictures-"))
    n = 230
    server = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    editor = Editor(f":{n}", work, str(model_path(hw.MODEL)))
    try:
        layout = editor.wait_ready()
        wx, wy = editor.window_origin()
        fx, fy, fw, fh = layout["frame"]
        # The view and the status line under it (the mode's hint), halved.
        mode_box = (wx + fx, wy + fy, fw, fh + 30)

        camera = _set_view(editor, "right")
        editor.key("1")
        editor.state("Camera mode", mode="camera")
        editor.drag(np.array([[440.0, 350.0], [520.0, 330.0]]), press_event="navigate", release_event="navigate_end")
        editor.quiet("camera_step")
        _shoot(editor, work, "editor-camera.png", mode_box, 0.5)

        camera = _set_view(editor, "right")
        editor.key("2")
        editor.state("Sketch mode", mode="sketch")
        editor.action("k", "toggle_skeleton")
        stroke = _carried(horse, hw.STROKES["fore_right"].pixels, hw.cameras(horse)["right"], camera)
        editor.drag(stroke, before_release=lambda: _shoot(editor, work, "editor-sketch.png", mode_box, 0.5))
        state = editor.state("the foreleg", n_commands=1)
        stroke = _carried(horse, hw.STROKES["body"].pixels, hw.cameras(horse)["right"], camera)
        editor.drag(stroke)
        state = editor.state("the body", n_commands=2)
        leg, body = (state["posed"][str(c)] for c in (1, 2))
        px = lambda p: camera.project(np.asarray(p)[None])[0][0]  # noqa: E731

        editor.key("4")
        editor.state("Link mode", mode="link")
        editor.click(px(leg[0]), release_event=None)
        editor.state("the leg's first point", selection=[1, 0])
        _shoot(editor, work, "editor-link.png", mode_box, 0.5)
        editor.click(px(body[-1]), release_event=None)
        editor.state("the link", n_commands=3)

        editor.key("3")
        editor.state("Edit mode", mode="edit")
        editor.click(px(leg[2]), release_event=None)
        gizmo = editor.wait_for(lambda e: e["event"] == "gizmo" and e["selection"] == [1, 2], "the knee's gizmo")
        centre = np.asarray(gizmo["center"])
        gizmo_box = (editor.origin[0] + centre[0] - 95, editor.origin[1] + centre[1] - 95, 190, 190)
        avoid = np.concatenate([list(gizmo["handles"].values()), gizmo["twist_ring"]])
        editor.drag(ring_sweep(centre, gz.RING_PX, avoid, 60.0, margin=(camera.width, camera.height)),
                    before_release=lambda: _shoot(editor, work, "editor-gizmo-rotate.png", gizmo_box))
        editor.state("the knee bent", n_commands=4)
        _shoot(editor, work, "editor-edit.png", mode_box, 0.5)

        gizmo = editor.last("gizmo")
        handles = np.asarray(list(gizmo["handles"].values()))
        ring = np.asarray(gizmo["twist_ring"])
        i = int(np.argmax(np.min(np.linalg.norm(ring[:, None] - handles[None], axis=2), axis=1)))
        along = ring[(i + 1) % len(ring)] - ring[i - 1]
        along = 30.0 * along / max(np.linalg.norm(along), 1e-9)
        editor.drag(ring[i] + np.linspace(0, 1, 8)[:, None] * along,
                    before_release=lambda: _shoot(editor, work, "editor-gizmo-twist.png", gizmo_box))
        editor.state("the twist", n_commands=5)

        gizmo = editor.last("gizmo")
        handle = np.asarray(gizmo["handles"]["scale_both"])
        editor.drag(handle + np.linspace(0, 0.6, 8)[:, None] * (handle - np.asarray(gizmo["center"])),
                    before_release=lambda: _shoot(editor, work, "editor-gizmo-scale.png", gizmo_box))
        editor.state("the scale", n_commands=6)
    finally:
        editor.close()
        server.terminate()
    print("screenshots in", work, "(uncropped)")


if __name__ == "__main__":
    main()
