"""chronos-recover: truncated files (cut anywhere, or a writer killed with SIGKILL) become valid MCAP."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from mcap.reader import make_reader
from pydantic import BaseModel, ConfigDict

from chronos_py.cli.recover import main as recover_main
from chronos_py.recording import Recorder, RecordingReader, recover


class Tick(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    tick: int


def _valid_summary(path):
    with open(path, "rb") as f:
        return make_reader(f).get_summary()


def test_cut_at_every_point_recovers_a_prefix(tmp_path):
    buf = io.BytesIO()
    with Recorder(buf, session_id="CUT", flush_interval_s=0, chunk_size=400) as rec:
        rec.add_metadata("protocol", {"name": "demo"})
        for i in range(200):
            rec.write("/tick", Tick(tick=i), log_time_ns=10_000 + i)
    data = buf.getvalue()
    src = tmp_path / "cut.mcap"
    prev = -1
    cuts = sorted(set(range(9, len(data), max(1, len(data) // 60))) | {len(data) - 1})
    for cut in cuts:
        src.write_bytes(data[:cut])
        dst = tmp_path / f"fixed_{cut}.mcap"
        if cut < 40:  # not even the header record: nothing to recover, said clearly
            with pytest.raises(ValueError, match="not an MCAP file"):
                recover(src, dst)
            assert not dst.exists() and not list(tmp_path.glob("*.partial"))
            continue
        rep = recover(src, dst)
        assert rep.truncated
        summary = _valid_summary(dst)  # a finished, seekable file
        n = summary.statistics.message_count
        ticks = [m.message["tick"] for m in RecordingReader(dst, typed=False).messages(["/tick"])]
        assert ticks == list(range(n))  # a gap-free prefix, in order
        assert n >= prev  # never fewer messages from a longer prefix
        prev = n
        dst.unlink()
    assert prev >= 190  # the last cut loses at most the last chunk (~ a few messages)
    r = RecordingReader(io.BytesIO(data))
    assert r.session_id == "CUT"


def test_recover_of_finished_file_keeps_everything(tmp_path):
    src = tmp_path / "ok.mcap"
    with Recorder(src, session_id="OK", flush_interval_s=0) as rec:
        rec.add_metadata("schedule", {"json": "[1, 2]"})
        for i in range(30):
            rec.write("/tick", Tick(tick=i), publish_time_ns=7 + i, log_time_ns=100 + i)
    rep = recover(src, tmp_path / "copy.mcap")
    assert rep.source_complete and not rep.truncated and rep.messages == 30
    a = list(RecordingReader(src, typed=False).messages())
    b = list(RecordingReader(tmp_path / "copy.mcap", typed=False).messages())
    assert [(m.topic, m.log_time_ns, m.publish_time_ns, m.sequence, m.message) for m in a] == \
           [(m.topic, m.log_time_ns, m.publish_time_ns, m.sequence, m.message) for m in b]
    meta = RecordingReader(tmp_path / "copy.mcap").metadata
    assert meta["schedule"] == {"json": "[1, 2]"} and meta["session"]["session_id"] == "OK"
    assert "recovery" in meta


def test_cli_errors(tmp_path, capsys):
    bad = tmp_path / "not.mcap"
    bad.write_bytes(b"hello world, not mcap")
    assert recover_main([str(bad), str(tmp_path / "o.mcap")]) == 1
    assert "cannot recover" in capsys.readouterr().err
    (tmp_path / "exists.mcap").write_bytes(b"")
    assert recover_main([str(bad), str(tmp_path / "exists.mcap")]) == 2


WRITER = textwrap.dedent('''
    import sys, time
    from pydantic import BaseModel
    from chronos_py.recording import Recorder

    class Beat(BaseModel):
        i: int
        t_ns: int

    with Recorder(sys.argv[1], session_id="KILL", flush_interval_s=0.5) as rec:
        i = 0
        while True:
            t = time.time_ns()
            rec.write("/beat", Beat(i=i, t_ns=t), log_time_ns=t)
            if i == 0:
                print("started", flush=True)
            i += 1
            time.sleep(0.0025)  # ~400 messages/s
''')


@pytest.mark.integration
def test_sigkill_then_recover_keeps_all_but_the_last_second(tmp_path):
    src, dst = tmp_path / "killed.mcap", tmp_path / "fixed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(src)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "started"
        time.sleep(2.3)
        kill_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    with open(src, "rb") as f:  # the killed file has no footer: the seeking reader refuses it
        with pytest.raises(Exception):
            list(make_reader(f).iter_messages())
    out = subprocess.run([sys.executable, "-m", "chronos_py.cli.recover", str(src), str(dst)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "recovered" in out.stdout
    summary = _valid_summary(dst)
    beats = [m.message for m in RecordingReader(dst, typed=False).messages(["/beat"])]
    assert len(beats) == summary.statistics.message_count > 100
    assert [b["i"] for b in beats] == list(range(len(beats)))
    lost_s = (kill_ns - beats[-1]["t_ns"]) / 1e9
    assert 0 <= lost_s <= 1.0, f"recovered file ends {lost_s:.3f} s before the kill"
