"""Plot builders, decimation, summary table, parameter controls and exports: pure
functions tested on a tiny fake Result, without a server or a browser."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from explorer import export, plots, summary
from explorer.decimate import min_max
from explorer.parameters import groups, make_control, nice_ceil, nice_step

from solver.result import GearSummary, Stats  # the fake result returns the real types

ASSETS = Path(__file__).resolve().parent.parent / "assets"



class FakeResult:
    """The part of ``solver.Result`` the explorer uses."""

    def __init__(self, n: int = 20001, dt: float = 1e-4, spike_at: int | None = 12345,
                 freq: float = 50.0) -> None:
        self.output_step = dt
        self.t = np.arange(n) * dt
        torque = 1000.0 + 200.0 * np.sin(2 * np.pi * freq * self.t)
        if spike_at is not None:
            torque[spike_at] = 5000.0  # one-sample tooth impact
        self._signals = {
            "mesh2.torque": torque,
            "shaft.torque": 0.5 * torque,
            "wheel.acceleration": np.cos(2 * np.pi * 7.0 * self.t),
        }

    def names(self):
        return list(self._signals)

    def __getitem__(self, name):
        return self._signals[name]

    def envelope(self, name):
        y = self._signals[name]
        if name != "mesh2.torque":
            raise KeyError(name)
        return y - 1.0, y + 1.0

    def stats(self, name):
        y = self._signals[name]
        return Stats(float(y.max()), float(y.min()), float(y.mean()), float(np.sqrt(np.mean(y**2))))

    def gear_summary(self, name):
        return GearSummary(impacts=3, time_out_of_contact=0.125)


# -- decimation ------------------------------------------------------------------------


def test_min_max_keeps_a_one_sample_peak_and_bounds_points():
    x = np.linspace(0, 1, 100_000)
    y = np.sin(40 * x)
    y[54321] = 9.0
    y[777] = -9.0
    xd, yd = min_max(x, y, buckets=500)
    assert xd.size <= 1000
    assert yd.max() == 9.0 and yd.min() == -9.0
    assert np.all(np.diff(xd) >= 0), "points stay in time order"
    assert x[54321] in xd


def test_min_max_short_input_unchanged():
    x = np.arange(10.0)
    xd, yd = min_max(x, x**2, buckets=100)
    assert np.array_equal(xd, x) and np.array_equal(yd, x**2)


def test_min_max_uses_envelope_extremes():
    x = np.linspace(0, 1, 10_000)
    y = np.zeros_like(x)
    lo, hi = y.copy(), y.copy()
    hi[5000] = 3.0  # peak between output samples, only in the envelope
    lo[100] = -2.0
    xd, yd = min_max(x, y, buckets=200, envelope=(lo, hi))
    assert yd.max() == 3.0 and yd.min() == -2.0
    xs, ys = min_max(x[:50], y[:50], buckets=200, envelope=(lo[:50], hi[:50]))
    assert xs.size == 100  # short input: lo/hi pairs


def test_min_max_rejects_bad_input():
    with pytest.raises(ValueError, match="differ in length"):
        min_max(np.arange(3.0), np.arange(4.0))


# -- figures ---------------------------------------------------------------------------


def _trace_sizes(fig):
    return [len(tr.x) for tr in fig.data]


def test_torque_figure_is_small_plain_scatter_with_peak():
    r = FakeResult()
    fig = plots.torque_figure(r, "mesh2", duration=3.0)
    assert [tr.type for tr in fig.data] == ["scatter"]
    assert max(_trace_sizes(fig)) <= 2000
    assert max(fig.data[0].y) == pytest.approx(5001.0), "the envelope's impact peak is kept"
    assert list(fig.layout.xaxis.range) == [0.0, 3.0]
    assert "mesh2" in fig.layout.title.text
    json.loads(fig.to_json())


def test_template_is_none():
    fig = plots.torque_figure(FakeResult(), "mesh2")
    template = json.loads(fig.to_json())["layout"]["template"]
    assert "layout" not in template, "template='none': no default styling to serialise"


def test_baseline_overlay_adds_a_trace_under_the_current_one():
    r, base = FakeResult(), FakeResult(spike_at=None)
    for fig in (plots.torque_figure(r, "mesh2", baseline=base),
                plots.spectrum_figure(r, "mesh2", baseline=base),
                plots.acceleration_figure(r, "wheel", baseline=base)):
        assert [tr.name for tr in fig.data] == ["baseline", "current"]
        assert fig.layout.showlegend
        assert all(n <= 2000 for n in _trace_sizes(fig))


def test_spectrum_peak_at_signal_frequency_and_modes_marked():
    r = FakeResult(spike_at=None, freq=50.0)
    fig = plots.spectrum_figure(r, "mesh2", natural_frequencies=[13.9, 98.7, float("nan")])
    tr = fig.data[0]
    f_peak = tr.x[int(np.argmax(tr.y))]
    assert f_peak == pytest.approx(50.0, abs=0.2)
    assert max(tr.y) == pytest.approx(200.0, rel=0.05), "amplitude in N m"
    assert fig.layout.yaxis.type == "log"
    assert [s.x0 for s in fig.layout.shapes] == [13.9, 98.7]
    lin = plots.spectrum_figure(r, "mesh2", log_amplitude=False)
    assert lin.layout.yaxis.type in (None, "linear", "-")
    assert "Hz" in fig.layout.xaxis.title.text


def test_hann_spectrum_amplitude():
    dt = 1e-3
    t = np.arange(4000) * dt
    f, a = plots.hann_spectrum(3.0 * np.sin(2 * np.pi * 125 * t), dt)
    assert f[np.argmax(a)] == pytest.approx(125.0, abs=0.3)
    assert a.max() == pytest.approx(3.0, rel=0.05)


def test_acceleration_figure_without_envelope():
    fig = plots.acceleration_figure(FakeResult(), "wheel", duration=2.0)
    assert fig.data[0].type == "scatter" and len(fig.data[0].x) <= 2000
    assert "rad/s" in fig.layout.title.text


def test_partial_result_plots():
    fig = plots.torque_figure(FakeResult(n=3, spike_at=None), "mesh2", duration=10.0)
    assert len(fig.data[0].x) == 6  # 3 samples as lo/hi envelope pairs
    assert list(fig.layout.xaxis.range) == [0.0, 10.0]


# -- summary ---------------------------------------------------------------------------


def test_torque_row_peak_rms_dynamic_factor_and_gear_numbers():
    r = FakeResult()
    row = summary.torque_row(r, "mesh2", is_gear=True)
    y = r["mesh2.torque"]
    assert row.peak == pytest.approx(5000.0)
    assert row.rms == pytest.approx(np.sqrt(np.mean(y**2)))
    assert row.dynamic_factor == pytest.approx(5000.0 / y.mean())
    assert (row.impacts, row.out_of_contact) == (3, 0.125)
    text = summary.result_markdown([row], [row])
    assert "| mesh2 | 5000 |" in text and "12.5 %" in text and "baseline peak" in text


def test_dynamic_factor_nan_for_zero_mean():
    class Zero(FakeResult):
        def stats(self, name):
            return Stats(1.0, -1.0, 0.0, 0.7)

    row = summary.torque_row(Zero(), "shaft", is_gear=False)
    assert math.isnan(row.dynamic_factor) and row.impacts is None
    assert "–" in summary.result_markdown([row])


# -- with the real model (presets) -----------------------------------------------------


@pytest.fixture(scope="module")
def locomotive():
    solver = pytest.importorskip("solver")
    try:
        return solver.load(ASSETS / "locomotive.toml")
    except (AttributeError, ImportError, FileNotFoundError) as exc:
        pytest.skip(f"no locomotive preset yet: {exc}")


def test_driveline_summary(locomotive):
    assert summary.default_torque_element(locomotive) == "mesh2"
    assert summary.total_ratio(locomotive) == pytest.approx(
        (0.19170 / 0.08645) * (0.21613 / 0.09867), rel=1e-9)
    text = summary.driveline_markdown(locomotive, [13.9, 98.7])
    assert "10 bodies" in text and "2 gears" in text and "13.9" in text and "4.86" in text
    assert "not available" in summary.driveline_markdown(locomotive, ())


def test_parameter_controls_from_specs(locomotive):
    gs = groups(locomotive)
    titles = [g.title for g in gs]
    assert titles[0] == "run" and "gear mesh2" in titles and "motor motor_rotor_motor" in titles
    controls = {c.path: c for g in gs for c in g.controls}
    b = controls["mesh2.backlash"]
    assert b.label == "backlash [mm]" and b.widget == "slider"
    assert b.min == 0.0 and b.min <= b.value <= b.max and b.value == pytest.approx(0.35)
    assert b.to_si(0.35) == pytest.approx(0.35e-3)
    assert "clearance" in b.hint and ">= 0" in b.hint
    v = controls["mesh2.stiffness_variation"]
    assert v.max == pytest.approx(0.99)
    d = controls["simulation.duration"]
    assert d.widget == "number" and d.min is None and d.value == 10.0
    speed = controls["motor_rotor_motor.base_speed"]
    assert speed.label.endswith("[rpm]") and speed.value == pytest.approx(150 * 60 / (2 * math.pi), rel=1e-5)
    inertia = controls["motor_rotor.inertia"]
    assert inertia.min > 0, "min_exclusive: the slider cannot reach 0"
    for c in controls.values():
        if c.widget == "slider":
            assert c.min <= c.value <= c.max and c.step > 0, c


def test_nice_numbers():
    assert nice_step(3.0) == 0.01
    assert nice_ceil(0.9) == 1.0 and nice_ceil(1.05) == 2.0 and nice_ceil(2.2) == 2.5
    c = make_control.__name__
    assert c == "make_control"


# -- export ----------------------------------------------------------------------------


def test_exports_fallbacks_csv_npz_html():
    r = FakeResult(n=100, spike_at=None)
    name, data = export.result_csv(r, "loco motive")
    assert name == "loco_motive.csv"
    head = data.decode().splitlines()[0]
    assert head == "t,mesh2.torque,shaft.torque,wheel.acceleration"
    name, data = export.result_npz(r, "x")
    z = np.load(io.BytesIO(data))
    assert np.array_equal(z["mesh2.torque"], r["mesh2.torque"])
    name, data = export.plots_html([plots.torque_figure(r, "mesh2"),
                                    plots.acceleration_figure(r, "wheel")], "loco plots")
    page = data.decode()
    assert name == "loco_plots.html" and page.count("Plotly.newPlot") == 2
    assert "<script" in page and len(data) > 1_000_000, "plotly.js inlined: works offline"


def test_driveline_without_torque_element_gets_placeholder_figures():
    # a driveline under construction in the editor: one body, no shaft or spring yet
    import viser

    import solver
    from explorer.views import PlotPanel, Shown

    d = solver.loads('name = "one"\n[[bodies]]\nname = "b"\ninertia = 1.0\n')
    r = solver.simulate(d, duration=0.01)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        panel = PlotPanel(server.gui, lambda: None)
        panel.select_driveline(d)
        torque, spectrum, acceleration = panel.figures(
            Shown(driveline=d, result=r, generation=1, complete=True))
        assert torque.layout.annotations[0].text == "no shaft or spring yet"
        assert spectrum.layout.annotations[0].text == "no shaft or spring yet"
        assert "b: angular acceleration" in acceleration.layout.title.text
    finally:
        server.stop()


def test_plot_data_is_sent_as_float32():
    fig = plots.torque_figure(FakeResult(), "mesh2", duration=3.0)
    data = json.loads(fig.to_json())["data"][0]
    assert data["x"]["dtype"] == "f4" and data["y"]["dtype"] == "f4"
    assert max(fig.data[0].y) == pytest.approx(5001.0)
    big = plots._wire(np.array([0.0, 1e300]))
    assert big.dtype == np.float64, "values float32 cannot hold stay float64"


# -- the plot panel: what is drawn, in which order ------------------------------------------


class RecordingHandle:
    """Stands in for a plot handle: records every figure assigned to it."""

    def __init__(self, name: str, log: list) -> None:
        self.name, self._log, self._figure = name, log, None

    @property
    def figure(self):
        return self._figure

    @figure.setter
    def figure(self, fig):
        self._figure = fig
        self._log.append((self.name, dict(fig.layout.meta or {})))


@pytest.fixture(scope="module")
def loco_results():
    """A short locomotive run: two partial results and the complete one."""
    solver = pytest.importorskip("solver")
    d = solver.load(ASSETS / "locomotive.toml").with_changes({"simulation.duration": 0.2})
    run = solver.Run(d)
    run.advance(0.05)
    first = run.result()
    run.advance(0.05)
    second = run.result()
    run.advance()
    return d, first, second, run.result()


@pytest.fixture()
def panel(loco_results):
    import viser

    from explorer.views import PlotPanel

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    asked = []

    def frequencies_of(driveline):
        asked.append(list(log))  # what had been sent when the frequencies were needed
        return (13.9, 98.7)

    log: list = []
    p = PlotPanel(server.gui, lambda: None, flush=lambda: log.append(("flush", {})),
                  frequencies_of=frequencies_of)
    p.attach_table(server.gui.add_markdown(""))
    p.select_driveline(loco_results[0])
    p.torque_plot = RecordingHandle("torque", log)
    p.acceleration_plot = RecordingHandle("acceleration", log)
    p.spectrum_plot = RecordingHandle("spectrum", log)
    p.log, p.asked = log, asked
    yield p
    server.stop()


def _publish(show):
    show()
    return True


def test_first_partial_of_a_change_draws_the_torque_alone(panel, loco_results):
    d, first, second, _ = loco_results
    assert panel.update(_publish, driveline=d, result=first, complete=False, generation=1)
    assert panel.log == [("torque", {"generation": 1, "complete": False,
                                     "t_end": pytest.approx(float(first.t[-1]))}),
                         ("flush", {})], "the torque plot alone, sent at once"
    assert panel.rest_pending and panel.shown.result is first
    panel.log.clear()
    panel.update(_publish, plots="rest")
    assert [name for name, _ in panel.log] == ["acceleration", "spectrum"]
    assert not panel.rest_pending
    panel.log.clear()
    panel.update(_publish, result=second, complete=False, generation=1)
    # same generation: torque and acceleration; the spectrum waits for SPECTRUM_INTERVAL
    assert [name for name, _ in panel.log] == ["torque", "acceleration"]


def test_complete_result_torque_first_in_its_own_message_then_the_rest(panel, loco_results):
    d, first, _, full = loco_results
    panel.update(_publish, driveline=d, result=first, complete=False, generation=1)
    panel.log.clear()
    assert panel.update(_publish, result=full, complete=True, generation=1, frequencies=None)
    assert [name for name, _ in panel.log] == ["torque", "flush", "acceleration", "spectrum"]
    assert panel.asked == [panel.log[:3]], "natural frequencies computed after the torque went out"
    assert panel.shown.frequencies == (13.9, 98.7)
    assert "peak" in panel.table.content


def test_a_late_partial_never_replaces_a_longer_or_complete_result(panel, loco_results):
    d, first, second, full = loco_results
    panel.update(_publish, driveline=d, result=second, complete=False, generation=3)
    panel.log.clear()
    assert not panel.update(_publish, result=first, complete=False, generation=3)
    assert panel.log == [] and panel.shown.result is second
    panel.update(_publish, result=full, complete=True, generation=3)
    panel.log.clear()
    assert not panel.update(_publish, result=second, complete=False, generation=3)
    assert panel.log == [] and panel.shown.complete
    # a newer generation is always drawn
    assert panel.update(_publish, result=first, complete=False, generation=4)
    assert panel.shown.generation == 4


def test_a_superseded_result_is_not_drawn(panel, loco_results):
    d, first, _, _ = loco_results
    assert not panel.update(lambda show: False, driveline=d, result=first, complete=False,
                            generation=7)
    assert panel.log == [] and panel.shown.generation != 7
