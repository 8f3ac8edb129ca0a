"""Benchmark meshes: the shared armadillo, Loop-subdivided once (172,966 vertices)
and twice (691,858), cached on disk between runs."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

import sdeform

REPO = Path(__file__).resolve().parent.parent
CACHE = Path(os.environ.get("SDEFORM_BENCH_CACHE", Path(tempfile.gettempdir()) / "sdeform-bench"))


def models_dir() -> Path:
    return Path(os.environ.get("SDEFORM_MODELS", REPO.parent / "shared" / "models"))


def armadillo(level: int = 0) -> sdeform.Mesh:
    """armadillo.obj Loop-subdivided ``level`` times (skips if the model is absent)."""
    path = models_dir() / "armadillo.obj"
    if not path.exists():
        pytest.skip(f"armadillo.obj not found in {models_dir()} (set SDEFORM_MODELS)")
    CACHE.mkdir(parents=True, exist_ok=True)
    cached = CACHE / f"armadillo-{level}.npz"
    if cached.exists():
        data = np.load(cached)
        return sdeform.Mesh(data["vertices"], data["faces"], name=f"armadillo x{level}")
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    if level:
        mesh = mesh.subdivide_loop(number_of_iterations=level)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    np.savez(cached, vertices=v, faces=f)
    return sdeform.Mesh(v, f, name=f"armadillo x{level}")


def axis_points(mesh: sdeform.Mesh, n: int = 5) -> np.ndarray:
    """n points along the longest bounding-box axis, just past both extremes
    (a polyline through them binds every vertex)."""
    v = mesh.vertices
    lo, hi = v.min(0), v.max(0)
    ax = int(np.argmax(hi - lo))
    pts = np.tile((lo + hi) / 2, (n, 1))
    pts[:, ax] = np.linspace(lo[ax] - 1e-3 * (hi - lo)[ax], hi[ax] + 1e-3 * (hi - lo)[ax], n)
    return pts


@pytest.fixture(scope="session")
def armadillo_mesh():
    return armadillo
