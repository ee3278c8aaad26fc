"""Faults during a protocol session (real chronos-server --protocol, one chronos-synth process per
participant, loopback): a participant killed mid-trial under each ``participant_loss`` policy,
the server killed mid-trial and resumed while the participants' processes stay up, and an
unusable recording folder refused before the session starts.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from deploy_helpers import BIN, cli_env, read_recording, start_server, start_synth, stop_all

pytestmark = pytest.mark.integration

PROTOCOL = """\
version: 1
name: faults
description: two short P trials of 3 participants, for the fault tests
participants: 3
seed: 3
timing: {{trial_s: {trial_s}, countdown_s: 1, rest_s: 0.5, wait_timeout_s: 40}}
participant_loss: {loss}
graphs: {{ring: {{kind: ring}}}}
conditions:
  P: {{graph: ring, questionnaire: false}}
blocks:
  - {{conditions: [P], repeats: 2, order: fixed}}
"""


def _protocol(tmp_path: Path, loss: str, trial_s: float = 3.5) -> Path:
    p = tmp_path / f"faults_{loss}.yaml"
    p.write_text(PROTOCOL.format(loss=loss, trial_s=trial_s))
    return p


def _trial_events(rec) -> list[dict]:
    return [m.message for m in rec.get("/trial", [])]


def _wait_trial_event(rec_dir: Path, server, pred, timeout=60.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise AssertionError(f"server exited ({server.returncode}): {server.stderr.read()}")
        for f in rec_dir.glob("*.mcap"):
            try:
                for ev in _trial_events(read_recording(f)):
                    if pred(ev):
                        return ev
            except Exception:  # noqa: BLE001 - being written
                pass
        time.sleep(0.2)
    raise AssertionError("trial event not seen")


@pytest.mark.parametrize("loss", [pytest.param("continue", marks=pytest.mark.slow), "abort"])
def test_participant_killed_mid_trial_follows_the_protocols_policy(tmp_path, loss):
    rec_dir = tmp_path / "rec"
    procs = []
    try:
        server, ep = start_server(["--protocol", str(_protocol(tmp_path, loss)), "--session", "faults",
                                   "--record", str(rec_dir), "--listen", "tcp/127.0.0.1:0",
                                   "--no-multicast-scouting"])
        procs.append(server)
        synths = {k: start_synth(k, ep, ["--session", "faults"]) for k in (1, 2, 3)}
        procs += list(synths.values())
        _wait_trial_event(rec_dir, server, lambda e: e["event"] == "started" and e["trial_index"] == 0)
        time.sleep(1.5)
        t_kill = time.time_ns()
        os.killpg(synths[2].pid, signal.SIGKILL)
        # participant 2 comes back once trial 0 is over (continue) / was aborted (abort)
        _wait_trial_event(rec_dir, server, lambda e: e["trial_index"] == 0 and e["event"] in ("stopped", "aborted"))
        synths[2] = start_synth(2, ep, ["--session", "faults"])
        procs.append(synths[2])
        out, err = server.communicate(timeout=90)
        assert server.returncode == 0, out + err
    finally:
        stop_all(procs)
    files = sorted(rec_dir.glob("*.mcap"))
    assert len(files) == 1
    rec = read_recording(files[0])
    lost = [m.log_time_ns for m in rec["/presence"] if m.message["participant"] == 2 and not m.message["present"]]
    assert lost and (lost[0] - t_kill) < 1e9
    ends = [(e["trial_index"], e["event"], e["missing"]) for e in _trial_events(rec)
            if e["event"] in ("stopped", "aborted")]
    if loss == "continue":
        # trial 0 ran to its end with 2 marked missing; trial 1 had everyone
        assert ends == [(0, "stopped", [2]), (1, "stopped", [])]
    else:
        # trial 0 was aborted when 2 left, then run again (complete) once 2 was back
        assert ends == [(0, "aborted", [2]), (0, "stopped", []), (1, "stopped", [])]
    sess = [m.message["event"] for m in rec["/session"]]
    assert sess[-1] == "finished"


def test_server_killed_mid_trial_and_resumed_participants_reconnect_by_themselves(tmp_path):
    from chronos_py.wire.zconfig import free_tcp_port

    rec_dir, rec_dir2 = tmp_path / "rec", tmp_path / "rec2"
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    common = ["--session", "faults", "--listen", ep, "--no-multicast-scouting"]
    procs = []
    try:
        server, _ = start_server(["--protocol", str(_protocol(tmp_path, "continue", trial_s=3)),
                                  "--record", str(rec_dir), *common])
        procs.append(server)
        retry = ["--cfg", "connect/retry:{period_init_ms:250,period_max_ms:500,period_increase_factor:2}"]
        synths = [start_synth(k, ep, ["--session", "faults", *retry]) for k in (1, 2, 3)]
        procs += synths
        _wait_trial_event(rec_dir, server, lambda e: e["event"] == "started" and e["trial_index"] == 1)
        time.sleep(1.5)
        t_kill = time.time_ns()
        os.killpg(server.pid, signal.SIGKILL)
        server.wait(timeout=10)
        broken = next(rec_dir.glob("*.mcap"))
        fixed = tmp_path / "fixed.mcap"
        r = subprocess.run([str(BIN / "chronos-recover"), str(broken), str(fixed)], capture_output=True,
                           text=True, timeout=60, env=cli_env())
        assert r.returncode == 0, r.stderr
        assert all(p.poll() is None for p in synths), "a synthetic human died with the server"
        # the same command line with --resume: the participants' processes were never restarted
        server2, _ = start_server(["--resume", str(fixed), "--record", str(rec_dir2), *common])
        procs.append(server2)
        out, err = server2.communicate(timeout=90)
        assert server2.returncode == 0, out + err
        for p in synths:       # they end on the resumed session's "end" event
            p.wait(timeout=20)
    finally:
        stop_all(procs)
    old = read_recording(fixed)
    assert max(m.log_time_ns for m in old["/phases"]) > t_kill - 1_000_000_000   # <= 1 s lost
    assert [(e["trial_index"], e["event"]) for e in _trial_events(old) if e["event"] == "stopped"] == [(0, "stopped")]
    new = read_recording(next(rec_dir2.glob("*.mcap")))
    sess = [m.message for m in new["/session"]]
    assert sess[0]["event"] == "resumed" and sess[0]["next_trial"] == 1 and sess[0]["part"] == 1
    assert sess[0]["session_id"] == [m.message for m in old["/session"]][0]["session_id"]
    assert sess[-1]["event"] == "finished"
    assert [(e["trial_index"], e["event"], e["missing"]) for e in _trial_events(new)
            if e["event"] == "stopped"] == [(1, "stopped", [])]
    assert {m.message["participant"] for m in new["/hand"]} == {1, 2, 3}


def test_unwritable_recording_folder_is_refused_before_the_session_starts(tmp_path):
    (tmp_path / "not-a-folder").write_text("x")
    t0 = time.monotonic()
    r = subprocess.run([str(BIN / "chronos-server"), "--protocol", str(_protocol(tmp_path, "continue")),
                        "--record", str(tmp_path / "not-a-folder"), "--listen", "tcp/127.0.0.1:0",
                        "--no-multicast-scouting"], capture_output=True, text=True, timeout=60, env=cli_env())
    assert r.returncode == 2
    assert "recording folder" in r.stderr and "not-a-folder" in r.stderr and "is not a folder" in r.stderr
    assert "LISTENING" not in r.stdout       # refused before any network was opened
    assert time.monotonic() - t0 < 30


def test_full_disk_is_refused_before_the_session_starts(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)]).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        with open(disk / "filler", "wb") as f:
            try:
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            except OSError:
                pass
        r = subprocess.run([str(BIN / "chronos-server"), "--protocol", str(_protocol(tmp_path, "continue")),
                            "--record", str(disk / "recordings"), "--listen", "tcp/127.0.0.1:0",
                            "--no-multicast-scouting"], capture_output=True, text=True, timeout=60, env=cli_env())
    finally:
        subprocess.run(["umount", "-l", str(disk)])
    assert r.returncode == 2
    assert "recording folder" in r.stderr and ("disk is full" in r.stderr or "cannot be created" in r.stderr)
    assert "LISTENING" not in r.stdout
