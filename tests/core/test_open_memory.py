"""Opening is bounded (issue 14, item 4): 2,000 small curves open within a fixed address-space limit.

Before, each curve's set-up (a binding over every vertex, about 52 bytes
each) was built on opening: 2,000 small curves on the armadillo took 4.7 GB.
Now only curves the pose moves are set up, and regions decoded from the same
bytes are one array (docs/reliability.md, API and history).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np

import sdeform
import sdeform.shapes
from sdeform.commands import AddHandle
from sdeform.skeleton import Curve
from sdeform.state import DocumentState

N_CURVES = 2000
#: Address space the open may add, far below the 2.8 GB the eager set-ups of these curves would take.
BUDGET = 400 << 20


def many_curves_session(path, n_curves: int = N_CURVES) -> sdeform.Document:
    """A session of ``n_curves`` small curves (40 vertices each) on a 29k-vertex block, one edited."""
    mesh = sdeform.shapes.block(divisions=(128, 48, 48))
    V = mesh.vertices
    rng = np.random.default_rng(4)
    curves = []
    for i in range(n_curves):
        a = int(rng.integers(mesh.n_vertices))
        near = np.argpartition(((V - V[a]) ** 2).sum(axis=1), 40)[:40]
        region = np.zeros(mesh.n_vertices, np.int8)
        region[near] = 1
        curves.append(Curve.new(i + 1, np.array([V[a], V[a] + [0.05, 0.0, 0.0]]), region, n_frames=20,
                                source="polyline"))
    doc = sdeform.Document(mesh, n_frames=20)
    doc.restore(DocumentState(mesh.n_vertices, curves, next_id=n_curves + 1))
    doc.history.reset([AddHandle("polyline", [c]) for c in curves], n_curves, n_curves)
    doc.set_twist(1, 0, 0.5)  # one posed curve: the open deforms
    doc.save(path)
    return doc


CHILD = textwrap.dedent("""
    import resource, sys, time
    import numpy as np
    import sdeform
    sdeform.default_plugin_manager()
    with open("/proc/self/status") as f:
        size = next(int(l.split()[1]) * 1024 for l in f if l.startswith("VmSize"))
    resource.setrlimit(resource.RLIMIT_AS, (size + int(sys.argv[2]), resource.RLIM_INFINITY))
    started = time.perf_counter()
    doc = sdeform.open_session(sys.argv[1])
    assert len(doc.curves) == int(sys.argv[3]) and np.isfinite(doc.positions).all()
    print(f"opened in {time.perf_counter() - started:.1f} s")
""")


def test_two_thousand_small_curves_open_in_bounded_memory(tmp_path):
    path = tmp_path / "many.sdeform"
    doc = many_curves_session(path)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               NUMBA_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-c", CHILD, str(path), str(BUDGET), str(N_CURVES)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert doc.mesh.n_vertices * 52 * N_CURVES > 6 * BUDGET  # what eager set-ups would have needed
