import time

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


def test_pacer_absolute_deadlines_and_missed_counting():
    p = TickPacer(200.0)
    ks = [p.wait()[0] for _ in range(5)]
    assert ks == [0, 1, 2, 3, 4]
    time.sleep(0.03)  # overrun six 5 ms periods: they are counted and skipped, not run in a burst
    k, d, late = p.wait()
    assert p.missed >= 4 and k >= 9
    assert d == p.t0 + k * p.period_ns  # deadlines stay on the absolute grid (no drift)
