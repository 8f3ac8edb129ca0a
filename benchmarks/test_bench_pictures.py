"""Pictures: one ``sdeform render``-style picture (1024x768, the mesh, a curve as a tube, its control points)
of every shared model and of the armadillo Loop-subdivided once (172,966 vertices), on the CPU rasterizer."""

from __future__ import annotations

import numpy as np
import pytest

import sdeform
from sdeform.curves import catmull_rom
from sdeform_apps import pictures

from sdeform_test_support import armadillo, axis_points, model_path

MODELS = ["armadillo.obj", "beast.obj", "cheburashka.obj", "cow.obj", "elephant.obj", "fertility.off", "homer.obj",
          "horse.ply", "spot.obj", "stanford-bunny.obj"]


def picture_items(mesh: sdeform.Mesh) -> list:
    """The mesh with a curve along its longest axis, drawn as ``sdeform render`` draws a session."""
    points = axis_points(mesh, 5)
    samples, _ = catmull_rom(points, np.linspace(0.0, 1.0, 200))
    return [pictures.MeshItem(mesh.vertices, mesh.faces), pictures.LineItem(pictures.polyline_segments(samples)),
            pictures.MarkerItem(points)]


def _bench(benchmark, mesh):
    items = picture_items(mesh)
    camera = pictures.camera_for(mesh.vertices, "iso", 1024, 768)
    image = benchmark.pedantic(pictures.render_meshes, args=(items, camera), rounds=5, iterations=1,
                               warmup_rounds=1)
    assert 0.03 < np.mean(np.any(image != 255, axis=2)) < 0.95
    benchmark.extra_info["vertices"] = mesh.n_vertices
    benchmark.extra_info["faces"] = mesh.n_faces


@pytest.mark.parametrize("name", MODELS)
def test_bench_picture_of_a_shared_model(benchmark, name):
    _bench(benchmark, sdeform.load_mesh(model_path(name)))


def test_bench_picture_of_the_armadillo_173k(benchmark):
    _bench(benchmark, armadillo(1))
