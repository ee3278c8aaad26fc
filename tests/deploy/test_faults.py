"""Fault tests with the real CLIs as processes: a client killed mid-trial, a slow consumer.

(The recording-folder faults are in test_secrets_preflight.py / test_protocol_faults.py, the
network cut in test_multihost.py.)
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from deploy_helpers import read_recording, start_server, start_synth, stop_all, wait_for_state

pytestmark = pytest.mark.integration


def _hands(rec) -> dict[int, list[tuple[int, int]]]:
    out: dict[int, list[tuple[int, int]]] = {}
    for m in rec["/hand"]:
        out.setdefault(m.message["participant"], []).append((m.message["seq"], m.log_time_ns))
    return out


def _contiguous(seqs: list[int]) -> bool:
    return seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_client_killed_mid_trial_presence_lost_within_1s_and_trial_goes_on(tmp_path):
    rec_dir = tmp_path / "rec"
    duration = 8.0
    procs = []
    try:
        server, ep = start_server(["--participants", "3", "--avatar", "none", "--countdown", "1",
                                   "--duration", str(duration), "--wait-timeout", "30",
                                   "--record", str(rec_dir), "--listen", "tcp/127.0.0.1:0",
                                   "--no-multicast-scouting"])
        procs.append(server)
        synths = {k: start_synth(k, ep) for k in (1, 2, 3)}
        procs += list(synths.values())
        wait_for_state(rec_dir, "trial", server)
        time.sleep(2.0)
        t_kill = time.time_ns()
        os.killpg(synths[2].pid, signal.SIGKILL)
        out, err = server.communicate(timeout=duration + 30)
        assert server.returncode == 0, err
    finally:
        stop_all(procs)
    rec = read_recording(next(rec_dir.glob("*.mcap")))

    lost = [m.log_time_ns for m in rec["/presence"]
            if m.message["participant"] == 2 and not m.message["present"]]
    assert lost, "participant 2's presence was never lost"
    latency_s = (lost[0] - t_kill) / 1e9
    print(f"presence lost {latency_s * 1e3:.1f} ms after SIGKILL")
    assert 0 <= latency_s < 1.0, f"presence lost {latency_s:.3f} s after the kill"

    trial = [m for m in rec["/phases"] if m.message["state"] == "trial"]
    t_first, t_last = trial[0].log_time_ns, trial[-1].log_time_ns
    assert abs((t_last - t_first) / 1e9 - duration) < 0.5           # the trial ran its full length
    after = [m.message for m in trial if m.log_time_ns > lost[0] + 100_000_000]
    assert after
    for ph in after:    # the others go on; 2 is no longer counted as fresh input
        assert {1, 3} <= set(ph["participants"])
        assert 2 not in ph["participants"] or not ph["fresh"][ph["participants"].index(2)]
    hands = _hands(rec)
    window_s = (t_last - lost[0]) / 1e9
    for pid in (1, 3):     # their samples keep arriving at 40 Hz after the kill
        n_after = sum(1 for _, t in hands[pid] if lost[0] < t <= t_last)
        assert n_after >= 0.8 * 40 * window_s, (pid, n_after, window_s)
    for pid in (1, 3):
        assert _contiguous([s for s, _ in hands[pid]]), f"participant {pid} lost samples"
    assert max(t for _, t in hands[2]) <= lost[0]


SLOW_CONSUMER = textwrap.dedent("""
    import json, os, sys, time, zenoh
    endpoint, key, run_s, sleep_s = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/timeout_ms", "20000")      # the router may not accept yet
    cfg.insert_json5("connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}")
    n = [0]
    def slow(sample):
        n[0] += 1
        time.sleep(sleep_s)           # a consumer that cannot keep up
    z = zenoh.open(cfg)
    sub = z.declare_subscriber(key, slow)
    print("READY", flush=True)
    time.sleep(run_s)
    print("RECEIVED", n[0], flush=True)
    os._exit(0)                       # do not wait for its backlog
