"""End to end: the real editor under Xvfb, driven with xdotool, checked through its saved session.

The test starts its own X server, runs ``sdeform-editor`` on the procedural
block written to a .ply file, sketches a stroke, switches to Edit mode, drags the curve's last
control point, undoes and redoes, saves with Ctrl+S and quits. The editor's
``--trace`` file tells the test where the view and the control points are;
the saved session tells it what the editor really did.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sdeform

pytestmark = pytest.mark.gui

TOOLS = ("Xvfb", "xdotool", "import")
missing = [tool for tool in TOOLS if shutil.which(tool) is None]
if missing:
    pytest.skip(f"the editor window test needs {', '.join(missing)} (Xvfb, xdotool, imagemagick)",
                allow_module_level=True)
pytest.importorskip("open3d")

EDITOR = Path(sys.executable).with_name("sdeform-editor")
SCREEN = (1400, 900)
WINDOW = (1200, 760)


def _free_display() -> int:
    for n in range(140, 240):
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
            return n
    pytest.skip("no free X display number between :140 and :239")


@pytest.fixture
def display():
    """A private Xvfb server; yields the DISPLAY string."""
    n = _free_display()
    server = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 10
    while not Path(f"/tmp/.X11-unix/X{n}").exists():
        if time.time() > deadline or server.poll() is not None:
            server.kill()
            pytest.skip(f"Xvfb :{n} did not start")
        time.sleep(0.1)
    yield f":{n}"
    server.terminate()
    try:
        server.wait(10)
    except subprocess.TimeoutExpired:
        server.kill()


class Editor:
    """A running editor process with its trace file."""

    def __init__(self, display: str, tmp_path: Path, *args: str):
        self.env = dict(os.environ, DISPLAY=display, PYTHONFAULTHANDLER="1")
        self.trace = tmp_path / "trace.jsonl"
        self.log = open(tmp_path / "editor.log", "w")
        self.proc = subprocess.Popen([str(EDITOR), *args, "--trace", str(self.trace),
                                      "--size", f"{WINDOW[0]}x{WINDOW[1]}"],
                                     env=self.env, stdout=self.log, stderr=subprocess.STDOUT)
        self.seen = 0

    def events(self) -> list[dict]:
        if not self.trace.exists():
            return []
        return [json.loads(line) for line in self.trace.read_text().splitlines() if line.strip()]

    def wait_for(self, predicate, what: str, timeout: float = 90.0) -> dict:
        """The first trace event after the last one returned that satisfies ``predicate``."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            events = self.events()
            for i in range(self.seen, len(events)):
                if predicate(events[i]):
                    self.seen = i + 1
                    return events[i]
            if self.proc.poll() is not None:
                raise AssertionError(f"the editor exited ({self.proc.returncode}) while waiting for {what}")
            time.sleep(0.1)
        raise AssertionError(f"timed out waiting for {what}; last events: {self.events()[-3:]}")

    def xdo(self, *args) -> None:
        subprocess.run(["xdotool", *map(str, args)], env=self.env, check=True)

    def screenshot(self, path: Path, until=None, timeout: float = 30.0) -> np.ndarray:
        """The screen once it has stopped changing and ``until(image)`` holds, or at the timeout.

        A software renderer presents late (seconds, on a loaded machine), so the
        test waits for the screen instead of sleeping a fixed time.
        """
        import open3d as o3d

        previous = None
        deadline = time.time() + timeout
        while True:
            subprocess.run(["import", "-window", "root", str(path)], env=self.env, check=True)
            image = np.asarray(o3d.io.read_image(str(path)), dtype=np.int16)[..., :3]
            settled = previous is not None and np.array_equal(image, previous)
            if settled and (until is None or until(image)) or time.time() > deadline:
                return image
            previous = image
            time.sleep(1.0)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.log.close()


def _window_origin(editor: Editor) -> np.ndarray:
    out = subprocess.run(["xdotool", "search", "--sync", "--name", "sdeform editor", "getwindowgeometry"],
                         env=editor.env, check=True, capture_output=True, text=True).stdout
    position = next(line for line in out.splitlines() if "Position" in line).split()[1]
    return np.array([float(v) for v in position.split(",")])


def _title(editor: Editor) -> str:
    wid = subprocess.run(["xdotool", "search", "--name", "sdeform editor"], env=editor.env, check=True,
                         capture_output=True, text=True).stdout.split()[0]
    return subprocess.run(["xdotool", "getwindowname", wid], env=editor.env, check=True,
                          capture_output=True, text=True).stdout.strip()


