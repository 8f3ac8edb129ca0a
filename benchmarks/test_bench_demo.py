"""``sdeform demo`` pieces on the embedded 16,202-vertex block: posing and export, and rendering.

* ``pose_export``: bind the handle, make the four poses and write the four PLY files and the
  session (``run_demo(render=False)``);
* ``render_four``: the four 640x480 pictures through ``pictures.render_meshes`` (the CPU
  rasterizer, in this process), as the demo renders them.
"""

from __future__ import annotations

import numpy as np

from sdeform_apps import demo, pictures


def test_bench_demo_pose_export(benchmark, tmp_path):
    result = benchmark.pedantic(lambda: demo.run_demo(out_dir=tmp_path, render=False, log=lambda m: None),
                                rounds=3, iterations=1)
    assert result["document"].mesh.n_vertices == 16202


def test_bench_demo_render_four(benchmark, tmp_path):
    paths = demo.run_demo(out_dir=tmp_path, render=False, log=lambda m: None)
    doc = paths["document"]
    mesh = doc.mesh
    items = [pictures.MeshItem(doc.positions, mesh.faces),
             pictures.LineItem(pictures.polyline_segments(demo.curve_polyline(doc.curves[1].control_points))),
             pictures.MarkerItem(doc.curves[1].control_points)]
    camera = pictures.camera_for(doc.positions, "iso", 640, 480)
    images = benchmark.pedantic(lambda: [pictures.render_meshes(items, camera) for _ in range(4)], rounds=3,
                                iterations=1)
    assert len(images) == 4 and all(np.any(im < 235) for im in images)
