"""Whole sessions over real Zenoh: the README's demo session (the shared ``demo_recording``) read
back; kill -9 mid-trial, chronos-recover, chronos-server --resume, chronos-analyze on the parts;
SIGTERM mid-trial. Real CLIs as subprocesses, loopback, tiny budgets."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from session_helpers import demo_with_timing, finish, kill_in_trial, start_server

from chronos_py.analysis.session import load_session
from chronos_py.cli import analyze as analyze_cli
from chronos_py.protocol.records import QuestionnaireResult, SessionEvent, TrialEvent
from chronos_py.protocol.schedule import Schedule
from chronos_py.recording import RecordingReader
from chronos_py.wire.messages import HandSample

pytestmark = pytest.mark.integration

BIN = Path(sys.executable).parent


def lab_protocol(tmp: Path, write_policy, **timing) -> Path:
    """demo.yaml as a lab's own file with shorter timing: the CA policy is the stand-in beside it."""
    write_policy(tmp / "tracker.pt")
    return demo_with_timing(tmp, "tracker.pt", **timing)


def server(*args, cwd: Path) -> subprocess.Popen:
    return start_server(*args, cwd=cwd)


def recording_path(out: str) -> Path:
    m = re.findall(r"^recording: (.+\.mcap)$", out, re.M)
    assert m, out[-2000:]
    return Path(m[-1])


def check_hand_sequences(r: RecordingReader) -> dict[int, tuple[int, int]]:
    """Per participant: the seq numbers of recorded samples only increase; returns
    (number missing, longest run missing)."""
    seqs: dict[int, list[int]] = defaultdict(list)
    for m in r.messages(["/hand"]):
        assert isinstance(m.message, HandSample)
        seqs[m.message.participant].append(m.message.seq)
    missing = {}
    for p, s in seqs.items():
        d = np.diff(s)
        assert (d > 0).all(), f"p{p}: seq not increasing"
        missing[p] = (int((d - 1).sum()), int((d - 1).max(initial=0)))
    return missing


