"""Test support shared by ``tests/`` and ``benchmarks/`` (a pytest plugin; both conftests load it).

The shared real meshes (found through ``SDEFORM_MODELS``, skipped with a
reason when absent), their Loop subdivisions for benchmark sizes, and a
long drag history built without deforming after every step.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

import sdeform
from sdeform.commands import EditCurve
from sdeform.history import CommandStack

REPO = Path(__file__).resolve().parent.parent
#: Where subdivided meshes are kept between runs.
CACHE = Path(os.environ.get("SDEFORM_BENCH_CACHE", Path(tempfile.gettempdir()) / "sdeform-bench"))


def models_dir() -> Path:
    """The folder of shared real meshes: $SDEFORM_MODELS or ../shared/models."""
    return Path(os.environ.get("SDEFORM_MODELS", REPO.parent / "shared" / "models"))


def model_path(name: str) -> Path:
    """Path of a shared model, or skip the test with a reason if it is absent."""
    path = models_dir() / name
    if not path.exists():
        pytest.skip(f"shared model {name} not found in {models_dir()} (set SDEFORM_MODELS)")
    return path


def armadillo(level: int = 0) -> sdeform.Mesh:
    """armadillo.obj Loop-subdivided ``level`` times (172,966 / 691,858 / 2,767,426 vertices for 1 / 2 / 3),
    cached on disk; skips if the model is absent."""
    path = model_path("armadillo.obj")
    CACHE.mkdir(parents=True, exist_ok=True)
    cached = CACHE / f"armadillo-{level}.npz"
    if cached.exists():
        data = np.load(cached)
        return sdeform.Mesh(data["vertices"], data["faces"], name=f"armadillo x{level}")
    o3d = pytest.importorskip("open3d")
    mesh = sdeform.load_mesh(path)
    tri = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(mesh.vertices)),
                                    o3d.utility.Vector3iVector(np.array(mesh.faces, dtype=np.int32)))
    if level:
        tri = tri.subdivide_loop(number_of_iterations=level)
    v, f = np.asarray(tri.vertices), np.asarray(tri.triangles)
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


def drag_history(doc: sdeform.Document, n_steps: int, seed: int = 0) -> None:
    """Append ``n_steps`` control point moves to ``doc``'s history, as its own edits would make them.

    Drags of 1 to 40 mouse events (one token: merged into one step)
    alternate with bursts of separate moves, on every curve in turn. The
    steps are pushed on a history of their own that folds the document's
    state without deforming after each (that is the deformer's cost, not the
    history's); the document then takes over the state and the history.
    """
    state = doc.state

    def run(command, direction):
        nonlocal state
        state = command.revert(state) if direction == "undo" else command.apply(state)

    history = CommandStack(run)
    history.reset(doc.history.commands, doc.history.index, doc.history.clean_index)
    rng = np.random.default_rng(seed)
    ids, step, drag = list(state.curves), 0, 0
    while step < n_steps:
        cid = ids[drag % len(ids)]
        length = int(rng.integers(1, 41))
        token = f"drag-{drag}" if drag % 2 == 0 else None  # odd: a burst of separate moves
        i = int(rng.integers(0, state.curve(cid).n_points))
        start = state.curve(cid).control_points[i].copy()
        for k in range(min(length, n_steps - step)):
            old = state.curve(cid).control_points
            new = old.copy()
            new[i] = start + rng.normal(scale=0.01, size=3) * (k + 1)
            history.push(EditCurve(cid, {"control_points": old}, {"control_points": new}, f"Move curve {cid}", token))
            step += 1
        drag += 1
    doc.restore(state)
    doc.history.reset(history.commands, history.index, history.clean_index)



def linked_tee():
    """The T shape with a five-point trunk along x and a four-point branch up its middle, the branch's
    first point linked to the trunk's middle one: (document, trunk id, branch id)."""
    from sdeform.shapes import t_shape

    doc = sdeform.Document(t_shape())
    trunk = doc.add_handle("polyline", points=[[-2, 0, 0], [-1, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 0]])[0]
    branch = doc.add_handle("polyline", points=[[0, 0.35, 0], [0, 1.0, 0], [0, 1.65, 0], [0, 2.3, 0]])[0]
    doc.link((branch, 0), (trunk, 2))
    return doc, trunk, branch


def tube_with_polyline(n: int = 4):
    """A cylinder along x (radius 0.5, length 4) with one n-point polyline curve on its axis, x from -1.5
    to 1.5: (document, curve id). The editor's controller and gizmo tests share it."""
    from sdeform.shapes import cylinder

    doc = sdeform.Document(cylinder(radius=0.5, length=4.0, segments=24, rings=48))
    points = np.stack([np.linspace(-1.5, 1.5, n), np.zeros(n), np.zeros(n)], 1)
    (cid,) = doc.add_handle("polyline", points=points)
    return doc, cid


def project_point(camera: sdeform.Camera, point) -> np.ndarray:
    """(2,) the pixel of one 3D point."""
    return camera.project(np.asarray(point, dtype=float)[None])[0][0]


def value_key(v):
    """A comparable form of a curve field: arrays by dtype, shape and bytes, tuples element by element."""
    if isinstance(v, np.ndarray):
        return (v.dtype.str, v.shape, v.tobytes())
    if isinstance(v, tuple):
        return tuple(value_key(x) for x in v)
    return (type(v).__name__, repr(v))


def curve_values(state) -> list:
    """The curves of a state (or a document) by value: a rolled-back edit may rebuild equal curves."""
    return [(cid, name, value_key(getattr(c, name))) for cid, c in state.curves.items()
            for name in c.__dataclass_fields__]


def key_values(state) -> list:
    """The keys of a state (or a document) by value: time, then each curve's pose fields' bytes."""
    return [(value_key(t), [(cid, [(name, value_key(v)) for name, v in pose[cid].fields().items()])
                            for cid in pose]) for t, pose in state.keys.items()]


def snapshot(doc) -> tuple:
    """Everything a refused call must leave as it was: curves by value, links, next id, positions'
    bytes, the history (commands, index, clean index), the keys by value and, last, the document's
    version."""
    h = doc.history
    state = doc.state
    return (curve_values(state), state.links, state.next_id, doc.positions.tobytes(), list(h.commands), h.index,
            h.clean_index, key_values(state), doc.version)


@pytest.fixture
def models():
    """``models("horse.ply")``: the path of a shared model, or a skip."""
    return model_path


@pytest.fixture(scope="session")
def armadillo_mesh():
    """``armadillo_mesh(level)``: the subdivided armadillo."""
    return armadillo
