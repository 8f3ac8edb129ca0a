"""Issue 17's memory: the peak resident set of a Document's set-up per vertex, each measured in a
process of its own (``benchmarks/memory_probe.py``).

* the armadillo Loop-subdivided once, twice and three times (172,966 / 691,858 / 2,767,426
  vertices), one polyline curve binding every vertex, edited once and dragged once;
* a finely gridded tube of 10 million vertices with five curves along it, each edited: the whole
  process must stay under 8 GB. It takes about ten minutes (topology, five curves each binding
  every vertex, their sums; about a minute and 7.4 GiB since the seventh session, 10.5 GiB
  before), so it runs only when asked for: ``SDEFORM_BENCH_10M=1`` (docs/benchmarks.md, Memory
  at ten million vertices).

Each step's peak (``VmHWM``) and what stays resident after it are in ``extra_info`` with the
peak over the run's start (bytes per vertex).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PROBE = Path(__file__).resolve().parent / "memory_probe.py"
GB = 2**30
#: Issue 17: a 10M-vertex mesh with 5 curves fits in 8 GB.
TUBE_VERTICES = 10_000_000
LIMIT = 8 * GB


def probe(kind: str, size: int) -> dict:
    env = dict(os.environ)
    out = subprocess.run([sys.executable, str(PROBE), kind, str(size)], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def record(benchmark, found: dict) -> None:
    n = found["vertices"]
    benchmark.extra_info.update(
        vertices=n, curves=found["curves"], peak_bytes=found["peak"],
        peak_over_start_per_vertex=round((found["peak"] - found["baseline_rss"]) / n, 1),
        steps={r["step"]: dict(peak_per_vertex=round((r["peak"] - r["rss_before"]) / n, 1),
                               kept_per_vertex=round((r["rss_after"] - r["rss_before"]) / n, 1),
                               wall_s=r["wall_s"]) for r in found["steps"]})


@pytest.mark.parametrize("level", [pytest.param(1, id="172966"), pytest.param(2, id="691858"),
                                   pytest.param(3, id="2767426")])
def test_memory_one_curve(benchmark, armadillo_mesh, level):
    armadillo_mesh(level)  # skips without the shared models; subdivides once into the disk cache
    found = benchmark.pedantic(probe, args=("armadillo", level), rounds=1, iterations=1)
    record(benchmark, found)
    assert found["peak_resettable"], "the kernel refused to reset the peak resident set"


@pytest.mark.skipif("SDEFORM_BENCH_10M" not in os.environ,
                    reason="7.4 GiB of memory: set SDEFORM_BENCH_10M=1 to run the 10M-vertex tube")
def test_memory_ten_million_vertices_five_curves(benchmark):
    found = benchmark.pedantic(probe, args=("tube", TUBE_VERTICES), rounds=1, iterations=1)
    record(benchmark, found)
    assert found["vertices"] >= TUBE_VERTICES and found["curves"] == 5
    assert found["peak"] < LIMIT, f"peak resident set {found['peak'] / GB:.2f} GB over {LIMIT / GB:.0f} GB"