def test_demo_session_over_zenoh_recorded_and_read_back(demo_session, demo_recording):
    """The README's demo: `chronos-server --protocol demo.yaml --synthetic 5 --listen
    tcp/127.0.0.1:0 --record DIR` (run.sh's flags) with the bundled policies/ca_dqn.pt, read back."""
    out = Path(demo_session["log"]).read_text()
    assert re.search(r"session \S+ \(demo\): finished", out)
    assert "[6/6]" in out and "<r_net>=" in out
    path = demo_recording
    r = RecordingReader(path)  # the file itself: tests/recording/test_demo_recording.py
    assert r.metadata["protocol"]["name"] == "demo"
    schedule = Schedule.model_validate_json(r.metadata["schedule"]["json"])
    by = r.by_topic()
    trials = [m.message for m in by["/trial"]]
    assert all(isinstance(t, TrialEvent) and t.session_id == r.session_id for t in trials)
    stopped = [t for t in trials if t.event == "stopped"]
    # every condition present, in the recorded (seeded) order, each with its planned duration
    assert [t.condition for t in stopped] == [t.condition for t in schedule.trials]
    assert set(t.condition for t in stopped) == {"Solo", "P", "CA", "NA", "CA-RC", "CA-RF"}
    for t in stopped:
        assert abs((t.stopped_ns - t.started_ns) / 1e9 - t.planned_duration_s) < 0.2
        assert t.r_net_mean is not None and 0 <= t.r_net_mean <= 1
        assert t.missing == []
    # Solo frequencies of all five, and the replacement rule applied to them
    solo = {m.message.participant: m.message.omega for m in by["/solo_frequency"]}
    assert sorted(solo) == [1, 2, 3, 4, 5] and all(1.0 < w < 10.0 for w in solo.values())
    mean = np.mean(list(solo.values()))
    dist = {p: abs(w - mean) for p, w in solo.items()}
    setups = {t.condition: t.setup for t in trials if t.event == "countdown"}
    assert setups["CA-RC"].avatar.replaces == min(dist, key=dist.get)
    assert setups["CA-RF"].avatar.replaces == max(dist, key=dist.get)
    configs = {m.message.condition: m.message for m in by["/trial_config"]}
    assert configs["CA-RC"].replaced == setups["CA-RC"].avatar.replaces
    assert configs["CA"].avatar == "ca" and configs["NA"].avatar == "naive" and configs["P"].avatar == "none"
    # questionnaire: the synthetic humans answer; chance = 1/options; correctness = the recorded slots
    answers = [m.message for m in by["/questionnaire"]]
    assert all(isinstance(a, QuestionnaireResult) for a in answers)
    per_trial = defaultdict(list)
    for a in answers:
        per_trial[a.condition].append(a)
    assert "Solo" not in per_trial
    for cond in ("P", "CA", "NA"):
        assert sorted(a.participant for a in per_trial[cond]) == [1, 2, 3, 4, 5]
    for cond in ("CA-RC", "CA-RF"):  # the replaced participant sees nothing and is not asked
        assert len(per_trial[cond]) == 4
        assert setups[cond].avatar.replaces not in {a.participant for a in per_trial[cond]}
    slots = {m.message.trial_index: m.message.slots for m in by["/slots"]}
    for a in answers:
        assert a.answered and a.choice in a.options
        assert a.chance_level == pytest.approx(1 / len(a.options))
        ident = slots[a.trial_index][str(a.participant)]
        assert [ident[str(k)] for k in range(1, len(ident) + 1)] == a.slot_identities
        assert a.correct == (a.choice == (a.slot_identities.index("avatar") + 1 if "avatar" in a.slot_identities else 0))
    assert len(by["/answer"]) >= len(answers) and len(by["/ack"]) >= len(answers)
    # hand samples: the seq numbers only increase, and the only gaps are what the transport dropped
    # (the synthetic humans publish with Zenoh's default congestion control, which drops a sample
    # rather than block: on this 2-core machine shared with other jobs (load ~6) we measured 0 %
    # for p1-p2 and up to ~5 % for p3-p5, in runs of 1-4 samples, all at the same seq numbers
    # for p3-p5: drops at the synthetic humans' publisher, before the server; 0 % for all five
    # once the synthetic humans' step was vectorized (less CPU per tick). The bound below is
    # loose on purpose; the recorder itself is tested loss-free in tests/recording/.)
    gaps = check_hand_sequences(r)
    assert sorted(gaps) == [1, 2, 3, 4, 5]
    counts = defaultdict(int)
    for m in by["/hand"]:
        counts[m.message.participant] += 1
    for p, (n_missing, longest) in gaps.items():
        assert n_missing <= 0.10 * counts[p] and longest <= 10, (p, n_missing, longest, counts[p])
    print(f"hand samples missing per participant (dropped by the transport): "
          f"{ {p: g[0] for p, g in gaps.items()} } of {dict(counts)}")
    # the coordinator's per-tick records exist during trials; the avatar in avatar trials
    assert len(by["/phases"]) > 40 * sum(t.planned_duration_s for t in stopped) * 0.9
    assert len(by["/avatar"]) > 0 and len(by["/view"]) > 0
    sess = [m.message for m in by["/session"]]
    assert isinstance(sess[0], SessionEvent) and sess[0].event == "started" and sess[-1].event == "finished"
    print(f"demo session: {demo_session['wall_s']:.1f} s wall, {sum(r.message_counts.values())} messages, "
          f"{path.stat().st_size / 1e6:.2f} MB")


def analyze(capsys, *paths: Path) -> dict:
    """chronos-analyze --json on ``paths`` (in this process: the CLI's own entry point)."""
    capsys.readouterr()
    assert analyze_cli.main([*map(str, paths), "--json", "--rho-window", "1", "--replications", "0"]) == 0
    return json.loads(capsys.readouterr().out)


