"""Peak memory of a Document's set-up, measured in a process of its own (run by
``test_bench_memory.py``; prints one JSON object).

    python benchmarks/memory_probe.py armadillo LEVEL   # one whole-body curve on armadillo.obj
                                                        # Loop-subdivided LEVEL times
    python benchmarks/memory_probe.py tube N_VERTICES   # five curves along a finely gridded tube

Each step's peak resident set (Linux ``VmHWM``, reset before the step through
``/proc/self/clear_refs``) and what stays resident after it (``VmRSS``) are
reported in bytes, with the step's wall and CPU time. The mesh's own arrays
and the process's libraries (numpy, scipy, numba, Open3D) are in the first
steps; a curve's share is the difference its steps make.
"""

from __future__ import annotations

import gc
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent / "tests")]


def _status(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(field)


def _reset_peak() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


class Steps:
    """Runs named steps, recording each one's peak and retained resident set and its times."""

    def __init__(self):
        self.rows: list[dict] = []
        self.resettable = _reset_peak()

    def __call__(self, name: str, fn):
        gc.collect()
        before = _status("VmRSS")
        _reset_peak()
        t, c = time.perf_counter(), time.process_time()
        result = fn()
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        gc.collect()
        self.rows.append(dict(step=name, rss_before=before, peak=_status("VmHWM"), rss_after=_status("VmRSS"),
                              wall_s=round(wall, 3), cpu_s=round(cpu, 3)))
        return result


def tube(n_vertices: int):
    """A capped tube of radius 0.5 and length 4 gridded into about ``n_vertices`` vertices with
    square-ish cells (segments around : rings along = pi : 4)."""
    from sdeform.shapes import cylinder

    segments = int(round(np.sqrt(n_vertices * np.pi / 4)))
    rings = int(round(n_vertices / segments)) - 1
    return cylinder(radius=0.5, length=4.0, segments=segments, rings=rings)


def edit(doc, cid, mesh):
    """The curve's first edit (which binds it), then the positions."""
    p = np.array(doc.curves[cid].control_points[1])
    doc.move_control_points(cid, {1: p + (0.0, 0.01 * mesh.radius, 0.0)})
    return doc.positions


def warm_up() -> None:
    """The same steps on a 30,000-vertex tube first: the libraries and compiled kernels are loaded
    before the measured steps, which then hold only what the mesh and its curves take."""
    import sdeform

    mesh = tube(30_000)
    mesh.vertex_adjacency, mesh.components, mesh.referenced, mesh.radius
    doc = sdeform.Document(mesh)
    cid = doc.add_handle("polyline", points=[(-2.001, 0, 0), (-1, 0, 0), (0, 0, 0), (1, 0, 0), (2.001, 0, 0)])[0]
    edit(doc, cid, mesh)
    doc.move_control_points(cid, {2: np.array(doc.curves[cid].control_points[2]) + 0.001}, drag="probe")
    doc.positions
    del doc, mesh
    gc.collect()


def main(kind: str, size: int) -> dict:
    import sdeform
    from sdeform_test_support import armadillo, axis_points

    warm_up()
    steps = Steps()
    baseline = _status("VmRSS")
    if kind == "armadillo":
        mesh = steps("mesh", lambda: armadillo(size))
        curves = [axis_points(mesh)]  # one polyline binding every vertex
    elif kind == "tube":
        mesh = steps("mesh", lambda: tube(size))
        # five curves along the axis, each over a fifth of the tube (body, then four along it)
        ends = np.linspace(-2.0, 2.0, 6)
        curves = [np.stack([np.linspace(a, b, 5), np.zeros(5), np.zeros(5)], 1) for a, b in zip(ends[:-1], ends[1:])]
        curves[0][0, 0] -= 1e-3  # just past the caps, so the ends bind too
        curves[-1][-1, 0] += 1e-3
    else:
        raise SystemExit(f"unknown mesh kind {kind!r}: armadillo or tube")
    steps("topology", lambda: (mesh.vertex_adjacency, mesh.components, mesh.referenced, mesh.radius))
    doc = steps("document", lambda: sdeform.Document(mesh))
    ids = []
    for i, pts in enumerate(curves):
        ids.append(steps(f"curve {i + 1}: add_handle", lambda: doc.add_handle("polyline", points=pts)[0]))
        steps(f"curve {i + 1}: first edit + positions", lambda: edit(doc, ids[-1], mesh))
    steps("positions after a drag event", lambda: (doc.move_control_points(ids[0], {2: np.array(
        doc.curves[ids[0]].control_points[2]) + 0.001}, drag="probe"), doc.positions))
    gc.collect()
    return dict(kind=kind, size=size, vertices=int(mesh.n_vertices), faces=int(len(mesh.faces)),
                curves=len(ids), roi_vertices=[int(doc.curves[c].roi.size) for c in ids],
                baseline_rss=baseline, peak_resettable=steps.resettable, steps=steps.rows,
                peak=max(r["peak"] for r in steps.rows), rss_end=_status("VmRSS"))


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], int(sys.argv[2]))))
