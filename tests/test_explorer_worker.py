"""The explorer's background solver, without a browser or the real kernel.

A fake run sleeps a little per chunk, so the tests control timing: latest request wins,
a newer request cancels a running one at its next chunk boundary, a stale result is never
published, an error reaches the sink and the worker keeps working.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import pytest

from explorer.worker import Chunking, RunSpec, SolverWorker


@dataclass(frozen=True)
class FakeDriveline:
    name: str
    duration: float = 1.0
    fail_at: float | None = None  # simulated time [s] where the run raises

    @property
    def simulation(self):
        return self


class FakeRun:
    """``solver.Run`` look-alike: `wall_per_second` wall seconds per simulated second."""

    wall_per_second = 0.05

    def __init__(self, driveline: FakeDriveline) -> None:
        self.driveline = driveline
        self.time = 0.0
        self.duration = driveline.duration
        self.chunks: list[float] = []

    @property
    def done(self) -> bool:
        return self.time >= self.duration - 1e-12

    def advance(self, seconds: float) -> None:
        seconds = min(seconds, self.duration - self.time)
        time.sleep(seconds * self.wall_per_second)
        self.chunks.append(seconds)
        if self.driveline.fail_at is not None and self.time + seconds >= self.driveline.fail_at:
            raise ValueError(f"diverged at t = {self.driveline.fail_at}")
        self.time += seconds

    def result(self):
        return ("result", self.driveline.name, round(self.time, 9))


class RecordingSink:
    """Collects what the worker sends; 'displays' only current generations."""

    def __init__(self) -> None:
        self.worker: SolverWorker | None = None
        self.events: list[tuple] = []
        self.displayed: list[tuple] = []
        self.lock = threading.Lock()
        self.idle_event = threading.Event()

    def _show(self, generation, what):
        assert self.worker is not None
        self.worker.publish_if_current(generation, lambda: self.displayed.append((generation, what)))

    def partial(self, generation, run, result, fraction):
        with self.lock:
            self.events.append(("partial", generation, run.tag, result, fraction))
        self._show(generation, result)

    def finished(self, generation, run, result):
        with self.lock:
            self.events.append(("finished", generation, run.tag, result))
        self._show(generation, result)

    def failed(self, generation, run, error):
        with self.lock:
            self.events.append(("failed", generation, run.tag if run else None, str(error)))

    def idle(self, generation):
        with self.lock:
            self.events.append(("idle", generation))
        self.idle_event.set()

    def of(self, kind):
        with self.lock:
            return [e for e in self.events if e[0] == kind]


@pytest.fixture()
def made():
    return []


@pytest.fixture()
def worker(made):
    sink = RecordingSink()

    def make_run(d):
        run = FakeRun(d)
        made.append(run)
        return run

    w = SolverWorker(make_run, sink, chunking=Chunking(first=0.05, first_wall=0.005, largest=0.1,
                                                     target_wall=0.005, second_publish=0.0,
                                                     publish_interval=0.0, final_soon=0.0))
    sink.worker = w
    yield w, sink
    w.stop()


def test_one_request_runs_to_the_end_and_publishes_partials(worker):
    w, sink = worker
    gen = w.post([RunSpec("current", FakeDriveline("a"))])
    assert w.wait_idle(5)
    finished = sink.of("finished")
    assert finished == [("finished", gen, "current", ("result", "a", 1.0))]
    partials = sink.of("partial")
    assert len(partials) >= 3, "partial results are published so plots fill in"
    fractions = [p[4] for p in partials]
    assert fractions == sorted(fractions) and 0 < fractions[0] < 1
    assert sink.displayed[-1] == (gen, ("result", "a", 1.0))


def test_first_chunk_is_small(worker, made):
    w, _ = worker
    w.post([RunSpec("current", FakeDriveline("a"))])
    assert w.wait_idle(5)
    assert made[0].chunks[0] == pytest.approx(0.05)


def test_first_chunk_sized_from_measured_speed(worker, made):
    w, _ = worker
    w.post([RunSpec("current", FakeDriveline("a"))])
    assert w.wait_idle(5)
    w.post([RunSpec("current", FakeDriveline("a", duration=0.9))])
    assert w.wait_idle(5)
    # 0.05 wall s per simulated s -> 20 sim s / s; first_wall 5 ms -> about 0.1 s simulated
    assert 0.02 < made[1].chunks[0] <= 0.1 + 1e-12


def test_latest_request_wins_and_burst_collapses(worker, made):
    w, sink = worker
    FakeRun.wall_per_second = 0.5  # 0.5 s wall per run of 1 s
    try:
        gens = [w.post([RunSpec("current", FakeDriveline(f"d{i}"))]) for i in range(20)]
        assert w.wait_idle(10)
    finally:
        FakeRun.wall_per_second = 0.05
    finished = sink.of("finished")
    assert [f[1] for f in finished] == [gens[-1]]
    assert finished[0][3][1] == "d19"
    assert len(made) <= 2, f"a burst of posts must not run every request ({len(made)} runs)"


def test_newer_request_cancels_running_one_at_chunk_boundary(worker, made):
    w, sink = worker
    FakeRun.wall_per_second = 1.0  # 1 s per simulated second: a long run
    try:
        w.post([RunSpec("current", FakeDriveline("slow", duration=5.0))])
        time.sleep(0.15)
        t0 = time.perf_counter()
        gen = w.post([RunSpec("current", FakeDriveline("fast", duration=0.05))])
        FakeRun.wall_per_second = 0.05
        assert w.wait_idle(5)
        elapsed = time.perf_counter() - t0
    finally:
        FakeRun.wall_per_second = 0.05
    slow = made[0]
    assert slow.time < 1.0, "the slow run was stopped long before its end"
    assert elapsed < 0.5
    assert [f[1:3] for f in sink.of("finished")] == [(gen, "current")]


def test_stale_result_is_never_displayed(worker):
    w, sink = worker
    FakeRun.wall_per_second = 0.3
    try:
        for i in range(5):
            w.post([RunSpec("current", FakeDriveline(f"d{i}"))])
            time.sleep(0.03)
        last = w.post([RunSpec("current", FakeDriveline("last"))])
        assert w.wait_idle(10)
    finally:
        FakeRun.wall_per_second = 0.05
    # every display happened while its generation was the newest, so after the last post
    # only 'last' may be displayed; displayed generations never go backwards
    gens = [g for g, _ in sink.displayed]
    assert gens == sorted(gens)
    assert sink.displayed[-1] == (last, ("result", "last", 1.0))


def test_publish_if_current_blocks_post_during_display(worker):
    w, _ = worker
    gen = w.post([])
    assert w.wait_idle(5)
    entered, release = threading.Event(), threading.Event()
    posted = []

    def slow_show():
        entered.set()
        release.wait(2)

    t = threading.Thread(target=lambda: w.publish_if_current(gen, slow_show))
    t.start()
    entered.wait(2)
    p = threading.Thread(target=lambda: posted.append(w.post([])))
    p.start()
    time.sleep(0.05)
    assert not posted, "post waits while a current result is being displayed"
    release.set()
    t.join(2)
    p.join(2)
    assert posted and not w.is_current(gen)


def test_error_reaches_sink_and_worker_keeps_working(worker):
    w, sink = worker
    bad = w.post([RunSpec("current", FakeDriveline("bad", fail_at=0.3))])
    assert w.wait_idle(5)
    assert sink.of("failed") == [("failed", bad, "current", "diverged at t = 0.3")]
    assert not [f for f in sink.of("finished") if f[1] == bad]
    good = w.post([RunSpec("current", FakeDriveline("good"))])
    assert w.wait_idle(5)
    assert sink.of("finished")[-1][1] == good


def test_error_in_constructor_is_reported(made):
    sink = RecordingSink()

    def make_run(d):
        raise RuntimeError("cannot assemble")

    w = SolverWorker(make_run, sink)
    sink.worker = w
    try:
        gen = w.post([RunSpec("current", FakeDriveline("x"))])
        assert w.wait_idle(5)
        assert sink.of("failed") == [("failed", gen, "current", "cannot assemble")]
    finally:
        w.stop()


def test_job_of_two_runs_and_cache(worker, made):
    w, sink = worker
    a, b = FakeDriveline("a"), FakeDriveline("b", duration=0.5)
    gen = w.post([RunSpec("current", a), RunSpec("baseline", b, "without backlash")])
    assert w.wait_idle(5)
    assert [f[2] for f in sink.of("finished") if f[1] == gen] == ["current", "baseline"]
    fractions = [p[4] for p in sink.of("partial") if p[1] == gen]
    assert max(fractions) <= 1.0 and any(f > 0.5 for f in fractions)
    n = len(made)
    gen2 = w.post([RunSpec("current", a), RunSpec("baseline", b)])
    assert w.wait_idle(5)
    assert len(made) == n, "both drivelines came from the cache"
    assert [f[2] for f in sink.of("finished") if f[1] == gen2] == ["current", "baseline"]


def test_sink_bug_does_not_kill_worker(made):
    class BadSink(RecordingSink):
        def finished(self, generation, run, result):
            raise RuntimeError("bug in the view")

    sink = BadSink()
    w = SolverWorker(FakeRun, sink)
    sink.worker = w
    try:
        w.post([RunSpec("current", FakeDriveline("a", duration=0.1))])
        assert w.wait_idle(5)
        assert sink.of("failed")[-1][3] == "bug in the view"
        w.post([RunSpec("current", FakeDriveline("b", duration=0.1))])
        assert w.wait_idle(5)
        assert sink.of("idle")[-1][1] == w.generation
    finally:
        w.stop()


def _timed_sink_worker(chunking):
    sink = RecordingSink()
    times = []
    original = sink.partial

    def partial(generation, run, result, fraction):
        times.append(time.perf_counter())
        original(generation, run, result, fraction)

    sink.partial = partial
    made = []

    def make_run(d):
        made.append(FakeRun(d))
        return made[-1]

    w = SolverWorker(make_run, sink, chunking=chunking)
    sink.worker = w
    return w, sink, times, made


def test_first_partial_after_the_first_chunk_then_at_most_every_interval():
    w, sink, times, made = _timed_sink_worker(Chunking(
        first=0.02, first_wall=0.005, largest=0.05, target_wall=0.005, second_publish=0.05,
        publish_interval=0.1, final_soon=0.0))
    FakeRun.wall_per_second = 0.5  # a run of 1 s takes 0.5 s
    try:
        w.post([RunSpec("current", FakeDriveline("a"))])
        assert w.wait_idle(5)
    finally:
        FakeRun.wall_per_second = 0.05
        w.stop()
    first = sink.of("partial")[0]
    assert first[3] == ("result", "a", pytest.approx(0.02)), "published right after chunk 1"
    assert len(times) >= 3, "partial results keep coming while the run goes on"
    assert times[1] - times[0] >= 0.05 - 1e-3, "the second one after second_publish"
    assert min(b - a for a, b in zip(times[1:], times[2:])) >= 0.1 - 1e-3


def test_no_partial_result_just_before_the_end():
    # the run should end within final_soon: only the first partial, then the final result
    w, sink, times, made = _timed_sink_worker(Chunking(
        first=0.02, first_wall=0.005, largest=0.05, target_wall=0.005, publish_interval=0.01,
        final_soon=10.0))
    FakeRun.wall_per_second = 0.2
    try:
        w.post([RunSpec("current", FakeDriveline("a"))])
        assert w.wait_idle(5)
    finally:
        FakeRun.wall_per_second = 0.05
        w.stop()
    assert len(sink.of("partial")) == 1
    assert len(made[0].chunks) > 5 and sink.of("finished")


def test_latest_only_runs_the_newest_item_after_its_delay():
    from explorer.worker import LatestOnly

    got = []
    lo = LatestOnly(lambda item: got.append((item, time.monotonic())), delay=0.1)
    try:
        t0 = time.monotonic()
        for i in range(5):
            lo.submit(i)
            time.sleep(0.01)
        assert lo.wait_idle(2)
        assert [g for g, _ in got] == [4], "a burst collapses to its newest item"
        assert got[0][1] - t0 >= 0.14, "the newest item waited its own delay"
        lo.submit("now", delay=0.0)
        assert lo.wait_idle(2) and got[-1][0] == "now"
        lo.submit("waiting")
        lo.submit("later", replace=False)  # does not push out what is waiting
        assert lo.wait_idle(2) and got[-1][0] == "waiting"
    finally:
        lo.stop()


def test_latest_only_survives_an_exception():
    from explorer.worker import LatestOnly

    got = []

    def fn(item):
        if item == "bad":
            raise RuntimeError("bug")
        got.append(item)

    lo = LatestOnly(fn)
    try:
        lo.submit("bad")
        assert lo.wait_idle(2)
        lo.submit("good")
        assert lo.wait_idle(2) and got == ["good"]
    finally:
        lo.stop()


# -- the worker inside the app (real solver, real viser server, no browser) ------------------

ASSETS = __import__("pathlib").Path(__file__).resolve().parent.parent / "assets"


class FakeClient:
    def __init__(self) -> None:
        self.notifications: list[tuple[str, str]] = []

    def add_notification(self, title, body, **kwargs):
        self.notifications.append((title, body))


@pytest.fixture()
def app():
    solver = pytest.importorskip("solver")
    try:
        solver.Run, solver.load  # noqa: B018
    except (ImportError, AttributeError) as exc:
        pytest.skip(f"solver not ready: {exc}")
    import viser

    from explorer.app import Explorer

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    client = FakeClient()
    server.get_clients = lambda: {1: client}
    try:
        a = Explorer(server, ASSETS / "two_disk_shaft.toml")
        a.client = client
        a._after_run.delay = 0.0  # the 3D scene at once (SCENE_DELAY is for moving sliders)
        assert a.wait_idle(120)
        yield a
        a.stop()
    finally:
        server.stop()


def test_app_first_result_and_summary(app):
    shown = app.view.shown
    assert shown.complete and shown.result is not None and shown.generation == app.worker.generation
    assert "element" in app.view.table.content and "peak" in app.view.table.content
    assert app.progress.value == 100.0
    assert "simulated, done after" in app.status.content


def test_app_invalid_value_is_notified_and_kept(app):
    before = app.driveline
    runs = app.worker.runs_started
    assert not app.set_parameter("simulation.duration", -1.0)
    assert app.driveline is before and app.changes["simulation.duration"] == -1.0
    assert app.client.notifications[-1][0] == "Invalid value"
    assert "duration" in app.client.notifications[-1][1]
    assert app.worker.wait_idle(5) and app.worker.runs_started == runs
    assert app.set_parameter("simulation.duration", 0.05)
    assert app.worker.wait_idle(60)
    assert app.view.shown.driveline.simulation.duration == 0.05


def test_app_simulation_error_keeps_previous_result(app, monkeypatch):
    import solver

    previous = app.view.shown.result

    def diverging(driveline):
        raise solver.SimulationError("the solution stopped being finite at t = 0.01 s")

    monkeypatch.setattr(app.worker, "_make_run", diverging)
    assert app.set_parameter("simulation.duration", 0.06)
    assert app.worker.wait_idle(10)
    assert app.client.notifications[-1] == (
        "Simulation failed", "SimulationError: the solution stopped being finite at t = 0.01 s")
    assert app.view.shown.result is previous, "the previous result stays on screen"
    assert "run failed" in app.status.content
    monkeypatch.setattr(app.worker, "_make_run", solver.Run)
    assert app.set_parameter("simulation.duration", 0.07)
    assert app.worker.wait_idle(60)
    assert app.view.shown.result is not previous and app.view.shown.complete


def test_app_pin_and_compare_without_backlash(app):
    assert app.load_preset("locomotive")
    assert app.set_parameter("simulation.duration", 0.02)
    assert app.worker.wait_idle(120)
    app.pin_baseline()
    assert app.view.shown.baseline is app.view.shown.result
    assert [tr.name for tr in app.view.figures()[0].data] == ["baseline", "current"]
    app.clear_baseline()
    assert app.view.shown.baseline is None
    app.compare_without_backlash()
    assert app.worker.wait_idle(120)
    shown = app.view.shown
    assert shown.baseline_label == "without backlash"
    assert [g.backlash for g in shown.baseline.driveline.gears] == [0.0, 0.0]
    assert [g.backlash for g in shown.result.driveline.gears] == [0.30e-3, 0.35e-3]
    assert "baseline peak" in app.view.table.content
    assert app.status.content.startswith("baseline (without backlash) 0.02 s simulated")


def test_app_sends_the_slider_key_script(app):
    assert app.slider_keys_script, "arrow keys on a slider must not also turn the 3D view"


def test_app_scene_takes_only_a_result_that_stays_newest(app, monkeypatch):
    shown = []
    monkeypatch.setattr(app.scene, "update", lambda result: shown.append(result))
    app._after_run.delay = 0.3
    assert app.set_parameter("simulation.duration", 0.02)
    assert app.worker.wait_idle(60)
    first = app.view.shown.result
    assert app.set_parameter("simulation.duration", 0.03)  # within the delay: supersedes
    assert app.wait_idle(60)
    assert shown == [app.view.shown.result] and shown[0] is not first
    assert shown[0].driveline.simulation.duration == 0.03


def test_app_partial_results_do_not_hold_up_the_solver(app, monkeypatch):
    # drawing a partial result takes long: the worker goes on computing meanwhile
    update = app.view.update
    slept = []

    def slow_update(*args, **kwargs):
        # the first plot of a change is drawn at once by the worker; the later ones are slow
        if kwargs.get("complete") is False and kwargs["generation"] == app.view.shown.generation:
            slept.append(kwargs["result"].t[-1])
            time.sleep(0.5)
        return update(*args, **kwargs)

    monkeypatch.setattr(app.view, "update", slow_update)
    monkeypatch.setattr(app.worker.chunking, "largest", 0.005)  # 10 chunks
    monkeypatch.setattr(app.worker.chunking, "second_publish", 0.0)  # a second partial
    monkeypatch.setattr(app.worker.chunking, "final_soon", 0.0)
    started = time.perf_counter()
    assert app.set_parameter("simulation.duration", 0.05)
    assert app.worker.wait_idle(60)
    worker_done = time.perf_counter() - started
    assert app.wait_idle(60)
    assert slept, "a later partial result was drawn (on the plots thread)"
    assert worker_done < 0.5, worker_done
    assert app.view.shown.complete and app.view.shown.driveline.simulation.duration == 0.05
    assert app.progress.value == 100.0 and "done after" in app.status.content


def test_big_arrays_from_fresh_pages_on_glibc():
    import platform

    from explorer.app import big_arrays_from_fresh_pages

    ok = big_arrays_from_fresh_pages()
    if platform.libc_ver()[0] == "glibc":
        assert ok, "mallopt(M_MMAP_THRESHOLD) is accepted by glibc"
