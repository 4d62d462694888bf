"""Smoke test of the benchmarks: each module still runs (--quick sizes), so they cannot rot.

No timing is asserted here (benchmarks are not tests: `python -m benchmarks` measures them);
only that every module imports, runs end to end and returns well-formed rows.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

pytest.importorskip("scipy")


@pytest.mark.parametrize("module", ["modal_speed", "vs_lumped", "vs_opentorsion"])
def test_benchmark_module_runs_quick(module):
    if module == "vs_opentorsion":
        pytest.importorskip("opentorsion")
    from benchmarks import Row

    rows = importlib.import_module(f"benchmarks.{module}").run(quick=True)
    assert rows and all(isinstance(r, Row) for r in rows)
    assert all(r.status in ("PASS", "FAIL", "info", "SKIP") for r in rows)
    assert all(r.value and r.name for r in rows)


def test_runner_writes_the_table(tmp_path, capsys):
    from benchmarks import run

    out = tmp_path / "RESULTS.md"
    assert run.main(["--quick", "--no-browser", "--only", "kernel", "modal", "--out", str(out)]) == 0
    text = out.read_text()
    assert "| status | group | benchmark | figure | target | notes |" in text
    assert "solver.modes" in text
    assert "STATUS" in capsys.readouterr().out


def test_foreign_rows_are_normalised():
    from benchmarks.run import _to_row

    assert _to_row({"name": "x", "value": 1.5, "unit": "ns", "target": "< 2 ns", "ok": True},
                   "kernel").status == "PASS"
    assert _to_row(("chain 10", "3 ns", "< 5 ns", False), "kernel").status == "FAIL"
    r = _to_row({"name": "compile", "value": "2 s"}, "kernel")
    assert (r.status, r.target) == ("info", "-")


def test_chain10_floor_kernels_generate_and_run(tmp_path):
    """benchmarks/chain10_floor.py: every generated kernel is valid Python, and the
    smallest one compiles and runs a few steps to finite values."""
    import numpy as np

    import solver
    from benchmarks import chain10_floor as floor

    topo = floor.Topology(solver.load(ROOT / "assets" / "chain10.toml"))
    assert (len(topo.clusters), topo.n_ends) == (7, 12)  # 4 lone bodies, 3 spring pairs
    kernels = floor.generated(topo)
    for label, source, _ in kernels:
        compile(source, label, "exec")
    label, source, per = kernels[-1]
    run = floor.compile_kernel(source, tmp_path, "core")
    acc = np.zeros(4)
    ec, ez2, cs = floor.coefficients(topo)
    run(200, np.zeros((topo.n_ends, 2 * topo.ring)), ec, ez2, cs, acc, per, 10)
    assert np.isfinite(acc).all() and acc[0] != 0.0
