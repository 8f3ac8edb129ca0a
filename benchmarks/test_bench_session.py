"""Session save and open times: the Loop-subdivided armadillo (172,966 vertices) with three curves
and 10,000 drag steps (half merged into drags, half single moves) in its history.

Run: .venv/bin/python -m pytest benchmarks/test_bench_session.py --benchmark-only -q
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import armadillo

import sdeform
from sdeform import session

N_STEPS = 10_000


def _drag_history(doc, n_steps: int, seed: int = 0) -> None:
    """As tests/core/test_session.py: drags of 1-40 events with one token alternate with bursts of
    separate moves; pushed through the Document's API, without deforming after each push."""
    rng = np.random.default_rng(seed)
    real_run = doc._run

    def run_without_deforming(command, direction):
        command.revert(doc) if direction == "undo" else command.apply(doc)
        doc._changed()

    doc._run = run_without_deforming
    try:
        ids, step, drag = list(doc.curves), 0, 0
        while step < n_steps:
            cid = ids[drag % len(ids)]
            curve = doc.curves[cid]
            length = int(rng.integers(1, 41))
            token = f"drag-{drag}" if drag % 2 == 0 else None
            i = int(rng.integers(0, curve.n_points))
            start = curve.control_points[i].copy()
            for k in range(min(length, n_steps - step)):
                doc.move_control_points(cid, {i: start + rng.normal(scale=0.01, size=3) * (k + 1)}, drag=token)
                step += 1
            drag += 1
    finally:
        doc._run = real_run


@pytest.fixture(scope="module")
def armadillo_doc():
    mesh = armadillo(1)
    doc = sdeform.Document(mesh)
    center, radius = mesh.bounding_sphere
    for offset in ([0.3, 0.2, 0.0], [-0.3, 0.2, 0.0], [0.0, -0.5, 0.0]):
        o = np.array(offset) * radius
        doc.add_handle("polyline", points=[center + o, center + 1.5 * o, center + 2 * o])
    _drag_history(doc, N_STEPS)
    doc.positions
    return doc


@pytest.fixture(scope="module")
def saved(armadillo_doc, tmp_path_factory):
    path = tmp_path_factory.mktemp("bench-session") / "armadillo.sdeform"
    armadillo_doc.save(path)
    return path


def _info(benchmark, doc, path):
    mesh_bytes = doc.mesh.n_vertices * 24 + doc.mesh.n_faces * 12
    size = path.stat().st_size
    benchmark.extra_info.update(vertices=doc.mesh.n_vertices, commands=len(doc.history.commands),
                                file_mb=round(size / 2**20, 2), beyond_mesh_mb=round((size - mesh_bytes) / 2**20, 2))


def test_save(benchmark, armadillo_doc, tmp_path):
    path = tmp_path / "armadillo.sdeform"
    benchmark.pedantic(armadillo_doc.save, args=(path,), rounds=5, iterations=1, warmup_rounds=1)
    _info(benchmark, armadillo_doc, path)


def test_open_without_deforming(benchmark, armadillo_doc, saved):
    doc = benchmark.pedantic(sdeform.open_session, args=(saved,), kwargs={"deform": False}, rounds=5,
                             iterations=1, warmup_rounds=1)
    assert len(doc.history.commands) == len(armadillo_doc.history.commands)
    _info(benchmark, armadillo_doc, saved)


def test_open_and_deform(benchmark, armadillo_doc, saved):
    doc = benchmark.pedantic(sdeform.open_session, args=(saved,), rounds=3, iterations=1, warmup_rounds=1)
    assert doc.positions.tobytes() == armadillo_doc.positions.tobytes()
    _info(benchmark, armadillo_doc, saved)


def test_read_and_check_only(benchmark, saved):
    """Reading, checksum, decoding and the mesh: what ``sdeform info`` costs."""
    benchmark.pedantic(session.read_session, args=(saved,), rounds=5, iterations=1, warmup_rounds=1)
