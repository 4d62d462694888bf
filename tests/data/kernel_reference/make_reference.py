"""Regenerate the kernel reference values used by tests/test_kernel_equivalence.py.

Made with the kernel of commit 873777f (before the speed work; the solver/ package is the
same at 0839ca4, whose assets were used), so that any later kernel change that alters
results beyond floating-point reassociation is caught. Each .npz also stores the TOML text
it was made from (``source``), so later edits of assets/ do not invalidate it. Run from
the repository root with that kernel checked out::

    python tests/data/kernel_reference/make_reference.py

Only re-run it on purpose (a deliberate change of the physics or of the numerics).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

import solver  # noqa: E402

HERE = Path(__file__).resolve().parent
MAX_SAMPLES = 500
# short durations: long enough for waves to cross every shaft several times and for the
# presets' gear meshes to open and close, short enough for a quick test
DURATIONS = {"car": 0.2, "locomotive": 0.2}
DEFAULT_DURATION = 0.05


def duration_of(stem: str) -> float:
    return DURATIONS.get(stem, DEFAULT_DURATION)


def decimation(n: int) -> np.ndarray:
    """Indices of at most MAX_SAMPLES samples, first and last included."""
    if n <= MAX_SAMPLES:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, MAX_SAMPLES).round().astype(int))


def extract(r) -> dict[str, np.ndarray]:
    """Every quantity the equivalence test compares, as named arrays."""
    idx = decimation(len(r.t))
    out: dict[str, np.ndarray] = {"idx": idx, "t": r.t[idx]}
    for name in r.names():
        out[f"sig:{name}"] = np.asarray(r[name])[idx]
    for name in r.torque_names():
        lo, hi = r.envelope(name)
        out[f"env_lo:{name}"] = np.asarray(lo)[idx]
        out[f"env_hi:{name}"] = np.asarray(hi)[idx]
        s = r.stats(name)
        out[f"stats:{name}"] = np.array([s.max, s.min, s.mean, s.rms])
    for g in r.driveline.gears:
        gs = r.gear_summary(g.name)
        out[f"gear:{g.name}"] = np.array([gs.impacts, gs.time_out_of_contact])
    for col, e in r.energy.items():
        out[f"energy:{col}"] = np.asarray(e)[idx]
    # the departing waves and their integrals (torque anywhere, twist) via the public API
    for s in r.driveline.shafts:
        out[f"torque_at:{s.name}"] = r.torque_at(s.name, 0.3 * s.length)[idx]
        out[f"twist:{s.name}"] = r.twist(s.name, r.t[-1], n=8)[1]
    out["steps_done"] = np.array([r.steps_done])
    return out


def run(stem: str, text: str):
    d = solver.loads(text, source=f"{stem}.toml")
    return solver.simulate(d, duration=duration_of(stem))


def main() -> None:
    for path in sorted((ROOT / "assets").glob("*.toml")):
        text = path.read_text()
        data = extract(run(path.stem, text))
        data["source"] = np.array(text)
        np.savez_compressed(HERE / f"{path.stem}.npz", **data)
        print(f"{path.stem}: {len(data)} arrays")


if __name__ == "__main__":
    main()
