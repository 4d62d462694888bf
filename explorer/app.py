"""The explorer application: one viser server, one shared session, one solver thread.

Every browser tab sees the same session (``server.gui`` is shared): the same driveline,
parameters, plots and baseline; a change made in one tab shows in all of them. Errors
are notified in every connected tab.

Threads:

* viser's callback pool runs the widget callbacks. They validate the change with
  ``Driveline.with_changes`` (cheap) and post a job to the worker; they never simulate.
  ``_edit_lock`` serialises edit + post so the latest posted job holds every change.
* the :class:`~explorer.worker.SolverWorker` thread runs the newest job in chunks (the
  kernel releases the GIL), draws the first plot of a change (the torque plot alone,
  right after the first chunk) and the complete result (torque plot first); it hands the
  other partial results to
* the ``plots`` thread, which draws them while the solver goes on (the acceleration and
  spectrum of a change :data:`REST_DELAY` after its torque plot), and
* the ``after-run`` thread, which gives a complete result to the 3D scene once it has
  stayed the newest for :data:`SCENE_DELAY` (the scene update is slow; not while sliders
  move).

Everything shown goes through ``SolverWorker.publish_if_current``: only while its
generation is still the newest.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import viser

import solver

from . import export, summary
from .editor_panel import EditorPanel
from .panels import ParameterPanel
from .playback import attach as attach_playback
from .scene import FAST_RENDER_JS, NO_EMPTY_BACKGROUND_JS, SOFTWARE_NOTICE_JS, DrivelineScene
from .views import PlotPanel
from .worker import Chunking, LatestOnly, RunSpec, SolverWorker

ASSETS = Path(__file__).resolve().parent.parent / "assets"
"""Directory of the preset driveline files."""
DEFAULT_PRESET = "locomotive"
PLOTS_PANEL_WIDTH = 560
CONTROL_PANEL_WIDTH = 380
REST_DELAY = 0.1
"""Seconds from the first torque plot of a change to the other plots (the page draws the
torque plot alone, then the rest)."""
SCENE_DELAY = 1.0
"""Seconds a complete result must stay the newest before the 3D scene takes it: the scene
update costs 0.1-0.3 s of Python (holding the GIL) and, for a changed driveline, a rebuild
of the 3D scene in the page (0.3-1 s of software WebGL): not while sliders are moving."""

SLIDER_KEYS_JS = """
if (!window.__wavetrainSliderKeys) {
  window.__wavetrainSliderKeys = true;
  const camera = new Set(["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight",
                          "KeyW", "KeyA", "KeyS", "KeyD", "KeyQ", "KeyE"]);
  document.documentElement.addEventListener("keydown", (e) => {
    const t = e.target;
    if (camera.has(e.code) && t && t.closest && t.closest('[role="slider"]')) e.stopPropagation();
  });
}
"""
"""Page script: a key pressed on a slider thumb stays with the slider.

