"""What the editor's scene hands Open3D, without a window: the x-ray overlay each redraw, and the
model's uploads (arrays Filament reads later, reused only once a later frame is on screen).

Every geometry added costs Filament handles until it is removed (1.5 s later); an
orbit or a drag redraws the overlay every turn of the loop. With two geometries a
curve, the seven-curve horse filled Filament's handle arena (issue 15). So the
whole overlay is one line set and one ball mesh, the balls rewritten in place.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform_apps.editor import render
from sdeform_apps.editor.gizmo import gizmo_for
from sdeform_apps.editor.interaction import Selection
from sdeform_test_support import linked_tee


class FakeScene:
    """The calls SceneView makes on an Open3DScene (and its Filament scene), recorded."""

    def __init__(self):
        self.geometries: dict[str, object] = {}
        self.added: list[str] = []
        self.updated: list[tuple[str, int]] = []  # (name, points handed)
        self.scene = self

    def has_geometry(self, name):
        return name in self.geometries

    def add_geometry(self, name, geometry, material):
        assert name not in self.geometries  # names are never reused
        self.geometries[name] = geometry
        self.added.append(name)

    def remove_geometry(self, name):
        del self.geometries[name]

    def show_geometry(self, name, show):
        assert name in self.geometries

    def update_geometry(self, name, cloud, flags):
        """Rewrite a tensor mesh's positions and colours in place, as Filament does (same count)."""
        geometry = self.geometries[name]
        self.updated.append((name, len(cloud.point.positions)))
        if hasattr(geometry, "vertex"):
            assert len(cloud.point.positions) == len(geometry.vertex.positions)
            geometry.vertex.positions = cloud.point.positions
            geometry.vertex.colors = cloud.point.colors


def orbit(k: int):
    a = np.radians(10.0 * k)
    eye = (6.0 * np.sin(a), 1.0, 6.0 * np.cos(a))
    return sdeform.Camera.look_at(eye, (0.0, 0.5, 0.0), up=(0, 1, 0), fov_y=45.0, width=640, height=480)


@pytest.fixture
def view():
    scene = FakeScene()
    v = render.SceneView(scene)
    return v, scene


def test_an_orbit_adds_one_geometry_a_redraw_and_rewrites_the_balls_in_place(view):
    v, scene = view
    doc, trunk, branch = linked_tee()
    v.set_mesh(doc.mesh, doc.positions)
    selection = Selection(branch, 1)
    for k in range(12):
        camera = orbit(k)
        v.set_view_direction(camera.basis[2])
        scene.added.clear()
        scene.updated.clear()
        v.set_curves(doc, selection, camera=camera, gizmo=gizmo_for(doc, branch, 1, camera))
        lines = [n for n in scene.added if n.startswith(render.OVERLAY_LINES)]
        balls = [n for n in scene.added if n.startswith(render.OVERLAY_BALLS)]
        assert len(lines) == 1 and len(scene.added) == (2 if k == 0 else 1)  # the balls only the first time
        if k:
            (name, count), = [u for u in scene.updated if u[0].startswith(render.OVERLAY_BALLS)]
            assert name == v._shown[render.OVERLAY_BALLS]
        else:
            assert balls
        v.tick()
    # every curve's frame origins, the link and the gizmo's rings and stems are in the one line set
    line_set = scene.geometries[v._shown[render.OVERLAY_LINES]]
    origins = sum(len(doc.frame_field(c).positions) - 1 for c in doc.curves)
    assert len(line_set.lines) == origins + 1 + 64 + 64 + len(render.SCALE_AXES)


