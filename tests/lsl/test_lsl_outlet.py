"""chronos-server --lsl: real LSL streams read by pylsl inlets on this host, checked against the
session's MCAP recording (same ticks, timestamps on the recorded clock mapping, markers at the
trial boundaries)."""

import json
import re
import secrets
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest

pylsl = pytest.importorskip("pylsl")

from chronos_py.lsl import ClockMapping, LslOutlet, measure_mapping, source_id  # noqa: E402
from chronos_py.recording.reader import RecordingReader  # noqa: E402
from chronos_py.wire.records import PhaseEstimates  # noqa: E402

SERVER = [sys.executable, "-m", "chronos_py.cli.server"]
SYNTH = [sys.executable, "-m", "chronos_py.cli.synth"]
MS = 1e-3


def test_mapping_round_trips_without_losing_precision():
    m = ClockMapping(server_ns=1_797_000_000_123_456_789, lsl_s=3000.25, uncertainty_ns=150)
    t = m.server_ns + 2_500_000_001
    assert m.to_lsl(t) == pytest.approx(3002.750000001, abs=1e-9)
    assert abs(m.to_server(m.to_lsl(t)) - t) <= 1
    assert m.offset_s == pytest.approx(3000.25 - 1_797_000_000.123456789, abs=1e-6)


def test_measure_keeps_the_narrowest_bracket():
    # server reads: a bracket of 10 us, then one of 2 us (its LSL read: 7.0 s)
    reads = iter([0, 10_000, 100_000, 102_000, 200_000, 250_000])
    lsl = iter([5.0, 7.0, 9.0])
    m = measure_mapping(lambda: next(reads), lambda: next(lsl), tries=3)
    assert (m.server_ns, m.lsl_s, m.uncertainty_ns) == (101_000, 7.0, 1_000)


def _phases(tick: int, t_ns: int) -> PhaseEstimates:
    return PhaseEstimates(tick=tick, server_time_ns=t_ns, participants=[3, 1], x=[0.5, -0.5],
                          theta=[1.0, -1.0], amp_pos=[1, 1], amp_neg=[1, 1], fresh=[True, True],
                          r_net=0.5, r_tot=None)


def test_outlet_channels_missing_participants_and_clock_records():
    sid = f"unit{secrets.token_hex(4)}"
    recorded = []
    clock = iter(range(10**18, 10**18 + 10**12, 1_000))  # a fake server clock, 1 us per read
    with LslOutlet(sid, [1, 2, 3], record=lambda *a: recorded.append(a), resync_s=0) as out:
        out.start(lambda: next(clock))
        info = pylsl.resolve_byprop("source_id", source_id(sid, "phases"), timeout=10)
        assert info, "the phases stream was not found on this host"
        inlet = pylsl.StreamInlet(info[0])
        inlet.open_stream(10)
        labels = inlet.info().get_channel_labels()
        assert labels == ["theta_p1", "theta_p2", "theta_p3", "r_net", "r_tot", "tick"]
        t0 = out.first.server_ns
        out("/phases", _phases(7, t0 + 25_000_000))
        sample, ts = inlet.pull_sample(timeout=10)
    assert sample[0] == -1.0 and np.isnan(sample[1]) and sample[2] == 1.0
    assert sample[3] == 0.5 and np.isnan(sample[4]) and sample[5] == 7.0
    assert ts == pytest.approx(out.first.lsl_s + 0.025, abs=1e-6)
    # one /lsl_clock record at start, one at close
    assert [r[0] for r in recorded] == ["/lsl_clock", "/lsl_clock"]
    assert recorded[0][1].source_ids == out.source_ids and recorded[0][1].drift_ns == 0


class _Reader(threading.Thread):
    """Pull one stream until told to stop; keeps (sample, timestamp, local_clock at receipt)."""

    def __init__(self, info):
        super().__init__(daemon=True)
        self.inlet = pylsl.StreamInlet(info, max_buflen=60)
        self.inlet.open_stream(10)
        self.correction = self.inlet.time_correction(10)
        self.rows: list[tuple[list, float, float]] = []
        self.stop = threading.Event()
        self.start()

    def run(self):
        while not self.stop.is_set():
            chunk, stamps = self.inlet.pull_chunk(timeout=0.2)
            now = pylsl.local_clock()
            self.rows += [(s, t, now) for s, t in zip(chunk, stamps)]