""")


@pytest.fixture
def lab():
    from netns import NetnsLab, unavailable_reason

    reason = unavailable_reason()
    if reason:
        pytest.skip(reason)
    with NetnsLab(3) as lab:
        yield lab


@pytest.mark.slow  # a network-namespace lab
def test_slow_consumer_does_not_hold_back_the_tick(lab, tmp_path):
    """Participants 1, 2 are synthetic humans (namespaces c1, c2); namespace c3 holds a consumer
    subscribed to every key of the session whose callback takes 20 ms per sample (it can take
    50 samples/s of the ~250/s published) behind a 4 KiB TCP receive buffer, so its link backs
    up within a second. The server's 40 Hz tick, the others' views and their input must not
    notice."""
    rec_dir = tmp_path / "rec"
    duration = 10.0
    # a tiny TCP receive window in the slow consumer's namespace (per-namespace sysctl)
    lab.run(lab.client_ns[2], ["sh", "-c", "echo '4096 4096 4096' > /proc/sys/net/ipv4/tcp_rmem"], check=True)
    ns = ["ip", "netns", "exec"]
    server, _ = start_server(["--participants", "2", "--avatar", "none", "--countdown", "1",
                              "--duration", str(duration), "--wait-timeout", "30", "--record", str(rec_dir),
                              "--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"],
                             prefix=[*ns, lab.server_ns])
    procs = [server]
    try:
        slow = subprocess.Popen([*ns, lab.client_ns[2], sys.executable, "-c", SLOW_CONSUMER,
                                 f"tcp/{lab.server_addr(3)}:7447", "chronos/default/**",
                                 str(duration + 1.5), "0.02"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        procs.append(slow)
        assert slow.stdout.readline().strip() == "READY", slow.stderr.read()
        synths = {k: start_synth(k, f"tcp/{lab.server_addr(k)}:7447", ["-v"], prefix=[*ns, lab.client_ns[k - 1]])
                  for k in (1, 2)}
        procs += list(synths.values())
        out, err = server.communicate(timeout=duration + 40)
        assert server.returncode == 0, err
        slow_out, _ = slow.communicate(timeout=30)
        synth_logs = {k: p.communicate(timeout=20)[1] for k, p in synths.items()}
    finally:
        stop_all(procs)
    rec = read_recording(next(rec_dir.glob("*.mcap")))

    trial = [m for m in rec["/phases"] if m.message["state"] == "trial"]
    t = np.array([m.log_time_ns for m in trial]) / 1e9
    ticks = np.array([m.message["tick"] for m in trial])
    # the tick was not held back: ticks at 40 Hz over the whole trial, no stall
    assert abs((t[-1] - t[0]) - duration) < 0.3
    assert len(ticks) >= 0.95 * duration * 40
    assert np.diff(t).max() < 0.2, f"longest pause between ticks {np.diff(t).max():.3f} s"
    missed = sum(m.message["missed_deadlines"] for m in rec["/tick_stats"])
    assert missed <= 0.05 * len(ticks)
    # the consumer really could not keep up: it got a fraction of what was published
    published = len(rec["/hand"]) + len(rec["/view"])
    received = int(slow_out.split("RECEIVED")[1].split()[0])
    print(f"slow consumer received {received} of {published} samples; ticks {len(ticks)}, "
          f"missed deadlines {missed}, longest tick gap {np.diff(t).max() * 1e3:.1f} ms")
    assert received < 0.5 * published, (received, published)
    # the others: input contiguous, views received at ~40 Hz
    hands = _hands(rec)
    for pid in (1, 2):
        assert _contiguous([s for s, _ in hands[pid]]), f"participant {pid} lost samples"
        views = int(synth_logs[pid].rsplit("received", 1)[1].split()[0])
        assert views >= 0.9 * duration * 40, (pid, views)
