"""Fixed-rate sampler/publisher, decoupled from the display's frame rate.

:class:`FixedRatePublisher` runs one thread that, at absolute deadlines ``t0 + k·period`` on the
monotonic clock (no drift: a late wake-up does not push the following deadlines back), reads the
input device and hands ``(seq, t_ns, x)`` to a send callable, ``t_ns`` being the real sampling
instant. A thread woken late (a loaded CPU) catches up on the deadlines it missed, sending them
back to back, so the long-run rate stays exactly the nominal one; after a stall longer than
``max_catchup`` periods the missed deadlines are skipped instead (counted in ``missed``), so a
stall never turns into a long burst. ``seq`` increases by exactly 1 per sample sent.

Optionally the grid is phase-locked to the server's tick: ``align(deadline_ns) -> shift_ns`` is
called once per period and the shift added to every later deadline (a first-order PLL on the
views' arrival, so a sample is sent a few ms before the tick that will carry it instead of waiting
0-25 ms for it). Locked, the rate is the server's 40 Hz; the shifts are bounded by the PLL's gain.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

__all__ = ["FixedRatePublisher", "PUBLISH_RATE_HZ"]

PUBLISH_RATE_HZ = 40.0


class FixedRatePublisher:
    """Call ``send(seq, t_ns, x)`` at ``rate_hz`` with ``x = sample(t_ns)``.

    ``t_ns`` is the sampling instant on ``clock_ns`` (default ``time.monotonic_ns``); ``seq``
    starts at ``first_seq``. ``send`` runs on the publisher thread and must not block for long;
    an exception in ``send`` is counted in ``send_errors`` (the last one kept in ``last_error``)
    and publishing goes on. Use as a context manager (``start`` / ``stop``).
    """

    def __init__(self, sample: Callable[[int], float], send: Callable[[int, int, float], None],
                 rate_hz: float = PUBLISH_RATE_HZ, clock_ns: Callable[[], int] = time.monotonic_ns,
                 first_seq: int = 0, max_catchup: int = 8,
                 align: Callable[[int], int] | None = None):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.period_ns = int(round(1e9 / rate_hz))
        self.max_catchup = int(max_catchup)
        self.align = align
        self.total_shift_ns = 0
        self.next_deadline_ns = 0  # the next sampling deadline (monotonic ns), for inspection
        self._sample, self._send, self._clock = sample, send, clock_ns
        self.seq = first_seq
        self.sent = 0
        self.missed = 0
        self.send_errors = 0
        self.last_error: BaseException | None = None
        self.max_lateness_ns = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> FixedRatePublisher:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="chronos-hand-publisher", daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout: float = 1.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def __enter__(self) -> FixedRatePublisher:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        period = self.period_ns
        deadline = self._clock() + period
        while not self._stop.is_set():
            now = self._clock()
            wait_ns = deadline - now
            if wait_ns > 0:
                # Event.wait returns early on stop(); sleep granularity is ~0.1 ms on Linux.
                if self._stop.wait(wait_ns * 1e-9):
                    break
                now = self._clock()
            late = now - deadline
            if late > self.max_catchup * period:
                skipped = late // period
                self.missed += int(skipped)
                deadline += int(skipped) * period
                late -= int(skipped) * period
            self.max_lateness_ns = max(self.max_lateness_ns, late)
            try:
                x = self._sample(now)
                self._send(self.seq, now, x)
                self.seq += 1
                self.sent += 1
            except Exception as err:  # keep publishing; the caller sees the count
                self.send_errors += 1
                self.last_error = err
            deadline += period
            if self.align is not None:
                try:
                    shift = int(self.align(deadline))
                except Exception as err:  # a faulty phase estimate must not stop publishing
                    shift, self.last_error = 0, err
                shift = max(-period // 2, min(period // 2, shift))
                deadline += shift
                self.total_shift_ns += shift
            self.next_deadline_ns = deadline
