"""Text for the panels: what the driveline is, and what a run gave (markdown).

Pure functions of a ``Driveline`` and a ``Result``; no server.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np


# --------------------------------------------------------------------------------------
# driveline


def torque_elements(driveline: Any) -> list[str]:
    """Names of the elements that carry a torque signal (shafts and massless links)."""
    return [e.name for e in driveline.edges()]


def default_torque_element(driveline: Any) -> str | None:
    """The second gear stage ("mesh2") when present, else the last gear, else the first edge."""
    names = torque_elements(driveline)
    gears = [g.name for g in driveline.gears]
    if "mesh2" in names:
        return "mesh2"
    if len(gears) >= 2:
        return gears[1]
    if gears:
        return gears[-1]
    return names[0] if names else None


def moving_bodies(driveline: Any) -> list[str]:
    """Names of the bodies that are not clamped to ground."""
    return [b.name for b in driveline.bodies if not b.fixed]


def driven_body(driveline: Any) -> str | None:
    """The body the first motor or engine torque acts on (else the first body)."""
    for tq in driveline.torques:
        if type(tq).__name__ in ("MotorTorque", "EngineTorque"):
            return tq.body
    return driveline.bodies[0].name if driveline.bodies else None


def total_ratio(driveline: Any) -> float:
    """Largest speed ratio omega_driven_body / omega_body over the driveline.

    Walks the graph from the driven body; gear meshes multiply the ratio (``r_to /
    r_from`` crossing from ``from_`` to ``to``), every other edge keeps it. For a chain
    this is the product of the stage ratios.
    """
    start = driven_body(driveline)
    if start is None:
        return 1.0
    ratio = {start: 1.0}
    frontier = [start]
    edges = list(driveline.edges())
    while frontier:
        body = frontier.pop()
        for e in edges:
            stage = getattr(e, "ratio", 1.0) if type(e).__name__ == "Gear" else 1.0
            if e.from_ == body and e.to not in ratio:
                ratio[e.to] = ratio[body] * stage
                frontier.append(e.to)
            elif e.to == body and e.from_ not in ratio:
                ratio[e.from_] = ratio[body] / stage
                frontier.append(e.from_)
    return max(ratio.values())


def driveline_markdown(driveline: Any, natural_frequencies: Sequence[float] | None) -> str:
    """Counts, total ratio and the first natural frequencies of a driveline."""
    counts = [
        (len(driveline.bodies), "bodies"), (len(driveline.shafts), "shafts"),
        (len(driveline.springs), "springs"), (len(driveline.couplings), "couplings"),
        (len(driveline.gears), "gears"), (len(driveline.joints), "joints"),
        (len(driveline.torques), "torques"),
    ]
    parts = [f"{n} {what}" for n, what in counts if n]
    lines = [f"**{driveline.name}**"]
    if driveline.description:
        lines.append(f"<small>{driveline.description.strip().splitlines()[0]}</small>")
    lines.append(", ".join(parts) + f"; total ratio **{total_ratio(driveline):.3g}**; "
                 f"run {driveline.simulation.duration:g} s")
    if natural_frequencies:
        shown = ", ".join(f"{f:.3g}" for f in list(natural_frequencies)[:6])
        lines.append(f"natural frequencies [Hz]: {shown}")
    else:
        lines.append("natural frequencies: (modal analysis not available)")
    return "\n\n".join(lines)


# --------------------------------------------------------------------------------------
# result


@dataclass(frozen=True)
class TorqueRow:
    """Summary of one element's torque history.

    Attributes:
        name: element.
        peak: largest |T| [N m].
        rms: root mean square [N m].
        mean: mean [N m].
        dynamic_factor: peak / |mean| (nan when the mean is 0).
        impacts: tooth impacts (gears only, else None).
        out_of_contact: fraction of the time out of contact (gears only, else None).
    """

    name: str
    peak: float
    rms: float
    mean: float
    dynamic_factor: float
    impacts: int | None = None
    out_of_contact: float | None = None


def torque_row(result: Any, name: str, is_gear: bool) -> TorqueRow:
    """Peak, RMS, mean, dynamic factor (and gear contact numbers) of one element."""
    signal = f"{name}.torque"
    stats = getattr(result, "stats", None)
    if stats is not None:
        s = stats(signal)
        peak = max(abs(float(s.max)), abs(float(s.min)))
        rms, mean = float(s.rms), float(s.mean)
    else:
        y = np.asarray(result[signal], dtype=float)
        peak, rms, mean = float(np.max(np.abs(y))), float(np.sqrt(np.mean(y**2))), float(y.mean())
    dyn = peak / abs(mean) if mean != 0 else math.nan
    impacts = out = None
    if is_gear and hasattr(result, "gear_summary"):
        g = result.gear_summary(name)
        impacts, out = int(g.impacts), float(g.time_out_of_contact)
    return TorqueRow(name, peak, rms, mean, dyn, impacts, out)


def torque_rows(result: Any, driveline: Any) -> list[TorqueRow]:
    """One :class:`TorqueRow` per torque-carrying element, in driveline order."""
    gears = {g.name for g in driveline.gears}
    return [torque_row(result, n, n in gears) for n in torque_elements(driveline)]


def _num(x: float | None, fmt: str = ".4g") -> str:
    if x is None:
        return ""
    if isinstance(x, float) and not math.isfinite(x):
        return "–"
    return format(x, fmt)


def result_markdown(rows: Sequence[TorqueRow], baseline: Sequence[TorqueRow] | None = None) -> str:
    """A markdown table of :class:`TorqueRow` (with the baseline's peak when pinned)."""
    base = {r.name: r for r in baseline or ()}
    head = "| element | peak [N m] | RMS [N m] | dyn. factor | impacts | out of contact |"
    rule = "|:--|--:|--:|--:|--:|--:|"
    if base:
        head += " baseline peak |"
        rule += "--:|"
    lines = [head, rule]
    for r in rows:
        out = "" if r.out_of_contact is None else f"{100 * r.out_of_contact:.1f} %"
        line = (f"| {r.name} | {_num(r.peak)} | {_num(r.rms)} | {_num(r.dynamic_factor, '.3g')} "
                f"| {'' if r.impacts is None else r.impacts} | {out} |")
        if base:
            b = base.get(r.name)
            line += f" {_num(b.peak) if b else ''} |"
        lines.append(line)
    return "\n".join(lines)
