"""Session save and open times: the Loop-subdivided armadillo (172,966 vertices) with three curves
and 10,000 drag steps (half merged into drags, half single moves) in its history.

Run: .venv/bin/python -m pytest benchmarks/test_bench_session.py --benchmark-only -q
"""

from __future__ import annotations

import numpy as np
import pytest
from sdeform_test_support import armadillo, drag_history

import sdeform
from sdeform import session

N_STEPS = 10_000


@pytest.fixture(scope="module")
def armadillo_doc():
    mesh = armadillo(1)
    doc = sdeform.Document(mesh)
    center, radius = mesh.bounding_sphere
    for offset in ([0.3, 0.2, 0.0], [-0.3, 0.2, 0.0], [0.0, -0.5, 0.0]):
        o = np.array(offset) * radius
        doc.add_handle("polyline", points=[center + o, center + 1.5 * o, center + 2 * o])
    drag_history(doc, N_STEPS)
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
