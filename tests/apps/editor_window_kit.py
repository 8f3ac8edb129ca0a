"""Driving the real editor window under Xvfb with xdotool, for the window tests.

Each test starts its own X server (:func:`display`) and editor process
(:class:`Editor`). The editor's ``--trace`` file is the test's eyes: where the view is
(``camera``), what the document holds after each edit (``state``: history, control
points where they are drawn, a digest of the vertex positions), where the gizmo parts
are (``gizmo``), and when the editor took a press, a release or a navigation drag.
Every step waits for the trace event that says it happened, never a fixed time: on
this loaded 2-core machine a software-rendered frame can hold the editor for seconds.
"""

from __future__ import annotations

import hashlib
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

TOOLS = ("Xvfb", "xdotool", "import")
EDITOR = Path(sys.executable).with_name("sdeform-editor")
SCREEN = (1400, 900)
WINDOW = (1200, 760)
#: Seconds any one step may take before the test gives up: a healthy step takes 0.1-5 s,
#: but at load average 5-9 on this 2-core machine the software renderer held the editor
#: for 30-60 s at a time, sometimes twice in one step (press and release).
STEP_TIMEOUT = 300.0


def require_window_tools() -> None:
    """Skip the calling test module when Xvfb, xdotool, ImageMagick or Open3D are missing."""
    missing = [tool for tool in TOOLS if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"the editor window tests need {', '.join(missing)} (Xvfb, xdotool, imagemagick)",
                    allow_module_level=True)
    pytest.importorskip("open3d")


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


def positions_digest(positions: np.ndarray) -> str:
    """The digest the editor's ``state`` trace events carry for the document's vertex positions."""
    return hashlib.sha1(np.ascontiguousarray(positions).tobytes()).hexdigest()


def camera_of(event: dict) -> sdeform.Camera:
    """The ``sdeform.Camera`` of a trace event (a ``camera`` event, or the ``camera`` field of another)."""
    data = event.get("camera", event)
    return sdeform.Camera.from_dict({k: data[k] for k in ("eye", "target", "up", "fov_y", "width", "height")})


