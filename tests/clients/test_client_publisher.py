"""The fixed-rate publisher: 40 Hz on absolute deadlines (no drift), consecutive sequence numbers,
sampling instants on the monotonic clock, a stall skipped (counted) instead of a burst.

The pacing logic runs on a fake clock (``SleeplessClock``): whenever the publisher reads it, the
time has jumped to the deadline it is waiting for, plus a scripted wake-up lateness, as if its
thread had slept exactly that long; a "stall" in ``send`` moves the clock on. So these tests need
no real sleeps and every count is exact. One test runs on the real monotonic clock."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from chronos_py.clients.gui.publisher import FixedRatePublisher

P = 25_000_000  # 40 Hz


class SleeplessClock:
    """A monotonic clock (ns) that never makes the publisher wait: read while the publisher is
    ahead of its next deadline, it returns that deadline plus ``lateness()`` (the wake-up delay of
    a real sleep); otherwise (behind, after a stall) it returns the current time unchanged."""

    def __init__(self, period_ns: int, start_ns: int = 10**12, lateness=lambda: 0):
        self.now, self.period, self.lateness = start_ns, period_ns, lateness
        self.pub: FixedRatePublisher | None = None
        self._first = True

    def __call__(self) -> int:
        if self._first:  # the publisher's start: its first deadline is one period later
            self._first = False
            return self.now
        due = self.pub.next_deadline_ns or 0
        if due == 0:
            due = self.first_deadline
        if self.now < due:
            self.now = due + int(self.lateness())
        return self.now

    def attach(self, pub: FixedRatePublisher) -> FixedRatePublisher:
        self.pub, self.first_deadline = pub, self.now + pub.period_ns
        return pub

    def advance(self, ns: int) -> None:
        self.now += int(ns)


def run_until(pub: FixedRatePublisher, done: threading.Event, timeout: float = 10.0) -> None:
    with pub:
        assert done.wait(timeout), "the publisher did not send the samples asked for"


def recorder(n: int, clock: SleeplessClock | None = None, stall_at: int | None = None, stall_ns: int = 0):
    """``send`` that records (seq, t_ns, x) and sets ``done`` after ``n`` samples; at seq
    ``stall_at`` it stalls for ``stall_ns`` of fake time."""
    got, done = [], threading.Event()

    def send(s, t, x):
        if len(got) < n:
            got.append((s, t, x))
            if len(got) == n:
                done.set()
        if s == stall_at:
            clock.advance(stall_ns)
    return got, done, send


def test_absolute_deadlines_do_not_drift_with_wakeup_lateness():
    rng = np.random.default_rng(3)
    clock = SleeplessClock(P, lateness=lambda: rng.uniform(0, 2_000_000))  # woken 0-2 ms late
    got, done, send = recorder(400, clock)
    run_until(clock.attach(FixedRatePublisher(lambda t: t * 1e-12, send, rate_hz=40.0, clock_ns=clock)), done)
    seq = np.array([g[0] for g in got])
    t = np.array([g[1] for g in got], dtype=np.int64)
    assert seq[0] == 0 and np.all(np.diff(seq) == 1)
    # sample k is at t0 + k * 25 ms + that wake-up's lateness, never more: the lateness does not
    # accumulate (a relative sleep would be 400 x 1 ms = ~0.4 s behind by the end)
    k = np.arange(len(t))
    lateness = t - (clock.first_deadline + k * P)
    assert lateness.min() >= 0 and lateness.max() < 2_000_000, (lateness.min(), lateness.max())
    assert all(g[2] == pytest.approx(g[1] * 1e-12) for g in got)  # x sampled at the instant sent


def test_a_short_stall_is_caught_up_so_the_rate_stays_exact():
    clock = SleeplessClock(P)
    got, done, send = recorder(40, clock, stall_at=3, stall_ns=60_000_000)  # 2.4 periods
    pub = clock.attach(FixedRatePublisher(lambda t: 0.0, send, rate_hz=40.0, clock_ns=clock))
    run_until(pub, done)
    assert pub.missed == 0
    t = np.array([g[1] for g in got], dtype=np.int64)
    deadlines = clock.first_deadline + np.arange(len(t)) * P
    # every deadline got its sample, none before it: the two overrun ones back to back at the
    # stall's end, then on the grid again
    assert np.all(t >= deadlines)
    assert list(t[4:7]) == [deadlines[3] + 60_000_000] * 2 + [deadlines[6]]
    assert np.all(t[7:] == deadlines[7:])


def test_a_long_stall_is_skipped_and_counted_not_burst():
    clock = SleeplessClock(P)
    got, done, send = recorder(30, clock, stall_at=3, stall_ns=200_000_000)  # 8 periods
    pub = clock.attach(FixedRatePublisher(lambda t: 0.0, send, rate_hz=40.0, clock_ns=clock, max_catchup=4))
    run_until(pub, done)
    assert pub.missed == 7  # deadlines 4-10 passed during the stall: more than the 4 caught up
    t = np.array([g[1] for g in got], dtype=np.int64)
    seq = [g[0] for g in got]
    assert seq == list(range(len(seq)))  # skipped deadlines take no sequence number
    # no burst: the first sample after the stall goes out at its end (deadline 11), then one per
    # period on the grid
    assert t[4] == clock.first_deadline + 3 * P + 200_000_000 == clock.first_deadline + 11 * P
    assert np.all(t[5:] == clock.first_deadline + (np.arange(5, len(t)) + 7) * P)
    assert pub.sent >= len(got)


def test_send_errors_are_counted_and_publishing_goes_on():
    clock = SleeplessClock(10_000_000)
    calls, done = [], threading.Event()

    def send(s, t, x):
        calls.append(s)
        if len(calls) == 20:
            done.set()
        if len(calls) % 2 == 0:
            raise ConnectionError("router gone")

    pub = clock.attach(FixedRatePublisher(lambda t: 0.0, send, rate_hz=100.0, clock_ns=clock))
    run_until(pub, done)
    assert pub.send_errors >= 10 and isinstance(pub.last_error, ConnectionError)
    # A failed send does not consume a sequence number: what the receiver sees stays consecutive.
    assert calls[:20] == ([0] + [k for k in range(1, 11) for _ in (0, 1)])[:20]
    assert pub.seq == pub.sent
    with pytest.raises(ValueError):
        FixedRatePublisher(lambda t: 0.0, send, rate_hz=0)


def test_grid_phase_locks_onto_the_server_tick():
    """With ``align`` (the client's PLL on view arrivals), samples go out ``lead`` before the tick."""
    from chronos_py.clients.synth import VIEW_DELAY_NS, align_correction

    lead = 3_000_000
    clock = SleeplessClock(P)
    v0 = clock.now + 11_000_000  # the "server's" tick grid, some arbitrary phase

    def last_view() -> int:  # a view arrives VIEW_DELAY after each tick
        return v0 + ((clock.now - VIEW_DELAY_NS - v0) // P) * P + VIEW_DELAY_NS

    def align(d):
        return align_correction(d, last_view(), P, lead) if clock.now >= v0 + VIEW_DELAY_NS else 0

    got, done, send = recorder(120, clock)
    pub = clock.attach(FixedRatePublisher(lambda t: 0.0, send, rate_hz=40.0, clock_ns=clock, align=align))
    run_until(pub, done)
    t = np.array([g[1] for g in got[-20:]], dtype=np.int64)
    err = ((t - (v0 - lead)) + P // 2) % P - P // 2  # phase error, ns, wrapped
    assert np.abs(err).max() < 100_000, err  # locked: within 0.1 ms of lead before the tick
    err0 = ((got[0][1] - (v0 - lead)) + P // 2) % P - P // 2
    assert abs(err0) > 5_000_000  # it started far off
    assert np.abs(np.diff(t) - P).max() < 1_000  # locked, the rate is the server's
    assert abs(pub.total_shift_ns) <= P


@pytest.mark.xdist_group("realtime")
def test_publishes_40hz_on_the_real_clock():
    """The real wait path (Event.wait on the monotonic clock): 40 Hz within 2 % and no drift."""
    got = []
    with FixedRatePublisher(lambda t: t * 1e-12, lambda s, t, x: got.append((s, t, x)), rate_hz=40.0):
        time.sleep(1.6)
    seq = np.array([g[0] for g in got])
    t = np.array([g[1] for g in got], dtype=np.int64)
    assert seq[0] == 0 and np.all(np.diff(seq) == 1)
    # Rate from the sampling instants: (n - 1) intervals over the span.
    rate = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)
    assert rate == pytest.approx(40.0, rel=0.02)
    # Absolute deadlines: the lateness of the second half is not larger than that of the first
    # (lower quantiles: the wake-ups the machine's load did not delay).
    k = np.arange(len(t))
    lateness = (t - t[0]) - k * 25_000_000
    half = len(t) // 2
    drift = np.percentile(lateness[half:], 20) - np.percentile(lateness[:half], 20)
    assert abs(drift) < 3_000_000, lateness
