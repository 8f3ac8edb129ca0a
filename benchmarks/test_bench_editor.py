"""Editor live deformation on the Loop-subdivided armadillo (172,966 vertices).

Measured: the time from one mouse-move event to the updated geometry handed
to the renderer (``Scene.update_geometry`` returned), rasterisation excluded,
for the path the editor uses and the alternatives it was chosen against:

* ``carried``: in-place positions + colours, normals carried through the frames (the editor's drag path);
* ``exact``: in-place positions + colours, normals recomputed from the triangles (Open3D);
* ``readd``: the whole mesh removed and added again (what docs/editor.md warns about);
* ``proxy``: a 20k-vertex decimated copy bound to the same curves, re-added per event
  (the Document still deforms the full mesh on every command, so this adds work).

Plus, for context, the frame time of the real editor window under Xvfb with
software Vulkan (llvmpipe), driven through its controller.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import sdeform
from sdeform_test_support import axis_points

rendering = pytest.importorskip("open3d.visualization.rendering")
import open3d as o3d  # noqa: E402

from sdeform_apps.editor.interaction import Controller, Mode, Pointer  # noqa: E402
from sdeform_apps.editor.render import LiveMesh, SceneView  # noqa: E402
from sdeform_apps.editor.shading import CarriedNormals, headlight  # noqa: E402
from sdeform.mesh import normalised  # noqa: E402


_RENDERER: list = []


def offscreen_renderer():
    """The process's one offscreen renderer: Filament panics at exit with two (a material
    instance destroyed while the other's renderable uses it)."""
    if not _RENDERER:
        _RENDERER.append(rendering.OffscreenRenderer(800, 600))
    return _RENDERER[0]


class DragBench:
    """A bound document, an offscreen scene showing it, and a drag in progress."""

    def __init__(self, mesh: sdeform.Mesh):
        self.doc = sdeform.Document(mesh)
        (self.cid,) = self.doc.add_handle("polyline", points=axis_points(mesh))
        self.renderer = offscreen_renderer()
        self.renderer.scene.clear_geometry()  # one renderer a process: the bench before this one is done
        self.view = SceneView(self.renderer.scene)
        self.view.set_mesh(mesh, self.doc.positions)
        rest_normals = self.view.exact_normals(mesh.vertices)
        self.carried = CarriedNormals(self.doc, rest_normals)
        self.carried.prepare()
        self.live = LiveMesh(self.view, self.doc, self.carried)
        c, r = self.view.center, self.view.radius
        self.camera = sdeform.Camera.look_at(c + np.array([0.0, 0.0, 2.6 * r]), c, fov_y=45.0, width=800, height=600)
        self.controller = Controller(self.doc, point_radius=0.015 * r, mode=Mode.EDIT)
        anchor = self.doc.curves[self.cid].control_points[3]
        self.start = self.camera.project(anchor[None])[0][0]
        consumed, _ = self.controller.pointer(Pointer("press", *self.start, self.camera))
        assert consumed and self.controller.selection.point == 3
        self.step = 0
        self.cpu_ms: list[float] = []

    def next_pixel(self) -> np.ndarray:
        self.step += 1
        return self.start + np.array([(self.step % 40) + 1.0, 0.0])

    def move_event(self, dragging: bool = True) -> float:
        """One mouse move through the controller to update_geometry; returns ms."""
        t0, c0 = time.perf_counter(), time.process_time()
        self.controller.pointer(Pointer("move", *self.next_pixel(), self.camera))
        changes = self.controller.flush()
        assert changes.mesh
        self.live.refresh(dragging=dragging)
        self.cpu_ms.append((time.process_time() - c0) * 1e3)
        took = (time.perf_counter() - t0) * 1e3
        # Not timed: what the editor's loop does once a frame is on screen (its marker read back),
        # which lets the uploads older than the last few be written again. Offscreen nothing is
        # drawn; every upload here is "frame 1", the marker never being set.
        self.view.uploads_done(1)
        return took


@pytest.fixture(scope="module")
def bench(armadillo_mesh):
    return DragBench(armadillo_mesh(1))


