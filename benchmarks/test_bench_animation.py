"""Issue 16's speed: exporting a 100-frame animation of the armadillo Loop-subdivided once (172,966
vertices) with 5 curves keyed at 0, 1, 2 and 3.96 s, at 25 fps (frames 0..99): a PC2 point cache (the
issue asks at most 10 s), a GLB baked per frame (at most 15 s), and a GLB with a morph target per key.

Run: .venv/bin/python -m pytest benchmarks/test_bench_animation.py --benchmark-only -q
"""

from __future__ import annotations

import numpy as np
import pytest
from sdeform_test_support import armadillo

import sdeform

FPS, END = 25, 99 / 25


@pytest.fixture(scope="module")
def keyed():
    mesh = armadillo(1)
    doc = sdeform.Document(mesh)
    center, radius = mesh.bounding_sphere
    ids = []
    for offset in ([0.3, 0.2, 0.0], [-0.3, 0.2, 0.0], [0.0, -0.5, 0.0], [0.25, -0.35, 0.1], [-0.25, -0.35, 0.1]):
        o = np.array(offset) * radius
        ids += doc.add_handle("polyline", points=[center + o, center + 1.5 * o, center + 2 * o])
    rng = np.random.default_rng(16)
    for t in (0.0, 1.0, 2.0, END):
        for cid in ids:
            end = doc.curves[cid].rest_control_points[-1] + rng.normal(scale=0.05 * radius, size=3)
            doc.move_control_points(cid, {2: end})
            doc.set_twist(cid, 2, float(rng.uniform(-0.5, 0.5)))
        doc.set_key(t)
    doc.positions_at(0.5)  # bindings built: the export is what is timed
    return doc


def _export(benchmark, doc, path, **kwargs):
    written = benchmark.pedantic(doc.export_animation, args=(path,), kwargs=dict(fps=FPS, end=END, **kwargs),
                                 rounds=2, iterations=1)
    benchmark.extra_info.update(vertices=doc.mesh.n_vertices, curves=len(doc.curves), frames=100,
                                file_mb=round(sum(p.stat().st_size for p in map(__import__("pathlib").Path, written))
                                              / 2**20, 1))


def test_export_pc2(benchmark, keyed, tmp_path):
    _export(benchmark, keyed, tmp_path / "armadillo.pc2")


def test_export_glb_baked(benchmark, keyed, tmp_path):
    _export(benchmark, keyed, tmp_path / "armadillo.glb", baked=True)


def test_export_glb_keys(benchmark, keyed, tmp_path):
    _export(benchmark, keyed, tmp_path / "armadillo-keys.glb")


def test_one_frame(benchmark, keyed):
    """positions_at of an in-between: the per-frame cost the exports pay 100 times."""
    times = iter(np.linspace(0.1, 3.9, 1000))
    benchmark.pedantic(lambda: keyed.positions_at(next(times)), rounds=10, iterations=1)
    benchmark.extra_info.update(vertices=keyed.mesh.n_vertices, curves=len(keyed.curves))