def _drag(editor: Editor, points: np.ndarray, pause: float = 0.04) -> None:
    """Press at the first screen point, move through the rest, release at the last.

    Each phase waits for the editor to report it, so a renderer that is slow
    to start cannot make the press arrive after the moves.
    """
    x, y = np.round(points[0]).astype(int)
    editor.xdo("mousemove", x, y)
    time.sleep(0.5)
    editor.xdo("mousedown", 1)
    editor.wait_for(lambda e: e["event"] == "press", "the button press")
    for p in points[1:]:
        x, y = np.round(p).astype(int)
        editor.xdo("mousemove", x, y)
        time.sleep(pause)
    time.sleep(0.5)
    editor.xdo("mouseup", 1)
    editor.wait_for(lambda e: e["event"] == "release", "the button release")


def _key(editor: Editor, chord: str) -> None:
    editor.xdo("key", "--clearmodifiers", chord)


def test_sketch_drag_undo_redo_save_quit(display, tmp_path):
    from sdeform.shapes import block

    mesh_path = tmp_path / "block.ply"
    sdeform.Document(block()).export_mesh(mesh_path)  # the editor opens it like any mesh file
    session = tmp_path / "pose.sdeform"
    editor = Editor(display, tmp_path, str(mesh_path), "--save-as", str(session))
    try:
        camera_event = editor.wait_for(lambda e: e["event"] == "camera" and e["width"] > 1, "the first layout")
        camera = sdeform.Camera.from_dict({k: camera_event[k] for k in ("eye", "target", "up", "fov_y", "width", "height")})
        time.sleep(3)  # the first frames of a software renderer
        origin = _window_origin(editor) + np.array(camera_event["frame"][:2], dtype=float)

        # Sketch mode is the default: a stroke along the middle of the block's front face.
        xs = np.linspace(-1.6, 1.6, 40)
        stroke_world = np.stack([xs, np.zeros_like(xs), np.full_like(xs, 0.5)], axis=1)
        stroke_px, _ = camera.project(stroke_world)
        _drag(editor, stroke_px + origin)
        state = editor.wait_for(lambda e: e["event"] == "state" and e["n_commands"] == 1 and not e["busy"],
                                "the sketched curve")
        assert state["undo"].startswith("Add sketch"), state
        (curve_id, points), = state["curves"].items()
        points = np.asarray(points)
        assert points.shape == (6, 3)
        # The curve lies on the front face, under the stroke.
        assert np.allclose(points[:, 2], 0.5, atol=1e-6)
        assert np.abs(points[:, 1]).max() < 0.05
        before = editor.screenshot(tmp_path / "after-stroke.png")
        assert _title(editor) == "block.ply* - sdeform editor"  # unsaved-changes mark

        _key(editor, "3")
        editor.wait_for(lambda e: e["event"] == "state" and e["mode"] == "edit", "Edit mode")
        anchor = points[-1]
        anchor_px = camera.project(anchor[None])[0][0]
        lift = np.array([0.0, -90.0])
        path = anchor_px + np.linspace(0.0, 1.0, 15)[:, None] * lift
        _drag(editor, path + origin)
        state = editor.wait_for(lambda e: e["event"] == "state" and e["n_commands"] == 2 and e["index"] == 2,
                                "the drag's undo step")
        assert state["undo"].startswith("Move curve"), state
        # The drag changed the mesh's pixels inside the 3D view (not only the panel).
        fx, fy, fw, fh = camera_event["frame"]
        wx, wy = _window_origin(editor)
        view = (slice(int(wy + fy), int(wy + fy + fh)), slice(int(wx + fx), int(wx + fx + fw)))

        def changed_pixels(image):
            return int((np.abs(image[view] - before[view]).max(axis=2) > 40).sum())

        after = editor.screenshot(tmp_path / "after-drag.png", until=lambda image: changed_pixels(image) > 2000)
        assert changed_pixels(after) > 2000, f"only {changed_pixels(after)} view pixels changed after the drag"

        _key(editor, "ctrl+z")
        editor.wait_for(lambda e: e["event"] == "state" and e["index"] == 1, "undo")
        _key(editor, "ctrl+shift+z")
        editor.wait_for(lambda e: e["event"] == "state" and e["index"] == 2, "redo")
        _key(editor, "ctrl+s")
        editor.wait_for(lambda e: e["event"] == "saved", "the save")
        deadline = time.time() + 20
        while _title(editor) != "pose.sdeform - sdeform editor" and time.time() < deadline:
            time.sleep(0.5)
        assert _title(editor) == "pose.sdeform - sdeform editor"
        _key(editor, "ctrl+q")
        editor.proc.wait(30)
        assert editor.proc.returncode == 0
    finally:
        editor.close()

    doc = sdeform.open_session(session)
    assert len(doc.curves) == 1
    curve = next(iter(doc.curves.values()))
    from sdeform_apps.editor.interaction import drag_target

    expected = drag_target(camera, curve.rest_control_points[-1], anchor_px + lift)
    np.testing.assert_allclose(curve.control_points[-1], expected, atol=1e-6 * 4)
    np.testing.assert_array_equal(curve.control_points[:-1], curve.rest_control_points[:-1])
    assert len(doc.history.commands) == 2 and doc.history.index == 2
    assert not doc.is_dirty
