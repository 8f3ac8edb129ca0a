"""The benchmarks are not run by the suite, but they must keep importing: a refactor that breaks one fails here."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_every_benchmark_module_is_collected():
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                          str(REPO / "benchmarks")], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode in (0, 5), out.stdout[-3000:] + out.stderr[-2000:]  # 5: all skipped (no models)
    assert "error" not in out.stdout.lower(), out.stdout[-3000:]
    modules = {line.split("::")[0] for line in out.stdout.splitlines() if "::" in line}
    expected = {f"benchmarks/{p.name}" for p in (REPO / "benchmarks").glob("test_*.py")}
    assert modules <= expected
