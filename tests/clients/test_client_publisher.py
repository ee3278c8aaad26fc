"""The fixed-rate publisher: 40 Hz on absolute deadlines (no drift), consecutive sequence numbers,
sampling instants on the monotonic clock, a stall skipped (counted) instead of a burst."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from chronos_py.clients.gui.publisher import FixedRatePublisher


def test_publishes_40hz_with_consecutive_seq_and_no_drift():
    got = []
    with FixedRatePublisher(lambda t: t * 1e-12, lambda s, t, x: got.append((s, t, x)), rate_hz=40.0):
        time.sleep(1.6)
    seq = np.array([g[0] for g in got])
    t = np.array([g[1] for g in got], dtype=np.int64)
    assert seq[0] == 0 and np.all(np.diff(seq) == 1)
    # Rate from the sampling instants: (n - 1) intervals over the span.
    rate = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)
    assert rate == pytest.approx(40.0, rel=0.01)
    # Absolute deadlines: sample k is at t0 + k * 25 ms (+ wake-up lateness), never accumulating:
    # the lateness of the second half is not larger than that of the first (lower quantiles: the
    # wake-ups the machine's load did not delay). A relative sleep would add ~0.1-1 ms per sample.
    k = np.arange(len(t))
    lateness = (t - t[0]) - k * 25_000_000
    half = len(t) // 2
    drift = np.percentile(lateness[half:], 20) - np.percentile(lateness[:half], 20)
    assert abs(drift) < 3_000_000, lateness
    assert all(g[2] == pytest.approx(g[1] * 1e-12) for g in got)  # x sampled at the instant sent


def _stalling_send(got, at_seq, stall_s):
    def send(s, t, x):
        got.append(t)
        if s == at_seq:
            time.sleep(stall_s)
    return send


def test_a_short_stall_is_caught_up_so_the_rate_stays_exact():
    got = []
    with FixedRatePublisher(lambda t: 0.0, _stalling_send(got, 3, 0.06), rate_hz=40.0) as pub:
        time.sleep(1.0)
        t_stop = time.monotonic_ns()
    assert pub.missed == 0
    # Every 25 ms deadline from the first sample to the stop got its sample (catch-up, no loss).
    expected = (t_stop - got[0]) // 25_000_000 + 1
    assert abs(len(got) - expected) <= 1


def test_a_long_stall_is_skipped_and_counted_not_burst():
    got = []
    with FixedRatePublisher(lambda t: 0.0, _stalling_send(got, 3, 0.2), rate_hz=40.0, max_catchup=4) as pub:
        time.sleep(0.7)
    assert pub.missed >= 4  # 8 periods lost, beyond the 4 caught up
    t = np.array(got)
    after = t[4:]  # the samples after the stall
    # No burst: within the first 50 ms after the stall at most 2 samples + the one due.
    assert np.sum(after < after[0] + 50_000_000) <= 3
    assert pub.sent == len(got)


def test_send_errors_are_counted_and_publishing_goes_on():
    calls = []

    def send(s, t, x):
        calls.append(s)
        if len(calls) % 2 == 0:
            raise ConnectionError("router gone")

    with FixedRatePublisher(lambda t: 0.0, send, rate_hz=100.0) as pub:
        time.sleep(0.2)
    assert pub.send_errors >= 5 and isinstance(pub.last_error, ConnectionError)
    assert len(calls) >= 10
    # A failed send does not consume a sequence number: what the receiver sees stays consecutive.
    assert pub.seq == pub.sent and sorted(set(calls)) == list(range(pub.seq + (len(calls) % 2 == 0)))
    with pytest.raises(ValueError):
        FixedRatePublisher(lambda t: 0.0, send, rate_hz=0)


def test_grid_phase_locks_onto_the_server_tick():
    """With ``align`` (the client's PLL on view arrivals), samples go out ``lead`` before the tick."""
    from chronos_py.clients.synth import VIEW_DELAY_NS, align_correction

    period, lead = 25_000_000, 3_000_000
    v0 = time.monotonic_ns() + 11_000_000  # the "server's" tick grid, some arbitrary phase
    last_view = [0]
    stop = threading.Event()

    def views():  # a view arrives VIEW_DELAY after each tick
        k = 0
        while not stop.is_set():
            t = v0 + k * period + VIEW_DELAY_NS
            dt = t - time.monotonic_ns()
            if dt > 0:
                time.sleep(dt * 1e-9)
            last_view[0] = t
            k += 1

    th = threading.Thread(target=views, daemon=True)
    th.start()
    got = []
    align = lambda d: align_correction(d, last_view[0], period, lead) if last_view[0] else 0  # noqa: E731
    with FixedRatePublisher(lambda t: 0.0, lambda s, t, x: got.append(t), rate_hz=40.0, align=align) as pub:
        time.sleep(1.5)
    stop.set()
    th.join()
    t = np.array(got[-20:])
    err = ((t - (v0 - lead)) + period // 2) % period - period // 2  # phase error, ns, wrapped
    assert np.median(np.abs(err)) < 2_500_000, err
    rate = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)
    assert rate == pytest.approx(40.0, rel=0.01)
    assert abs(pub.total_shift_ns) <= period
