"""chronos-analyze / chronos-replay on real recorded sessions: chronos-server --protocol … --synthetic 5
over real Zenoh on loopback, a finished session and one killed with SIGKILL then chronos-recover'ed."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from chronos_py.analysis.metrics import order_series, trial_phases
from chronos_py.analysis.session import load_session
from chronos_py.core.order import r_net
from chronos_py.recording import RecordingReader
from chronos_py.resources import data_dir

pytestmark = [pytest.mark.integration, pytest.mark.slow]

BIN = Path(sys.executable).parent
TIMING = {"trial_s": 2, "countdown_s": 0.5, "rest_s": 0.2, "timeout_s": 2}


def _policy(path: Path) -> Path:
    """A real TorchScript policy file: the bundled default when present, else an untrained net."""
    try:
        from chronos_py.resources import find

        return find("policies", "ca_dqn.pt")
    except FileNotFoundError:
        import torch

        from chronos_py.policy.export import build_metadata, save_policy
        from chronos_py.policy.network import QNetwork

        torch.manual_seed(0)
        meta = build_metadata(dt=0.01, omega_bounds=(-15.0, 15.0), normalization="degree",
                              training_config={"note": "untrained, analysis test only"}, seed=0,
                              name="untrained_test", commit="test")
        save_policy(QNetwork(), path, meta)
        return path


def _protocol(tmp: Path) -> Path:
    pol = _policy(tmp / "untrained.pt")
    text = (data_dir("protocols") / "demo.yaml").read_text().replace("file: ca_dqn.pt", f"file: {pol}")
    for k, v in TIMING.items():
        text, n = re.subn(rf"(\n\s*{k}:) [0-9.]+", rf"\1 {v}", text)
        assert n == 1, k
    p = tmp / "demo_analysis.yaml"
    p.write_text(text)
    return p


def _server(protocol: Path, record: Path, cwd: Path) -> subprocess.Popen:
    cmd = [str(BIN / "chronos-server"), "--protocol", str(protocol), "--record", str(record),
           "--synthetic", "5", "--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting"]
    return subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def _server_resume(recording: Path, record: Path, cwd: Path) -> subprocess.CompletedProcess:
    cmd = [str(BIN / "chronos-server"), "--resume", str(recording), "--record", str(record),
           "--synthetic", "5", "--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting"]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=180,
                          start_new_session=True)


def _run(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / args[0]), *args[1:]], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def finished_session(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("networked")
    proc = _server(_protocol(tmp), tmp / "rec", tmp)
    try:
        out, _ = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail("server did not finish:\n" + out[-3000:])
    assert proc.returncode == 0, out[-3000:]
    files = sorted((tmp / "rec").glob("*.mcap"))
    assert len(files) == 1, out[-2000:]
    return files[0]


def test_recorded_phases_give_the_servers_online_r(finished_session):
    s = load_session(finished_session)
    assert [t.condition for t in s.trials][0] == "Solo"
    assert {t.condition for t in s.trials} == {"Solo", "P", "CA", "NA", "CA-RC", "CA-RF"}
    stopped = {m.message["trial_index"]: m.message for m in
               RecordingReader(finished_session, typed=False).messages(["/trial"])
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


def test_analyze_cli_on_the_session(finished_session, tmp_path):
    r = _run("chronos-analyze", str(finished_session), "--json", "--out", str(tmp_path),
             "--rho-window", "1", "--replications", "2", "--coupling-normalization", "degree")
    assert r.returncode == 0, r.stderr
    g = json.loads(r.stdout)["groups"][0]
    assert list(g["conditions"]) == ["P", "CA", "NA", "CA-RC", "CA-RF"]
    n_answers = RecordingReader(finished_session).message_counts["/questionnaire"]
    assert sum(q["answers"] for q in g["questionnaire"].values()) == n_answers > 0
    for c, e in g["conditions"].items():
        assert e["real_mean"] == pytest.approx(g["trials"][e["trials"][0]]["online"][e["metric"]], abs=1e-9)
        assert len(e["synthetic"]) == 2
    assert np.isfinite(g["coupling"]["c"])
    assert (tmp_path / "report.md").exists() and (tmp_path / "experiment_results.png").exists()


def test_replay_of_the_session(finished_session, tmp_path):
    from rerun.chunk import RrdReader

    out = tmp_path / "s.rrd"
    r = _run("chronos-replay", str(finished_session), "--save", str(out))
    assert r.returncode == 0, r.stderr
    rows = {}
    for ch in RrdReader(str(out)).stream().to_chunks():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    counts = RecordingReader(finished_session).message_counts
    assert rows["/order/r_net"] == counts["/phases"]
    assert rows["/avatar/omega"] == counts["/avatar"]
    assert sum(v for k, v in rows.items() if k.startswith("/views/")) == counts["/view"]
    assert all(rows[f"/participants/p{p}/phase"] > 0 for p in range(1, 6))


def test_killed_server_recording_recovers_and_analyses(tmp_path):
    proc = _server(_protocol(tmp_path), tmp_path / "rec", tmp_path)
    lines: list[str] = []
    third = threading.Event()

    def reader():
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("[3/6]") and "trial" in line:
                third.set()

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    try:
        assert third.wait(120), "".join(lines)[-3000:]
        time.sleep(1.2)  # mid-trial 3
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    broken = next((tmp_path / "rec").glob("*.mcap"))
    parts = tmp_path / "parts"
    parts.mkdir()
    fixed = parts / "fixed.mcap"
    r = _run("chronos-recover", str(broken), str(fixed))
    assert r.returncode == 0, r.stderr
    s = load_session(fixed)
    assert not s.truncated and load_session(broken).truncated  # the broken file reads as it is too
    finished = [t for t in s.trials if t.complete]
    assert len(finished) >= 2 and s.trials[0].condition == "Solo"  # Solo + >= 1 trial before the kill
    assert not s.trials[-1].complete  # the trial cut by the kill is known as such
    r = _run("chronos-analyze", str(fixed), "--json", "--rho-window", "1", "--replications", "1")
    assert r.returncode == 0, r.stderr
    g = json.loads(r.stdout)["groups"][0]
    assert g["n_trials"] == len(finished) and g["n_incomplete_trials"] == len(s.trials) - len(finished)
    assert sum(e["n_trials"] for e in g["conditions"].values()) == len(finished) - 1  # minus Solo
    # resume the session into the same folder: the two files are analysed as one group
    proc2 = _server_resume(fixed, parts, tmp_path)
    assert proc2.returncode == 0, proc2.stdout[-3000:]
    assert len(list(parts.glob("*.mcap"))) == 2
    r = _run("chronos-analyze", str(parts), "--json", "--rho-window", "1", "--replications", "1")
    assert r.returncode == 0, r.stderr
    groups = json.loads(r.stdout)["groups"]
    assert len(groups) == 1 and groups[0]["session_id"] == s.session_id
    g = groups[0]
    assert g["n_trials"] == 6 and g["n_incomplete_trials"] == 0
    assert list(g["conditions"]) == ["P", "CA", "NA", "CA-RC", "CA-RF"]
