"""Tick pacing on the monotonic clock, the server clock, and per-participant clock offset / RTT.

Pure logic with the clock read passed in where it matters (the pacer sleeps; everything else
takes times as arguments).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np


class ServerClock:
    """Server time: Unix-epoch ns at start, advanced by the monotonic clock (never jumps)."""

    def __init__(self):
        self.mono0 = time.monotonic_ns()
        self.wall0 = time.time_ns()

    def now_ns(self) -> int:
        return self.wall0 + (time.monotonic_ns() - self.mono0)

    def to_server(self, mono_ns: int) -> int:
        return self.wall0 + (mono_ns - self.mono0)


class TickPacer:
    """Absolute deadlines t0 + k * period on ``time.monotonic_ns`` (no drift).

    ``wait()`` sleeps until the next deadline and returns (tick index k, deadline ns, lateness ns).
    When processing overran one or more deadlines, those ticks are *missed*: counted, skipped
    (never run in a burst), and the next future deadline is used.
    """

    def __init__(self, rate_hz: float, spin_ns: int = 200_000):
        self.period_ns = int(round(1e9 / rate_hz))
        self.t0 = time.monotonic_ns() + self.period_ns
        self.k = 0
        self.missed = 0
        self.spin_ns = spin_ns
        self.lateness = deque(maxlen=4096)

    def deadline(self, k: int) -> int:
        return self.t0 + k * self.period_ns

    def index_of(self, deadline_ns: int) -> int:
        """The tick index k of deadline ``t0 + k * period``."""
        return int(round((deadline_ns - self.t0) / self.period_ns))

    def upcoming(self) -> int:
        """The deadline the next ``wait()`` will sleep until (missed ones skipped), ns."""
        now = time.monotonic_ns()
        d = self.deadline(self.k)
        if now > d + self.period_ns:
            d = self.deadline(self.k + int((now - d) // self.period_ns))
        return d

    def sleep_until(self, t_ns: int, stop_event=None) -> bool:
        """Sleep until ``time.monotonic_ns() >= t_ns`` (the last ``spin_ns`` spun for precision);
        True if ``stop_event`` was set meanwhile."""
        while True:
            rem = t_ns - time.monotonic_ns()
            if rem <= 0:
                return False
            if rem > self.spin_ns:
                if stop_event is not None:
                    if stop_event.wait((rem - self.spin_ns) / 1e9):
                        return True
                else:
                    time.sleep((rem - self.spin_ns) / 1e9)

    def wait(self, stop_event=None) -> tuple[int, int, int]:
        now = time.monotonic_ns()
        d = self.deadline(self.k)
        if now > d + self.period_ns:  # overran: skip the deadlines that already passed
            behind = (now - d) // self.period_ns
            self.missed += int(behind)
            self.k += int(behind)
            d = self.deadline(self.k)
        self.sleep_until(d, stop_event)
        now = time.monotonic_ns()
        late = now - d
        self.lateness.append(late)
        k = self.k
        self.k += 1
        return k, d, late


@dataclass
class ClockStats:
    """Per-participant clock probes: RTT and offset (client - server), NTP-style.

    offset = ((t1 - t0) + (t2 - t3)) / 2, rtt = (t3 - t0) - (t2 - t1) with t0 ping sent (server),
    t1 ping received (client), t2 pong sent (client), t3 pong received (server). The best offset
    estimate is the one of the probe with the smallest RTT among the last ``window`` probes.
    """

    window: int = 20
    rtts: deque = field(default_factory=lambda: deque(maxlen=20))
    offsets: deque = field(default_factory=lambda: deque(maxlen=20))
    best_offset_ns: int | None = None  # of the probe with the smallest RTT in the window
    last_rtt_ns: int | None = None

    def add(self, t0: int, t1: int, t2: int, t3: int) -> tuple[int, int, int, int]:
        """Add one probe; (its RTT, its offset, the window's smallest RTT, that probe's offset)."""
        rtt = (t3 - t0) - (t2 - t1)
        off = ((t1 - t0) + (t2 - t3)) // 2
        self.rtts.append(rtt)
        self.offsets.append(off)
        i = int(np.argmin(self.rtts))
        self.best_offset_ns, self.last_rtt_ns = int(self.offsets[i]), int(rtt)
        return int(rtt), int(off), int(self.rtts[i]), int(self.offsets[i])