def _report(benchmark, bench, name):
    benchmark.extra_info.update(path=name, vertices=bench.doc.mesh.n_vertices, faces=bench.doc.mesh.n_faces,
                                openblas_threads=os.environ.get("OPENBLAS_NUM_THREADS", "default"),
                                load_average=round(os.getloadavg()[0], 1))


def test_move_event_carried_normals(benchmark, bench):
    """The editor's drag path."""
    _report(benchmark, bench, "carried")
    bench.cpu_ms.clear()
    benchmark.pedantic(bench.move_event, kwargs=dict(dragging=True), rounds=40, iterations=1, warmup_rounds=3)
    # CPU time of this process per event: what the wall time would be on an otherwise idle machine
    # (the work is single-threaded), since a loaded machine inflates wall time.
    benchmark.extra_info["cpu_ms_median"] = round(float(np.median(bench.cpu_ms[3:])), 2)


def test_move_event_exact_normals(benchmark, bench):
    _report(benchmark, bench, "exact")
    bench.cpu_ms.clear()
    benchmark.pedantic(bench.move_event, kwargs=dict(dragging=False), rounds=40, iterations=1, warmup_rounds=3)
    benchmark.extra_info["cpu_ms_median"] = round(float(np.median(bench.cpu_ms[3:])), 2)


def test_move_event_remove_and_add(benchmark, bench):
    """Baseline: re-add the full mesh per event (positions, exact normals, colours)."""
    _report(benchmark, bench, "readd")
    view, doc = bench.view, bench.doc

    def readd():
        bench.controller.pointer(Pointer("move", *bench.next_pixel(), bench.camera))
        bench.controller.flush()
        view.set_mesh(doc.mesh, doc.positions)

    benchmark.pedantic(readd, rounds=8, iterations=1, warmup_rounds=1)
    view.set_mesh(doc.mesh, doc.positions)


def test_move_event_proxy(benchmark, bench):
    """Alternative: a decimated proxy with regions transferred by nearest original vertex."""
    from scipy.spatial import cKDTree
    from sdeform.deformer import Deformer

    _report(benchmark, bench, "proxy")
    doc = bench.doc
    legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(doc.mesh.vertices)),
                                       o3d.utility.Vector3iVector(np.array(doc.mesh.faces, dtype=np.int32)))
    small = legacy.simplify_quadric_decimation(40000)
    pv, pf = np.asarray(small.vertices), np.asarray(small.triangles)
    proxy_mesh = sdeform.Mesh(pv, pf, name="proxy")
    nearest = cKDTree(doc.mesh.vertices).query(pv)[1]
    proxy = Deformer(proxy_mesh, doc.components.constraints.get)

    def proxy_curves():
        return [c.replace(region=c.region[nearest], influence=None if c.influence is None else c.influence[nearest])
                for c in doc.curves.values()]

    base = proxy_curves()  # plain data transfer, once per drag
    proxy.positions(base)
    tmesh = o3d.t.geometry.TriangleMesh()
    tmesh.triangle.indices = o3d.core.Tensor(pf.astype(np.int32))
    mat = rendering.MaterialRecord()
    mat.shader = "defaultUnlit"
    scene = bench.view.scene
    benchmark.extra_info["proxy_vertices"] = int(len(pv))

    def move():
        bench.controller.pointer(Pointer("move", *bench.next_pixel(), bench.camera))
        bench.controller.flush()  # the Document deforms the full mesh here regardless
        current = doc.curves[bench.cid]
        curves = [b.replace(control_points=current.control_points) for b in base]
        positions = proxy.positions(curves).astype(np.float32)
        tmesh.vertex.positions = o3d.core.Tensor(positions)
        tmesh.compute_vertex_normals()
        n = normalised(tmesh.vertex.normals.numpy())
        tmesh.vertex.colors = o3d.core.Tensor(headlight(n, bench.view.view_direction, np.array([0.78, 0.74, 0.68])))
        if scene.has_geometry("proxy"):
            scene.remove_geometry("proxy")
        scene.add_geometry("proxy", tmesh, mat)

    benchmark.pedantic(move, rounds=30, iterations=1, warmup_rounds=2)
    scene.remove_geometry("proxy")


