"""Speed of the exact modal analysis: ``solver.modes`` of the car preset (target < 0.2 s).

The car (17 bodies, 11 shafts, 5 springs/couplings/gears linearised) is the largest preset.
``solver.modes(d)`` (10 lowest elastic modes with shapes, damping estimates and energy
shares) is timed as the median of 5 calls after one warm-up call (the warm-up includes the
module import and is reported separately as the first call).

Usage: ``python -m benchmarks.modal_speed [--quick]``.
"""

from __future__ import annotations

import argparse
import time

from benchmarks import ASSETS, INFO, Row, fmt_s, timed, verdict

TARGET = 0.2  # s


def run(quick: bool = False) -> list[Row]:
    import solver

    d = solver.load(ASSETS / "car.toml")
    t0 = time.perf_counter()
    m = solver.modes(d)
    first = time.perf_counter() - t0
    wall, m = timed(lambda: solver.modes(d), 2 if quick else 5)
    f = ", ".join(f"{x:.1f}" for x in m.frequencies[:4])
    return [
        Row("modal", "car: solver.modes (10 modes, shapes, damping, energy shares)",
            fmt_s(wall), f"< {fmt_s(TARGET)}", verdict(wall < TARGET),
            f"median of {2 if quick else 5} after a warm-up; lowest {f} ... Hz"),
        Row("modal", "car: solver.modes first call (includes imports)", fmt_s(first), "-", INFO, ""),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    for r in run(args.quick):
        print(f"{r.status:4} | {r.name} | {r.value} | {r.target} | {r.note}")


if __name__ == "__main__":
    main()
