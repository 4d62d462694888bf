"""Playback of the 3D driveline: what is drawn at time t, and the controls that drive it.

* :class:`Motion` (pure, no viser): from a result, the VIBRATORY angle of every body and
  along every shaft at any time t. The rigid-body rotation of the driveline is removed:
  for each freely turning part, theta_rigid(t) = sum I_i r_i theta_i / sum I_i r_i^2 (the
  inertia-weighted mean angle referred through the gear ratios r_i = speed ratios, i.e. the
  rigid-body mode), and a body shows theta_i - r_i theta_rigid. Optionally the slow part
  (a moving average) is removed too, leaving only the oscillation.
* :class:`ModeMotion` (pure): a mode shape from ``solver.modes`` oscillating at a visible
  rate (one cycle per second of wall time).
* :class:`Playback`: GUI controls (play/pause, slow motion to 1/1000, time slider,
  amplification, mode dropdown, labels, render quality) and a background loop (<= 60 Hz,
  every frame in ``server.atomic()``) that poses the :class:`~explorer.scene.DrivelineScene`,
  moves a cursor line on the time plots (<= 5 Hz) and selects clicked elements in the
  plots.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, Callable, Sequence

import numpy as np

from solver.result import initial_wave

SPEEDS: dict[str, float] = {
    "1 (real time)": 1.0, "1/2": 0.5, "1/5": 0.2, "1/10": 0.1, "1/20": 0.05, "1/50": 0.02,
    "1/100": 0.01, "1/200": 0.005, "1/500": 0.002, "1/1000": 0.001,
}
"""Playback speed (simulated seconds per wall second)."""
DEFAULT_SPEED = "1/20"
TARGET_ANGLE = 0.25
"""Drawn deflection [rad] the automatic amplification aims at (about 15 deg)."""
MODE_AMPLITUDE = 0.35
"""Drawn amplitude [rad] of a mode shape (normalised to max 1)."""
MODE_RATE = 1.0
"""Cycles per wall second of an animated mode shape."""
CURSOR_NAME = "playback-cursor"
FPS = 30.0
"""Scene updates per second while playing (each is one message batch in ``atomic()``)."""
CURSOR_HZ = 1.0
"""Plot cursor (and time slider) updates per second while playing."""


# --------------------------------------------------------------------------------------
# pure motion


def rigid_parts(driveline: Any) -> list[dict[str, float]]:
    """Freely turning parts of the driveline: ``{body: speed ratio}`` each (gear ratios)."""
    from solver.modal import speed_ratios

    seen: set[str] = set()
    parts = []
    for b in driveline.bodies:
        if b.name in seen or b.fixed:
            continue
        try:
            ratios = speed_ratios(driveline, b.name)
        except Exception:  # clamped or locked: no rigid-body motion to remove
            seen.add(b.name)
            continue
        seen.update(ratios)
        parts.append(ratios)
    return parts


def moving_average(y: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over n samples along the last axis (shrinking at the ends)."""
    if n <= 1:
        return y.copy()
    c = np.cumsum(np.pad(y, [(0, 0)] * (y.ndim - 1) + [(1, 0)]), axis=-1)
    m = y.shape[-1]
    i = np.arange(m)
    lo = np.clip(i - n // 2, 0, m)
    hi = np.clip(i + n - n // 2, 0, m)
    return (c[..., hi] - c[..., lo]) / (hi - lo)


def nice_factor(x: float) -> float:
    """The 1-2-5 number at or below x (amplification factors)."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    e = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10**e <= x:
            return m * 10**e
    return 10**e


class _RunProxy:
    """A run whose shaft-wave history is laid out time-contiguous per (shaft, column)."""

    def __init__(self, run: Any, n: int) -> None:
        self._run = run
        packed = np.ascontiguousarray(np.asarray(run.o_shw)[:n].transpose(1, 2, 0))
        self.o_shw = packed.transpose(2, 0, 1)  # [:n, j, col] is a contiguous 1-D view

    def __getattr__(self, name: str) -> Any:
        return getattr(self._run, name)


def fast_result(result: Any) -> Any:
    """`result`, or a copy of it whose ``twist`` / ``shear_stress`` are about 10x faster.

    ``Result`` interpolates a strided column of the run's wave history on every call
    (a 40 000-sample copy); the copy here reads a contiguous re-layout of that history
    through the same ``Result`` code, checked equal to the original at a few times (if
    the solver's internals change, the original result is used).
    """
    import copy

    try:
        fast = copy.copy(result)
        fast._run = _RunProxy(result._run, result._n)
        shafts = list(getattr(result.driveline, "shafts", ()))
        if not shafts:
            return result
        tmax = float(result.t[-1])
        for s in shafts[:3]:
            for t in (0.0, 0.37 * tmax, tmax):
                a, b = result.twist(s.name, t, 5)[1], fast.twist(s.name, t, 5)[1]
                c, d = result.shear_stress(s.name, t, 5)[1], fast.shear_stress(s.name, t, 5)[1]
                if not (np.array_equal(a, b) and np.array_equal(c, d)):
                    return result
        return fast
    except Exception:
        return result


class ShaftField:
    """Twist and shear stress along every shaft at once, for one frame.

    ``Result.twist`` / ``shear_stress`` interpolate each shaft's departing waves (and their
    running integrals) at the points' retarded times with a handful of numpy calls per
    shaft: ~0.3 ms a shaft, most of a frame's server time for the car (11 shafts, 30
    frames/s). Here the points of all shafts are one flat array and each wave column is
    read by one gather on the uniform output grid: the same interpolation (linear between
    output samples; before t = 0 ``solver.result.initial_wave``, as Result), checked
    against ``Result`` when built. Raises if the result has no wave history to read.
    """

    def __init__(self, result: Any, counts: dict[str, int]) -> None:
        run = result._run
        a = run.asm
        d = result.driveline
        self.names = list(counts)
        index = {sh.name: j for j, sh in enumerate(d.shafts)}
        js, xs, sizes = [], [], []
        for name in self.names:
            j = index[name]
            n = int(counts[name])
            js.append(np.full(n, j))
            xs.append(np.linspace(0.0, d.shafts[j].length, n))
            sizes.append(n)
        self.sizes = sizes
        self.j = np.concatenate(js) if js else np.zeros(0, int)
        x = np.concatenate(xs) if xs else np.zeros(0)
        sh = d.shafts
        speed = np.array([sh[j].wave_speed for j in range(len(sh))])[self.j]
        length = np.array([sh[j].length for j in range(len(sh))])[self.j]
        self.du = x / speed  # retarded times: u at t - x/a, v at t - (l - x)/a
        self.dv = (length - x) / speed
        self.tau = np.array([sh[j].transit_time for j in range(len(sh))])[self.j]
        self.tz = np.array([sh[j].impedance * sh[j].diameter / 2 / sh[j].polar_moment
                            for j in range(len(sh))])[self.j]  # stress per (u - v)
        self.u0 = np.asarray(a.sh_u0, float)[self.j]
        self.v0 = np.asarray(a.sh_v0, float)[self.j]
        self.slope = np.asarray(a.sh_slope, float)[self.j]
        n_out = result._n
        # (shaft, column, sample) contiguous: u, v and their running integrals U, V
        self.w = np.ascontiguousarray(np.asarray(run.o_shw)[:n_out].transpose(1, 2, 0))
        self.dt = float(result.output_step)
        self.last = n_out - 1
        self.tmax = float(result.t[-1])
        self.starts = np.cumsum([0] + sizes)
        self.ramps = [np.linspace(0.0, 1.0, n) for n in sizes]  # 0 .. 1 along each shaft
        # the same numbers as Result's, to rounding: the twist is a difference of two
        # interpolated running integrals (angles), so its rounding scales with theirs, and
        # a stress is Z (u - v) of two nearly equal waves, so its rounding scales with the
        # waves'; self.rounding: (twist, stress) tolerances of this check
        t = 0.37 * self.tmax
        tw, st = self.at(t)
        wmax = float(np.max(np.abs(self.w))) if self.w.size else 0.0
        sc_t = 1e-12 * max(1.0, wmax)
        sc_s = 1e-12 * max(1.0, float(np.max(self.tz, initial=0.0)) * wmax)
        for k, name in enumerate(self.names):
            ref_t = result.twist(name, t, sizes[k])[1]
            ref_s = result.shear_stress(name, t, sizes[k])[1]
            if (np.max(np.abs(tw[k] - ref_t)) > sc_t
                    or np.max(np.abs(st[k] - ref_s)) > sc_s):
                raise ValueError(f"shaft field differs from Result for {name}")
        self.rounding = sc_t, sc_s

    def _col(self, col: int, s: np.ndarray) -> np.ndarray:
        p = s / self.dt
        i = np.clip(np.floor(p).astype(np.int64), 0, max(self.last - 1, 0))
        f = np.clip(p - i, 0.0, 1.0)
        i1 = np.minimum(i + 1, self.last)
        return self.w[self.j, col, i] * (1.0 - f) + self.w[self.j, col, i1] * f

    def at(self, t: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """(twist [rad] from each shaft's from end, shear stress [Pa]) at the points of each
        shaft (in ``names`` order) at time t."""
        t = float(min(max(t, 0.0), self.tmax))
        su = t - self.du
        sv = t - self.dv
        u = self._col(0, su)
        v = self._col(1, sv)
        uu = self._col(2, su)
        vv = self._col(3, sv)
        if t < float(np.max(self.tau)):  # points whose retarded time is before t = 0
            for s_, cols in ((su, ((0, u), (2, uu))), (sv, ((1, v), (3, vv)))):
                b = s_ < 0
                for col, arr in cols:
                    arr[b] = initial_wave(col, self.u0[b], self.v0[b], self.slope[b],
                                          self.tau[b], s_[b])
        twist, stress = [], []
        for k in range(len(self.names)):
            a, b = self.starts[k], self.starts[k + 1]
            twist.append((uu[a:b] - uu[a]) + (vv[a:b] - vv[a]))
            stress.append(self.tz[a:b] * (u[a:b] - v[a:b]))
        return twist, stress


class Motion:
    """Vibratory angles of a result, at any time.

    Args:
        driveline: the driveline the result belongs to.
        result: a ``solver.Result`` (or anything with ``t``, ``[<body>.angle]``,
            ``twist``, ``shear_stress``, ``[<gear>.contact]``).
        average_window: seconds of the moving average removed in "oscillation only".
    """

    def __init__(self, driveline: Any, result: Any, *, average_window: float = 0.1) -> None:
        self.driveline = driveline
        self.result = fast_result(result)
        self.t = np.asarray(result.t, dtype=float)
        self.names = [b.name for b in driveline.bodies]
        self.index = {n: i for i, n in enumerate(self.names)}
        ang = np.array([np.asarray(result[f"{n}.angle"], dtype=float) for n in self.names])
        inertia = {b.name: float(b.inertia) for b in driveline.bodies}
        vib = ang - ang[:, :1]  # locked parts: deflection from the start
        for part in rigid_parts(driveline):
            idx = [self.index[n] for n in part]
            r = np.array([part[n] for n in part])
            w = np.array([inertia[n] for n in part]) * r
            rigid = (w @ ang[idx]) / float(w @ r)
            vib[idx] = ang[idx] - r[:, None] * rigid[None, :]
        self.vib = vib
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        self.window = max(1, int(round(average_window / dt)))
        self.mean = moving_average(vib, self.window)
        self.shafts = {s.name: s for s in driveline.shafts}
        self.gears = [g.name for g in driveline.gears]
        self.torque_scale = self._stress_scale()
        self._field: ShaftField | None = None  # along_shafts: the field of these points
        self._field_key: tuple | None = None
        self._contact: dict[str, np.ndarray] = {}  # gear -> its contact history

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    def _weights(self, t: float) -> tuple[int, int, float]:
        t = float(np.clip(t, self.t[0], self.t[-1]))
        j = int(np.searchsorted(self.t, t))
        if j <= 0:
            return 0, 0, 0.0
        i = j - 1
        f = (t - self.t[i]) / (self.t[j] - self.t[i]) if self.t[j] > self.t[i] else 0.0
        return i, j, f

    def bodies(self, t: float, oscillation_only: bool = False) -> np.ndarray:
        """Vibratory angle of every body [rad] at time t (in ``driveline.bodies`` order)."""
        i, j, f = self._weights(t)
        a = self.vib[:, i] * (1 - f) + self.vib[:, j] * f
        if oscillation_only:
            a = a - (self.mean[:, i] * (1 - f) + self.mean[:, j] * f)
        return a

    def shaft(self, name: str, t: float, n: int, body_angles: np.ndarray | None = None,
              oscillation_only: bool = False) -> np.ndarray:
        """Vibratory angle at n points along shaft `name` (from its ``from_`` end): the
        from-body's angle plus the wave solution's twist ``result.twist``. With
        `oscillation_only` the slow part is removed as a straight line between the end
        bodies' moving averages (static wind-up is linear along a shaft)."""
        _, twist = self.result.twist(name, t, n)
        return self._along(self.shafts[name], self._weights(t), np.asarray(twist, float),
                           np.linspace(0.0, 1.0, n), oscillation_only)

    def _along(self, s: Any, weights: tuple[int, int, float], twist: np.ndarray,
               ramp: np.ndarray, oscillation_only: bool) -> np.ndarray:
        """Vibratory angles along shaft s from its twist at the points: the from-body's angle
        (interpolated with `weights`, see _weights) plus the twist; with `oscillation_only`
        less the straight line between the end bodies' moving averages (ramp: 0 .. 1 at
        the points)."""
        i, j, f = weights
        a, b = self.index[s.from_], self.index[s.to]
        ang = self.vib[a, i] * (1 - f) + self.vib[a, j] * f + twist
        if oscillation_only:
            m0 = self.mean[a, i] * (1 - f) + self.mean[a, j] * f
            m1 = self.mean[b, i] * (1 - f) + self.mean[b, j] * f
            ang = ang - (m0 + (m1 - m0) * ramp)
        return ang

    def along_shafts(self, t: float, counts: dict[str, int], *,
                     oscillation_only: bool = False, stress: bool = False
                     ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray] | None]:
        """:meth:`shaft` (and :meth:`stress` when `stress`) of every shaft in `counts` (name
        -> points) at once: one :class:`ShaftField` per frame instead of a few numpy calls
        per shaft (the per-shaft methods when the result has no wave history)."""
        key = tuple(counts.items())
        if self._field_key != key:
            self._field_key = key
            try:
                self._field = ShaftField(self.result, dict(counts))
            except Exception:
                self._field = None
        field = self._field
        if field is None:
            angles = {n: self.shaft(n, t, k, oscillation_only=oscillation_only)
                      for n, k in counts.items()}
            return angles, ({n: self.stress(n, t, k) for n, k in counts.items()}
                            if stress else None)
        twist, tau = field.at(t)
        weights = self._weights(t)
        angles = {name: self._along(self.shafts[name], weights, twist[k], field.ramps[k],
                                    oscillation_only)
                  for k, name in enumerate(field.names)}
        return angles, (dict(zip(field.names, tau)) if stress else None)

    def stress(self, name: str, t: float, n: int) -> np.ndarray:
        """Shear stress [Pa] at n points along shaft `name`."""
        _, tau = self.result.shear_stress(name, t, n)
        return np.asarray(tau, float)

    def contact(self, gear: str, t: float) -> float:
        """Gear contact state at t: 1 drive flank, -1 coast flank, 0 in the gap."""
        i, _, _ = self._weights(t)
        j = min(i + 1, len(self.t) - 1)
        c = self._contact.get(gear)
        if c is None:
            c = self._contact[gear] = np.asarray(self.result[f"{gear}.contact"])
        return float(c[j] if abs(c[j]) < abs(c[i]) else c[i]) if len(c) else 1.0

    def _stress_scale(self) -> float:
        """Largest |shear stress| [Pa] of the run at mid-span of any shaft (colour scale)."""
        best = 0.0
        for s in self.driveline.shafts:
            try:
                torque = np.asarray(self.result[f"{s.name}.torque"], float)
            except Exception:
                continue
            if len(torque):
                best = max(best, float(np.max(np.abs(torque))) * (s.diameter / 2) / s.polar_moment)
        return best or 1.0

    def auto_amplification(self) -> float:
        """A 1-2-5 factor that draws the largest oscillation at about 15 deg (static wind-up
        does not count: it is a constant offset)."""
        v = self.vib - self.mean
        peak = float(np.percentile(np.max(np.abs(v), axis=0), 99.5)) if v.size else 0.0
        if peak <= 0:
            return 1.0
        return max(1.0, nice_factor(TARGET_ANGLE / peak))


class ModeMotion:
    """A mode shape of ``solver.modes`` oscillating at MODE_RATE cycles per wall second."""

    def __init__(self, driveline: Any, shape: Any, frequency: float) -> None:
        self.driveline = driveline
        self.shape = shape
        self.frequency = frequency
        self.names = [b.name for b in driveline.bodies]
        self.amplitude = np.array([shape.body(n) for n in self.names])
        self.shafts = {s.name: s for s in driveline.shafts}

    def phase(self, wall: float) -> float:
        return math.sin(2 * math.pi * MODE_RATE * wall)

    def bodies(self, wall: float) -> np.ndarray:
        return self.amplitude * MODE_AMPLITUDE * self.phase(wall)

    def shaft(self, name: str, wall: float, n: int) -> np.ndarray:
        xi = np.linspace(0.0, 1.0, n)
        return np.asarray(self.shape.shaft_angle(name, xi), float) * MODE_AMPLITUDE * self.phase(wall)

    def strain(self, name: str, n: int) -> np.ndarray:
        """|d theta / dx| * d/2 along the shaft (relative modal shear stress)."""
        s = self.shafts[name]
        xi = np.linspace(0.0, 1.0, n)
        th = np.asarray(self.shape.shaft_angle(name, xi), float)
        return np.abs(np.gradient(th, xi * s.length)) * s.diameter / 2


# --------------------------------------------------------------------------------------
# the plot cursor


def cursor_shape(t: float, color: str = "#d62728") -> dict:
    """A plotly shape: a vertical line at time t across the plot (the playback cursor)."""
    return dict(type="line", xref="x", yref="paper", x0=t, x1=t, y0=0, y1=1, name=CURSOR_NAME,
                line=dict(color=color, width=1.5, dash="dot"))


def with_cursor(figure: Any, t: float | None) -> Any:
    """`figure` (plotly Figure, modified in place and returned) with the playback cursor at
    t (None: removed); other shapes are kept."""
    shapes = [s for s in (figure.layout.shapes or ()) if getattr(s, "name", None) != CURSOR_NAME]
    if t is not None:
        shapes.append(cursor_shape(t))
    figure.layout.shapes = shapes
    return figure


# --------------------------------------------------------------------------------------
# the controller


class Playback:
    """Playback controls in the GUI and the animation loop.

    Args:
        gui: ``server.gui``.
        scene: the :class:`~explorer.scene.DrivelineScene`.
        time_plots: plot handles (``GuiPlotlyHandle``) whose x axis is time: they get the
            cursor line.
        plot_lock: lock held while a plot handle is read and re-assigned (the plot panel's
            render lock), so a cursor move never puts back an older figure.
        select: ``select(element_name, client)`` called when an element is clicked in 3D
            (`client`: the tab that clicked, or None).
        fps: animation frame rate (<= 60).
        plot_hz: cursor update rate while playing (<= 5). Each update re-sends the whole
            plotly figure of every time plot (viser has no partial update) and the page
            parses and redraws it: about 40 ms of the page's main thread per plot in
            headless Chromium here, so the default is 1 Hz (the cursor steps about 6 px a
            second at the default slow motion on the car's 4.2 s run).
    """

    def __init__(self, gui: Any, scene: Any, *, time_plots: Sequence[Any] = (),
                 plot_lock: Any = None, select: Callable[[str, Any], None] | None = None,
                 page_script: Callable[[str], Any] | None = None,
                 fps: float = FPS, plot_hz: float = CURSOR_HZ) -> None:
        self.scene = scene
        self.time_plots = list(time_plots)
        self.plot_lock = plot_lock or threading.RLock()
        self.select_callback = select
        self.page_script = page_script
        self.fps = min(float(fps), 60.0)
        self.plot_hz = min(float(plot_hz), 5.0)
        self.motion: Motion | None = None
        self.mode: ModeMotion | None = None
        self.modes: Any = None
        self.t = 0.0
        self.amplification = 1.0
        self.frames = 0
        self._lock = threading.RLock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._playing = False
        self._last_cursor = (-1.0, None)
        self._cursor_figs: dict[int, Any] = {}
        self._build(gui)
        scene.on_pick = self._on_pick
        scene.on_result = self.set_result
        scene.on_show = self.set_driveline
        self._modes_for: Any = None
        self._thread = threading.Thread(target=self._loop, name="playback", daemon=True)
        self._thread.start()

    # -- GUI -------------------------------------------------------------------------------
    def _build(self, gui: Any) -> None:
        import viser

        from .scene import RENDER_QUALITIES

        with gui.add_folder("3D animation", expand_by_default=True):
            self.what = gui.add_markdown(
                "Each body turns by its **vibratory angle**: its angle minus the rigid-body "
                "rotation of the driveline (inertia-weighted mean angle through the gear "
                "ratios), times the amplification. Shafts twist along their length "
                "(wave solution), coloured by shear stress.")
            self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.play_button.on_click(lambda ev: self.toggle())
            self.speed = gui.add_dropdown("slow motion", tuple(SPEEDS), initial_value=DEFAULT_SPEED,
                                          hint="simulated seconds per second of playback")
            self.time = gui.add_slider("time [s]", min=0.0, max=1.0, step=1e-4, initial_value=0.0,
                                       hint="scrub the animation (also moves the plot cursor)")
            self.time.on_update(self._on_time)
            self.amp = gui.add_number("amplification ×", 1.0, min=0.0, step=1.0,
                                      hint="drawn angle = vibratory angle × this")
            self.amp.on_update(self._on_amp)
            self.auto_button = gui.add_button("auto amplification", color="gray")
            self.auto_button.on_click(lambda ev: self.auto_amplify())
            self.oscillation = gui.add_checkbox(
                "oscillation only", True,
                hint="also remove the slow part (0.1 s moving average): no static wind-up")
            self.oscillation.on_update(lambda ev: self._after_setting())
            self.mode_select = gui.add_dropdown("show", ("simulation",),
                                                hint="the simulation, or a natural mode shape")
            self.mode_select.on_update(self._on_mode)
            self.labels = gui.add_checkbox("labels", True, hint="element names in the 3D view")
            self.labels.on_update(lambda ev: self.scene.show_labels(bool(ev.target.value)))
            self.quality = gui.add_dropdown(
                "render quality", RENDER_QUALITIES, initial_value="auto",
                hint="auto: fast when the browser renders WebGL in software (no GPU); "
                     "full: antialiased edges (and the environment map's lighting, "
                     "when on); fast: edges not antialiased, a fill light instead of "
                     "the environment map, a higher frame rate in software WebGL")
            self.quality.on_update(lambda ev: self._on_quality())
            self.legend = gui.add_html("")
            self.selected = gui.add_markdown("")

    def _on_quality(self) -> None:
        from .scene import render_quality_js

        if self.page_script is not None:
            self.page_script(render_quality_js(str(self.quality.value)))

    # -- public ----------------------------------------------------------------------------
    def set_result(self, driveline: Any, result: Any) -> None:
        """A complete result is on screen: animate it (keeps the time and the play state)."""
        motion = Motion(driveline, result)
        with self._lock:
            first = self.motion is None or self.motion.driveline.name != driveline.name
            self.mode = None if first else self.mode
            self.motion = motion
            self.t = min(self.t, motion.duration)
            if first:
                self.amplification = motion.auto_amplification()
                self.amp.value = self.amplification
            self.time.max = max(motion.duration, 1e-6)
            self.time.step = max(float(np.median(np.diff(motion.t))) if len(motion.t) > 1 else 1e-4,
                                 1e-6)
        self.scene.set_backlash_amplification(self.amplification)
        self._set_legend()
        self._refresh_modes(driveline)
        self.render()

    def set_driveline(self, driveline: Any) -> None:
        """Another driveline is shown (before its first result)."""
        with self._lock:
            self.motion = None
            self.mode = None
            self.t = 0.0
        self.mode_select.options = ("simulation",)
        self.mode_select.value = "simulation"
        if bool(self.labels.value) != self.scene.labels_visible:  # the scene's default
            self.labels.value = self.scene.labels_visible
        self._refresh_modes(driveline)

    def play(self) -> None:
        with self._lock:
            self._playing = True
            self._wall0 = time.perf_counter()
            self._t0 = self.t
        self.play_button.label = "Pause"
        self.play_button.icon = _icon("PLAYER_PAUSE")
        self._wake.set()

    def pause(self) -> None:
        with self._lock:
            self._playing = False
        self.play_button.label = "Play"
        self.play_button.icon = _icon("PLAYER_PLAY")
        self._sync_slider(force=True)
        self._update_cursor(force=True)

    def toggle(self) -> None:
        self.pause() if self._playing else self.play()

    @property
    def playing(self) -> bool:
        return self._playing

    def seek(self, t: float) -> None:
        """Show time t (paused or playing: playing continues from t)."""
        with self._lock:
            self.t = float(t)
            self._wall0 = time.perf_counter()
            self._t0 = self.t
        self.render()
        self._update_cursor(force=True)

    def auto_amplify(self) -> None:
        if self.motion is None:
            return
        self.amp.value = self.motion.auto_amplification()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2.0)

    # -- callbacks ---------------------------------------------------------------------------
    def _on_time(self, ev: Any) -> None:
        if ev.client is None:  # our own slider sync
            return
        self.seek(float(ev.target.value))

    def _on_amp(self, ev: Any) -> None:
        try:
            a = max(float(ev.target.value), 0.0)
        except (TypeError, ValueError):
            return
        with self._lock:
            self.amplification = a
        self.scene.set_backlash_amplification(a)
        self.render()

    def _after_setting(self) -> None:
        self.render()

    def _on_mode(self, ev: Any) -> None:
        value = ev.target.value
        with self._lock:
            if value == "simulation" or self.modes is None:
                self.mode = None
            else:
                k = list(self.mode_select.options).index(value) - 1
                self.mode = ModeMotion(self.motion.driveline if self.motion else None,
                                       self.modes.shapes[k], float(self.modes.frequencies[k]))
        if self.mode is not None and not self._playing:
            self.play()
        self._set_legend()
        self.render()

    def _on_pick(self, name: str, client: Any = None) -> None:
        self.selected.content = f"selected: **{name}**"
        self.scene.highlight(name)
        if self.select_callback is not None:
            try:
                self.select_callback(name, client)
            except Exception:
                pass

    # -- modes -------------------------------------------------------------------------------
    def _refresh_modes(self, driveline: Any) -> None:
        if self._modes_for is not None and self._modes_for == driveline:
            return
        self._modes_for = driveline
        try:
            import solver

            modes = solver.modes(driveline, 8)
        except Exception:
            modes = None
        self.modes = modes
        options = ["simulation"]
        if modes is not None:
            for i, f in enumerate(modes.frequencies):
                options.append(f"mode {i + 1}: {f:.4g} Hz")
        current = self.mode_select.value
        if tuple(options) != tuple(self.mode_select.options):
            self.mode_select.options = tuple(options)
            if current not in options:
                self.mode_select.value = "simulation"

    # -- drawing -----------------------------------------------------------------------------
    def _set_legend(self) -> None:
        if self.mode is not None:
            self.legend.content = _legend_html(0.0, 1.0, "relative modal shear stress", "")
            self.what.content = (
                f"**Mode shape at {self.mode.frequency:.4g} Hz**, slowed to one cycle per "
                f"second; largest angle drawn {math.degrees(MODE_AMPLITUDE):.0f}°. Shafts "
                "coloured by relative modal shear stress.")
            return
        scale = self.motion.torque_scale if self.motion else 1.0
        self.legend.content = _legend_html(0.0, scale / 1e6, "|shear stress| [MPa]", "")
        self.what.content = (
            "Each body turns by its **vibratory angle**: angle minus the rigid-body rotation "
            "of the driveline (inertia-weighted mean angle through the gear ratios), × the "
            "amplification"
            + (", minus its 0.1 s moving average" if self.oscillation.value else "")
            + ". Shafts twist along their length (wave solution), coloured by |shear stress|; "
            "gear teeth with the backlash × the same amplification.")

    def render(self) -> None:
        """Pose the scene for the current time (or mode phase)."""
        with self._lock:
            motion, mode, t, amp = self.motion, self.mode, self.t, self.amplification
        if mode is not None:
            wall = time.perf_counter()
            self.scene.pose_mode(mode, wall)
            self.frames += 1
            return
        if motion is None:
            return
        self.scene.pose(motion, t, amp, oscillation_only=bool(self.oscillation.value))
        self.frames += 1

    def _sync_slider(self, force: bool = False) -> None:
        if self.motion is None:
            return
        v = round(self.t / self.time.step) * self.time.step if self.time.step else self.t
        v = min(max(v, self.time.min), self.time.max)
        if force or abs(v - self.time.value) > 0.5 * self.time.step:
            self.time.value = v

    def _update_cursor(self, force: bool = False) -> None:
        if not self.time_plots or self.motion is None or self.mode is not None:
            return
        t = self.t
        with self.plot_lock:
            for h in self.time_plots:
                fig = h.figure
                same_fig = self._cursor_figs.get(id(h)) is fig
                if same_fig and not force and abs(t - self._last_cursor[0]) < 1e-9:
                    continue
                with_cursor(fig, t)
                h.figure = fig
                self._cursor_figs[id(h)] = fig
        self._last_cursor = (t, None)

    def _loop(self) -> None:
        next_cursor = 0.0
        while not self._stop.is_set():
            period = 1.0 / self.fps  # read every frame: the rates may change while playing
            cursor_period = 1.0 / self.plot_hz if self.plot_hz > 0 else math.inf
            if not self._playing:
                self._wake.wait(0.25)
                self._wake.clear()
                # a new figure arrived while paused: put the cursor back on it
                if not self._playing and self.time_plots and self.motion is not None:
                    if any(self._cursor_figs.get(id(h)) is not h.figure for h in self.time_plots):
                        try:
                            self._update_cursor(force=True)
                        except Exception:
                            pass
                continue
            tick = time.perf_counter()
            with self._lock:
                if self.mode is None and self.motion is not None:
                    speed = SPEEDS.get(self.speed.value, 0.05)
                    self.t = self._t0 + (tick - self._wall0) * speed
                    if self.t > self.motion.duration:  # loop
                        self.t = 0.0
                        self._t0, self._wall0 = 0.0, tick
            try:
                self.render()
                if tick >= next_cursor:
                    next_cursor = tick + cursor_period
                    self._sync_slider()
                    self._update_cursor()
            except Exception:  # a frame must never kill the loop
                pass
            self._stop.wait(max(0.0, period - (time.perf_counter() - tick)))