@pytest.mark.integration
@pytest.mark.xdist_group("realtime")  # asserts a 40 Hz rate
def test_server_lsl_streams_line_up_with_the_recording(tmp_path):
    session = f"lsl{secrets.token_hex(4)}"
    duration = 4.0
    proc = subprocess.Popen(
        SERVER + ["--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting", "--session", session,
                  "--participants", "3", "--countdown", "1.0",
                  "--duration", str(duration), "--avatar", "fixed", "--record", str(tmp_path), "--lsl"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    readers: dict[str, _Reader] = {}
    synth = None
    try:
        endpoint = proc.stdout.readline().split()[-1]  # LISTENING tcp/127.0.0.1:<port>
        for line in proc.stdout:
            if line.startswith("lsl: streams"):
                break
        else:
            pytest.fail(f"no lsl line; stderr: {proc.stderr.read()}")
        # the inlets are open before the participants join (as LabRecorder records before a session)
        prefix = source_id(session, "", socket.gethostname())
        found = pylsl.resolve_bypred(f"starts-with(source_id,'{prefix}')", minimum=4, timeout=30)
        kinds = {i.source_id()[len(prefix):]: i for i in found}
        assert sorted(kinds) == ["avatar", "hands", "markers", "phases"], kinds
        readers = {k: _Reader(i) for k, i in kinds.items()}
        synth = subprocess.Popen(SYNTH + ["--participants", "3", "--connect", endpoint, "--session", session,
                                          "--no-multicast-scouting"])
        rest, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    finally:
        for p in (proc, synth):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        for r in readers.values():
            r.stop.set()
            r.join(5)

    rec = RecordingReader(next(tmp_path.glob("*.mcap")))
    clocks = [m.message for m in rec.messages(["/lsl_clock"])]
    assert len(clocks) >= 2 and all(c.uncertainty_ns < 1_000_000 for c in clocks)
    assert all(abs(c.drift_ns) < 1_000_000 for c in clocks)  # one host: one monotonic clock
    mapping = ClockMapping(clocks[0].server_time_ns, clocks[0].lsl_time_s, clocks[0].uncertainty_ns)
    phases = {m.message.tick: m.message for m in rec.messages(["/phases"])}
    avatar = {m.message.tick: m.message for m in rec.messages(["/avatar"])}
    trial = {m.message.event: m.message for m in rec.messages(["/trial"])}

    # markers: every trial event, at the recorded event time
    markers = [(json.loads(s[0]), t + readers["markers"].correction) for s, t, _ in readers["markers"].rows]
    by_event = {d["event"]: t for d, t in markers}
    for ev in ("countdown", "started", "stopped"):
        assert f"trial_{ev}" in by_event, markers
        assert abs(by_event[f"trial_{ev}"] - mapping.to_lsl(trial[ev].time_ns)) < 2 * MS
    assert "session_finished" in by_event
    t_start, t_stop = by_event["trial_started"], by_event["trial_stopped"]

    for kind, table in (("hands", phases), ("phases", phases), ("avatar", avatar)):
        r = readers[kind]
        assert r.rows, kind
        ticks = [int(s[-1]) for s, _, _ in r.rows]
        stamps = np.array([t + r.correction for _, t, _ in r.rows])
        # every tick the recording has from the first received on, in order, none twice
        expected = [k for k in sorted(table) if k >= ticks[0]]
        assert ticks == expected[: len(ticks)] and len(ticks) >= len(expected) - 2, kind
        # timestamps: the recording's server time through the recorded mapping
        err = np.array([t - mapping.to_lsl(table[k].server_time_ns) for k, t in zip(ticks, stamps)])
        assert np.abs(err).max() < 2 * MS, (kind, np.abs(err).max())
        # never stamped in the future of the moment it arrived (a wrong offset would be)
        assert all(t <= now + 2 * MS for (_, t, now) in r.rows), kind
        # 40 Hz during the trial
        inside = stamps[(stamps >= t_start) & (stamps <= t_stop)]
        assert len(inside) >= 0.85 * 40 * duration, (kind, len(inside))
        # the ticks' wake times: a loaded machine's late ticks and their catch-up shift the
        # median interval by a fraction of a millisecond; 40 Hz is 25 ms, 50 Hz or 33 Hz far outside
        assert np.median(np.diff(inside)) == pytest.approx(0.025, abs=2 * MS), kind
        print(f"{kind}: {len(ticks)} samples, {len(inside)} in the trial, max |LSL - recording| "
              f"{np.abs(err).max() / MS:.4f} ms, median interval {np.median(np.diff(inside)) / MS:.3f} ms")
    # the hand channels are the recording's positions, in roster order
    for s, _, _ in readers["hands"].rows[-20:]:
        row = phases[int(s[-1])]
        want = dict(zip(row.participants, row.x))
        assert [s[i] if not np.isnan(s[i]) else None for i in range(3)] == \
            [want.get(p) for p in (1, 2, 3)]
    assert re.search(r"LSL clock \(s\) = server clock \(ns\) / 1e9 [+-]\d+\.\d+", line)


def test_periodic_resync_on_the_server_clock_records_no_drift():
    """Re-measured every few ms against the coordinator's own clock: one host, one monotonic clock,
    so every measurement predicts the next (drift within the 2 ms budget)."""
    import time

    from chronos_py.server.clock import ServerClock
    clock = ServerClock()
    recorded = []
    with LslOutlet(f"unit{secrets.token_hex(4)}", [1], record=lambda *a: recorded.append(a[1]),
                   resync_s=0.005) as out:
        out.start(clock.now_ns)
        for k in range(5):
            time.sleep(0.01)
            out("/phases", PhaseEstimates(tick=k, server_time_ns=clock.now_ns(), participants=[1], x=[0.0],
                                          theta=[0.0], amp_pos=[1], amp_neg=[1], fresh=[True],
                                          r_net=None, r_tot=None))
    assert len(recorded) == 7  # start, one per record, close
    assert [r.drift_ns for r in recorded][0] == 0
    assert all(abs(r.drift_ns) < 1_000_000 for r in recorded), [r.drift_ns for r in recorded]
    assert all(r.uncertainty_ns < 1_000_000 for r in recorded)
    assert out.pushed["hands"] == 5 and out.pushed["phases"] == 5


@pytest.mark.parametrize("error,needle", [("ImportError('No module named pylsl')", "needs pylsl"),
                                          ("RuntimeError('LSL binary library file was not found')",
                                           "cannot load liblsl")])
def test_lsl_without_pylsl_or_liblsl_is_one_line_exit_2(tmp_path, error, needle):
    import os
    fake = tmp_path / "site" / "pylsl"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text(f"raise {error}\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path / "site"), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run(SERVER + ["--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting", "--lsl",
                                   "--record", str(tmp_path / "rec")],
                         capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "--lsl" in lines[0], lines
    assert not (tmp_path / "rec").exists()