class Editor:
    """A running editor process with its trace file.

    ``name`` keeps the trace and log of a second editor in the same test apart.
    """

    def __init__(self, display: str, tmp_path: Path, *args: str, name: str = "editor"):
        # A private config directory: the editor's recent-files list is not the user's.
        self.env = dict(os.environ, DISPLAY=display, PYTHONFAULTHANDLER="1",
                        XDG_CONFIG_HOME=str(tmp_path / "config"))
        self.trace = tmp_path / f"{name}-trace.jsonl"
        self.log_path = tmp_path / f"{name}.log"
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen([str(EDITOR), *args, "--trace", str(self.trace),
                                      "--size", f"{WINDOW[0]}x{WINDOW[1]}"],
                                     env=self.env, stdout=self.log, stderr=subprocess.STDOUT)
        self.seen = 0
        self.origin: np.ndarray | None = None  # the 3D view's top-left corner on the screen
        self.layout: dict | None = None  # the first camera event with a laid-out view
        self.opened: dict | None = None  # the state of the document as opened

    # -- the trace ----------------------------------------------------------------

    def events(self) -> list[dict]:
        if not self.trace.exists():
            return []
        lines = self.trace.read_text().splitlines()
        out = []
        for line in lines:
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:  # a line being written right now
                break
        return out

    def wait_for(self, predicate, what: str, timeout: float = STEP_TIMEOUT) -> dict:
        """The first trace event after the last one returned that satisfies ``predicate``."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            events = self.events()
            for i in range(self.seen, len(events)):
                if predicate(events[i]):
                    self.seen = i + 1
                    return events[i]
            if self.proc.poll() is not None:
                raise AssertionError(f"the editor exited ({self.proc.returncode}) while waiting for {what}; "
                                     f"its log ends: {self.log_path.read_text()[-2000:]}")
            time.sleep(0.1)
        raise AssertionError(f"timed out waiting for {what}; last events: {self.events()[-3:]}")

    def state(self, what: str, timeout: float = STEP_TIMEOUT, **wanted) -> dict:
        """The next ``state`` event (the document after an edit) whose fields equal ``wanted``, not busy."""
        return self.wait_for(lambda e: e["event"] == "state" and not e["busy"]
                             and all(e.get(k) == v for k, v in wanted.items()), what, timeout)

    def last(self, kind: str) -> dict:
        """The last trace event of ``kind`` written so far."""
        return [e for e in self.events() if e["event"] == kind][-1]

    def quiet(self, kind: str, seconds: float = 1.5, timeout: float = STEP_TIMEOUT) -> None:
        """Wait until no ``kind`` event has been written for ``seconds``."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            times = [e["t"] for e in self.events() if e["event"] == kind]
            if not times or time.time() - times[-1] > seconds:
                return
            time.sleep(0.2)
        raise AssertionError(f"the editor kept writing {kind} events for {timeout} s")

    # -- start-up -----------------------------------------------------------------

    def wait_ready(self) -> dict:
        """Wait for the first layout; note the view's origin on screen and the document as opened."""
        self.layout = self.wait_for(lambda e: e["event"] == "camera" and e["width"] > 1, "the first layout")
        self.origin = self.window_origin() + np.array(self.layout["frame"][:2], dtype=float)
        self.opened = next(e for e in self.events() if e["event"] == "state")  # written before the layout
        return self.layout

    def window_origin(self) -> np.ndarray:
        out = subprocess.run(["xdotool", "search", "--sync", "--name", "sdeform editor", "getwindowgeometry"],
                             env=self.env, check=True, capture_output=True, text=True, timeout=60).stdout
        position = next(line for line in out.splitlines() if "Position" in line).split()[1]
        return np.array([float(v) for v in position.split(",")])

    def title(self) -> str:
        wid = subprocess.run(["xdotool", "search", "--name", "sdeform editor"], env=self.env, check=True,
                             capture_output=True, text=True, timeout=60).stdout.split()[0]
        return subprocess.run(["xdotool", "getwindowname", wid], env=self.env, check=True,
                              capture_output=True, text=True, timeout=60).stdout.strip()

    def wait_title(self, title: str, timeout: float = STEP_TIMEOUT) -> None:
        deadline = time.time() + timeout
        while self.title() != title and time.time() < deadline:
            time.sleep(0.3)
        assert self.title() == title

    # -- input ----------------------------------------------------------------------

    def xdo(self, *args) -> None:
        subprocess.run(["xdotool", *map(str, args)], env=self.env, check=True, timeout=60)

    def key(self, chord: str, clear: bool = True) -> None:
        """Press ``chord``; ``clear``: with the other keys' modifiers cleared (xdotool's
        --clearmodifiers, which also lifts a held mouse button: off mid-drag)."""
        self.xdo("key", *(["--clearmodifiers"] if clear else []), chord)

    def action(self, chord: str, name: str) -> dict:
        """Press ``chord`` and wait for the editor to run the action ``name``."""
        self.key(chord)
        return self.wait_for(lambda e: e["event"] == "action" and e["name"] == name, f"the {name} action ({chord})")

    def move_to(self, view_pixel) -> None:
        x, y = np.round(np.asarray(view_pixel, dtype=float) + self.origin).astype(int)
        self.xdo("mousemove", x, y)

    def drag(self, points, button: int = 1, modifiers: tuple[str, ...] = (), pause: float = 0.03,
             press_event: str | None = "press", release_event: str | None = "release",
             before_release=None) -> tuple[dict | None, dict | None]:
        """Press at the first view pixel, move through the rest, release at the last.

        ``modifiers`` (xdotool key names: "shift", "ctrl", "alt") are held through the drag.
        Each phase waits for the editor to report it (``press_event`` / ``release_event``:
        the trace events that say it took the press and the release; None: nothing to wait
        for), so a renderer slow to start cannot make the press arrive after the moves.
        ``before_release()`` runs with the button still down (e.g. to press Escape).
        Returns the press and release events.
        """
        points = np.asarray(points, dtype=float)
        self.move_to(points[0])
        time.sleep(0.3)
        for m in modifiers:
            self.xdo("keydown", m)
        self.xdo("mousedown", button)
        press = None if press_event is None else self.wait_for(lambda e: e["event"] == press_event,
                                                               f"the button press ({press_event})")
        for p in points[1:]:
            self.move_to(p)
            time.sleep(pause)
        time.sleep(0.3)
        if before_release is not None:
            before_release()
        self.xdo("mouseup", button)
        for m in reversed(modifiers):
            self.xdo("keyup", m)
        release = None if release_event is None else self.wait_for(lambda e: e["event"] == release_event,
                                                                   f"the button release ({release_event})")
        return press, release

    def click(self, view_pixel, **kw) -> tuple[dict | None, dict | None]:
        return self.drag(np.array([view_pixel, view_pixel], dtype=float), **kw)

    # -- the screen -----------------------------------------------------------------

    def screenshot(self, path: Path, until=None, timeout: float = STEP_TIMEOUT) -> np.ndarray:
        """The screen once it has stopped changing and ``until(image)`` holds, or at the timeout.

        A software renderer presents late (seconds, on a loaded machine), so the
        test waits for the screen instead of sleeping a fixed time.
        """
        import open3d as o3d

        previous = None
        deadline = time.time() + timeout
        while True:
            subprocess.run(["import", "-window", "root", str(path)], env=self.env, check=True, timeout=60)
            image = np.asarray(o3d.io.read_image(str(path)), dtype=np.int16)[..., :3]
            settled = previous is not None and np.array_equal(image, previous)
            if settled and (until is None or until(image)) or time.time() > deadline:
                return image
            previous = image
            time.sleep(1.0)

    def view_slice(self) -> tuple[slice, slice]:
        """The 3D view's rows and columns in a screenshot."""
        fx, fy, fw, fh = self.layout["frame"]
        wx, wy = self.window_origin()
        return slice(int(wy + fy), int(wy + fy + fh)), slice(int(wx + fx), int(wx + fx + fw))

    # -- the end ----------------------------------------------------------------------

    def quit(self) -> int:
        """Ctrl+Q (nothing unsaved, or the prompt would stay open) and the exit status."""
        self.key("ctrl+q")
        self.proc.wait(STEP_TIMEOUT)
        return self.proc.returncode

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(STEP_TIMEOUT)  # a killed editor took over 10 s to go at load average 10
        self.log.close()