FRAME_SCRIPT = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    import open3d.visualization.gui as gui
    import sdeform
    sys.path.insert(0, sys.argv[2])
    from sdeform_test_support import armadillo
    from sdeform_test_support import axis_points
    from sdeform_apps.editor.interaction import Mode, Pointer
    from sdeform_apps.editor.state import OpenDocument
    from sdeform_apps.editor.window import EditorWindow

    mesh = armadillo(1)
    doc = sdeform.Document(mesh)
    (cid,) = doc.add_handle("polyline", points=axis_points(mesh))
    app = gui.Application.instance
    app.initialize()
    win = EditorWindow(OpenDocument(doc, None, None), size=(1280, 800))
    for _ in range(200):
        app.run_one_tick()
        if win.ready:
            break
    ctl = win.state.controller
    ctl.set_mode(Mode.EDIT)
    cam = win.viewport.camera()
    start = cam.project(doc.curves[cid].control_points[3][None])[0][0]
    ctl.pointer(Pointer("press", *start, cam))
    assert ctl.dragging
    idle, drag, updates = [], [], []
    for i in range(30):
        t = time.perf_counter(); win.viewport.redraw(); app.run_one_tick(); idle.append((time.perf_counter() - t) * 1e3)
    for i in range(int(sys.argv[1])):
        t = time.perf_counter()
        ctl.pointer(Pointer("move", start[0], start[1] - 1 - i, cam))
        app.run_one_tick()
        drag.append((time.perf_counter() - t) * 1e3)
        updates.append(win.viewport.view.last_update_ms)
    ctl.pointer(Pointer("release", start[0], start[1] - 1 - i, cam))
    print("RESULT " + json.dumps({"idle_ms": idle, "drag_frame_ms": drag, "update_ms": updates}))
    win.close_now()
    app.run_one_tick()
""")


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="needs Xvfb for the window frame time")
def test_move_event_carried_normals_691858(benchmark, armadillo_mesh):
    """The editor's drag path at 691,858 vertices (issue 17: at most 16 ms). On the process's one
    renderer, after the 172,966-vertex bench's tests (it clears their scene): keep it after them."""
    bench = DragBench(armadillo_mesh(2))
    _report(benchmark, bench, "carried")
    bench.cpu_ms.clear()
    benchmark.pedantic(bench.move_event, kwargs=dict(dragging=True), rounds=40, iterations=1, warmup_rounds=3)
    benchmark.extra_info["cpu_ms_median"] = round(float(np.median(bench.cpu_ms[3:])), 2)


def test_window_frame_time_under_xvfb(benchmark, armadillo_mesh, tmp_path):
    """Context only: frame time of the real window (software Vulkan) while dragging at 173k."""
    armadillo_mesh(1)  # skip early when the model is absent; fills the cache the script reads
    n = next(d for d in range(150, 250) if not Path(f"/tmp/.X{d}-lock").exists())
    server = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", "1400x900x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 10
        while not Path(f"/tmp/.X11-unix/X{n}").exists() and time.time() < deadline:
            time.sleep(0.1)
        script = tmp_path / "frames.py"
        script.write_text(FRAME_SCRIPT)
        env = dict(os.environ, DISPLAY=f":{n}")
        result = {}

        def run():
            support = Path(__file__).parent.parent / "tests"  # where sdeform_test_support lives
            out = subprocess.run([sys.executable, str(script), "60", str(support)], env=env,
                                 capture_output=True, text=True, timeout=600)
            line = next((l for l in out.stdout.splitlines() if l.startswith("RESULT ")), None)
            assert line, out.stdout[-2000:] + out.stderr[-2000:]
            result.update(json.loads(line[7:]))

        benchmark.pedantic(run, rounds=1, iterations=1)
    finally:
        server.terminate()
        server.wait(10)
    for key in ("idle_ms", "drag_frame_ms", "update_ms"):
        values = np.asarray(result[key][3:])
        benchmark.extra_info[f"{key}_median"] = round(float(np.median(values)), 2)
        benchmark.extra_info[f"{key}_p90"] = round(float(np.percentile(values, 90)), 2)
    print(json.dumps(benchmark.extra_info))
