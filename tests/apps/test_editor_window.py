"""End to end: the real editor under Xvfb, driven with xdotool, checked through its saved session.

The test starts its own X server, runs ``sdeform-editor`` on the procedural
block written to a .ply file, sketches a stroke, switches to Edit mode, drags the curve's last
control point (its bone turns about its joint), drags the rotate ring, the twist ring and a
scale handle of another point, undoes and redoes, saves with Ctrl+S and quits. The editor's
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
from sdeform_apps.editor import gizmo as gz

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
        # A private config directory: the editor's recent-files list is not the user's.
        self.env = dict(os.environ, DISPLAY=display, PYTHONFAULTHANDLER="1",
                        XDG_CONFIG_HOME=str(tmp_path / "config"))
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


def _last_gizmo(editor: Editor) -> dict:
    """The last gizmo the editor drew (where its parts are, view pixels)."""
    return [e for e in editor.events() if e["event"] == "gizmo"][-1]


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
        bend = editor.events()[editor.seen - 1]  # the release: where the drag ended (view pixels)
        state = editor.wait_for(lambda e: e["event"] == "state" and e["n_commands"] == 2 and e["index"] == 2,
                                "the drag's undo step")
        assert state["undo"] == "Turn curve 1 at point 4", state  # a bone's end turns about its joint
        # The drag changed the mesh's pixels inside the 3D view (not only the panel).
        fx, fy, fw, fh = camera_event["frame"]
        wx, wy = _window_origin(editor)
        view = (slice(int(wy + fy), int(wy + fy + fh)), slice(int(wx + fx), int(wx + fx + fw)))

        def changed_pixels(image):
            return int((np.abs(image[view] - before[view]).max(axis=2) > 40).sum())

        after = editor.screenshot(tmp_path / "after-drag.png", until=lambda image: changed_pixels(image) > 2000)
        assert changed_pixels(after) > 2000, f"only {changed_pixels(after)} view pixels changed after the drag"

        # The gizmos of point 2: click it (a click selects, no command), then drag the rotate ring.
        click = camera.project(np.asarray(state["curves"][curve_id])[2][None])[0][0]
        _drag(editor, np.array([click, click]) + origin)
        gizmo = editor.wait_for(lambda e: e["event"] == "gizmo" and e["selection"] == [int(curve_id), 2],
                                "the gizmo of point 2")
        center = np.asarray(gizmo["center"])
        handles = np.asarray(list(gizmo["handles"].values()))
        angles = np.radians(np.arange(0, 360, 10))
        on_ring = center + gz.RING_PX * np.stack([np.cos(angles), np.sin(angles)], 1)
        clear = np.min(np.linalg.norm(on_ring[:, None] - handles[None], axis=2), axis=1)
        a0 = angles[int(np.argmax(clear))]  # the ring point farthest from the scale handles
        sweep = a0 + np.radians(np.linspace(0, 40, 12))
        _drag(editor, center + gz.RING_PX * np.stack([np.cos(sweep), np.sin(sweep)], 1) + origin)
        press, turn_release = [e for e in editor.events() if e["event"] in ("press", "release")][-2:]
        editor.wait_for(lambda e: e["event"] == "state" and e["n_commands"] == 3 and e["undo"].startswith("Turn")
                        and not e["busy"], "the rotate ring's undo step")

        # The twist ring (the gizmo as drawn now): grab it where it is farthest from the handles.
        gizmo = _last_gizmo(editor)
        handles = np.asarray(list(gizmo["handles"].values()))
        ring = np.asarray(gizmo["twist_ring"])
        i = int(np.argmax(np.min(np.linalg.norm(ring[:, None] - handles[None], axis=2), axis=1)))
        along = ring[(i + 1) % len(ring)] - ring[i - 1]
        along = 30.0 * along / max(np.linalg.norm(along), 1e-9)
        _drag(editor, ring[i] + np.linspace(0, 1, 8)[:, None] * along + origin)
        state = editor.wait_for(lambda e: e["event"] == "state" and e["n_commands"] == 4, "the twist ring's step")
        assert state["undo"] == "Twist curve 1", state

        # The v scale handle: drag it out to about twice its distance.
        gizmo = _last_gizmo(editor)
        center, handle = np.asarray(gizmo["center"]), np.asarray(gizmo["handles"]["scale_v"])
        _drag(editor, handle + np.linspace(0, 1, 8)[:, None] * (handle - center) + origin)
        scale_press, scale_release = [e for e in editor.events() if e["event"] in ("press", "release")][-2:]
        state = editor.wait_for(lambda e: e["event"] == "state" and e["n_commands"] == 5, "the scale handle's step")
        assert state["undo"] == "Scale curve 1", state

        _key(editor, "ctrl+z")
        editor.wait_for(lambda e: e["event"] == "state" and e["index"] == 4, "undo")
        _key(editor, "ctrl+shift+z")
        editor.wait_for(lambda e: e["event"] == "state" and e["index"] == 5, "redo")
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
    assert len(doc.curves) == 1 and len(doc.history.commands) == 5 and doc.history.index == 5
    assert not doc.is_dirty
    cid = next(iter(doc.curves))
    rest = doc.curves[cid].rest_control_points

    def points_at(step):
        while doc.history.index > step:
            doc.undo()
        return doc.posed_control_points(cid), doc.curves[cid]

    final, curve = points_at(5)
    twisted, twisted_curve = points_at(4)
    turned, _ = points_at(3)
    bent, _ = points_at(2)
    lengths = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    # The bone turn: the joints before the end stay, the last bone keeps its length and points at the cursor.
    np.testing.assert_array_equal(bent[:5], rest[:5])
    np.testing.assert_allclose(np.linalg.norm(np.diff(bent, axis=0), axis=1), lengths, atol=1e-6)
    direction = camera.project(bent[5][None])[0][0] - camera.project(bent[4][None])[0][0]
    wanted = np.array([bend["x"], bend["y"]]) - camera.project(bent[4][None])[0][0]
    assert direction @ wanted / (np.linalg.norm(direction) * np.linalg.norm(wanted)) > 0.999
    # The rotate ring: points beyond 2 turned about it by the angle swept on screen, lengths kept (1e-6).
    swept = gz.unwrap(gz.screen_angle(camera, bent[2], [turn_release["x"], turn_release["y"]]),
                      gz.screen_angle(camera, bent[2], [press["x"], press["y"]]))
    swept -= gz.screen_angle(camera, bent[2], [press["x"], press["y"]])
    assert np.degrees(swept) == pytest.approx(40.0, abs=3.0)
    R = gz.axis_angle(camera.basis[2], swept)
    np.testing.assert_allclose(turned[3:], (bent[3:] - bent[2]) @ R.T + bent[2], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(np.diff(turned, axis=0), axis=1), lengths, atol=1e-6)
    # The twist ring twisted at point 2; the scale handle scaled v only, by the ratio its drag made.
    assert abs(twisted_curve.twist[2]) > np.radians(5)
    g = gz.gizmo_for(doc, cid, 2, camera)
    ratio = gz.scale_ratio(g, "scale_v", camera, [scale_release["x"], scale_release["y"]],
                           [scale_press["x"], scale_press["y"]])
    assert ratio == pytest.approx(2.0, abs=0.15)
    np.testing.assert_allclose(curve.scale[2], [twisted_curve.scale[2, 0] * ratio, *twisted_curve.scale[2, 1:]],
                               rtol=1e-3)  # the gizmo rebuilt from the reopened session
    np.testing.assert_array_equal(final, twisted)  # scaling moves no control point
