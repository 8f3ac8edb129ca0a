"""The editor's camera, Blender style: a turntable about the model's up axis, pan, zoom, numpad views.

Pure numpy (no Open3D), so every binding's effect on the camera is unit-tested.
The window feeds mouse deltas in (:class:`NavigationInput` coalesces them to one
change per frame) and hands :meth:`OrbitView.camera` to the renderer, so what is
drawn and what is picked come from the same camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import sdeform

#: Degrees the view turns per pixel of an orbit drag (Blender's turntable is close to this).
ORBIT_DEG_PER_PX = 0.4
#: Distance factor per wheel step towards the model (wheel forward zooms in, as in Blender).
ZOOM_PER_STEP = 0.85
#: Distance factor per pixel of a Ctrl+middle drag (dragging up zooms in).
ZOOM_PER_PX = 1.008
#: How much farther an orthographic view's eye sits: a narrow perspective that is
#: orthographic to well under a pixel, so picking and drawing keep one camera model.
ORTHO_DISTANCE_FACTOR = 60.0
FOV_Y = 45.0

#: Signed world axis names accepted by ``--up``.
AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1),
        "x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}
#: A signed axis must stand on a base this many times broader than +y's to be chosen over it
#: (+y is the usual convention of scanned meshes; ties, e.g. a box, keep it).
Y_UP_PREFERENCE = 1.25


def guess_up_axis(vertices: np.ndarray, slab: float = 0.05) -> np.ndarray:
    """(3,) the signed world axis the model most likely stands on, as a unit vector.

    A standing figure rests on a broad base (four hooves, two feet): for each of
    the six signed axes, the vertices within ``slab`` of the extent from the
    bottom are projected onto the ground plane, and the area of their convex hull
    relative to the model's cross-section scores that axis. +y is kept unless
    another axis scores ``Y_UP_PREFERENCE`` times higher. The horse (z up) scores
    0.34 on +z and 0.04 on +y; the armadillo, cow and bunny choose +y.
    """
    from scipy.spatial import ConvexHull, QhullError

    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    extent = np.ptp(v, axis=0) if len(v) else np.zeros(3)
    if len(v) < 4 or np.count_nonzero(extent > 0) < 3:
        return np.array([0.0, 1.0, 0.0])
    scores = {}
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        for sign in (1.0, -1.0):
            height = sign * v[:, axis]
            base = v[height < height.min() + slab * extent[axis]][:, others]
            try:
                area = ConvexHull(base).volume if len(base) >= 3 else 0.0
            except QhullError:  # all on a line
                area = 0.0
            scores[(axis, sign)] = area / (extent[others[0]] * extent[others[1]])
    best = max(scores, key=scores.get)
    if scores[best] <= Y_UP_PREFERENCE * scores[(1, 1.0)]:
        best = (1, 1.0)
    up = np.zeros(3)
    up[best[0]] = best[1]
    return up


def up_axis_from_name(name: str | None, vertices: np.ndarray) -> np.ndarray:
    """(3,) the up axis ``--up`` names ("+z", "-y", ...), or the guessed one for None / "auto"."""
    if name is None or name == "auto":
        return guess_up_axis(vertices)
    try:
        return np.array(AXES[name.lower()], dtype=np.float64)
    except KeyError:
        raise NavigationError(f"--up must be one of auto, {', '.join(k for k in AXES if len(k) == 2)}; "
                              f"got {name!r}") from None


class NavigationError(sdeform.SdeformError):
    """An impossible navigation setting (an unknown up axis)."""


def model_axes(up: np.ndarray) -> np.ndarray:
    """(3, 3) rows X, Y, Z of the model's Blender frame: Z is ``up``, right-handed.

    A y-up model maps as Blender imports y-up files (X = x, Y = -z, Z = y), so its
    front view (numpad 1) looks at it from +z, the convention of y-up scans; a
    z-up model keeps its axes.
    """
    up = np.asarray(up, dtype=np.float64)
    axis = int(np.argmax(np.abs(up)))
    sign = float(np.sign(up[axis]))
    e = np.eye(3)
    x, y = {2: (e[0], e[1]), 1: (e[0], -e[2]), 0: (e[1], e[2])}[axis]
    if sign < 0:
        x = -x
    return np.stack([x, y, sign * e[axis]])


@dataclass
class OrbitView:
    """A turntable camera: ``yaw`` about the model's up axis, ``pitch`` above its ground plane.

    Parameters
    ----------
    target : (3,) the point orbited about.
    distance : eye to target.
    axes : (3, 3) the model frame rows X, Y, Z (:func:`model_axes`); Z is up.
    yaw, pitch : radians; yaw 0 looks along +Y (Blender's front view), pitch +pi/2 looks down.
    ortho : orthographic projection (numpad 5).
    """

    target: np.ndarray
    distance: float
    axes: np.ndarray = field(default_factory=lambda: np.eye(3))
    yaw: float = 0.0
    pitch: float = 0.0
    ortho: bool = False
    radius: float = 1.0  # the model's bounding radius: near and far planes

    # -- the camera ----------------------------------------------------------------

    def forward(self) -> np.ndarray:
        """(3,) unit direction from the eye towards the target."""
        X, Y, Z = self.axes
        cp = np.cos(self.pitch)
        # yaw 0: looking along +Y; positive yaw turns the eye to the right (counter-clockwise seen from above).
        return cp * (np.cos(self.yaw) * Y - np.sin(self.yaw) * X) - np.sin(self.pitch) * Z

    def screen_up(self) -> np.ndarray:
        """(3,) the view's up vector: the derivative of the view direction along pitch, defined looking straight down too."""
        X, Y, Z = self.axes
        sp = np.sin(self.pitch)
        return sp * (np.cos(self.yaw) * Y - np.sin(self.yaw) * X) + np.cos(self.pitch) * Z

    def eye(self) -> np.ndarray:
        """(3,) where the camera is (farther back when orthographic, see ORTHO_DISTANCE_FACTOR)."""
        return np.asarray(self.target, dtype=np.float64) - self._eye_distance() * self.forward()

    def _eye_distance(self) -> float:
        return self.distance * (ORTHO_DISTANCE_FACTOR if self.ortho else 1.0)

    def fov_y(self) -> float:
        """Vertical field of view in degrees; an orthographic view keeps the same height at the target."""
        if not self.ortho:
            return FOV_Y
        half = self.distance * np.tan(np.radians(FOV_Y) / 2)
        return float(np.degrees(2 * np.arctan(half / self._eye_distance())))

    def near_far(self) -> tuple[float, float]:
        """Near and far plane distances that hold the whole model."""
        d = self._eye_distance()
        reach = 2.5 * self.radius
        return max(d - reach, 1e-3 * self.radius, d * 1e-3), d + reach

    def camera(self, width: int, height: int) -> sdeform.Camera:
        """The view as an ``sdeform.Camera`` of ``width`` x ``height`` pixels (drawing and picking use it)."""
        eye = self.eye()
        return sdeform.Camera.look_at(eye, eye + self.forward(), self.screen_up(), fov_y=self.fov_y(),
                                      width=max(int(width), 1), height=max(int(height), 1))

    def world_per_pixel(self, height: int) -> float:
        """World length of one pixel at the target's depth."""
        return 2.0 * self.distance * np.tan(np.radians(FOV_Y) / 2) / max(int(height), 1)

    # -- gestures --------------------------------------------------------------------

    def orbit(self, dx: float, dy: float) -> None:
        """Turn by a drag of (dx, dy) pixels: right turns the model right, down tilts it towards the eye."""
        self.yaw -= np.radians(ORBIT_DEG_PER_PX * dx)
        self.pitch = float(np.clip(self.pitch + np.radians(ORBIT_DEG_PER_PX * dy), -np.pi / 2, np.pi / 2))

    def pan(self, dx: float, dy: float, height: int) -> None:
        """Move the view so the point under the cursor follows a drag of (dx, dy) pixels."""
        right = np.cross(self.forward(), self.screen_up())
        step = self.world_per_pixel(height)
        self.target = np.asarray(self.target, dtype=np.float64) - step * dx * right + step * dy * self.screen_up()

    def zoom(self, steps: float) -> None:
        """Move towards the target by ``steps`` wheel steps (negative: away)."""
        self.distance = float(np.clip(self.distance * ZOOM_PER_STEP ** steps, 1e-3 * self.radius,
                                      100.0 * self.radius))

    def zoom_drag(self, dy: float) -> None:
        """Ctrl+middle drag of ``dy`` pixels (down is positive): dragging up zooms in."""
        self.distance = float(np.clip(self.distance * ZOOM_PER_PX ** dy, 1e-3 * self.radius, 100.0 * self.radius))

    def view(self, name: str) -> None:
        """Blender's numpad views: "front" (1), "right" (3), "top" (7) and "back", "left", "bottom" (Ctrl)."""
        yaw, pitch = {"front": (0.0, 0.0), "back": (np.pi, 0.0), "right": (np.pi / 2, 0.0),
                      "left": (-np.pi / 2, 0.0), "top": (0.0, np.pi / 2), "bottom": (0.0, -np.pi / 2)}[name]
        self.yaw, self.pitch = yaw, pitch

    def frame(self, center, radius: float) -> None:
        """Centre ``center`` and move so a sphere of ``radius`` fills most of the view's height."""
        self.target = np.asarray(center, dtype=np.float64).copy()
        self.distance = float(max(radius, 1e-3 * self.radius) / np.sin(np.radians(FOV_Y) / 2) * 1.1)


def opening_view(vertices: np.ndarray, up: np.ndarray) -> OrbitView:
    """The view a model opens in: upright, framed, across its thinnest horizontal extent, a little from above.

    A horse is seen from its side, a box at its long face.
    """
    v = np.asarray(vertices, dtype=np.float64)
    center = 0.5 * (v.min(axis=0) + v.max(axis=0))
    radius = float(np.linalg.norm(v - center, axis=1).max()) if len(v) else 1.0
    axes = model_axes(up)
    extent = np.ptp(v @ axes.T, axis=0) if len(v) else np.ones(3)
    # Look along the thinner ground axis: yaw 0 looks along Y, yaw pi/2 along -X.
    yaw = 0.0 if extent[1] <= extent[0] else np.pi / 2
    view = OrbitView(center, 1.0, axes, yaw=yaw + np.radians(20.0), pitch=np.radians(15.0), radius=radius)
    view.frame(center, radius)
    return view


@dataclass
class NavigationInput:
    """Mouse navigation between two frames: drags summed, wheel steps counted, applied once.

    However many motion events arrive while a frame is drawn, the next frame turns
    the camera once by their sum: the camera ends where the last event put it and
    no event costs a frame of its own.
    """

    kind: str | None = None  # "orbit", "pan" or "zoom": the last navigation drag (pending motion applies as it)
    held: bool = False       # a navigation drag is in progress
    last: tuple[float, float] | None = None
    dx: float = 0.0
    dy: float = 0.0
    wheel: float = 0.0
    events: int = 0
    first_input: float | None = None  # time of the oldest event not yet applied

    def press(self, kind: str, x: float, y: float) -> None:
        """A navigation drag starts (motion left from an earlier drag of another kind is dropped)."""
        if kind != self.kind:
            self.dx = self.dy = 0.0
        self.kind, self.held, self.last = kind, True, (x, y)

    def move(self, x: float, y: float, now: float) -> None:
        if not self.held or self.last is None:
            return
        self.dx += x - self.last[0]
        self.dy += y - self.last[1]
        self.last = (x, y)
        self._note(now)

    def release(self) -> None:
        self.held, self.last = False, None

    def cancel(self) -> None:
        """Escape: the drag stops where the camera is; motion not yet applied is dropped."""
        self.held, self.last = False, None
        self.dx = self.dy = 0.0

    def scroll(self, steps: float, now: float) -> None:
        self.wheel += steps
        self._note(now)

    def _note(self, now: float) -> None:
        self.events += 1
        if self.first_input is None:
            self.first_input = now

    @property
    def pending(self) -> bool:
        return bool(self.dx or self.dy or self.wheel)

    def apply(self, view: OrbitView, height: int) -> tuple[int, float | None]:
        """Apply everything pending to ``view``; return (events coalesced, oldest input time)."""
        kind = self.kind
        if self.dx or self.dy:
            if kind == "orbit":
                view.orbit(self.dx, self.dy)
            elif kind == "pan":
                view.pan(self.dx, self.dy, height)
            elif kind == "zoom":
                view.zoom_drag(self.dy)
        if self.wheel:
            view.zoom(self.wheel)
        done = (self.events, self.first_input)
        self.dx = self.dy = self.wheel = 0.0
        self.events, self.first_input = 0, None
        return done


def drag_navigation(button: str, shift: bool, ctrl: bool, alt: bool, camera_mode: bool) -> str | None:
    """What a mouse drag starting with ``button`` ("left", "middle", "right") does to the camera, or None (a tool).

    Blender's bindings: middle orbits, Shift+middle pans, Ctrl+middle zooms;
    Alt+left orbits (laptops without a middle button); right-drag pans (the
    editor's own). In Camera mode a plain left drag orbits too.
    """
    if button == "middle":
        return "pan" if shift else "zoom" if ctrl else "orbit"
    if button == "right":
        return "pan"
    if button == "left" and (alt or camera_mode):
        return "pan" if shift else "orbit"
    return None


#: The mouse bindings, for Help and docs/editor.md: (gesture, what it does, Blender's binding).
MOUSE_BINDINGS = (
    ("Middle-drag", "orbit (turntable about the model's up axis)", "same"),
    ("Shift+middle-drag", "pan", "same"),
    ("Ctrl+middle-drag", "zoom (drag up: closer)", "same"),
    ("Wheel", "zoom (forward: closer)", "same"),
    ("Alt+left-drag", "orbit (Shift: pan)", "Emulate 3 Button Mouse"),
    ("Right-drag", "pan", "context menu in Blender"),
    ("Left-drag in Camera mode", "orbit", "-"),
    ("Left click / drag", "the mode's tool: sketch, pick and drag, link", "select / tool"),
    ("Edit: drag a control point", "turn its bone about the point before it (length kept)", "R on a pose bone"),
    ("Edit: Shift+drag a point", "stretch: the point moves freely in the view plane", "G on a pose bone"),
    ("Edit: drag the white ring", "turn the curve beyond the selected point about the view axis", "R (view ring)"),
    ("Edit: drag the yellow ring", "twist the frames at the selected point", "R Y Y (about the bone)"),
    ("Edit: drag a red/green/white dot", "scale the cross-section along v / w / both", "S with axis"),
    ("Edit: drag the blue dot", "scale along the curve (u): the limb gets longer", "S Y Y (along the bone)"),
)
