"""The tick thread: ticks on absolute deadlines (``clock.TickPacer``), each prepared a lead before
its deadline, both inside the quiet window (``realtime.QuietWindow``)."""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Callable

import numpy as np

from . import realtime as rt
from .clock import TickPacer

MIN_LEAD_MARGIN_NS = 200_000  # added to 1.5 x the slowest recent preparation


class TickThread:
    """Runs ``prepare(deadline)`` before each deadline (see :func:`preparation_lead_ns`; ``prep_ns``:
    the recent preparations' times) and ``tick(k, deadline)`` at it (monotonic ns), then
    ``done(k, start_ns)``; ``failed(message, k)`` when either raises (the session goes on).
    ``flush()`` after every tick and at the end (the tick's records)."""

    def __init__(self, pacer: TickPacer, window: rt.QuietWindow, min_lead_ns: int, prep_ns: deque, *,
                 prepare: Callable[[int], None], tick: Callable[[int, int], None],
                 done: Callable[[int, int], None], failed: Callable[[str, int], None],
                 flush: Callable[[], None], on_start: Callable[[], None], realtime: bool):
        self.pacer, self._window, self._min_lead_ns, self._prep_ns = pacer, window, min_lead_ns, prep_ns
        self._prepare, self._tick, self._done, self._failed = prepare, tick, done, failed
        self._flush, self._on_start, self._realtime = flush, on_start, realtime
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="chronos-tick", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout)

    def _run(self) -> None:
        if self._realtime:
            rt.use_fifo_for_tick()
        self._on_start()
        pacer, window, stop = self.pacer, self._window, self._stop
        try:
            while not stop.is_set():
                deadline = pacer.upcoming()
                lead = preparation_lead_ns(self._min_lead_ns, self._prep_ns, pacer.period_ns)
                if lead and time.monotonic_ns() < deadline - lead:
                    if pacer.sleep_until(deadline - lead, stop):
                        break
                    window.hold()  # the ingest holds still here too; what it stages after is patched in
                    try:
                        self._prepare(deadline)
                    except Exception:  # noqa: BLE001 - the tick prepares again
                        self._failed("preparing tick %d failed (further failures counted)", pacer.k)
                    finally:
                        window.release()
                k, deadline, _late = pacer.wait(stop)
                if stop.is_set():
                    break
                t0 = time.monotonic_ns()
                window.hold()
                try:
                    self._tick(k, deadline)
                except Exception:  # noqa: BLE001 - one bad tick must not end the session
                    self._failed("tick %d failed (further failures counted)", k)
                finally:
                    window.release()
                    self._flush()
                self._done(k, t0)
        finally:
            self._flush()  # records the tick thread put after its last tick (e.g. in on_tick)


def preparation_lead_ns(minimum_ns: int, recent_ns: deque, period_ns: float) -> int:
    """How long before a deadline the views are prepared: ``minimum_ns``, or more when the recent
    preparations took longer (1.5 x the slowest + 0.2 ms; at most a third of the period).
    0 when ``minimum_ns`` is 0 (everything at the deadline)."""
    if minimum_ns <= 0:
        return 0
    recent = max(recent_ns, default=0)
    return int(min(max(minimum_ns, 1.5 * recent + MIN_LEAD_MARGIN_NS), period_ns / 3))


class Handoff:
    """A one-item mailbox from an API thread to the tick thread: the tick :meth:`take` s what was
    :meth:`put`; the API thread may wait until it has."""

    def __init__(self):
        self._lock = threading.Lock()
        self._item = None

    @property
    def pending(self) -> bool:
        return self._item is not None

    def put(self, item) -> None:
        with self._lock:
            self._item = item

    def take(self):
        with self._lock:
            item, self._item = self._item, None
        return item

    def wait_taken(self, timeout_s: float, poll_s: float = 0.002) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            with self._lock:
                if self._item is None:
                    return True
            time.sleep(poll_s)
        return False


class SectionTrace:
    """Per-tick section times for benchmarks: :meth:`mark` at the end of each section, then
    :meth:`done` appends {section: ns} (and the preparation's time) to ``out``."""

    def __init__(self, out: deque, start_ns: int):
        self._out, self._start, self._marks = out, start_ns, []

    def mark(self, name: str) -> None:
        self._marks.append((name, time.monotonic_ns()))

    def done(self, prepare_ns: int) -> None:
        row, t = {"prepare": prepare_ns}, self._start
        for name, m in self._marks:
            row[name], t = m - t, m
        self._out.append(row)


class _NoTrace:
    def mark(self, name: str) -> None:
        pass

    def done(self, prepare_ns: int) -> None:
        pass


NO_TRACE = _NoTrace()


def timing_stats(pacer: TickPacer | None, proc_ns, views_ns, wait_ns) -> dict:
    """Percentiles (ns) of the tick's lateness, whole processing, processing to the last view, and
    of the samples' wait for their tick."""
    lat = np.asarray(pacer.lateness if pacer else [], float)
    proc, views, wait = (np.asarray(d, float) for d in (proc_ns, views_ns, wait_ns))

    def pct(a, q):
        return float(np.percentile(a, q)) if a.size else math.nan

    return {"missed_deadlines": pacer.missed if pacer else 0,
            "late_p50_ns": pct(lat, 50), "late_p99_ns": pct(lat, 99), "late_max_ns": pct(lat, 100),
            "proc_p50_ns": pct(proc, 50), "proc_p99_ns": pct(proc, 99),
            "views_p50_ns": pct(views, 50), "views_p99_ns": pct(views, 99),
            "wait_p50_ns": pct(wait, 50), "wait_p99_ns": pct(wait, 99)}
