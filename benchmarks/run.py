"""Run every Wavetrain benchmark in one process, print one table, write benchmarks/RESULTS.md.

    python -m benchmarks [--quick] [--no-browser] [--only NAME ...] [--out PATH]
    python benchmarks/run.py ...        (the same)

Order: kernel (benchmarks/kernel.py, if present), modal, vs opentorsion, vs lumped, and the
browser latency last (benchmarks/latency_browser.py in a child process: it starts the
explorer's server and a headless Chromium). Every ratio's baseline is measured in this same
run. See benchmarks/README.md for what each row means.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import inspect
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

if __package__ in (None, ""):  # `python benchmarks/run.py`
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import FAIL, INFO, PASS, ROOT, SKIP, Row, log, verdict  # noqa: E402

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "RESULTS.md"
BENCHMARKS = ["kernel", "modal", "opentorsion", "lumped", "browser"]
KERNEL_ENTRY = ("rows", "run", "benchmark", "benchmarks", "collect", "run_all")


# --------------------------------------------------------------------------------------
# rows from modules that are not ours (kernel.py, latency_browser.py)


def _to_row(item, group: str) -> Row:
    """A row in whatever shape another module returns it: Row, dict, tuple or list."""
    if isinstance(item, Row):
        return item
    if hasattr(item, "as_dict") and callable(item.as_dict):
        item = item.as_dict()
    elif hasattr(item, "__dataclass_fields__"):
        item = {k: getattr(item, k) for k in item.__dataclass_fields__}
    if isinstance(item, dict):
        get = lambda *keys, default="": next(  # noqa: E731
            (item[k] for k in keys if k in item and item[k] is not None), default)
        value = get("value", "figure", "result", "measured")
        unit = get("unit")
        if unit and isinstance(value, (int, float)):
            value = f"{value:.4g} {unit}"
        status = get("status", "verdict", default=None)
        if status is None and any(k in item for k in ("ok", "passed", "pass")):
            ok = get("ok", "passed", "pass", default=None)
            status = INFO if ok is None else verdict(bool(ok))
        if isinstance(status, bool):
            status = verdict(status)
        return Row(str(get("group", default=group)), str(get("name", "what", "case", "benchmark")),
                   str(value), str(get("target", default="-")), str(status or INFO),
                   str(get("note", "notes", "detail", "details")))
    if isinstance(item, (tuple, list)):
        parts = [str(x) for x in item] + [""] * 5
        status = parts[3] or INFO
        if isinstance(item[3] if len(item) > 3 else None, bool):
            status = verdict(item[3])
        return Row(group, parts[0], parts[1], parts[2] or "-", status, parts[4])
    return Row(group, str(item), "", "-", INFO, "")


def kernel_rows(quick: bool) -> list[Row]:
    group = "kernel"
    if not (HERE / "kernel.py").exists():
        return [Row(group, "kernel throughput, chains, presets, compile time", "missing", "-",
                    SKIP, "benchmarks/kernel.py is not there: no kernel rows in this run")]
    mod = importlib.import_module("benchmarks.kernel")
    entry = next((getattr(mod, n) for n in KERNEL_ENTRY if callable(getattr(mod, n, None))), None)
    if entry is None:
        return [Row(group, "kernel throughput", "no entry function", "-", SKIP,
                    f"benchmarks/kernel.py defines none of {', '.join(KERNEL_ENTRY)}")]
    params = inspect.signature(entry).parameters
    kwargs = {"quick": quick} if "quick" in params else {}
    out = entry(**kwargs)
    if isinstance(out, dict) and "rows" in out:
        out = out["rows"]
    return [_to_row(x, group) for x in out]


def browser_rows(quick: bool) -> list[Row]:
    group = "explorer"
    script = HERE / "latency_browser.py"
    if not script.exists():
        return [Row(group, "slider-to-plot latency", "missing", "<= 300 ms", SKIP,
                    "benchmarks/latency_browser.py is not there")]
    changes = 3 if quick else 20
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "latency.json"
        cmd = [sys.executable, str(script), "--changes", str(changes), "--json", str(out)]
        if quick:
            cmd += ["--full-timeout", "0"]
        log(f"[browser] {' '.join(cmd[1:])}")
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
        except subprocess.TimeoutExpired:
            return [Row(group, "slider-to-plot latency", "timeout", "<= 300 ms", FAIL,
                        "latency_browser.py did not finish within 600 s")]
        wall = time.perf_counter() - t0
        if proc.returncode != 0 or not out.exists():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            return [Row(group, "slider-to-plot latency", "error", "<= 300 ms", FAIL,
                        f"latency_browser.py exit {proc.returncode}: {tail[0][:200]}")]
        rep = json.loads(out.read_text())
    n = rep.get("changes")
    note = (f"{n} changes of the mesh2 backlash slider on {rep.get('preset')}, headless "
            f"Chromium; best {rep.get('best_ms')} ms; key->callback median "
            f"{rep.get('key_to_callback_median_ms')} ms, callback->plot sent median "
            f"{rep.get('callback_to_sent_median_ms')} ms; explorer startup {rep.get('startup_s')} s; "
            f"child process {wall:.0f} s")
    rows = [
        Row(group, "slider-to-plot latency, median", f"{rep['median_ms']:.0f} ms", "<= 300 ms",
            verdict(rep["median_ms"] <= 300), note),
        Row(group, "slider-to-plot latency, worst", f"{rep['worst_ms']:.0f} ms", "<= 300 ms",
            verdict(rep["worst_ms"] <= 300), f"worst of the {n}"),
    ]
    full = rep.get("full_run_in_page_s")
    if full is None:
        rows.append(Row(group, "full 10 s run-up shown in the page", "not measured", "<= 1.5 s",
                        SKIP, "quick mode" if quick else "latency_browser.py gave no full run"))
    else:
        rows.append(Row(group, "full 10 s run-up shown in the page", f"{full:.2f} s", "<= 1.5 s",
                        verdict(full <= 1.5), "last slider change left to run to completion"))
    return rows


def _ours(name: str):
    def call(quick: bool) -> list[Row]:
        return importlib.import_module(f"benchmarks.{name}").run(quick=quick)
    return call


RUNNERS = {
    "kernel": kernel_rows,
    "modal": _ours("modal_speed"),
    "opentorsion": _ours("vs_opentorsion"),
    "lumped": _ours("vs_lumped"),
    "browser": browser_rows,
}


# --------------------------------------------------------------------------------------
# table


def table_text(rows: list[Row]) -> str:
    cols = [("status", 6), ("group", 14), ("name", 72), ("value", 16), ("target", 16)]
    lines = ["  ".join(h.upper().ljust(w) for h, w in cols)]
    for r in rows:
        d = r.as_dict()
        lines.append("  ".join(str(d[h])[:w].ljust(w) for h, w in cols).rstrip())
        if r.note:
            lines.append(" " * 8 + r.note)
    return "\n".join(lines)


def _md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def machine_info() -> dict:
    import numpy

    info = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "numpy": numpy.__version__,
    }
    from importlib.metadata import PackageNotFoundError, version

    for mod in ("numba", "scipy", "opentorsion"):
        try:
            info[mod] = version(mod)
        except PackageNotFoundError:
            info[mod] = "absent"
    try:
        info["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                                        capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, capture_output=True, text=True).stdout.strip()
        if dirty:
            info["commit"] += " (with uncommitted changes)"
    except OSError:
        info["commit"] = "?"
    return info


def write_markdown(path: Path, rows: list[Row], info: dict, args, wall: float,
                   load: tuple) -> None:
    npass = sum(r.status == PASS for r in rows)
    nfail = sum(r.status == FAIL for r in rows)
    cmd = "python -m benchmarks" + (" --quick" if args.quick else "") + \
        (" --no-browser" if args.no_browser else "") + \
        (f" --only {' '.join(args.only)}" if args.only else "")
    out = [
        "# Wavetrain benchmark results",
        "",
        f"Generated by `{cmd}` on {info['date']}, in one process ({wall:.0f} s in all). "
        "Every ratio's baseline was measured in this same run on this machine. "
        "What each row measures: [README.md](README.md).",
        "",
        f"Machine: {info['platform']}, {info['cpus']} cores; load average "
        f"{load[0]:.1f} at the start, {load[1]:.1f} at the end (other work may share the "
        f"machine). Python {info['python']}, numpy {info['numpy']}, numba {info['numba']}, "
        f"scipy {info['scipy']}, opentorsion {info['opentorsion']}; commit {info['commit']}.",
        "",
        f"**{npass} PASS, {nfail} FAIL** ({len(rows)} rows).",
        "",
        "| status | group | benchmark | figure | target | notes |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append("| " + " | ".join(_md(x) for x in (
            f"**{r.status}**" if r.status == FAIL else r.status, r.group, r.name, r.value,
            r.target, r.note)) + " |")
    path.write_text("\n".join(out) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="tiny sizes, a few seconds per benchmark (smoke test; figures "
                         "meaningless); RESULTS.md is not written unless --out is given")
    ap.add_argument("--no-browser", action="store_true", help="skip the browser latency rows")
    ap.add_argument("--only", nargs="+", choices=BENCHMARKS, help="run only these")
    ap.add_argument("--out", help=f"markdown file to write (default {RESULTS.relative_to(ROOT)})")
    args = ap.parse_args(argv)

    wanted = args.only or BENCHMARKS
    if args.no_browser:
        wanted = [b for b in wanted if b != "browser"]
    t_start = time.perf_counter()
    load0 = os.getloadavg()[0]
    rows: list[Row] = []
    for name in wanted:
        log(f"== {name}")
        t0 = time.perf_counter()
        try:
            got = RUNNERS[name](args.quick)
        except Exception as exc:  # noqa: BLE001 - one broken benchmark must not hide the rest
            traceback.print_exc()
            got = [Row(name, f"{name} benchmark", "error", "-", FAIL,
                       f"{type(exc).__name__}: {exc}"[:300])]
        log(f"== {name}: {time.perf_counter() - t0:.1f} s")
        rows += got
    if args.no_browser and not args.only:
        rows.append(Row("explorer", "slider-to-plot latency", "skipped", "<= 300 ms", SKIP,
                        "--no-browser"))
    wall = time.perf_counter() - t_start
    load1 = os.getloadavg()[0]

    print(table_text(rows))
    print(f"\n{sum(r.status == PASS for r in rows)} PASS, {sum(r.status == FAIL for r in rows)} "
          f"FAIL, {len(rows)} rows, {wall:.0f} s")
    out = Path(args.out) if args.out else (None if args.quick else RESULTS)
    if out is not None:
        info = machine_info()
        info["date"] = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
        write_markdown(out, rows, info, args, wall, (load0, load1))
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
