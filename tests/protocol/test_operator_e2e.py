"""The operator's desk on a real session: in-process coordinator over real Zenoh (loopback), three
synthetic humans (chronos-synth), a tiny protocol; the desk pauses, resumes and ends the session,
and the recording read back holds the operator's actions and the participant information."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from chronos_py.protocol.feed import CoordinatorFeed
from chronos_py.protocol.operator import OperatorAction
from chronos_py.protocol.records import OperatorRecord, ParticipantInfo, SessionEvent, TrialEvent
from chronos_py.protocol.runner import SessionRun
from chronos_py.protocol.session import prepare_session
from chronos_py.recording import RecordingReader
from chronos_py.server import Coordinator
from chronos_py.wire.zconfig import free_tcp_port, make_config

pytestmark = [pytest.mark.integration]

TINY = """\
version: 1
name: tiny
participants: 3
seed: 3
participant_fields: [age]
timing: {trial_s: 1.5, countdown_s: 0.3, rest_s: 0.2, wait_timeout_s: 60}
questionnaire: {timeout_s: 2}
graphs:
  ring: {kind: ring}
  none: {kind: solo}
avatars:
  naive: {kind: naive}
conditions:
  Solo: {graph: none, questionnaire: false, estimates_frequency: true}
  P: {graph: ring}
  NA: {graph: ring, avatar: naive}
blocks:
  - {conditions: [Solo], order: fixed}
  - {conditions: [P, NA, P], order: fixed}
"""


def wait_until(pred, timeout_s=60.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_desk_pauses_resumes_and_ends_a_real_session(tmp_path):
    proto = tmp_path / "tiny.yaml"
    proto.write_text(TINY)
    plan = prepare_session(proto, tmp_path / "rec", session="desk")
    port = free_tcp_port()
    rec = plan.open_recorder()
    feed = CoordinatorFeed(rec)
    synth = None
    try:
        with Coordinator(session=plan.wire_session, zenoh_config=make_config(
                "router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False),
                sink=feed, roster=set(plan.protocol.ids)) as coord:
            run = SessionRun(coord, plan, rec, feed, console=None, linger_s=0.2)
            desk = run.desk
            for pid in (1, 2, 3):
                desk.set_participant_info(pid, f"S-{pid:03d}", {"age": str(20 + pid)})
            synth = subprocess.Popen([sys.executable, "-m", "chronos_py.cli.synth", "--participants", "1-3",
                                      "--connect", f"tcp/127.0.0.1:{port}", "--session", plan.wire_session,
                                      "--seed", "0", "--no-multicast-scouting"], stdin=subprocess.DEVNULL)
            seen: list[str] = []

            def operator():
                status = desk.status
                assert wait_until(lambda: status().state == "trial" and status().trial_index == 1)
                seen.append(desk.request(OperatorAction.PAUSE, "a break", source="test"))
                assert wait_until(lambda: status().paused)
                seen.append("paused")
                time.sleep(0.5)
                desk.request(OperatorAction.RESUME, source="test")
                assert wait_until(lambda: status().state == "trial" and status().trial_index == 2)
                desk.request(OperatorAction.END, "enough for the test", source="test")

            t = threading.Thread(target=operator, daemon=True)
            t.start()
            summary = run.run()
            t.join(10)
            status = desk.status()
    finally:
        rec.close()
        if synth is not None:
            synth.terminate()
            synth.wait(10)
    assert seen[-1] == "paused"
    assert summary.status == "ended" and summary.exit_code == 0 and summary.completed == 2
    assert status.state == "finished"
    assert [e.action for e in status.events if e.kind == "operator"] == ["pause", "resume", "end"]
    assert {e.pid for e in status.events if e.kind == "join"} == {1, 2, 3}
    r = RecordingReader(plan.recording_path)
    assert not r.truncated and not r.decode_errors
    ops = [m.message for m in r.messages(["/operator"])]
    assert all(isinstance(o, OperatorRecord) for o in ops)
    assert [(o.action, o.reason, o.source) for o in ops] == [
        ("pause", "a break", "test"), ("resume", "", "test"), ("end", "enough for the test", "test")]
    info = {m.message.participant: m.message for m in r.messages(["/participant_info"])}
    assert all(isinstance(i, ParticipantInfo) for i in info.values())
    assert {p: (i.subject_code, i.fields) for p, i in info.items()} == {
        p: (f"S-{p:03d}", {"age": str(20 + p)}) for p in (1, 2, 3)}
    trials = [(m.message.trial_index, m.message.event) for m in r.messages(["/trial"])
              if isinstance(m.message, TrialEvent)]
    assert (2, "aborted") in trials and (1, "stopped") in trials and (3, "countdown") not in trials
    assert [m.message.event for m in r.messages(["/session"]) if isinstance(m.message, SessionEvent)][-1] == "ended"
    # nothing the participants received names a subject code
    for m in r.messages(["/control", "/view", "/prompt"]):
        assert "S-00" not in m.message.model_dump_json()
    # the session can be resumed: the ended trial runs again
    plan2 = prepare_session(None, tmp_path / "rec", resume=plan.recording_path)
    assert plan2.completed == {0, 1} and plan2.first_trial == 2
