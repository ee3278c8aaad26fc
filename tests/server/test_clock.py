import time

import chronos_py.server.clock as clock
from chronos_py.server.clock import ClockStats, ServerClock, TickPacer


def test_ntp_offset_and_rtt():
    cs = ClockStats()
    # client clock = server + 1000 ns offset; 200 ns each way; client holds 50 ns
    t0 = 10_000
    t1 = t0 + 200 + 1000
    t2 = t1 + 50
    t3 = (t2 - 1000) + 200
    rtt, off, rmin, obest = cs.add(t0, t1, t2, t3)
    assert rtt == 400 and off == 1000 and rmin == 400 and obest == 1000
    # a slower asymmetric probe does not replace the best estimate
    rtt2, off2, rmin2, obest2 = cs.add(0, 5000 + 1000, 5050 + 0, 5050 - 1000 + 200)
    assert rtt2 > rtt and rmin2 == 400 and obest2 == 1000


def test_server_clock_monotonic_and_epoch():
    c = ServerClock()
    a, b = c.now_ns(), c.now_ns()
    assert b >= a and abs(a - time.time_ns()) < 10**9


class FakeTime:
    """``time`` for the pacer: ``sleep`` moves the clock on at once; every read of the clock
    advances it 10 us (what the pacer's final spin costs), so a spin ends."""

    def __init__(self):
        self.now = 10**12

    def monotonic_ns(self) -> int:
        self.now += 10_000
        return self.now

    def sleep(self, s: float) -> None:
        self.now += int(s * 1e9)


def test_pacer_absolute_deadlines_and_missed_counting(monkeypatch):
    fake = FakeTime()
    monkeypatch.setattr(clock, "time", fake)  # the pacer's module reads time.monotonic_ns / time.sleep
    p = TickPacer(200.0)
    ticks = [p.wait() for _ in range(5)]
    assert [t[0] for t in ticks] == [0, 1, 2, 3, 4]
    assert [t[1] for t in ticks] == [p.t0 + k * p.period_ns for k in range(5)]  # absolute grid
    assert all(0 <= t[2] < 50_000 for t in ticks)  # woken at the deadline (the spin's last reads)
    fake.sleep(0.03)  # processing overran six 5 ms periods: counted and skipped, not run in a burst
    k, d, late = p.wait()
    assert (k, p.missed) == (10, 5)  # deadlines 5-9 passed during the overrun; 10 just now: run late
    assert d == p.t0 + k * p.period_ns  # deadlines stay on the absolute grid (no drift)
    assert 0 <= late < p.period_ns
    assert p.wait()[:2] == (11, p.t0 + 11 * p.period_ns)  # and on it goes, one tick per period
