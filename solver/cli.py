"""Command line: ``python -m solver run|check|modes FILE.toml ...``.

* ``run FILE.toml [--duration S] [--time-step S] [--output-step S] [--set NAME.FIELD=VALUE ...]
  [--out OUT.csv|OUT.npz]``: simulate, print a summary table (max/min/mean/RMS of every torque
  signal, tooth impacts and time out of contact of every gear), write every signal (``t``
  first) if ``--out`` is given. A progress bar goes to stderr when stderr is a terminal.
* ``check FILE.toml [--set ...]``: validate only and print a short summary.
* ``modes FILE.toml``: natural frequencies (provided by :mod:`solver.modal`).

Any :class:`~solver.errors.DrivelineError` is printed as ``error: <message>`` on one line to
stderr and the exit status is 2, without a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Any, Sequence

from .errors import Cancelled, DrivelineError

EXIT_OK = 0
EXIT_ERROR = 2
EXIT_INTERRUPTED = 130


# --------------------------------------------------------------------------------------
# helpers


def _parse_sets(items: Sequence[str] | None) -> dict[str, str]:
    """``["mesh1.backlash=0", ...]`` -> ``{"mesh1.backlash": "0", ...}`` (values as text)."""
    changes: dict[str, str] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise DrivelineError(
                f"--set {item!r}: must be NAME.FIELD=VALUE, e.g. --set mesh1.backlash=0"
            )
        changes[name] = value.strip()
    return changes


def _load(path: str, sets: Sequence[str] | None, extra: dict[str, Any] | None = None):
    from .fileformat import load

    d = load(path)
    changes: dict[str, Any] = _parse_sets(sets)
    for key, value in (extra or {}).items():
        if value is not None:
            changes[key] = value
    if changes:
        d = d.with_changes(changes)
    return d


def _fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return str(x)
    return f"{x:.6g}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    def line(cells: Sequence[str]) -> str:
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:], widths[1:])]
        return "  ".join([first, *rest]).rstrip()
    out = [line(header), line(["-" * w for w in widths])]
    out += [line(r) for r in rows]
    return "\n".join(out)


class _ProgressBar:
    """A one-line progress bar on stderr (only drawn when stderr is a terminal)."""

    def __init__(self, stream: Any, label: str, width: int = 30) -> None:
        self.stream = stream
        self.label = label
        self.width = width
        self.start = time.perf_counter()
        self.last = -1.0
        self.drawn = False

    def __call__(self, fraction: float, partial: Any = None) -> None:
        now = time.perf_counter()
        if fraction < 1.0 and now - self.last < 0.1:
            return
        self.last = now
        fraction = min(max(float(fraction), 0.0), 1.0)
        filled = int(round(fraction * self.width))
        elapsed = now - self.start
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else float("nan")
        tail = f"{elapsed:5.1f} s" + (f", {eta:5.1f} s left" if fraction < 1 and math.isfinite(eta) else "")
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {fraction * 100:5.1f} % {tail}  "
        )
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()


# --------------------------------------------------------------------------------------
# commands


def _cmd_check(args: argparse.Namespace) -> int:
    d = _load(args.file, args.set)
    gears = list(d.gears)
    massless = {
        "springs": len(d.springs), "couplings": len(d.couplings),
        "gears": len(d.gears), "joints": len(d.joints),
    }
    fixed = [b.name for b in d.bodies if b.fixed]
    cranks = [b.name for b in d.bodies if b.crank is not None]
    print(f"{args.file}: OK, driveline {d.name!r}")
    print(
        f"  bodies:   {len(d.bodies)}"
        + (f" ({len(fixed)} fixed: {', '.join(fixed)})" if fixed else "")
        + (f", {len(cranks)} with a crank" if cranks else "")
    )
    if d.shafts:
        shortest = min(d.shafts, key=lambda s: s.transit_time)
        print(
            f"  shafts:   {len(d.shafts)} (shortest transit time {shortest.transit_time * 1e6:.4g} us, "
            f"{shortest.name})"
        )
    else:
        print("  shafts:   0")
    n_massless = sum(massless.values())
    detail = ", ".join(f"{n} {k}" for k, n in massless.items() if n)
    print(f"  massless: {n_massless}" + (f" ({detail})" if detail else ""))
    print(f"  torques:  {len(d.torques)}" + (
        " (" + ", ".join(f"{t.name} [{t.TYPE}]" for t in d.torques) + ")" if d.torques else ""
    ))
    if gears:
        total = 1.0
        for g in gears:
            total *= g.ratio
        each = " x ".join(f"{g.ratio:.4g}" for g in gears)
        print(f"  gear ratio: {total:.6g} (product along the gears: {each})")
    sim = d.simulation
    line = f"  simulation: duration {sim.duration:g} s"
    try:
        from . import assembly
    except ImportError:
        assembly = None
    if assembly is not None and hasattr(assembly, "choose_time_step"):
        steps = assembly.choose_time_step(d)
        dt = getattr(steps, "time_step", steps)
        how = "given" if sim.time_step is not None else "automatic"
        line += f", time step {float(dt):.4g} s ({how})"
        every = getattr(steps, "output_every", None)
        n = getattr(steps, "n_steps", None)
        if every is not None:
            line += f", output step {float(dt) * every:.4g} s"
        if n is not None:
            line += f", {n} steps"
    elif sim.time_step is not None:
        line += f", time step {sim.time_step:g} s"
    else:
        line += ", time step automatic"
    print(line)
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    out = args.out
    if out is not None:
        ext = os.path.splitext(out)[1].lower()
        if ext not in (".csv", ".npz"):
            raise DrivelineError(f"--out {out!r}: the file name must end in .csv or .npz")
    d = _load(
        args.file, args.set,
        {
            "simulation.duration": args.duration,
            "simulation.time_step": args.time_step,
            "simulation.output_step": args.output_step,
        },
    )
    from .runner import simulate

    bar = _ProgressBar(sys.stderr, d.name) if _isatty(sys.stderr) else None
    t0 = time.perf_counter()
    try:
        result = simulate(d, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0

    t = result.t
    span = float(t[-1]) if len(t) else 0.0
    print(
        f"{d.name}: simulated {span:g} s in {wall:.3g} s "
        f"(time step {result.time_step:.4g} s, output step {result.output_step:.4g} s, "
        f"{len(t)} samples)"
    )
    rows = []
    for name in result.names():
        if name.endswith(".torque"):
            s = result.stats(name)
            rows.append([name, _fmt(s.max), _fmt(s.min), _fmt(s.mean), _fmt(s.rms)])
    if rows:
        print()
        print(_table(["torque [N m]", "max", "min", "mean", "rms"], rows))
    if d.gears:
        grows = []
        for g in d.gears:
            s = result.gear_summary(g.name)
            grows.append([g.name, str(s.impacts), f"{100.0 * s.time_out_of_contact:.3g} %"])
        print()
        print(_table(["gear", "impacts", "out of contact"], grows))
    if out is not None:
        parent = os.path.dirname(os.path.abspath(out))
        if not os.path.isdir(parent):
            raise DrivelineError(f"--out {out!r}: directory {parent!r} does not exist")
        try:
            if out.lower().endswith(".csv"):
                result.to_csv(out)
            else:
                result.to_npz(out)
        except OSError as e:
            raise DrivelineError(f"--out {out!r}: cannot write: {e.strerror or e}") from None
        print()
        print(f"wrote {len(result.names()) + 1} columns (t first) to {out}")
    return EXIT_OK


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


# --------------------------------------------------------------------------------------
# `modes` subcommand (owned by solver/modal.py)
#
# solver/modal.py provides ``add_cli_command(subparsers)``: it adds its subparser and sets
# ``set_defaults(func=handler)`` with ``handler(args) -> int``. DrivelineError raised by the
# handler is reported here like any other.


def _add_modes_command(subparsers: Any) -> None:
    try:
        from .modal import add_cli_command
    except ModuleNotFoundError as e:
        if e.name in ("solver.modal", __package__ + ".modal"):
            return  # not written yet
        reason = f"{type(e).__name__}: {e}"
    except ImportError as e:
        reason = f"{type(e).__name__}: {e}"
    else:
        add_cli_command(subparsers)
        return

    # modal exists but cannot be imported: keep the rest of the CLI working.
    p = subparsers.add_parser("modes", help="natural frequencies (unavailable)")
    p.add_argument("rest", nargs=argparse.REMAINDER)

    def unavailable(args: argparse.Namespace) -> int:
        raise DrivelineError(f"the modes command is unavailable ({' '.join(reason.split())})")

    p.set_defaults(func=unavailable)


# --------------------------------------------------------------------------------------
# main


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line on stderr with exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_ERROR, f"error: {' '.join(message.split())} (see '{self.prog} --help')\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m solver",
        description="Wavetrain: torsional vibrations of drivelines by the wave method.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    set_help = "change a field before running, e.g. --set mesh1.backlash=0 (repeatable)"

    run = sub.add_parser("run", help="simulate a driveline file and summarise the torques")
    run.add_argument("file", help="driveline file (.toml)")
    run.add_argument("--duration", type=float, metavar="S", help="simulated time [s]")
    run.add_argument("--time-step", type=float, metavar="S", help="integration step [s] (default automatic)")
    run.add_argument("--output-step", type=float, metavar="S", help="output sampling [s]")
    run.add_argument("--set", action="append", metavar="NAME.FIELD=VALUE", help=set_help)
    run.add_argument("--out", metavar="OUT.csv|OUT.npz", help="write every signal (t first)")
    run.set_defaults(func=_cmd_run)

    check = sub.add_parser("check", help="validate a driveline file and summarise it")
    check.add_argument("file", help="driveline file (.toml)")
    check.add_argument("--set", action="append", metavar="NAME.FIELD=VALUE", help=set_help)
    check.set_defaults(func=_cmd_check)

    _add_modes_command(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input)."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DrivelineError as e:
        sys.stdout.flush()
        print(f"error: {' '.join(str(e).split())}", file=sys.stderr)
        return EXIT_ERROR
    except Cancelled:
        print("error: cancelled", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
