"""prepare_session / open_recorder / resume state on real MCAP files (no network)."""

from __future__ import annotations

import json

import pytest

from chronos_py.policy import DEFAULT_CA_POLICY
from chronos_py.protocol.records import SoloFrequency, TrialEvent
from chronos_py.protocol.session import ResumeError, prepare_session
from chronos_py.protocol.spec import ProtocolError
from chronos_py.recording import RecordingReader
from chronos_py.resources import data_dir
from chronos_py.security.preflight import PreflightError
from chronos_py.wire.records import PhaseEstimates


@pytest.fixture
def lab(tmp_path):
    """demo.yaml as a lab file whose policy is a (non-TorchScript) file beside it: only hashed here."""
    (tmp_path / "pol.pt").write_bytes(b"not really torchscript, only hashed here")
    (tmp_path / "pol.json").write_text(json.dumps({"kind": "ca_dqn_v1", "dt": 0.025}))
    text = (data_dir("protocols") / "demo.yaml").read_text().replace(f"file: {DEFAULT_CA_POLICY}", "file: pol.pt")
    p = tmp_path / "lab.yaml"
    p.write_text(text)
    return p


def test_new_session_plan_and_recorder_metadata(lab, tmp_path):
    plan = prepare_session(lab, tmp_path / "rec", seed=11)
    assert plan.schedule.seed == 11 and len(plan.schedule) == 6 and plan.first_trial == 0
    assert plan.recording_path == tmp_path / "rec" / f"{plan.session_id}.mcap"
    assert plan.wire_session == plan.session_id and plan.part == 0   # the key prefix is the id
    assert plan.policies["ca"]["file"] == "pol.pt" and len(plan.policies["ca"]["sha256"]) == 64
    assert plan.policy_path("ca").endswith("pol.pt")
    with plan.open_recorder({"server": {"tick_hz": 40}}) as rec:
        assert rec.path == plan.recording_path
    r = RecordingReader(plan.recording_path)
    md = r.metadata
    assert r.session_id == plan.session_id and not r.truncated
    assert md["protocol"]["yaml"] == lab.read_text() and md["protocol"]["name"] == "demo"
    assert json.loads(md["schedule"]["json"])["seed"] == 11
    assert json.loads(md["roster"]["expected"]) == [1, 2, 3, 4, 5]
    assert json.loads(md["policies"]["json"])["ca"]["metadata"] == {"kind": "ca_dqn_v1", "dt": 0.025}
    assert md["server"]["tick_hz"] == "40" and md["software"]["chronos_py"]
    assert md["session"]["wire_session"] == plan.session_id and "hostname" in md["host"]


def test_clear_errors_before_anything_starts(lab, tmp_path):
    with pytest.raises(ProtocolError, match="no protocol given"):
        prepare_session(None, tmp_path)
    with pytest.raises(ProtocolError, match="not found"):
        prepare_session("no_such.yaml", tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text(lab.read_text().replace("file: pol.pt", "file: missing.pt"))
    with pytest.raises(ProtocolError, match=r"policies\.ca\.file"):
        prepare_session(bad, tmp_path)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(PreflightError, match="not a folder"):
        prepare_session(lab, tmp_path / "afile")
    with pytest.raises(ValueError, match="session id"):
        prepare_session(lab, tmp_path, session="bad/id")
    with pytest.raises(ResumeError, match="does not exist"):
        prepare_session(None, tmp_path, resume=tmp_path / "nope.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n")  # a header-less stub
    with pytest.raises(ResumeError):
        prepare_session(None, tmp_path, resume=junk)


def test_resume_state_from_a_cut_recording(lab, tmp_path):
    plan = prepare_session(lab, tmp_path / "rec")
    rec = plan.open_recorder(flush_interval_s=0)
    now = 10**18

    def event(t, kind, at, **kw):
        return TrialEvent(session_id=plan.session_id, trial_index=t.index, n_trials=len(plan.schedule),
                          condition=t.condition, event=kind, time_ns=at, block=t.block,
                          repetition=t.repetition, planned_duration_s=4.0, **kw)

    for t in plan.schedule.trials[:2]:
        rec.write("/trial", event(t, "started", now))
        rec.write("/trial", event(t, "stopped", now + 1, started_ns=now, stopped_ns=now + 1))
    rec.write("/solo_frequency", SoloFrequency(session_id=plan.session_id, participant=2, omega=4.1,
                                               per_trial=[4.1], trials=[0], time_ns=now))
    rec.write("/trial", event(plan.schedule.trials[2], "started", now + 5))
    ph = PhaseEstimates(tick=1, server_time_ns=now, participants=[1], x=[0.0], theta=[0.0], amp_pos=[1.0],
                        amp_neg=[1.0], fresh=[True], r_net=1.0, r_tot=1.0)
    rec.write("/phases", ph)
    rec.flush()
    # simulate kill -9: copy the file as it is on disk (never finished)
    src = plan.recording_path
    data = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data)
    rec._stream.close()  # abandon the writer without finishing
    assert RecordingReader(cut).truncated
    plan2 = prepare_session("five_conditions.yaml", tmp_path / "rec", resume=cut, session="lab1")
    assert plan2.session_id == plan.session_id and plan2.part == 1
    assert plan2.schedule == plan.schedule and plan2.protocol == plan.protocol  # the recorded ones
    assert plan2.completed == {0, 1} and plan2.first_trial == 2
    assert plan2.resume.solo == {2: {0: 4.1}}
    assert plan2.recording_path.name == f"{plan.session_id}.resume1.mcap"
    assert plan2.wire_session == "lab1"
    with plan2.open_recorder() as rec2:
        pass
    md = RecordingReader(plan2.recording_path).metadata["session"]
    assert md["previous_file"] == "cut.mcap" and json.loads(md["completed_before"]) == [0, 1]
    # resuming the resumed file knows about trials of both parts
    plan3 = prepare_session(None, tmp_path / "rec", resume=plan2.recording_path)
    assert plan3.completed == {0, 1} and plan3.part == 2 and plan3.wire_session == "lab1"
