"""The plot panel: what to plot (element, body, log amplitude), the three plots, the table.

:class:`PlotPanel` owns its widgets and turns a displayed result into figures
(:mod:`explorer.plots`) and the summary table (:mod:`explorer.summary`). It never
simulates. :meth:`PlotPanel.render` may be called from the worker thread (final results),
the explorer's ``plots`` thread (partial results) and viser's callback threads; a lock
keeps one render at a time so the figures on screen always match one (result, selection)
pair.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import plotly.graph_objects as go
import viser

from . import plots, summary

PLOT_BUCKETS = 500
"""Pixel buckets per trace: the plot area is about 490 px wide; <= 1000 points a trace."""
SPECTRUM_INTERVAL = 2.0
"""Least wall time between two spectrum updates of a run in progress [s] (the FFT of a
growing signal is the costliest figure; the first and the final result always update it)."""
PLOT_ASPECT = 0.5
"""Height / width of each plot in the panel (viser sizes plots as height = width * aspect)."""


@dataclass
class Shown:
    """What the plots currently show.

    Attributes:
        driveline: the driveline the result belongs to.
        result: the current result (partial while running).
        baseline: the pinned result, or None.
        baseline_label: what the baseline is ("pinned", "without backlash").
        frequencies: natural frequencies [Hz] of `driveline`, possibly empty; None: not
            known yet, asked from the panel's `frequencies_of` when the spectrum is built
            (after the torque plot has gone out).
        complete: the result covers the whole run.
        generation: the worker generation of `result` (0: none); written into every
            figure's ``layout.meta`` so tests and the latency benchmark can tell, in the
            page, which request a plot shows.
    """

    driveline: Any = None
    result: Any = None
    baseline: Any = None
    baseline_label: str = ""
    frequencies: Sequence[float] | None = field(default_factory=tuple)
    complete: bool = False
    generation: int = 0


def _t_end(result: Any) -> float:
    t = getattr(result, "t", None)
    return float(t[-1]) if t is not None and len(t) else 0.0


def _older(new: Shown, old: Shown) -> bool:
    """`new` (same generation as `old`) is a partial result shorter than the one shown,
    or the complete one is shown already: displaying it would step back."""
    if new.result is None or old.result is None or new.result is old.result:
        return False
    if new.complete:
        return False
    return old.complete or _t_end(new.result) < _t_end(old.result)


class PlotPanel:
    """Selection widgets, plots and summary table; built inside the current container.

    Args:
        gui: ``server.gui``.
        on_selection: called after the user changed what is plotted (re-render).
        flush: sends queued messages now (``server.flush``); called after the first
            figure of a new generation so the browser draws it before the others arrive.
        frequencies_of: ``driveline -> natural frequencies [Hz]`` for a shown result whose
            frequencies are None (not computed yet).
    """

    def __init__(self, gui: viser.GuiApi, on_selection: Callable[[], None],
                 flush: Callable[[], None] | None = None,
                 frequencies_of: Callable[[Any], Sequence[float]] | None = None) -> None:
        self._gui = gui
        self._flush = flush or (lambda: None)
        self._frequencies_of = frequencies_of
        self._lock = threading.RLock()
        self.shown = Shown()
        self.element = gui.add_dropdown("torque of", ("—",), hint="element whose torque is plotted")
        self.body = gui.add_dropdown("acceleration of", ("—",),
                                     hint="body whose angular acceleration is plotted")
        self.log_amplitude = gui.add_checkbox("log amplitude", True,
                                              hint="logarithmic amplitude axis of the spectrum")
        self.torque_plot = gui.add_plotly(plots.empty_figure("torque"), aspect=PLOT_ASPECT)
        self.spectrum_plot = gui.add_plotly(plots.empty_figure("spectrum"), aspect=PLOT_ASPECT)
        self.acceleration_plot = gui.add_plotly(plots.empty_figure("angular acceleration"),
                                                aspect=PLOT_ASPECT)
        self._quiet = 0
        self._spectrum_sent = 0.0
        self._spectrum_generation = -1
        self.rest_pending = False
        """The last render drew the torque plot only: the others are still to be sent."""
        for h in (self.element, self.body, self.log_amplitude):
            h.on_update(lambda _ev: None if self._quiet else on_selection())

    def attach_table(self, table: Any) -> None:
        """The markdown handle that shows the summary table (lives in another tab)."""
        self.table = table

    def select_driveline(self, driveline: Any) -> None:
        """Fill the dropdowns for `driveline` and pick the defaults (second gear stage)."""
        elements = summary.torque_elements(driveline) or ["—"]
        bodies = summary.moving_bodies(driveline) or ["—"]
        default = summary.default_torque_element(driveline) or elements[0]
        edge = next((e for e in driveline.edges() if e.name == default), None)
        body = edge.to if edge is not None and edge.to in bodies else bodies[0]
        with self._lock:
            self._quiet += 1
            try:
                self.element.options = elements
                self.element.value = default
                self.body.options = bodies
                self.body.value = body
            finally:
                self._quiet -= 1

    def _builders(self, s: Shown) -> list[tuple[Any, Callable[[], go.Figure]]]:
        """(plot handle, figure builder) in the order they are sent: the torque first."""
        if s.result is None:
            return [(self.torque_plot, lambda: plots.empty_figure("torque")),
                    (self.acceleration_plot, lambda: plots.empty_figure("angular acceleration")),
                    (self.spectrum_plot, lambda: plots.empty_figure("spectrum"))]
        duration = s.driveline.simulation.duration
        element, body = self.element.value, self.body.value
        log = bool(self.log_amplitude.value)
        t_end = float(s.result.t[-1]) if len(s.result.t) else 0.0
        meta = {"generation": s.generation, "complete": s.complete, "t_end": t_end}
        # a driveline under construction may have no torque element or no moving body yet
        if f"{element}.torque" in s.result:
            torque = lambda: plots.torque_figure(  # noqa: E731
                s.result, element, baseline=s.baseline, duration=duration,
                buckets=PLOT_BUCKETS, meta=meta)
            spectrum = lambda: plots.spectrum_figure(  # noqa: E731
                s.result, element, baseline=s.baseline, log_amplitude=log,
                natural_frequencies=self._resolve_frequencies(s), buckets=PLOT_BUCKETS,
                meta=meta)
        else:
            torque = lambda: plots.empty_figure("torque", "no shaft or spring yet")  # noqa: E731
            spectrum = lambda: plots.empty_figure("spectrum", "no shaft or spring yet")  # noqa: E731
        if f"{body}.acceleration" in s.result:
            acceleration = lambda: plots.acceleration_figure(  # noqa: E731
                s.result, body, baseline=s.baseline, duration=duration,
                buckets=PLOT_BUCKETS, meta=meta)
        else:
            acceleration = lambda: plots.empty_figure("angular acceleration", "no moving body")  # noqa: E731
        return [(self.torque_plot, torque), (self.acceleration_plot, acceleration),
                (self.spectrum_plot, spectrum)]

    def _resolve_frequencies(self, s: Shown) -> Sequence[float]:
        """The natural frequencies of `s`, computed now if not known yet (kept in `s`)."""
        if s.frequencies is None:
            try:
                s.frequencies = (tuple(self._frequencies_of(s.driveline))
                                 if self._frequencies_of else ())
            except Exception:
                s.frequencies = ()
        return s.frequencies

    def figures(self, shown: Shown | None = None) -> list[go.Figure]:
        """The figures (torque, spectrum, acceleration) for `shown` (default: what is on
        screen) and the current selection."""
        torque, acceleration, spectrum = (build() for _, build in self._builders(shown or self.shown))
        return [torque, spectrum, acceleration]

    def render(self, shown: Shown, publish: Callable[[Callable[[], None]], bool] | None = None,
               plots: str = "auto") -> bool:
        """Build the figures for `shown` and put them on screen, one by one.

        The torque plot is built and sent first (it is what the user watches after a
        change), in a message of its own (``flush``) when the generation is new or the
        result complete. The first partial result of a new generation draws the torque
        plot only (``plots="auto"``): the page then draws it alone instead of three plots
        at once; the caller sends the others shortly after (``plots="rest"``, see
        :attr:`rest_pending`), and every later result draws all of them. While a run is in
        progress the spectrum is refreshed at most every :data:`SPECTRUM_INTERVAL` (always
        when it shows another generation, and for the final result).

        A partial result never replaces a longer or complete one of the same generation
        (a late partial from another thread is dropped).

        Args:
            shown: what to display.
            publish: ``publish(show) -> bool`` runs ``show`` only if the result is still
                current (``SolverWorker.publish_if_current`` bound to a generation); None
                shows unconditionally and redraws every plot (a user action).
            plots: "auto" (as above), "all", or "rest" (every plot but the torque).

        Returns:
            whether the first figure was displayed.
        """
        publish_all = publish is None  # a user action (selection, baseline): redraw everything
        publish = publish or (lambda show: (show(), True)[1])
        with self._lock:
            new_generation = shown.generation != self.shown.generation
            if not publish_all and not new_generation and _older(shown, self.shown):
                return False
            if plots == "auto":
                plots = "torque" if (new_generation and not shown.complete
                                     and not publish_all) else "all"
            now = time.monotonic()
            builders = self._builders(shown)
            if plots == "torque":
                builders = builders[:1]
            elif plots == "rest":
                builders = builders[1:]
            for i, (handle, build) in enumerate(builders):
                first = i == 0 and plots != "rest"
                if not publish(lambda: None):  # superseded: do not build stale figures
                    return i > 0
                if handle is self.spectrum_plot and shown.result is not None:
                    if not (shown.complete or publish_all
                            or self._spectrum_generation != shown.generation
                            or now - self._spectrum_sent >= SPECTRUM_INTERVAL):
                        continue
                    self._spectrum_sent = now
                    self._spectrum_generation = shown.generation
                fig = build()

                def show(handle=handle, fig=fig, first=first) -> None:
                    if first:
                        self.shown = shown
                    handle.figure = fig

                if not publish(show):
                    return i > 0
                if first and (new_generation or shown.complete):
                    self._flush()  # the torque plot in a message of its own
            self.rest_pending = plots == "torque" and shown.result is not None
            if shown.complete and shown.result is not None and getattr(self, "table", None):
                rows = summary.torque_rows(shown.result, shown.driveline)
                base = (summary.torque_rows(shown.baseline, shown.driveline)
                        if shown.baseline is not None else None)
                label = f"\n\nbaseline: {shown.baseline_label}" if shown.baseline is not None else ""
                text = summary.result_markdown(rows, base) + label
                publish(lambda: setattr(self.table, "content", text))
            return True

    def update(self, publish: Callable[[Callable[[], None]], bool] | None = None,
               plots: str = "auto", **changes: Any) -> bool:
        """Render what is shown with some fields of :class:`Shown` replaced.

        The replacement happens under the panel lock, so a baseline pinned from one thread
        and a partial result published from another never overwrite each other.
        """
        with self._lock:
            return self.render(dataclasses.replace(self.shown, **changes), publish, plots)

    def rerender(self) -> None:
        """Render what is shown again (after a selection change)."""
        self.update()
