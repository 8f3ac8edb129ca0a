"""Suggestive contours: curvature precompute and per-view line extraction on the armadillo.

Targets (issue 7): per-view extraction at most 30 ms at 172,966 vertices with
the curvature cached; the curvature precompute at most 1 s at that size.
"""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.curvature import compute_curvature, curvature
from sdeform.lines import chain_lines, extract_lines

from sdeform_test_support import armadillo


def front_camera(mesh):
    center, R = mesh.bounding_sphere
    return sdeform.Camera.look_at(center + np.array([0.3 * R, 0.2 * R, 3.0 * R]), center, fov_y=30)


@pytest.mark.parametrize("level", [0, 1], ids=["43k", "173k"])
def test_curvature_precompute(benchmark, level):
    mesh = armadillo(level)
    result = benchmark.pedantic(compute_curvature, args=(mesh.vertices, mesh.faces, mesh.radius),
                                rounds=3, iterations=1, warmup_rounds=1)
    assert np.isfinite(result.k1).all()
    benchmark.extra_info["vertices"] = mesh.n_vertices


@pytest.mark.parametrize("level", [0, 1], ids=["43k", "173k"])
def test_extract_lines_per_view(benchmark, level):
    mesh = armadillo(level)
    curvature(mesh)  # cached, as in the editor
    cam = front_camera(mesh)
    extract_lines(mesh, cam)  # warm the per-mesh topology cache
    lines = benchmark(extract_lines, mesh, cam)
    assert len(lines) > 0
    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark.extra_info["segments"] = len(lines)


@pytest.mark.parametrize("level", [0, 1], ids=["43k", "173k"])
def test_chain_lines(benchmark, level):
    mesh = armadillo(level)
    lines = extract_lines(mesh, front_camera(mesh))
    chains = benchmark(chain_lines, lines, 0.25 * mesh.radius)
    assert chains
    benchmark.extra_info["segments"] = len(lines)
