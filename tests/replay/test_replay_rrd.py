"""chronos-replay and the live sink: the .rrd read back with rerun.chunk.RrdReader."""

import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from chronos_py.cli import replay
from chronos_py.recording import RecordingReader
from chronos_py.replay.live import LiveRerunSink

BIN = Path(sys.executable).parent


def _read(path):
    rows, timelines = Counter(), defaultdict(set)
    for ch in RrdReader(str(path)).stream().to_chunks():
        if ch.is_static:
            continue
        rows[ch.entity_path] += ch.num_rows
        timelines[ch.entity_path].update(ch.timeline_names)
    return rows, timelines


def _counts(path):
    rec = RecordingReader(path, typed=False)
    views = Counter(m.message["participant"] for m in rec.messages(["/view"]))
    return rec.message_counts, views


@pytest.fixture(scope="module")
def counts(simulated_recording):
    return _counts(simulated_recording)


def _check(rows, timelines, counts, n_trials=12, avatar_trial=3):
    msgs, views = counts
    n_ticks = msgs["/phases"]
    assert rows["/order/r_net"] == n_ticks and rows["/order/r_tot"] == n_ticks
    for p in range(1, 6):
        assert rows[f"/participants/p{p}/position"] == n_ticks
        assert rows[f"/participants/p{p}/phase"] == n_ticks
        assert rows[f"/views/p{p}"] == views[p]
    for e in ("/avatar/position", "/avatar/phase", "/avatar/omega"):
        assert rows[e] == msgs["/avatar"]
    assert rows["/events/questionnaire"] == msgs["/questionnaire"]
    assert rows["/events"] >= 3 * n_trials  # countdown, trial, rest for each trial
    trial_tl = {f"trial_{k:02d}" for k in range(n_trials)}
    assert trial_tl <= timelines["/order/r_net"]
    assert {"wall_clock", "tick"} <= timelines["/participants/p1/phase"]
    assert f"trial_{avatar_trial:02d}" in timelines["/avatar/omega"]  # a CA trial


def test_replay_file_entities_and_rows(simulated_recording, tmp_path, counts, capsys):
    out = tmp_path / "s.rrd"
    assert replay.main([str(simulated_recording), "--save", str(out)]) == 0
    assert "12 trials" in capsys.readouterr().out
    rows, timelines = _read(out)
    _check(rows, timelines, counts)
    assert RrdReader(str(out)).blueprints()  # the default layout travels with the file


def test_live_sink_logs_the_same_entities(short_recording, tmp_path):
    out = tmp_path / "live.rrd"
    rec = RecordingReader(short_recording)  # typed: the sink gets pydantic models, as live
    with LiveRerunSink(save=out) as live:
        for m in rec.messages():
            live(m.topic, m.message, m.log_time_ns)
        live("/phases", {"broken": True}, 0)  # a bad record is counted, never raised
    assert live.errors["/phases"] == 1
    rows, timelines = _read(out)
    _check(rows, timelines, _counts(short_recording), n_trials=3, avatar_trial=2)
    # the file replay of the same recording gives the same rows
    assert replay.main([str(short_recording), "--save", str(tmp_path / "file.rrd")]) == 0
    assert _read(tmp_path / "file.rrd")[0] == rows


def test_replay_bad_arguments(tmp_path, capsys):
    assert replay.main([str(tmp_path / "nope.mcap"), "--save", str(tmp_path / "x.rrd")]) == 2
    assert "no such recording" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        replay.main([str(tmp_path / "nope.mcap")])  # an output is required
    with pytest.raises(ValueError, match="spawn"):
        LiveRerunSink()


@pytest.mark.integration
@pytest.mark.slow  # the SDK's own flush waits make it long
def test_replay_to_an_absent_viewer_gives_up_with_a_message(short_recording):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = subprocess.run([str(BIN / "chronos-replay"), str(short_recording),
                        "--connect", f"rerun+http://127.0.0.1:{port}/proxy", "--timeout", "1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "did not take the data" in r.stderr


@pytest.mark.integration
def test_replay_of_the_demo_session(demo_recording, tmp_path):
    out = tmp_path / "s.rrd"
    r = subprocess.run([str(BIN / "chronos-replay"), str(demo_recording), "--save", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = {}
    for ch in RrdReader(str(out)).stream().to_chunks():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    counts = RecordingReader(demo_recording).message_counts
    assert rows["/order/r_net"] == counts["/phases"]
    assert rows["/avatar/omega"] == counts["/avatar"]
    assert sum(v for k, v in rows.items() if k.startswith("/views/")) == counts["/view"]
    assert all(rows[f"/participants/p{p}/phase"] > 0 for p in range(1, 6))