def _icon(name: str) -> Any:
    import viser

    return getattr(viser.Icon, name)


COLORMAP = np.array([  # (position, r, g, b): steel blue-grey -> teal -> yellow -> red
    (0.0, 150, 170, 205), (0.35, 40, 175, 160), (0.65, 245, 215, 50), (1.0, 215, 40, 40)])


def colormap(v: np.ndarray) -> np.ndarray:
    """RGB uint8 (N, 3) of values v in [0, 1] (clipped)."""
    v = np.clip(np.asarray(v, float), 0.0, 1.0)
    out = np.empty(v.shape + (3,))
    for k in range(3):
        out[..., k] = np.interp(v, COLORMAP[:, 0], COLORMAP[:, k + 1])
    return out.astype(np.uint8)


def _legend_html(lo: float, hi: float, title: str, note: str) -> str:
    stops = ", ".join(f"rgb({int(r)},{int(g)},{int(b)}) {100 * p:.0f}%" for p, r, g, b in COLORMAP)
    return (
        f'<div style="font-size:12px;margin:2px 0 6px 0">{title}'
        f'<div style="height:12px;border-radius:3px;background:linear-gradient(to right, {stops})">'
        f'</div><div style="display:flex;justify-content:space-between">'
        f"<span>{lo:.3g}</span><span>{(lo + hi) / 2:.3g}</span><span>{hi:.3g}</span></div>"
        f"{note}</div>")


def attach(app: Any, **kwargs: Any) -> Playback:
    """Playback controls for an :class:`explorer.app.Explorer`: the cursor on its torque and
    acceleration plots; a click in 3D selects the element in its plot dropdowns and opens
    its parameter folder in the tab that clicked."""
    from .app import reveal_folder, run_in_pages

    view = app.view

    def select(name: str, client: Any = None) -> None:
        for dropdown in (view.element, view.body):
            if name in tuple(dropdown.options) and dropdown.value != name:
                dropdown.value = name  # fires the panel's own re-render
        title = app.parameters.folder_title(name)
        if client is not None and title is not None:
            reveal_folder(client, title)

    return Playback(app.server.gui, app.scene,
                    time_plots=(view.torque_plot, view.acceleration_plot),
                    plot_lock=getattr(view, "_lock", None), select=select,
                    page_script=lambda source: run_in_pages(app.server, source), **kwargs)
