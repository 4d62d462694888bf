"""The background solver: one thread, the latest request wins.

GUI callbacks (viser runs plain ``def`` callbacks on a 32-thread pool) never simulate:
they call :meth:`SolverWorker.post`, which only stores the request and wakes the worker.
The worker thread takes the newest request, runs it in chunks of simulated time
(``solver.Run.advance``) and, at every chunk boundary, stops if a newer request has been
posted. Results are handed to a :class:`Sink` together with the request's *generation*;
:meth:`SolverWorker.publish_if_current` lets the sink display them atomically with respect
to :meth:`post`, so a stale result is never displayed.

A request is a *job*: one or more runs in order, each with a tag ("current",
"baseline"), so a pinned "without backlash" baseline and the current run are computed by
the same single thread. Finished runs are cached by driveline (drivelines are frozen,
hashable dataclasses), so asking again for a driveline already computed costs nothing.

:class:`LatestOnly` is the same "newest wins" idea for the work that follows a result
(drawing partial results, the 3D scene): a thread with a one-item mailbox.
"""

from __future__ import annotations

import collections
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence


@dataclass(frozen=True)
class RunSpec:
    """One simulation of a job.

    Attributes:
        tag: what it is for ("current", "baseline").
        driveline: what to simulate.
        label: free text for the display ("without backlash").
    """

    tag: str
    driveline: Any
    label: str = ""


@dataclass(frozen=True)
class Job:
    """What the GUI asked for: runs in order, under one generation number."""

    generation: int
    runs: tuple[RunSpec, ...]


class Sink(Protocol):
    """Where the worker sends what it computes (called from the worker thread)."""

    def partial(self, generation: int, run: RunSpec, result: Any, fraction: float) -> None:
        """A partial result of `run`; `fraction` of the whole job done (0..1)."""

    def finished(self, generation: int, run: RunSpec, result: Any) -> None:
        """`run` is complete."""

    def failed(self, generation: int, run: RunSpec | None, error: BaseException) -> None:
        """`run` raised (None: the worker itself failed); the job is abandoned."""

    def idle(self, generation: int) -> None:
        """The job of `generation` is over (done, failed or superseded)."""


@dataclass
class Chunking:
    """How a run is cut into chunks of simulated time, and when partial results go out.

    Attributes:
        first: simulated time of the first chunk [s] when the speed of the solver on this
            driveline is not known yet; once it is, the first chunk is sized to take
            `first_wall` (it decides how soon the first plot appears after a change).
        first_wall: wall time of the first chunk [s].
        largest: simulated time of the longest chunk [s].
        target_wall: wall time a chunk should take [s]; chunks after the first are sized
            from the measured speed so a newer request waits at most about this long.
        second_publish: wall time from the first partial result (after the first chunk,
            a sliver of the run) to the second [s], which shows a good part of it.
        publish_interval: least wall time between two partial results [s] after the
            second one. Each one rebuilds and sends the
            plots and the browser redraws them: a page busy redrawing answers the next
            slider move late, and takes CPU from the solver on a small machine (every
            0.5 s cost about a quarter of a core in headless Chromium, every 1 s half
            that).
        final_soon: no partial result (after the first) when the run is expected to end
            within this wall time [s]: the complete result follows at once, and a page
            still drawing the partial one would show it later.
    """

    first: float = 0.03
    first_wall: float = 0.008
    largest: float = 0.25
    target_wall: float = 0.008
    second_publish: float = 0.25
    publish_interval: float = 1.0
    final_soon: float = 0.25


def _duration_of(run: Any, driveline: Any) -> float:
    for obj, attr in ((run, "duration"), (getattr(driveline, "simulation", None), "duration")):
        value = getattr(obj, attr, None)
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    return 1.0