viser's keyboard camera controls (arrows, WASD, QE on ``document``) skip only inputs,
text areas and selects; a Mantine slider thumb is a ``div role="slider"``, so every arrow
key that moves a slider also rotated the 3D view and made software WebGL render it for
about 0.7 s (back-to-back 50-200 ms frames), during which the new plot waited. React
has already handled the key at its root element when this listener (on ``<html>``, one
level below ``document``) stops it.
"""


def preset_files(directory: Path = ASSETS) -> dict[str, Path]:
    """Preset name (file stem) -> path, for every ``*.toml`` in `directory`, sorted."""
    return {p.stem: p for p in sorted(directory.glob("*.toml"))}


def natural_frequencies(driveline: Any) -> tuple[float, ...]:
    """Natural frequencies [Hz] from ``solver.modes`` (empty when modal analysis is absent
    or fails; rigid-body modes at 0 Hz dropped)."""
    try:
        freqs = solver.modes(driveline).frequencies
    except Exception:
        return ()
    return tuple(float(f) for f in freqs if math.isfinite(f) and f > 1e-6)


def run_in_pages(server: viser.ViserServer, source: str) -> bool:
    """Run a script in every page of `server`, now and in pages that connect later.

    viser has no public call for it; it sends plotly.js the same way (a persistent
    ``RunJavascriptMessage``, replayed to each new connection). Returns False (and does
    nothing) when that internal is not there.
    """
    try:
        from viser import _messages

        server.gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))
        return True
    except Exception:
        return False


REVEAL_JS = """
(() => {
  // open the folder titled %s inside the "Parameters" folder, and scroll it into view
  const title = %s;
  const own = (e, text) => Array.from(e.childNodes).some(
      n => n.nodeType === 3 && n.textContent.trim() === text);
  const heads = Array.from(document.querySelectorAll('.mantine-Paper-root'))
      .filter(e => e.style.cursor === 'pointer');
  const top = heads.find(e => own(e, 'Parameters'));
  const box = top && top.parentElement;
  const head = box && heads.find(e => box.contains(e) && own(e, title));
  if (!head) return;
  const content = head.nextElementSibling;
  if (!content || content.getAttribute('aria-hidden') === 'true') head.click();
  setTimeout(() => head.scrollIntoView({block: 'start'}), 250);  // after it opened
})();
"""


def reveal_folder(client: Any, title: str) -> bool:
    """Open the parameter folder `title` in `client`'s page and scroll to it (a one-off
    page script, like :func:`run_in_pages` but to one tab). False: not sent."""
    try:
        import json

        from viser import _messages

        src = REVEAL_JS % (json.dumps(title), json.dumps(title))
        client._websock_connection.queue_message(_messages.RunJavascriptMessage(source=src))
        return True
    except Exception:
        return False


def big_arrays_from_fresh_pages(threshold: int = 1 << 20) -> bool:
    """Make glibc's malloc take every block of `threshold` bytes or more from fresh,
    zero-filled pages of the OS (``mallopt(M_MMAP_THRESHOLD)``), for the whole process.

    glibc raises that threshold by itself after large blocks are freed (up to 32 MB), and
    then serves the next ``solver.Run``'s output arrays (tens of MB of ``np.zeros``) from
    its heap, which ``calloc`` must clear first: 10-60 ms inside the Run constructor, with
    the GIL held, on the path from a slider change to its first plot (measured in the
    latency benchmark; 2-4 ms with fresh pages, which the OS zero-fills only where the run
    writes). Returns False where it does not apply (not glibc).
    """
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(-3, int(threshold)))  # M_MMAP_THRESHOLD
    except (OSError, AttributeError):
        return False


def without_backlash(driveline: Any) -> Any:
    """The same driveline with every gear backlash set to 0."""
    changes = {f"{g.name}.backlash": 0.0 for g in driveline.gears}
    return driveline.with_changes(changes) if changes else driveline


@dataclass
class Options:
    """Start-up options.

    Attributes:
        envmap: show the environment map (off in e2e tests: software WebGL is slow).
        chunking: chunk sizes of the background solver.
    """

    envmap: bool = True
    chunking: Chunking | None = None


class Explorer:
    """The what-if explorer on a running viser server.

    Args:
        server: a started ``viser.ViserServer``.
        preset: path of the driveline file shown first.
        presets: preset name -> path for the dropdown (default: every ``assets/*.toml``).
    """

    def __init__(self, server: viser.ViserServer, preset: Path, *,
                 presets: dict[str, Path] | None = None, options: Options | None = None) -> None:
        self.server = server
        self.options = options or Options()
        big_arrays_from_fresh_pages()
        self.presets = dict(presets or preset_files())
        preset = Path(preset)
        if preset.stem not in self.presets or self.presets[preset.stem] != preset:
            self.presets[preset.stem] = preset
        self._edit_lock = threading.RLock()
        self._frequencies: dict[Any, tuple[float, ...]] = {}
        self.preset_name = ""
        self.base: Any = None
        """The driveline as loaded from its file."""
        self.changes: dict[str, float] = {}
        """User changes on top of :attr:`base` (``"mesh2.backlash": 0.0``), SI."""
        self.driveline: Any = None
        """The driveline currently asked for (base + changes, validated)."""
        self._baseline_wanted: tuple[str, Any] | None = None
        self._started: dict[int, float] = {}
        self.errors: list[str] = []
        """Every error message shown to the user (for tests)."""
        self._outcome: dict[int, str] = {}
        self.first_shown: dict[int, float] = {}
        """Generation -> seconds from its post to its first plot sent (for the benchmark)."""

        self._configure(server)
        self._build_gui(server.gui)
        self.scene = DrivelineScene(server.scene, server, envmap=self.options.envmap)
        self.playback = attach_playback(self)  # 3D animation controls (issue 6)
        self._plots = LatestOnly(self._show_partial, name="plots")
        """Draws partial results, so the solver thread goes on computing meanwhile."""
        self._ended = 0
        """Newest generation whose job is over (its progress is final)."""
        self._after_run = LatestOnly(self._after_complete, delay=SCENE_DELAY, name="after-run")
        """Off the worker thread: the 3D scene and the modal summary of a complete result."""
        self.worker = SolverWorker(solver.Run, self, chunking=self.options.chunking)
        self.load_preset(preset.stem)
        self.editor = EditorPanel(self, self.editor_folder)

    # -- construction --------------------------------------------------------------------
    def _configure(self, server: viser.ViserServer) -> None:
        server.request_share_url = lambda *a, **k: None  # never reach the share service
        server.gui.configure_theme(show_share_button=False, control_width="large",
                                   brand_color=(31, 95, 191))
        if not self.options.envmap:
            server.scene.configure_environment_map(None)
        self.slider_keys_script = run_in_pages(server, SLIDER_KEYS_JS)
        """Whether the slider-key script went out (False: this viser lacks the internal)."""
        run_in_pages(server, NO_EMPTY_BACKGROUND_JS)  # see explorer/scene.py
        run_in_pages(server, FAST_RENDER_JS)
        run_in_pages(server, SOFTWARE_NOTICE_JS)

    def _build_gui(self, gui: viser.GuiApi) -> None:
        gui.main_panel.dock_right()
        gui.main_panel.set_width(CONTROL_PANEL_WIDTH)
        self.preset_select = gui.add_dropdown("preset", tuple(self.presets),
                                              hint="driveline files in assets/")
        self.preset_select.on_update(self._on_preset)
        self.about = gui.add_markdown("")
        # never animated: the striped animation repaints the page at 60 Hz, about a
        # fifth of a core in software rendering, taken from the solver on a small machine
        self.progress = gui.add_progress_bar(0.0, animated=False)
        self.status = gui.add_markdown("starting…")
        self.pin_button = gui.add_button("Pin as baseline", icon=viser.Icon.PIN,
                                         hint="keep the current result and overlay it on every plot")
        self.compare_button = gui.add_button("Compare without backlash",
                                             icon=viser.Icon.ARROWS_DIFF,
                                             hint="run with every gear backlash = 0 as the baseline")
        self.clear_button = gui.add_button("Clear baseline", icon=viser.Icon.X, color="gray")
        self.pin_button.on_click(lambda ev: self.pin_baseline())
        self.compare_button.on_click(lambda ev: self.compare_without_backlash())
        self.clear_button.on_click(lambda ev: self.clear_baseline())
        self.parameters = ParameterPanel(gui, self._on_parameter)
        self.editor_folder = gui.add_folder("Edit driveline", expand_by_default=False)
        """Filled by :class:`~explorer.editor_panel.EditorPanel` once a driveline is loaded."""
        with gui.add_folder("Export", expand_by_default=False):
            for label, kind in (("Results as CSV", "csv"), ("Results as NPZ", "npz"),
                                ("Plots as HTML", "html")):
                b = gui.add_button(label, icon=viser.Icon.DOWNLOAD)
                b.on_click(lambda ev, kind=kind: self._on_export(kind, ev.client))

        self.plot_window = gui.add_panel()
        with self.plot_window.add_tab("Plots", viser.Icon.CHART_LINE):
            self.view = PlotPanel(gui, self._on_selection, flush=self.server.flush,
                                  frequencies_of=self._modes)
        with self.plot_window.add_tab("Summary", viser.Icon.TABLE):
            self.view.attach_table(gui.add_markdown("(no result yet)"))
        self.plot_window.dock_left()
        self.plot_window.set_width(PLOTS_PANEL_WIDTH)

    # -- user actions (viser callback threads) -----------------------------------------------
    def load_preset(self, name: str) -> bool:
        """Load preset `name`, rebuild the panels and start its run."""
        with self._edit_lock:
            try:
                base = solver.load(self.presets[name])
            except Exception as exc:
                self.notify("Cannot load preset", f"{name}: {exc}")
                return False
            self.base, self.changes, self.driveline = base, {}, base
            self.preset_name = name
            self._baseline_wanted = None
            if self.preset_select.value != name:
                self.preset_select.value = name
            self.about.content = summary.driveline_markdown(base, self._modes(base))
            self.view.select_driveline(base)
            self.view.update(driveline=base, result=None, baseline=None, complete=False,
                             frequencies=self._modes(base))
            self.parameters.show(base)
            self.scene.show(base)
            self._post()
            return True

    def set_driveline(self, driveline: Any) -> None:
        """Show and run `driveline` (built in the editor or loaded from a file).

        It becomes the base of the parameter sliders. When its elements are those of the
        current driveline, the plots and a pinned baseline stay until the new result
        arrives; otherwise the plot selection is reset and the baseline cleared, as for a
        preset. The 3D scene is redrawn either way.
        """
        with self._edit_lock:
            old = self.driveline
            self.base, self.changes, self.driveline = driveline, {}, driveline
            same = old is not None and ([(type(e), e.name) for e in old.elements()]
                                        == [(type(e), e.name) for e in driveline.elements()])
            self.about.content = summary.driveline_markdown(driveline, self._modes(driveline))
            if not same:
                self._baseline_wanted = None
                self.view.select_driveline(driveline)
                self.view.update(driveline=driveline, result=None, baseline=None, complete=False,
                                 frequencies=self._frequencies.get(driveline, ()))
            self.parameters.show(driveline)
            self.scene.show(driveline)
            self._post()

    def _on_preset(self, event: viser.GuiEvent) -> None:
        if event.target.value != self.preset_name:
            self.load_preset(event.target.value)

    def _on_parameter(self, path: str, value: float, client: Any) -> None:
        with self._edit_lock:
            if path not in self.parameters.controls:  # a widget of the previous preset
                return
            self.set_parameter(path, value)

    def set_parameter(self, path: str, value: float) -> bool:
        """Change one field (SI) and re-run; a refused value is notified, nothing else changes."""
        with self._edit_lock:
            self.changes[path] = value
            try:
                driveline = self.base.with_changes(self.changes)
            except Exception as exc:
                self.notify("Invalid value", str(exc))
                return False
            self.driveline = driveline
            self._post()
            return True

    def pin_baseline(self) -> None:
        """Keep what is on screen as the baseline of every plot."""
        shown = self.view.shown
        if shown.result is None:
            return
        self.view.update(baseline=shown.result, baseline_label="pinned")

    def compare_without_backlash(self) -> None:
        """Run the current driveline with all gear backlash = 0 as the baseline."""
        with self._edit_lock:
            try:
                reference = without_backlash(self.driveline)
            except Exception as exc:
                self.notify("Cannot compare", str(exc))
                return
            self._baseline_wanted = ("without backlash", reference)
            self._post()

    def clear_baseline(self) -> None:
        with self._edit_lock:
            self._baseline_wanted = None
        self.view.update(baseline=None, baseline_label="")

    def _on_selection(self) -> None:
        self.view.rerender()

    def _on_export(self, kind: str, client: Any) -> None:
        shown = self.view.shown
        if shown.result is None:
            self.notify("Nothing to export", "no result yet", color="yellow")
            return
        stem = shown.driveline.name
        if kind == "csv":
            name, data = export.result_csv(shown.result, stem)
        elif kind == "npz":
            name, data = export.result_npz(shown.result, stem)
        else:
            name, data = export.plots_html(self.view.figures(shown), f"{stem} plots")
        target = client if client is not None else self.server
        target.send_file_download(name, data)

    # -- jobs ---------------------------------------------------------------------------
    def _post(self) -> int:
        runs = [RunSpec("current", self.driveline)]
        if self._baseline_wanted is not None:
            label, driveline = self._baseline_wanted
            runs.append(RunSpec("baseline", driveline, label))
        posted = time.perf_counter()
        gen = self.worker.post(runs)
        self._started[gen] = posted
        return gen

    # -- Sink: called from the worker thread --------------------------------------------------
    def partial(self, generation: int, run: RunSpec, result: Any, fraction: float) -> None:
        item = (generation, run, result, fraction, "auto")
        if run.tag == "current" and generation != self.view.shown.generation:
            # the first plot of a change: drawn here at once (the torque plot alone, a few
            # ms), not after a wake-up of the plots thread on a busy machine
            self._show_partial(item)
        else:  # hand over and go on computing (the newest partial wins)
            self._plots.submit(item)

    def _show_partial(self, item: tuple[int, RunSpec, Any, float, str]) -> None:
        """Draw a partial result (thread ``plots``): the first one of a change draws the
        torque plot alone, the other plots follow :data:`REST_DELAY` later."""
        generation, run, result, fraction, plots = item
        if not self.worker.is_current(generation):
            return
        publish = lambda show: self.worker.publish_if_current(generation, show)  # noqa: E731
        if run.tag == "current":
            if plots == "rest":
                if self.view.rest_pending and self.view.shown.generation == generation:
                    self.view.update(publish, plots="rest")
                return
            if self.view.update(publish, driveline=run.driveline, result=result, complete=False,
                                generation=generation,
                                frequencies=self._frequencies.get(run.driveline, ())):
                self._mark_first_shown(generation)
                if self.view.rest_pending:  # unless a newer partial is already waiting
                    self._plots.submit((generation, run, result, fraction, "rest"),
                                       delay=REST_DELAY, replace=False)
        # not after the job is over (idle() set it to 100 %): checked under the worker lock
        self.worker.publish_if_current(
            generation, lambda: self._progress(fraction) if generation > self._ended else None)

    def finished(self, generation: int, run: RunSpec, result: Any) -> None:
        if not self.worker.is_current(generation):
            return
        publish = lambda show: self.worker.publish_if_current(generation, show)  # noqa: E731
        if run.tag == "current":
            # frequencies None when not known yet: computed after the torque plot is out
            freqs = self._frequencies.get(run.driveline)
            if self.view.update(publish, driveline=run.driveline, result=result, complete=True,
                                generation=generation, frequencies=freqs):
                self._mark_first_shown(generation)
                self._outcome[generation] = self._done_text(generation, run, "")
                # a preset or a driveline just loaded: no slider is moving, no need to wait
                delay = 0.0 if run.driveline is self.base else SCENE_DELAY
                self._after_run.submit((generation, run.driveline, result), delay=delay)
        elif run.tag == "baseline":
            if self.view.update(publish, baseline=result, baseline_label=run.label):
                self._outcome[generation] = self._done_text(
                    generation, run, f"baseline ({run.label}) ")
                with self._edit_lock:
                    if self._baseline_wanted and self._baseline_wanted[1] == run.driveline:
                        self._baseline_wanted = None

    def _after_complete(self, item: tuple[int, Any, Any]) -> None:
        """The slow part of showing a complete result (thread ``after-run``): the driveline
        summary with its natural frequencies, and the 3D scene (issue 6). Skipped when a
        newer request came meanwhile: its own result will be shown instead."""
        generation, driveline, result = item
        if not self.worker.is_current(generation):
            return
        text = summary.driveline_markdown(driveline, self._modes(driveline))
        if not self.worker.publish_if_current(generation,
                                              lambda: setattr(self.about, "content", text)):
            return
        self.scene.update(result)  # animate the new result in 3D

    def failed(self, generation: int, run: RunSpec | None, error: BaseException) -> None:
        if not self.worker.is_current(generation):
            return
        self.notify("Simulation failed", f"{type(error).__name__}: {error}")
        self._outcome[generation] = f"**run failed**, showing the previous result: {error}"

    def idle(self, generation: int) -> None:
        self._ended = max(self._ended, generation)
        text = self._outcome.pop(generation, None)

        def done() -> None:
            self.progress.value = 100.0
            if text is not None:
                self.status.content = text
        self.worker.publish_if_current(generation, done)
        for old in [g for g in list(self._outcome) if g < generation]:
            self._outcome.pop(old, None)
        for old in [g for g in list(self._started) if g < generation - 16]:
            self._started.pop(old, None)

    def _done_text(self, generation: int, run: RunSpec, what: str) -> str:
        wall = time.perf_counter() - self._started.get(generation, time.perf_counter())
        return f"{what}{run.driveline.simulation.duration:g} s simulated, done after {wall:.2f} s"

    def _mark_first_shown(self, generation: int) -> None:
        if generation not in self.first_shown and generation in self._started:
            self.first_shown[generation] = time.perf_counter() - self._started[generation]

    def _progress(self, fraction: float) -> None:
        self.progress.value = round(100.0 * fraction, 1)
        self.status.content = f"running… {100 * fraction:.0f} %"

    def _modes(self, driveline: Any) -> tuple[float, ...]:
        if driveline not in self._frequencies:
            self._frequencies[driveline] = natural_frequencies(driveline)
        return self._frequencies[driveline]

    # -- notifications ----------------------------------------------------------------------
    def notify(self, title: str, body: str, *, color: str = "red") -> None:
        """A notification in every connected browser tab."""
        self.errors.append(f"{title}: {body}")
        for client in self.server.get_clients().values():
            try:
                client.add_notification(title, body, color=color, auto_close_seconds=10.0)
            except Exception:
                pass

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Until the worker and the scene update of its last result are done (tests)."""
        deadline = time.monotonic() + timeout
        return (self.worker.wait_idle(timeout)
                and self._plots.wait_idle(max(deadline - time.monotonic(), 0.0))
                and self._after_run.wait_idle(max(deadline - time.monotonic(), 0.0)))

    def stop(self) -> None:
        self.playback.stop()
        self.worker.stop()
        self._plots.stop()
        self._after_run.stop()
