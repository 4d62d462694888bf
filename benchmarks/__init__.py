"""Wavetrain benchmarks: `python -m benchmarks` runs them all in one process (see README.md).

Each benchmark module exposes ``run(quick=False) -> list[Row]``; :mod:`benchmarks.run`
collects the rows, prints one table and writes ``benchmarks/RESULTS.md``.

This package is not part of the product and is not collected by pytest (the smoke test
``tests/test_benchmarks_smoke.py`` only checks that each module still runs in --quick mode).
"""

from __future__ import annotations

import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "assets"
for _p in (ROOT, ROOT / "tests"):  # `solver` and the independent `reference` package
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

PASS, FAIL, INFO, SKIP = "PASS", "FAIL", "info", "SKIP"


@dataclass
class Row:
    """One line of the results table."""

    group: str       # e.g. "vs lumped", "kernel"
    name: str        # what is measured
    value: str       # the figure, with its unit
    target: str      # the target, or "-" for an informative row
    status: str      # PASS / FAIL / info / SKIP
    note: str = ""   # how it was measured, errors, what is not met

    def as_dict(self) -> dict:
        return dict(group=self.group, name=self.name, value=self.value, target=self.target,
                    status=self.status, note=self.note)


def verdict(ok: bool) -> str:
    return PASS if ok else FAIL


def timed(fn: Callable[[], object], repeats: int = 3) -> tuple[float, object]:
    """(median wall time [s] of `repeats` calls of fn, the last result), time.perf_counter."""
    times = []
    out = None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def fmt_s(seconds: float) -> str:
    if seconds >= 1.0:
        return f"{seconds:.2f} s"
    if seconds >= 1e-3:
        return f"{1e3 * seconds:.1f} ms"
    return f"{1e6 * seconds:.0f} us"


def log(msg: str) -> None:
    """Progress on stderr (the table goes to stdout)."""
    print(msg, file=sys.stderr, flush=True)
