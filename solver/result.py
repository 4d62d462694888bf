"""Named results of a run: signals, full-rate statistics, shaft twist and torque anywhere."""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import DrivelineError
from .kernel import ENERGY_COLUMNS

if TYPE_CHECKING:  # pragma: no cover
    from .runner import Run


@dataclass(frozen=True)
class Stats:
    """Summary statistics of a signal [its unit]."""

    max: float
    min: float
    mean: float
    rms: float


@dataclass(frozen=True)
class GearSummary:
    """Contact statistics of a gear mesh over the run."""

    impacts: int
    """Tooth impacts: transitions from the gap into contact on either flank."""
    time_out_of_contact: float
    """Fraction of the time in the backlash gap, 0..1."""


def initial_wave(col, u0, v0, slope, tau, s):
    """A shaft's departing wave (col 0: u at the from end, 1: v at the to end) or its running
    integral (2: U, 3: V) at times s <= 0, from the initial steady state: u(s) = u0 - slope
    s, v(s) = v0 + slope s, held at their values at -tau before that (the runner's ring
    fill). Elementwise over arrays of the same shape (or scalars)."""
    sign = -1.0 if col in (0, 2) else 1.0
    init = u0 if col in (0, 2) else v0
    slope = sign * slope
    sc = np.maximum(s, -tau)
    if col in (0, 1):
        return init + slope * sc
    return init * s + 0.5 * slope * sc * sc + slope * (-tau) * np.minimum(s + tau, 0)


