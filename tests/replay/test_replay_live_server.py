"""chronos-server --rerun-save: the live view of a running session (LiveRerunSink) over real Zenoh."""

import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

pytestmark = pytest.mark.integration
BIN = Path(sys.executable).parent


def test_live_view_of_a_free_session(tmp_path):
    rrd = tmp_path / "live.rrd"
    cmd = [str(BIN / "chronos-server"), "--participants", "3", "--synthetic", "3", "--avatar", "naive",
           "--duration", "3", "--countdown", "0.5", "--wait-timeout", "30", "--rerun-save", str(rrd),
           "--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    rows, timelines = Counter(), defaultdict(set)
    for ch in RrdReader(str(rrd)).stream().to_chunks():
        if not ch.is_static:
            rows[ch.entity_path] += ch.num_rows
            timelines[ch.entity_path].update(ch.timeline_names)
    ticks_in_trial = 3 * 40
    assert rows["/order/r_net"] >= 0.9 * ticks_in_trial
    for p in (1, 2, 3):
        assert rows[f"/participants/p{p}/phase"] >= 0.9 * ticks_in_trial
        assert rows[f"/views/p{p}"] >= 0.9 * ticks_in_trial
    assert rows["/avatar/omega"] >= 0.9 * ticks_in_trial
    assert rows["/events"] >= 2  # countdown, trial, ...
    assert "trial_00" in timelines["/order/r_net"] and "wall_clock" in timelines["/views/p1"]
