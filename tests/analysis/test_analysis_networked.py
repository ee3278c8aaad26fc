"""chronos-analyze on a real recorded session: the README's demo session (the shared
``demo_recording``: chronos-server --protocol demo.yaml --synthetic 5 over real Zenoh on loopback).
The killed-and-recovered session is analysed in tests/protocol/test_session_e2e.py."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from chronos_py.analysis.metrics import order_series, trial_phases
from chronos_py.analysis.session import load_session
from chronos_py.core.order import r_net
from chronos_py.recording import RecordingReader

pytestmark = pytest.mark.integration

BIN = Path(sys.executable).parent


def _run(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / args[0]), *args[1:]], capture_output=True, text=True, timeout=timeout)


def test_recorded_phases_give_the_servers_online_r(demo_recording):
    s = load_session(demo_recording)
    assert [t.condition for t in s.trials][0] == "Solo"
    assert {t.condition for t in s.trials} == {"Solo", "P", "CA", "NA", "CA-RC", "CA-RF"}
    stopped = {m.message["trial_index"]: m.message for m in
               RecordingReader(demo_recording, typed=False).messages(["/trial"])
               if m.message["event"] == "stopped"}
    for t in s.trials:
        on = np.isfinite(t.online_r_net)
        assert on.mean() > 0.95, (t.index, on.mean())
        rn, rt = order_series(trial_phases(t, "recorded"), t.has_avatar)  # what the analysis uses
        np.testing.assert_allclose(rn[on], t.online_r_net[on], atol=1e-12)
        np.testing.assert_allclose(rt[on], t.online_r_tot[on], atol=1e-12)
        assert np.isnan(rn[~on]).all()  # nobody live: no r, as the server
        # the trial means the runner printed and recorded (coordinator.live_order(), read when it
        # stops the trial, so a tick or so off the recorded state change) agree
        assert np.mean(t.online_r_net[on]) == pytest.approx(stopped[t.index]["r_net_mean"], abs=0.02)
        # Algorithm 1 re-run offline on the raw hand samples reproduces the online phases, except
        # after a sample that arrived between a tick's clock read and its hand-over (the offline
        # resampling puts it one tick later; the estimator then differs until its next amplitude
        # updates): measured > 99 % of ticks on an idle machine, ~93 % under heavy load
        agree = np.abs(np.angle(np.exp(1j * (t.theta_alg1 - t.theta)))) < 1e-6
        assert agree.mean() > 0.75, (t.index, agree.mean())
        assert r_net(t.theta_alg1, t.has_avatar).mean() == pytest.approx(
            r_net(t.theta, t.has_avatar).mean(), abs=0.03)
        if t.replaced is not None:
            assert t.replaced not in t.humans and t.has_avatar


def test_analyze_cli_on_the_session(demo_recording, tmp_path):
    r = _run("chronos-analyze", str(demo_recording), "--json", "--out", str(tmp_path),
             "--rho-window", "1", "--replications", "2", "--coupling-normalization", "degree")
    assert r.returncode == 0, r.stderr
    g = json.loads(r.stdout)["groups"][0]
    assert list(g["conditions"]) == ["P", "CA", "NA", "CA-RC", "CA-RF"]
    n_answers = RecordingReader(demo_recording).message_counts["/questionnaire"]
    assert sum(q["answers"] for q in g["questionnaire"].values()) == n_answers > 0
    for c, e in g["conditions"].items():
        assert e["real_mean"] == pytest.approx(g["trials"][e["trials"][0]]["online"][e["metric"]], abs=1e-9)
        assert len(e["synthetic"]) == 2
    assert np.isfinite(g["coupling"]["c"])
    assert (tmp_path / "report.md").exists() and (tmp_path / "conditions.png").exists()
