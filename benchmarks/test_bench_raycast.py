"""A stroke's rays on a freshly posed mesh: the screen grid against Open3D's scene (build and first cast).

On the armadillo Loop-subdivided once (172,966 vertices, 345,928 faces) and
on horse.ply (48,485 vertices, 96,966 faces), posed by a smooth bend (each
round a new Mesh object, as ``Document.add_handle`` passes the sources for
every pose), seen from the front, 300 pixels along a stroke (the whole-body
stroke of test_bench_sketch.py on the armadillo; across the middle of the
horse's view on the horse):

* ``screen-grid``: ``cast_pixels`` on the new mesh (no scene: the grid);
* ``open3d-build-and-cast``: the same rays through Open3D's scene, whose
  BVH is built on this first cast;
* ``open3d-warm``: the same rays on a mesh whose scene is already built
  (what ``cast_pixels`` does on the rest mesh after its first stroke).

The ratio of the first two is in docs/benchmarks.md ("Ray casting without a scene").
"""

from __future__ import annotations

import gc

import numpy as np
import pytest

import sdeform
from sdeform.curves import resample_polyline

#: The whole-body stroke of test_bench_sketch.py on the 800x600 front view.
WHOLE_BODY = [(400, 115), (400, 250), (420, 330), (480, 420), (490, 480)]
N_RAYS = 300


def bent(vertices: np.ndarray, angle: float) -> np.ndarray:
    """The vertices with everything above the middle height turned by up to ``angle`` about x (a smooth pose)."""
    y = vertices[:, 1]
    middle, height = np.median(y), np.ptp(y)
    turn = angle * np.clip((y - middle) / (0.5 * height), 0.0, 1.0) ** 2
    out = vertices.copy()
    dy, dz = y - middle, vertices[:, 2] - vertices[:, 2].mean()
    out[:, 1] = middle + np.cos(turn) * dy - np.sin(turn) * dz
    out[:, 2] = vertices[:, 2].mean() + np.sin(turn) * dy + np.cos(turn) * dz
    return out


@pytest.mark.parametrize("method", ["screen-grid", "open3d-build-and-cast", "open3d-warm"])
@pytest.mark.parametrize("name", ["armadillo-172966", "horse-48485"])
def test_stroke_rays_on_a_freshly_posed_mesh(benchmark, armadillo_mesh, models, name, method):
    from sdeform_apps.pictures import camera_for
    from sdeform_builtins import _open3d_raycast as raycast

    rest = armadillo_mesh(1) if name.startswith("armadillo") else sdeform.load_mesh(models("horse.ply"))
    cam = camera_for(rest.vertices, "front", 800, 600)
    if name.startswith("armadillo"):
        path = np.asarray(WHOLE_BODY, dtype=np.float64)
    else:
        seen = cam.project(rest.vertices)[0]
        low, high = seen.min(axis=0), seen.max(axis=0)
        path = low + np.array([[0.1, 0.45], [0.5, 0.55], [0.9, 0.4]]) * (high - low)
    pixels = resample_polyline(path, N_RAYS)
    origins, directions = cam.rays(pixels)
    rounds = iter(range(10 ** 6))

    def setup():
        gc.collect()
        posed = rest.with_vertices(bent(rest.vertices, 0.2 + 1e-3 * next(rounds)))
        if method == "open3d-warm":
            raycast.cast_rays(posed, origins[:1], directions[:1])  # the BVH is built on the first cast
        return (posed,), {}

    def run(mesh):
        if method == "screen-grid":
            assert not raycast.has_scene(mesh)
            return raycast.cast_pixels(mesh, cam, pixels)
        return raycast.cast_rays(mesh, origins, directions)

    benchmark.pedantic(run, setup=setup, rounds=10, iterations=1, warmup_rounds=1)
    posed = rest.with_vertices(bent(rest.vertices, 0.2))
    hits = run(posed)
    reference = raycast.cast_rays(posed, origins, directions)
    assert np.array_equal(hits.hit, reference.hit)
    assert np.allclose(hits.points[hits.hit], reference.points[hits.hit], atol=1e-5 * posed.radius)
    benchmark.extra_info.update(vertices=posed.n_vertices, faces=posed.n_faces, rays=N_RAYS,
                                hits=int(hits.hit.sum()))