def test_kill_9_mid_trial_then_recover_analyse_and_resume(tmp_path, tracking_policy, capsys):
    proto = lab_protocol(tmp_path, tracking_policy, trial_s=2, countdown_s=0.5, rest_s=0.2, timeout_s=3)
    rec = tmp_path / "rec"
    proc = server("--protocol", str(proto), "--record", str(rec), cwd=tmp_path)
    kill_ns, lines = kill_in_trial(proc, r"\[3/6\]", after_s=1.0, timeout_s=90)
    assert kill_ns is not None, "".join(lines)[-3000:]
    (broken,) = rec.glob("*.mcap")
    r = RecordingReader(broken)
    assert r.truncated  # no footer: the writer was killed
    # chronos-recover: a valid file with everything up to at most 1 s before the kill
    parts = tmp_path / "parts"
    parts.mkdir()
    fixed = parts / "fixed.mcap"
    res = subprocess.run([str(BIN / "chronos-recover"), str(broken), str(fixed)], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    with open(fixed, "rb") as f:
        summary = make_reader(f).get_summary()
    rf = RecordingReader(fixed)
    assert not rf.truncated and rf.session_id == r.session_id
    assert summary.statistics.message_count == sum(rf.message_counts.values()) > 1000
    assert (kill_ns - rf.last_log_time_ns) / 1e9 <= 1.0
    ev = [m.message for m in rf.messages(["/trial"])]
    assert [t.trial_index for t in ev if t.event == "stopped"] == [0, 1]
    assert any(t.trial_index == 2 and t.event == "started" for t in ev)
    # the recovered file analyses: the trial cut by the kill is known as incomplete
    s = load_session(fixed)
    assert not s.truncated and load_session(broken).truncated  # the broken file reads as it is too
    finished = [t for t in s.trials if t.complete]
    assert len(finished) == 2 and s.trials[0].condition == "Solo" and not s.trials[-1].complete
    g = analyze(capsys, fixed)["groups"][0]
    assert g["n_trials"] == 2 and g["n_incomplete_trials"] == len(s.trials) - 2 >= 1
    assert sum(e["n_trials"] for e in g["conditions"].values()) == 1  # minus Solo
    # resume from the broken file (the recovered one would do as well), into the parts' folder
    proc2 = server("--resume", str(broken), "--record", str(parts), cwd=tmp_path)
    out = finish(proc2, 120)
    assert proc2.returncode == 0, out[-3000:]
    new = recording_path(out)
    assert new.name == f"{r.session_id}.resume1.mcap" and new.parent == parts
    r2 = RecordingReader(new)
    assert r2.session_id == r.session_id and not r2.truncated
    assert r2.metadata["session"]["previous_file"] == broken.name
    assert r2.metadata["schedule"]["json"] == r.metadata["schedule"]["json"]
    ev2 = [m.message for m in r2.messages(["/trial"])]
    assert ev2[0].event == "countdown" and ev2[0].trial_index == 2  # first unfinished trial
    done = {t.trial_index for t in ev if t.event == "stopped"} | {t.trial_index for t in ev2 if t.event == "stopped"}
    assert done == set(range(6))
    assert [m.message.event for m in r2.messages(["/session"])][::len(list(r2.messages(["/session"]))) - 1] \
        == ["resumed", "finished"]
    solo1 = {m.message.participant: m.message.omega for m in rf.messages(["/solo_frequency"])}
    solo2 = {m.message.participant: m.message.omega for m in r2.messages(["/solo_frequency"])}
    assert solo2 == solo1 and len(solo1) == 5  # carried over, not re-estimated
    assert re.search(r"session \S+ \(demo\): finished", out) and "1 in earlier" not in out
    assert "2 in earlier parts" in out
    # the recovered part and the resumed one are analysed as one session
    groups = analyze(capsys, parts)["groups"]
    assert len(groups) == 1 and groups[0]["session_id"] == r.session_id
    assert groups[0]["n_trials"] == 6 and groups[0]["n_incomplete_trials"] == 0
    assert list(groups[0]["conditions"]) == ["P", "CA", "NA", "CA-RC", "CA-RF"]


def test_sigterm_mid_trial_finishes_the_file_and_marks_the_trial_aborted(tmp_path, tracking_policy):
    proto = lab_protocol(tmp_path, tracking_policy, trial_s=2, countdown_s=0.5, rest_s=0.2, timeout_s=3)
    rec = tmp_path / "rec"
    proc = server("--protocol", str(proto), "--record", str(rec), cwd=tmp_path)
    lines = []
    try:
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if re.match(r"\[2/6\] \S+: trial", line):
                time.sleep(0.5)
                proc.send_signal(signal.SIGTERM)  # the server only: it stops its synthetic humans itself
                break
        out = "".join(lines) + proc.communicate(timeout=60)[0]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    assert proc.returncode == 1, out[-3000:]
    assert re.search(r"session \S+ \(demo\): aborted \(stopped by signal\)", out)
    assert "resume with: chronos-server --resume" in out
    path = recording_path(out)
    r = RecordingReader(path)
    assert not r.truncated  # finished cleanly: summary and footer written
    with open(path, "rb") as f:
        assert make_reader(f).get_summary() is not None
    trials = [m.message for m in r.messages(["/trial"])]
    assert trials[-1].event == "aborted" and trials[-1].trial_index == 1
    assert trials[-1].reason == "stopped by signal"
    assert [m.message.event for m in r.messages(["/session"])][-1] == "aborted"
    time.sleep(0.5)
    assert subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True).stdout == b""  # no orphans
