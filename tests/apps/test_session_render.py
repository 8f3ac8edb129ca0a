"""``sdeform render`` never hangs: every shared model and a posed session, 20 times in a row, each picture checked.

Issue 12 asks for a bound of 10 s a picture (Open3D's Filament renderer had
hung for 100 s on a posed spot session). The shared models render in this
process through ``sdeform_apps.cli.main``, the function the ``sdeform``
command runs, to keep the models suite short; the posed procedural session,
which also runs in CI, renders in 20 real ``sdeform render`` processes
(docs/pictures.md, "Tests").
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.spatial import cKDTree

import sdeform
import sdeform.shapes
from sdeform_apps import cli, demo
from sdeform_apps.pictures import camera_for, read_png

#: The shared models (docs: ../shared/models/README.md).
MODELS = ["armadillo.obj", "beast.obj", "cheburashka.obj", "cow.obj", "elephant.obj", "fertility.off", "homer.obj",
          "horse.ply", "spot.obj", "stanford-bunny.obj"]
RUNS = 20
BOUND_S = 10.0  # the bound for one picture
WIDTH, HEIGHT = 1024, 768  # sdeform render's default size
#: How far the picture's extent may lie from the projected geometry's: pixel-centre sampling and faceted balls.
SLACK_PX = 3.0


def posed_session(mesh, path, bend_degrees: float = 60.0):
    """Save ``mesh`` with one polyline handle along its principal axis, bent; the Document."""
    doc = sdeform.Document(mesh)
    points, axes = demo.axis_points(mesh, 5)
    cid = doc.add_handle("polyline", points=points)[0]
    arc = demo.bent_points(doc.curves[cid].rest_control_points, axes.axes[1], np.radians(bend_degrees))
    doc.move_control_points(cid, {i: p for i, p in enumerate(arc)})
    doc.save(path)
    return doc


def drawn_geometry(doc):
    """What ``sdeform render`` draws, computed from the Document alone: mesh points, and curve points with radii.

    Curve points are the curves' frame-field polylines, 8 points a segment,
    with the tube radius (1% of the scene's radius), and the control points
    with the ball radius (2.5%), as docs/pictures.md states.
    """
    positions = doc.positions
    polylines = [doc.frame_field(cid).positions for cid in doc.curves]
    controls = [doc.curves[cid].control_points for cid in doc.curves]
    everything = np.concatenate([positions, *polylines, *controls])
    centre = 0.5 * (everything.min(axis=0) + everything.max(axis=0))
    radius = np.linalg.norm(everything - centre, axis=1).max()
    t = np.linspace(0.0, 1.0, 8, endpoint=False)[:, None, None]
    tubes = [np.concatenate([(p[:-1][None] + t * (p[1:] - p[:-1])[None]).reshape(-1, 3), p[-1:]]) for p in polylines]
    points = [(np.concatenate(tubes) if tubes else np.zeros((0, 3)), 0.01 * radius),
              (np.concatenate(controls) if controls else np.zeros((0, 3)), 0.025 * radius)]
    return positions, points


def check_picture(image, doc, view: str = "front"):
    """Assert that ``image`` shows ``doc``'s posed mesh (and curves) where they project, and nothing elsewhere."""
    assert image.shape == (HEIGHT, WIDTH, 3)
    ink = ~np.all(image == 255, axis=2)
    assert 0.03 < ink.mean() < 0.95, f"{ink.mean():.1%} of the picture is drawn"
    camera = camera_for(doc.positions, view, WIDTH, HEIGHT)  # how sdeform render frames the pose
    positions, curve_points = drawn_geometry(doc)
    used = doc.mesh.referenced
    mesh_px, _ = camera.project(positions[used])
    edges = doc.mesh.edges
    edge_px = np.linalg.norm(camera.project(positions[edges[:, 0]])[0] - camera.project(positions[edges[:, 1]])[0],
                             axis=1).max()
    lo, hi = mesh_px.min(axis=0), mesh_px.max(axis=0)
    balls = []
    for points, radius in curve_points:
        if len(points):
            px, depth = camera.project(points)
            r = camera.focal * radius / depth
            lo, hi = np.minimum(lo, (px - r[:, None]).min(axis=0)), np.maximum(hi, (px + r[:, None]).max(axis=0))
            balls.append((px, r))
    # The silhouette's extent: the drawn pixels span the projected geometry's box.
    rows, cols = np.nonzero(ink)
    drawn_lo, drawn_hi = np.array([cols.min(), rows.min()]), np.array([cols.max() + 1, rows.max() + 1])
    assert np.abs(drawn_lo - lo).max() <= SLACK_PX and np.abs(drawn_hi - hi).max() <= SLACK_PX, \
        (drawn_lo, drawn_hi, lo, hi)
    # Background where nothing projects: every drawn pixel is within a face's reach of a vertex,
    # or on a curve's tube or ball.
    centres = np.stack([cols + 0.5, rows + 0.5], axis=1)
    near = cKDTree(mesh_px).query(centres)[0] <= edge_px + 1.0
    for px, r in balls:
        distance, index = cKDTree(px).query(centres, k=min(8, len(px)))
        near |= np.any(distance.reshape(len(centres), -1) <= r[index].reshape(len(centres), -1) + 1.0, axis=1)
    assert near.all(), f"{(~near).sum()} pixels drawn where nothing projects"
    # The silhouette where expected: (nearly) every vertex's pixel or a neighbour of it is drawn.
    inside = (mesh_px >= 1).all(axis=1) & (mesh_px[:, 0] < WIDTH - 1) & (mesh_px[:, 1] < HEIGHT - 1)
    x, y = np.floor(mesh_px[inside]).astype(int).T
    seen = np.zeros(len(x), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            seen |= ink[y + dy, x + dx]
    assert seen.mean() > 0.995, f"{(~seen).sum()} of {len(seen)} vertices fall on background"
    if doc.curves:  # the curves are drawn, in front of the mesh or faded through it (orange, not clay)
        warm = image[..., 0].astype(int) - image[..., 2] > 60
        assert warm.sum() > 50


@pytest.fixture(scope="module")
def block_session(tmp_path_factory):
    path = tmp_path_factory.mktemp("render") / "posed-block.sdeform"
    doc = posed_session(sdeform.shapes.block((4.0, 1.0, 1.0), (64, 16, 16)), path)
    cid = next(iter(doc.curves))
    doc.set_twist(cid, len(doc.curves[cid].control_points) - 1, np.radians(80))
    doc.save(path)
    return path, sdeform.open_session(path)


def test_sdeform_render_processes_finish_in_time_20_times_in_a_row(block_session, tmp_path):
    path, doc = block_session
    first = None
    for run in range(RUNS):
        out = tmp_path / f"run{run}.png"
        started = time.monotonic()
        try:
            done = subprocess.run([sys.executable, "-m", "sdeform_apps.cli", "render", str(path), str(out)],
                                  capture_output=True, text=True, timeout=BOUND_S)
        except subprocess.TimeoutExpired:
            pytest.fail(f"sdeform render run {run + 1} took over {BOUND_S:g} s")
        elapsed = time.monotonic() - started
        assert done.returncode == 0, done.stderr[-2000:]
        assert elapsed < BOUND_S
        image = read_png(out)
        if first is None:
            check_picture(image, doc)
            first = image
        else:
            assert np.array_equal(image, first), f"run {run + 1} drew a different picture"


@pytest.mark.models
@pytest.mark.parametrize("name", MODELS)
def test_sdeform_render_on_a_shared_model_finishes_in_time_20_times_in_a_row(name, models, tmp_path, capsys):
    path = tmp_path / f"{name}.sdeform"
    posed_session(sdeform.load_mesh(models(name)), path)
    doc = sdeform.open_session(path)
    first = None
    for run in range(RUNS):
        out = tmp_path / f"run{run}.png"
        started = time.monotonic()
        assert cli.main(["render", str(path), str(out), "--view", "iso"]) == 0
        elapsed = time.monotonic() - started
        assert elapsed < BOUND_S, f"run {run + 1} took {elapsed:.1f} s"
        image = read_png(out)
        if first is None:
            check_picture(image, doc, "iso")
            first = image
        else:
            assert np.array_equal(image, first), f"run {run + 1} drew a different picture"
    assert capsys.readouterr().out.count("wrote") == RUNS