#: The editor's numpad views (Alt+digit, Ctrl: the other side) by name: chord and action.
VIEW_KEYS = {"front": ("alt+1", "view_front"), "back": ("ctrl+alt+1", "view_back"),
             "right": ("alt+3", "view_right"), "left": ("ctrl+alt+3", "view_left"),
             "top": ("alt+7", "view_top"), "bottom": ("ctrl+alt+7", "view_bottom")}


def set_view(editor: Editor, view: str) -> sdeform.Camera:
    """Put the editor in the numpad view ``view`` (a key of VIEW_KEYS); its camera."""
    chord, action = VIEW_KEYS[view]
    editor.action(chord, action)
    return camera_of(editor.wait_for(lambda e: e["event"] == "camera", f"the {view} view"))


def ray_hits(mesh, camera: sdeform.Camera, pixels) -> np.ndarray:
    """(n, 3) where the camera rays through ``pixels`` first meet the mesh (NaN for a miss)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    origins, directions = camera.rays(np.asarray(pixels, dtype=np.float64))
    rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    return origins + np.where(np.isfinite(t), t, np.nan)[:, None] * directions


def carried_stroke(mesh, stroke_pixels, scene_camera, editor_camera) -> np.ndarray:
    """Stroke pixels drawn in ``scene_camera`` (an API scene's) where ``editor_camera`` sees the
    same points of the mesh.

    With both cameras looking along one axis, a pixel's first hit on the mesh projects
    onto the same part in the editor's view; a pixel that misses the mesh is carried
    through the plane facing the view at the mean depth of the hits."""
    hits = ray_hits(mesh, scene_camera, stroke_pixels)
    missed = np.isnan(hits).any(axis=1)
    if missed.any():
        forward = scene_camera.basis[2]
        depth = float(np.nanmean((hits[~missed] - scene_camera.eye) @ forward))
        origins, directions = scene_camera.rays(np.asarray(stroke_pixels, dtype=np.float64)[missed])
        hits[missed] = origins + (depth / (directions @ forward))[:, None] * directions
    return editor_camera.project(hits)[0]


def ring_sweep(center, radius: float, avoid, degrees: float, n: int = 14, margin=None) -> np.ndarray:
    """Pixels round ``center`` at ``radius`` sweeping ``degrees`` (screen angles: x right, y down),
    starting where the ring is farthest from the pixels ``avoid`` (the other gizmo parts, which
    the press would pick first) and, with ``margin`` = (width, height), inside the view."""
    center = np.asarray(center, dtype=float)
    avoid = np.asarray(avoid, dtype=float).reshape(-1, 2)
    starts = np.radians(np.arange(0, 360, 5))
    best, best_score = None, -np.inf
    for a0 in starts:
        sweep = a0 + np.radians(np.linspace(0, degrees, n))
        path = center + radius * np.stack([np.cos(sweep), np.sin(sweep)], 1)
        if margin is not None and ((path < 15).any() or (path > np.asarray(margin) - 15).any()):
            continue
        score = np.min(np.linalg.norm(path[0] - avoid, axis=1)) if len(avoid) else 0.0  # the press picks
        if score > best_score:
            best, best_score = path, score
    return best


def twist_ring_grab(gizmo: dict) -> np.ndarray:
    """(8, 2) view pixels of a short drag along the twist ring (a ``gizmo`` trace event), from where
    the ring is farthest from the scale handles (so the press grabs the ring, not a handle)."""
    handles = np.asarray(list(gizmo["handles"].values()))
    ring = np.asarray(gizmo["twist_ring"])
    i = int(np.argmax(np.min(np.linalg.norm(ring[:, None] - handles[None], axis=2), axis=1)))
    along = ring[(i + 1) % len(ring)] - ring[i - 1]
    along = 30.0 * along / max(np.linalg.norm(along), 1e-9)
    return ring[i] + np.linspace(0, 1, 8)[:, None] * along