class Result:
    """Results of a run (or of the part done so far).

    Signals (see :meth:`names`): ``"<shaft>.torque"`` (mid-span, positive when the `from`
    end drives the `to` end), ``"<spring|coupling|gear|joint>.torque"`` (gear: mesh force
    times base_radius_from), ``"<gear>.contact"`` (1 drive flank, -1 coast flank, 0 gap),
    ``"<body>.angle"`` [rad], ``"<body>.speed"`` [rad/s], ``"<body>.acceleration"`` [rad/s^2].
    All are sampled every :attr:`output_step`; :meth:`envelope` and :meth:`stats` of torques
    see every integration step, so no impact peak is lost between samples.

    Attributes:
        driveline: the simulated driveline.
        t: output times [s].
        time_step: integration step [s].
        output_step: sampling of `t` [s].
        complete: the run reached its duration.
        wall_time: seconds spent in the kernel.
    """

    def __init__(self, run: "Run", n: int) -> None:
        self._run = run
        self._n = n
        self.driveline = run.driveline
        self.time_step = run.steps.time_step
        self.output_step = run.steps.output_step
        self.t = np.arange(n) * self.output_step
        self.complete = run.done
        self.wall_time = run.wall_time
        self.steps_done = run.step
        self.newton_iterations = run.newton_iterations
        d = self.driveline
        self._bodies = {b.name: i for i, b in enumerate(d.bodies)}
        self._shafts = {s.name: j for j, s in enumerate(d.shafts)}
        self._elements = {e.name: k for k, e in enumerate(d.massless())}
        self._gears = {g.name for g in d.gears}
        # copies of the full-rate statistics at this moment (the run goes on)
        self._st = run.st.copy()
        self._impacts = run.gc[:, 0].copy()
        self._gap_steps = run.gc[:, 1].copy()

    # -- names --------------------------------------------------------------------------
    def names(self) -> list[str]:
        """Every signal name."""
        out = [f"{s}.torque" for s in self._shafts]
        out += [f"{e}.torque" for e in self._elements]
        out += [f"{g}.contact" for g in self._gears]
        for b in self._bodies:
            out += [f"{b}.angle", f"{b}.speed", f"{b}.acceleration"]
        return out

    def torque_names(self) -> list[str]:
        """Names of the torque signals (shafts, then massless elements)."""
        return [f"{s}.torque" for s in self._shafts] + [f"{e}.torque" for e in self._elements]

    def _unknown(self, name: str) -> DrivelineError:
        close = difflib.get_close_matches(name, self.names(), n=5, cutoff=0.4)
        hint = f"; closest: {', '.join(close)}" if close else ""
        return DrivelineError(f"unknown signal {name!r}{hint}")

    def _signal_index(self, name: str) -> tuple[str, int]:
        elem, _, quantity = name.rpartition(".")
        if quantity == "torque":
            if elem in self._shafts:
                return "shaft", self._shafts[elem]
            if elem in self._elements:
                return "element", self._elements[elem]
        elif quantity == "contact" and elem in self._gears:
            return "contact", self._elements[elem]
        elif quantity in ("angle", "speed", "acceleration") and elem in self._bodies:
            return quantity, self._bodies[elem]
        raise self._unknown(name)

    def __contains__(self, name: str) -> bool:
        try:
            self._signal_index(name)
        except DrivelineError:
            return False
        return True

    def __getitem__(self, name: str) -> np.ndarray:
        kind, i = self._signal_index(name)
        r, n = self._run, self._n
        if kind == "shaft":
            return r.o_sht[:n, i]
        if kind == "element":
            return r.o_elf[:n, i]
        if kind == "contact":
            return r.o_elct[:n, i].astype(float)
        col = {"angle": 0, "speed": 1, "acceleration": 2}[kind]
        return r.o_body[:n, i, col]

    # -- statistics ---------------------------------------------------------------------
    def _torque_slot(self, name: str) -> int | None:
        kind, i = self._signal_index(name)
        if kind == "shaft":
            return i
        if kind == "element":
            return len(self._shafts) + i
        return None

    def envelope(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) of a torque signal inside each output interval, at full step rate.

        Sample k covers ((k-1) output_step, k output_step]; sample 0 is the value at t=0.
        Other signals return the samples themselves.
        """
        slot = self._torque_slot(name)
        if slot is None:
            x = self[name]
            return x, x
        env = self._run.o_env[: self._n, slot]
        return env[:, 0], env[:, 1]

    def stats(self, name: str) -> Stats:
        """Max, min, mean, RMS; for torques over every integration step."""
        slot = self._torque_slot(name)
        if slot is None:
            x = self[name]
            return Stats(float(x.max()), float(x.min()), float(x.mean()),
                         float(np.sqrt(np.mean(x * x))))
        s, q, mx, mn = self._st[slot, :4]
        count = self.steps_done + 1
        return Stats(float(mx), float(mn), float(s / count), float(np.sqrt(max(q / count, 0.0))))

    def gear_summary(self, name: str) -> GearSummary:
        """Tooth impacts and the fraction of time out of contact of gear `name`."""
        if name not in self._gears:
            close = difflib.get_close_matches(name, sorted(self._gears), n=3, cutoff=0.3)
            raise DrivelineError(f"no gear named {name!r}" + (f"; gears: {', '.join(close)}"
                                                               if close else ""))
        k = self._elements[name]
        steps = max(self.steps_done, 1)
        return GearSummary(int(self._impacts[k]), float(self._gap_steps[k] / steps))

    # -- energy -------------------------------------------------------------------------
    @property
    def energy(self) -> dict[str, np.ndarray]:
        """Energy-balance histories [J] at the output times.

        ``work`` of external torques, ``kinetic`` of the bodies, ``shaft`` (kinetic + strain
        energy held in the shafts' waves), ``elastic`` (massless elements), dissipated by
        ``dissipated_bodies`` and ``dissipated_elements``, ``parametric`` work of the mesh
        stiffness variation, ``end_damping`` work of the shafts' end damping (negative when
        dissipative), and ``residual`` = stored - stored(0) - (work - dissipated + parametric +
        end_damping), which is zero for an exact integration.
        """
        e = self._run.o_energy[: self._n]
        out = {name: e[:, c].copy() for c, name in enumerate(ENERGY_COLUMNS)}
        stored = out["kinetic"] + out["shaft"] + out["elastic"]
        supplied = (out["work"] - out["dissipated_bodies"] - out["dissipated_elements"]
                    + out["parametric"] + out["end_damping"])
        out["stored"] = stored
        out["residual"] = stored - stored[0] - supplied
        return out

    # -- along a shaft ------------------------------------------------------------------
    def _shaft(self, shaft: str):
        if shaft not in self._shafts:
            close = difflib.get_close_matches(shaft, list(self._shafts), n=3, cutoff=0.3)
            raise DrivelineError(f"no shaft named {shaft!r}"
                                 + (f"; closest: {', '.join(close)}" if close else ""))
        j = self._shafts[shaft]
        return j, self.driveline.shafts[j]

    def _wave(self, j: int, col: int, s: np.ndarray) -> np.ndarray:
        """Departing wave (col 0: u at from-end, 1: v at to-end) or its integral (2, 3) at
        times s, interpolated from the output samples; before t=0 the initial steady state."""
        w = self._run.o_shw[: self._n, j, col]
        a = self._run.asm
        tau = self.driveline.shafts[j].transit_time
        s = np.asarray(s, float)
        vals = np.interp(s, self.t, w)
        return np.where(s < 0, initial_wave(col, a.sh_u0[j], a.sh_v0[j], a.sh_slope[j], tau, s),
                        vals)

    def torque_at(self, shaft: str, x: float) -> np.ndarray:
        """Torque history [N m] at distance x [m] from the shaft's `from` end.

        T(x, t) = Z [u(t - x/a) - v(t - (l - x)/a)] from the departing waves, which are
        sampled at the output step (so content above the output Nyquist frequency is
        lost; the mid-span signal ``"<shaft>.torque"`` is exact at every step).
        """
        j, s = self._shaft(shaft)
        if not 0.0 <= x <= s.length:
            raise DrivelineError(f"x = {x!r} m is outside shaft {shaft!r} (0 .. {s.length} m)")
        a = s.wave_speed
        u = self._wave(j, 0, self.t - x / a)
        v = self._wave(j, 1, self.t - (s.length - x) / a)
        return s.impedance * (u - v)

    def twist(self, shaft: str, t: float, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Twist distribution along a shaft at time t: (x [m], theta(x) - theta(0) [rad]).

        theta(x, t) = U(t - x/a) + V(t - (l - x)/a) + C with U, V the running integrals of
        the departing waves (wave-method.md §7).
        """
        j, s = self._shaft(shaft)
        x = np.linspace(0.0, s.length, n)
        a = s.wave_speed
        t = float(np.clip(t, 0.0, self.t[-1]))
        U = self._wave(j, 2, t - x / a)
        V = self._wave(j, 3, t - (s.length - x) / a)
        return x, (U - U[0]) + (V - V[0])

    def shear_stress(self, shaft: str, t: float, n: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Maximum shear stress along a shaft at time t: (x [m], tau [Pa]) = T (d/2) / J."""
        j, s = self._shaft(shaft)
        x = np.linspace(0.0, s.length, n)
        a = s.wave_speed
        t = float(np.clip(t, 0.0, self.t[-1]))
        u = self._wave(j, 0, np.array([t]) - x / a)
        v = self._wave(j, 1, np.array([t]) - (s.length - x) / a)
        return x, s.impedance * (u - v) * (s.diameter / 2) / s.polar_moment

    # -- export -------------------------------------------------------------------------
    def table(self) -> dict[str, np.ndarray]:
        """Every signal as a column, ``t`` first."""
        out = {"t": self.t}
        for name in self.names():
            out[name] = self[name]
        return out

    def to_csv(self, path) -> None:
        """Write every signal as CSV columns (``t`` first)."""
        cols = self.table()
        data = np.column_stack(list(cols.values()))
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")

    def to_npz(self, path) -> None:
        """Write every signal to a numpy .npz archive (``t`` first)."""
        np.savez_compressed(path, **self.table())

    def __repr__(self) -> str:
        return (f"Result({self.driveline.name!r}, t = 0..{self.t[-1]:.4g} s, "
                f"{len(self.t)} samples, dt = {self.time_step:.3g} s)")