def test_the_ball_mesh_holds_every_control_point_and_handle_at_its_posed_place(view):
    v, scene = view
    doc, trunk, branch = linked_tee()
    doc.rotate_joint(trunk, 0, np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    v.set_mesh(doc.mesh, doc.positions)
    v.set_curves(doc, None, point_radius=0.05)  # no camera: no x-ray, the balls where the points are
    mesh = scene.geometries[v._shown[render.OVERLAY_BALLS]]
    points = mesh.vertex.positions.numpy()
    ball = len(render._unit_ball()[0])
    posed = np.vstack([doc.posed_control_points(c) for c in doc.curves])
    assert len(points) == len(posed) * ball + 2  # and the two far points of the culling box
    centres = points[:-2].reshape(len(posed), ball, 3).mean(axis=1)
    np.testing.assert_allclose(centres, posed, atol=1e-5)
    assert mesh.triangle.indices.numpy().max() == len(points) - 1


def test_a_new_number_of_balls_adds_a_new_mesh_and_retires_the_old(view, monkeypatch):
    v, scene = view
    doc, trunk, branch = linked_tee()
    v.set_mesh(doc.mesh, doc.positions)
    v.set_curves(doc, None, camera=orbit(0))
    first = v._shown[render.OVERLAY_BALLS]
    doc.add_handle("polyline", points=[[-1.8, 0, 0], [-1.2, 0, 0]])
    scene.added.clear()
    v.set_curves(doc, None, camera=orbit(0))
    second = v._shown[render.OVERLAY_BALLS]
    assert second != first and second in scene.added
    assert first in scene.geometries  # hidden, removed once the render thread is surely done with it
    monkeypatch.setattr(render.time, "perf_counter", lambda: 1e12)
    v.tick()
    assert first not in scene.geometries and second in scene.geometries


def test_zoomed_in_the_control_points_stay_a_few_pixels_wide(view):
    """A ball is drawn at the model's scale, but never more than POINT_MAX_PX pixels in radius:
    zoomed in on a point it does not cover the gizmo."""
    v, scene = view
    doc, trunk, branch = linked_tee()
    v.set_mesh(doc.mesh, doc.positions)
    ball = len(render._unit_ball()[0])
    point = doc.posed_control_points(branch)[1]

    def radius_on_screen(camera):
        """The on-screen radius (pixels) of the ball of the branch's point 1, in the middle of the view."""
        v.set_curves(doc, None, point_radius=0.05, camera=camera)
        mesh = scene.geometries[v._shown[render.OVERLAY_BALLS]]
        balls = mesh.vertex.positions.numpy()[:-2].reshape(-1, ball, 3).astype(np.float64)
        centres = camera.project(balls.mean(axis=1))[0]
        (middle,) = np.flatnonzero(np.linalg.norm(centres - [320, 240], axis=1) < 1.0)
        pixels = camera.project(balls[middle])[0]  # (balls off screen are stretched by the perspective)
        return float((pixels.max(axis=0) - pixels.min(axis=0)).max() / 2)

    far = sdeform.Camera.look_at(point + [0.0, 0.0, 8.0], point, up=(0, 1, 0), fov_y=45.0, width=640, height=480)
    near = sdeform.Camera.look_at(point + [0.0, 0.0, 0.4], point, up=(0, 1, 0), fov_y=45.0, width=640, height=480)
    # from afar the model's scale: 0.05 at 8 units is 3.6 pixels; up close it would be 72, capped
    assert 3.0 < radius_on_screen(far) < 4.2
    assert abs(radius_on_screen(near) - render.POINT_MAX_PX) < 0.3


def test_uploads_are_written_again_only_once_a_later_frame_is_on_screen(view):
    """The model's upload arrays are shared with Open3D: an array pair is reused only after
    uploads_done says a frame handed after it is on screen, and only a few released pairs are kept."""
    v, scene = view
    doc, trunk, branch = linked_tee()
    v.set_mesh(doc.mesh, doc.positions)
    held = []
    for k in range(render.KEEP_UPLOADS + 10):
        v._marked = k  # the frame marker's serial: this upload is first drawn by frame k + 1
        v.update_mesh(doc.positions)
        held.append(v.positions)
    ids = [id(a) for a in held]
    assert len(set(ids)) == len(ids)  # nothing confirmed on screen: every upload in new arrays
    v.uploads_done(5)  # frames up to 5 are on screen: uploads first drawn by frames 1-5 are read
    assert len(v._free) == min(5, render.FREE_UPLOADS)
    v._marked = 100
    v.update_mesh(doc.positions)
    assert id(v.positions) in ids[:5]  # written into a released pair
    assert all(v.positions is not a for a in held[5:])  # never into one Filament may still read
    v.uploads_done(1000)
    assert len(v._free) <= render.FREE_UPLOADS


def test_zoomed_in_close_to_the_surface_the_overlay_stays_in_front_of_it(view):
    """The x-ray overlay is slid along its rays in front of the model; with the eye a little way off
    the surface (closer than 5% of its distance to the model's centre) it must still be in front of
    the nearest surface, or the model hides every curve, point and gizmo (seen zoomed in on the horse)."""
    v, scene = view
    doc, trunk, branch = linked_tee()
    v.set_mesh(doc.mesh, doc.positions)
    V = doc.mesh.vertices
    spot = V[np.argmax(V[:, 2] - 0.1 * np.abs(V[:, 0] - 1.0))]  # on the front face of the trunk, near x = 1
    camera = sdeform.Camera.look_at(spot + [0.0, 0.0, 0.03], spot, up=(0, 1, 0), fov_y=45.0, width=640, height=480)
    v.set_curves(doc, Selection(trunk, 3), camera=camera, gizmo=gizmo_for(doc, trunk, 3, camera))
    _, model_depth = camera.project(V)
    nearest = model_depth[model_depth > 0].min()
    lines = np.asarray(scene.geometries[v._shown[render.OVERLAY_LINES]].points)
    balls = scene.geometries[v._shown[render.OVERLAY_BALLS]].vertex.positions.numpy()[:-2].astype(np.float64)
    for points in (lines, balls):
        _, depth = camera.project(points)
        ahead = depth > 0
        assert ahead.any() and depth[ahead].max() < nearest
