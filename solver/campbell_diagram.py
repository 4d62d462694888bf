"""Campbell diagram data: where excitation orders cross the natural frequencies.

An excitation of order q relative to a reference body turning at speed omega has frequency
``f = q omega / (2 pi)``; it crosses natural frequency f_n at ``omega = 2 pi f_n / q``.
Natural frequencies come from :func:`solver.modal.modes` (exact, linearised model) and do
not depend on speed here (no gyroscopic or speed-dependent stiffness in a torsional model).

:func:`excitation_orders` collects the orders a driveline file implies, relative to a
reference body, using the speed ratios of the gear train (the rigid-body motion):

* engine orders (half orders of a four-stroke) of every :class:`~solver.model.EngineTorque`,
  scaled by the speed of its crank body relative to the reference;
* tooth-mesh orders of every gear with ``teeth_from > 1`` (1 is the file default, 'not
  given'): ``teeth_from`` times the speed of the driving wheel relative to the reference
  (the mesh stiffness variation turns at that rate);
* motor torque ripple is a fixed frequency, not an order: reported separately.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from .errors import DrivelineError
from .modal import Modes, modes, speed_ratios
from .model import Driveline, EngineTorque, MotorTorque

__all__ = ["Excitation", "FixedExcitation", "ExcitationOrders", "Crossing", "Campbell",
           "excitation_orders", "campbell"]

RPM = 60.0 / (2.0 * math.pi)  # rad/s -> rpm


@dataclass(frozen=True)
class Excitation:
    """An excitation order relative to the reference body."""

    order: float
    label: str
    source: str  # element name (torque or gear)
    in_phase: float = 1.0
    """For engine orders: |sum over cylinders of exp(i q firing_angle)| / cylinders, 1 for the
    major orders of an evenly firing engine (all cylinders in phase), ~0 for orders that
    cancel on a rigid crankshaft (they still excite modes that twist the crankshaft)."""


@dataclass(frozen=True)
class FixedExcitation:
    """A speed-independent excitation frequency (e.g. motor torque ripple)."""

    frequency: float
    label: str
    source: str


@dataclass(frozen=True)
class ExcitationOrders:
    orders: tuple[Excitation, ...]
    fixed: tuple[FixedExcitation, ...]

    def values(self) -> list[float]:
        """The distinct order values, ascending."""
        return sorted({e.order for e in self.orders})


@dataclass(frozen=True)
class Crossing:
    """An order line crossing a natural frequency inside the speed range."""

    order: float
    mode: int  # 0-based index into Campbell.frequencies
    frequency: float  # natural frequency [Hz]
    speed: float  # reference-body speed [rad/s]
    label: str = ""

    @property
    def rpm(self) -> float:
        return self.speed * RPM

    def __iter__(self):  # (order, mode, frequency Hz, speed rad/s, rpm)
        return iter((self.order, self.mode, self.frequency, self.speed, self.rpm))


@dataclass(frozen=True)
class Campbell:
    """Campbell diagram data.

    Attributes:
        body: reference body name.
        speeds: speed grid of the reference body [rad/s].
        frequencies: natural frequencies used [Hz] (ascending, elastic modes).
        orders: order values [-].
        labels: a label per order.
        lines: excitation frequency [Hz] of each order along `speeds`, shape
            (len(orders), len(speeds)).
        crossings: every (order, mode, frequency, speed, rpm) with
            ``order x speed / 2 pi = frequency`` inside the speed range, by speed.
        fixed: speed-independent excitations (motor ripple) with their nearest mode:
            (FixedExcitation, mode index, natural frequency, relative detuning).
        modes: the :class:`~solver.modal.Modes` behind the frequencies.
    """

    body: str
    speeds: np.ndarray
    frequencies: np.ndarray
    orders: np.ndarray
    labels: tuple[str, ...]
    lines: np.ndarray
    crossings: tuple[Crossing, ...]
    fixed: tuple[tuple[FixedExcitation, int, float, float], ...]
    modes: Modes

    def table(self) -> str:
        rows = [f"{'order':>7}  {'mode':>4}  {'f [Hz]':>10}  {'speed [rad/s]':>13}  {'rpm':>8}  source"]
        for c in self.crossings:
            rows.append(f"{c.order:>7.3f}  {c.mode + 1:>4}  {c.frequency:>10.3f}  {c.speed:>13.2f}  "
                        f"{c.rpm:>8.0f}  {c.label}")
        for fx, k, fn, det in self.fixed:
            rows.append(f"fixed {fx.frequency:g} Hz ({fx.label}): nearest mode {k + 1} at "
                        f"{fn:.3f} Hz ({100 * det:+.1f} %)")
        return "\n".join(rows)


def excitation_orders(driveline: Driveline, body: str) -> ExcitationOrders:
    """Engine orders, tooth-mesh orders (relative to `body`) and fixed ripple frequencies.

    Raises:
        DrivelineError: `body` unknown or unable to turn.
    """
    ratios = speed_ratios(driveline, body)
    found: list[Excitation] = []
    # engine orders, grouped per crank-speed ratio (all cylinders of one engine together)
    engines: dict[float, dict[float, list[float]]] = {}
    names: dict[float, list[str]] = {}
    for tq in driveline.torques:
        if isinstance(tq, EngineTorque) and tq.body in ratios:
            r = ratios[tq.body]
            key = round(r, 12)
            per = engines.setdefault(key, {})
            names.setdefault(key, []).append(tq.name or f"{tq.body}_engine")
            for q in tq.orders:
                per.setdefault(float(q), []).append(tq.firing_angle)
    for key, per in engines.items():
        src = names[key][0] if len(names[key]) == 1 else f"{len(names[key])} cylinders"
        for q in sorted(per):
            phases = np.asarray(per[q])
            coherence = float(abs(np.sum(np.exp(1j * q * phases))) / len(phases))
            lab = f"engine order {q:g}" + (f" (x {key:g} speed ratio)" if key != 1.0 else "")
            found.append(Excitation(q * key, lab, src, coherence))
    for g in driveline.gears:
        if g.from_ in ratios and g.teeth_from > 1:  # teeth_from = 1 is the 'not given' default
            q = g.teeth_from * ratios[g.from_]
            found.append(Excitation(q, f"tooth mesh {g.name} (z = {g.teeth_from})", g.name))
    fixed = []
    for tq in driveline.torques:
        if isinstance(tq, MotorTorque) and tq.ripple > 0 and tq.ripple_frequency > 0:
            fixed.append(FixedExcitation(tq.ripple_frequency, f"motor ripple {tq.name or tq.body}",
                                         tq.name or tq.body))
    found.sort(key=lambda e: e.order)
    return ExcitationOrders(tuple(found), tuple(fixed))


def campbell(driveline: Driveline, body: str, speeds: Sequence[float] | np.ndarray,
             orders: Iterable[float | Excitation] | ExcitationOrders | None = None,
             count: int | None = None) -> Campbell:
    """Campbell diagram data for reference body `body` over `speeds` [rad/s].

    Args:
        driveline: the model.
        body: reference body; speeds and orders refer to it.
        speeds: speed range of `body` [rad/s] (its min and max bound the crossings; the
            values are also the grid of `lines`).
        orders: order values or :class:`Excitation` objects, or an
            :class:`ExcitationOrders`; default :func:`excitation_orders` (which also adds
            the fixed ripple frequencies).
        count: natural frequencies to use; default every mode up to the highest excitation
            frequency (max order x max speed / 2 pi, also the highest fixed frequency),
            with a 10 % margin.

    Returns:
        :class:`Campbell`.
    """
    sp = np.asarray(speeds, dtype=float).ravel()
    if sp.size == 0 or not np.all(np.isfinite(sp)) or np.any(sp < 0):
        raise DrivelineError("campbell: speeds must be finite, >= 0 [rad/s], and not empty")
    fixed_exc: tuple[FixedExcitation, ...] = ()
    if orders is None:
        orders = excitation_orders(driveline, body)
    else:
        speed_ratios(driveline, body)  # validates the body
    if isinstance(orders, ExcitationOrders):
        fixed_exc = orders.fixed
        orders = orders.orders
    exc: list[Excitation] = []
    for o in orders:
        if isinstance(o, Excitation):
            exc.append(o)
        else:
            q = float(o)
            if not (q > 0 and math.isfinite(q)):
                raise DrivelineError(f"campbell: order {o!r}: must be > 0")
            exc.append(Excitation(q, f"order {q:g}", ""))
    lo, hi = float(sp.min()), float(sp.max())
    qmax = max((e.order for e in exc), default=0.0)
    fmax = max([qmax * hi / (2 * math.pi)] + [f.frequency for f in fixed_exc])
    if count is not None:
        m = modes(driveline, count=count)
    elif fmax > 0:
        m = modes(driveline, max_frequency=1.1 * fmax)
    else:
        m = modes(driveline, count=0)
    fn = m.frequencies
    q_arr = np.array([e.order for e in exc], dtype=float)
    lines = q_arr[:, None] * sp[None, :] / (2 * math.pi) if len(exc) else np.zeros((0, sp.size))
    crossings = []
    for e in exc:
        for k, f in enumerate(fn):
            w = 2 * math.pi * f / e.order
            if lo <= w <= hi:
                crossings.append(Crossing(e.order, k, float(f), w, e.label))
    crossings.sort(key=lambda c: (c.speed, c.order))
    fixed_rows = []
    for fx in fixed_exc:
        if len(fn):
            k = int(np.argmin(np.abs(fn - fx.frequency)))
            fixed_rows.append((fx, k, float(fn[k]), float(fx.frequency / fn[k] - 1.0)))
    return Campbell(body, sp, fn, q_arr, tuple(e.label for e in exc), lines, tuple(crossings),
                    tuple(fixed_rows), m)