class SolverWorker:
    """One background thread running the latest :class:`Job`.

    Args:
        make_run: ``driveline -> run`` with ``run.advance(dt)``, ``run.done``,
            ``run.time`` [s] and ``run.result()`` (``solver.Run``).
        sink: receives partial and final results and errors.
        chunking: chunk sizes and publishing rate.
        cache_size: finished results kept, by driveline.
    """

    def __init__(
        self,
        make_run: Callable[[Any], Any],
        sink: Sink,
        *,
        chunking: Chunking | None = None,
        cache_size: int = 4,
        name: str = "solver-worker",
    ) -> None:
        self._make_run = make_run
        self._sink = sink
        self.chunking = chunking or Chunking()
        self._cache: collections.OrderedDict[Any, Any] = collections.OrderedDict()
        self._cache_size = cache_size
        self._speed: dict[str, float] = {}
        """Simulated seconds per wall second, by driveline name (changes keep the name)."""
        self._cv = threading.Condition(threading.Lock())
        self._generation = 0
        self._pending: Job | None = None
        self._busy = False
        self._stopping = False
        self.runs_started = 0
        """Number of runs actually simulated (cache hits excluded); for tests."""
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    # -- called from any thread -----------------------------------------------------------
    def post(self, runs: Sequence[RunSpec]) -> int:
        """Ask for `runs`; cancels whatever is running at its next chunk boundary.

        Returns:
            the generation number of this request.
        """
        with self._cv:
            self._generation += 1
            self._pending = Job(self._generation, tuple(runs))
            self._cv.notify_all()
            return self._generation

    @property
    def generation(self) -> int:
        """Generation of the newest request."""
        with self._cv:
            return self._generation

    def is_current(self, generation: int) -> bool:
        with self._cv:
            return generation == self._generation

    def publish_if_current(self, generation: int, show: Callable[[], None]) -> bool:
        """Run ``show()`` only if `generation` is still the newest request.

        :meth:`post` waits while ``show`` runs, so nothing newer can be requested between
        the check and the display. Keep ``show`` short (assign prepared figures).
        """
        with self._cv:
            if generation != self._generation:
                return False
            show()
            return True

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until no job is pending or running (for tests and start-up)."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while self._busy or self._pending is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
            return True

    def cached(self, driveline: Any) -> Any | None:
        """The finished result for `driveline`, if computed recently."""
        with self._cv:
            return self._cache.get(driveline)

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread (the running job is cancelled at its next chunk)."""
        with self._cv:
            self._stopping = True
            self._cv.notify_all()
        self._thread.join(timeout)

    # -- the worker thread -------------------------------------------------------------------
    def _superseded(self) -> bool:
        with self._cv:
            return self._pending is not None or self._stopping

    def _loop(self) -> None:
        while True:
            with self._cv:
                while self._pending is None and not self._stopping:
                    self._busy = False
                    self._cv.notify_all()
                    self._cv.wait()
                if self._stopping:
                    self._busy = False
                    self._cv.notify_all()
                    return
                job, self._pending = self._pending, None
                self._busy = True
            try:
                self._run_job(job)
            except BaseException as exc:  # a bug in a sink must not kill the worker
                traceback.print_exc()
                try:
                    self._sink.failed(job.generation, None, exc)
                except BaseException:
                    traceback.print_exc()
            finally:
                try:
                    self._sink.idle(job.generation)
                except BaseException:
                    traceback.print_exc()

    def _run_job(self, job: Job) -> None:
        n = len(job.runs)
        for i, spec in enumerate(job.runs):
            if self._superseded():
                return
            hit = self.cached(spec.driveline)
            if hit is not None:
                self._sink.finished(job.generation, spec, hit)
                continue
            try:
                result = self._simulate(job, spec, i, n)
            except BaseException as exc:
                self._sink.failed(job.generation, spec, exc)
                return
            if result is None:  # superseded
                return
            with self._cv:
                self._cache[spec.driveline] = result
                while len(self._cache) > self._cache_size:
                    self._cache.popitem(last=False)
            self._sink.finished(job.generation, spec, result)

    def _simulate(self, job: Job, spec: RunSpec, index: int, count: int) -> Any | None:
        """Run one driveline in chunks; None if a newer request arrived."""
        c = self.chunking
        run = self._make_run(spec.driveline)
        self.runs_started += 1
        duration = _duration_of(run, spec.driveline)
        key = str(getattr(spec.driveline, "name", ""))
        speed = self._speed.get(key)
        step = c.first if speed is None else min(c.largest, speed * c.first_wall)
        published = 0
        last_publish = 0.0
        while not run.done:
            t0 = time.perf_counter()
            sim0 = run.time
            run.advance(step)
            wall = time.perf_counter() - t0
            if self._superseded():
                return None
            simulated = run.time - sim0
            if simulated > 0 and wall > 0:
                speed = simulated / wall if speed is None else 0.5 * (speed + simulated / wall)
                self._speed[key] = speed
                step = min(c.largest, speed * c.target_wall)
            if run.done:
                break
            now = time.perf_counter()
            if published == 0:
                due = True
            else:
                wait = c.second_publish if published == 1 else c.publish_interval
                left = (duration - run.time) / speed if speed else float("inf")
                due = now - last_publish >= wait and left > c.final_soon
            if due:
                published += 1
                last_publish = now
                fraction = (index + min(run.time / duration, 1.0)) / count
                self._sink.partial(job.generation, spec, run.result(), fraction)
        return run.result()


class LatestOnly:
    """A background thread that calls ``fn(item)`` for the newest item submitted.

    For work that follows a result but must not hold up the next one (the 3D scene of a
    complete run): :meth:`submit` never waits; an item waits `delay` seconds first and is
    dropped when a newer one is submitted meanwhile, so a burst of results costs one call.
    ``fn`` itself checks whether its item is still worth doing (its generation is still
    the newest). Exceptions in ``fn`` are printed; the thread keeps going.
    """

    def __init__(self, fn: Callable[[Any], None], *, delay: float = 0.0,
                 name: str = "latest-only") -> None:
        self._fn = fn
        self.delay = delay
        self._cv = threading.Condition(threading.Lock())
        self._item: Any = None
        self._has_item = False
        self._due = 0.0
        self._busy = False
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, item: Any, delay: float | None = None, *, replace: bool = True) -> None:
        """Replace what is waiting by `item`, due in `delay` s (default: the thread's).

        With ``replace=False`` an item already waiting is kept and `item` dropped.
        """
        with self._cv:
            if self._has_item and not replace:
                return
            self._item, self._has_item = item, True
            self._due = time.monotonic() + (self.delay if delay is None else delay)
            self._cv.notify_all()

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until nothing is waiting or running."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while self._busy or self._has_item:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
            return True

    def stop(self, timeout: float = 5.0) -> None:
        with self._cv:
            self._stopping = True
            self._cv.notify_all()
        self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            with self._cv:
                while not self._stopping:
                    if self._has_item:
                        left = self._due - time.monotonic()
                        if left <= 0:
                            break
                        self._cv.wait(left)
                    else:
                        self._busy = False
                        self._cv.notify_all()
                        self._cv.wait()
                if self._stopping:
                    self._busy = False
                    self._cv.notify_all()
                    return
                item, self._item, self._has_item = self._item, None, False
                self._busy = True
            try:
                self._fn(item)
            except BaseException:
                traceback.print_exc()
