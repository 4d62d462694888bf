"""The kernel's results did not change with its speed work (reference: commit 873777f).

tests/data/kernel_reference/*.npz hold, for every preset in assets/ (its TOML text as it
was then is stored with it, so later edits of a preset do not matter), decimated signals,
envelopes, full-rate statistics, gear summaries, energy columns, torque along each shaft and
the final twist, made by make_reference.py in that folder with the kernel before the speed
work. The speed work may only reorder floating-point operations (e.g. a linear cluster's
second residual evaluation replaced by the exact linear update, products hoisted out of
loops); it must not change the discretisation. Reordering changes each operation by about
one unit in the last place (1e-16 relative); over 1e4-1e5 steps of a stable (damped or
energy-conserving) scheme such differences accumulate to roughly sqrt(n) to n ulps, i.e.
1e-14 to 1e-11 of the signal's scale, and Newton's stopping test (1e-12) adds at most that
order. A tolerance of 1e-9 of each signal's scale leaves room for that and still catches
any change of the method (a different interpolation, a missing term: >= 1e-6).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import solver

REF = Path(__file__).resolve().parent / "data" / "kernel_reference"
sys.path.insert(0, str(REF))
from make_reference import extract, run  # noqa: E402

RTOL = 1e-9
ASSETS = sorted((Path(__file__).resolve().parents[1] / "assets").glob("*.toml"))
REFS = sorted(REF.glob("*.npz"))


def _scale(ref: dict, key: str) -> float:
    """The scale a quantity's error is measured against."""
    kind, _, name = key.partition(":")
    if kind == "energy":  # one budget: the residual is judged against the stored energy
        return max(float(np.max(np.abs(ref[k]))) for k in ref if k.startswith("energy:"))
    if kind in ("env_lo", "env_hi", "stats"):  # against the signal itself
        return max(float(np.max(np.abs(ref[f"sig:{name}"]))),
                   float(np.max(np.abs(ref[key]))))
    return float(np.max(np.abs(ref[key]))) if ref[key].size else 0.0


def test_every_preset_has_a_reference() -> None:
    assert {p.stem for p in ASSETS} <= {p.stem for p in REFS}


@pytest.mark.parametrize("path", REFS, ids=[p.stem for p in REFS])
def test_matches_reference(path: Path) -> None:
    ref = dict(np.load(path))
    r = run(path.stem, str(ref.pop("source")))
    new = extract(r)
    assert set(new) == set(ref)
    assert np.array_equal(new["idx"], ref["idx"])
    assert int(new["steps_done"][0]) == int(ref["steps_done"][0])
    bad = []
    for key in sorted(ref):
        if key in ("idx", "steps_done"):
            continue
        a, b = new[key], ref[key]
        if key.startswith("gear:"):
            # impacts exact; fraction of steps in the gap within one step
            if a[0] != b[0] or abs(a[1] - b[1]) > 1.5 / r.steps_done:
                bad.append(f"{key}: {a} != {b}")
            continue
        if key.startswith("sig:") and key.endswith(".contact"):
            if not np.array_equal(a, b):
                bad.append(f"{key}: contact state differs")
            continue
        tol = RTOL * _scale(ref, key) + 1e-300
        err = float(np.max(np.abs(a - b))) if a.size else 0.0
        if not err <= tol:
            bad.append(f"{key}: max error {err:.3g} > {tol:.3g}")
    assert not bad, "\n".join(bad)


def test_chunked_run_is_the_same_run() -> None:
    """Advancing in chunks (as the explorer does) continues the same state exactly."""
    d = solver.loads(str(np.load(REF / "locomotive.npz")["source"]), source="locomotive.toml")
    whole = solver.simulate(d, duration=0.05)
    parts = solver.simulate(d, duration=0.05, progress=lambda f, r: None, chunk=0.0037)
    for name in whole.names():
        np.testing.assert_array_equal(whole[name], parts[name])
    for name in whole.torque_names():
        assert whole.stats(name) == parts.stats(name)
    np.testing.assert_array_equal(whole.energy["work"], parts.energy["work"])
