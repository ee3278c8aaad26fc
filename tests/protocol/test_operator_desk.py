"""The operator's controls on the session machine, driven by a simulated clock: pause after the
trial / resume, repeat, skip, end, start now, participant information, the event log, refusals,
and a resumed session that continues the schedule after repeats and skips."""

from __future__ import annotations

import pytest

from chronos_py.protocol.commands import Notice, Observation, Record, SetState
from chronos_py.protocol.machine import SessionMachine
from chronos_py.protocol.operator import ControlRefused, OperatorAction
from chronos_py.protocol.records import OperatorRecord, ParticipantInfo, SessionEvent, TrialEvent
from chronos_py.protocol.schedule import make_schedule
from chronos_py.protocol.session import prepare_session
from chronos_py.protocol.spec import load_protocol
from chronos_py.resources import data_dir

from session_world import World

A = OperatorAction


def _machine(spec=None, **kw):
    spec = spec or load_protocol("demo")
    return SessionMachine(spec, make_schedule(spec), "S", policy_paths={"ca": "ca.pt"}, **kw)


def run_until(w: World, pred, max_s=300.0):
    t_end = w.now + int(max_s * 1e9)
    while not pred() and not w.m.done and w.now < t_end:
        w.run(max_s=0.025)
    assert pred(), f"never reached (state {w.m.state})"


def in_trial(m, index):
    return lambda: m.state == "trial" and m.current.index == index


def events(w, kind):
    return [(t.trial_index, t.event) for t in w.records(TrialEvent)] if kind is TrialEvent else w.records(kind)


def test_pause_after_the_trial_then_resume():
    m = _machine()
    w = World(m, answer_with=lambda a: 0)
    run_until(w, in_trial(m, 1))
    assert "pauses" in m.desk.request(A.PAUSE, "participant 3 asked for a break")
    with pytest.raises(ControlRefused, match="already requested"):
        m.desk.request(A.PAUSE)
    w.run(max_s=0.05)
    with pytest.raises(ControlRefused, match="already requested"):
        m.desk.request(A.PAUSE)
    assert m.state == "trial"  # the running trial goes on
    run_until(w, lambda: m.state == "paused")
    st = m.desk.status()
    assert st.state == "paused" and st.paused and st.trial_index == 2
    assert [e.status for e in st.schedule[:3]] == ["done", "done", "pending"]
    w.run(max_s=30)  # stays paused
    assert m.state == "paused" and not [e for e in events(w, TrialEvent) if e[0] == 2]
    assert [c for c in w.cmds if isinstance(c, SetState)][-1].state == "rest"  # the clients rest
    m.desk.request(A.RESUME, source="test")
    w.run(max_s=0.05)
    with pytest.raises(ControlRefused, match="not paused"):
        m.desk.request(A.RESUME)
    w.run()
    assert m.summary.status == "finished" and m.summary.completed == 6
    ops = w.records(OperatorRecord)
    assert [(o.action, o.state) for o in ops] == [("pause", "trial"), ("resume", "paused")]
    assert ops[0].reason == "participant 3 asked for a break" and ops[1].source == "test"
    assert [e.action for e in m.desk.status().events if e.kind == "operator"] == ["pause", "resume"]


def test_resume_cancels_a_pending_pause():
    m = _machine()
    w = World(m, answer_with=lambda a: 0)
    run_until(w, in_trial(m, 1))
    m.desk.request(A.PAUSE)
    w.run(max_s=0.05)
    m.desk.request(A.RESUME)
    w.run()
    assert not [c for c in w.cmds if isinstance(c, SetState) and c.message.startswith("Paused")]
    assert m.summary.status == "finished" and m.summary.completed == 6


def test_repeat_the_current_and_the_last_trial():
    m = _machine()
    w = World(m, answer_with=lambda a: 0)
    run_until(w, in_trial(m, 1))
    m.desk.request(A.REPEAT, "the mouse fell")
    w.run(max_s=0.05)
    with pytest.raises(ControlRefused, match="already runs again"):
        m.desk.request(A.REPEAT)
    run_until(w, lambda: m.state == "rest" and m.last.index == 1 and
              sum(1 for e in events(w, TrialEvent) if e == (1, "stopped")) == 2)
    m.desk.request(A.REPEAT)  # in the rest after trial 1's second run: the last trial again
    w.run()
    stopped = [i for i, e in events(w, TrialEvent) if e == "stopped"]
    assert stopped == [0, 1, 1, 1, 2, 3, 4, 5]
    assert m.summary.completed == 6 and m.summary.repeated == 2 and m.summary.status == "finished"
    assert [o.trial_index for o in w.records(OperatorRecord)] == [1, 1]


def test_skip_the_next_trial():
    m = _machine()
    w = World(m, answer_with=lambda a: 0)
    run_until(w, in_trial(m, 1))
    assert "skipped" in m.desk.request(A.SKIP)
    w.run()
    ev = events(w, TrialEvent)
    assert (2, "skipped") in ev and (2, "countdown") not in ev
    assert [i for i, e in ev if e == "stopped"] == [0, 1, 3, 4, 5]
    assert m.summary.skipped == [2] and m.summary.completed == 5 and m.summary.status == "finished"
    assert "1 skipped" in m.summary.render()


def test_skip_while_waiting_skips_the_awaited_trial_and_nothing_left_refuses():
    m = _machine()
    w = World(m, present=(1, 2, 3, 4))
    run_until(w, lambda: m.state == "waiting" and m.desk.status().state == "waiting")
    m.desk.request(A.SKIP)
    w.run(max_s=0.05)
    assert m.current.index == 1 and m.state == "waiting"
    for _ in range(5):
        m.desk.request(A.SKIP)
        w.run(max_s=0.05)
    assert m.done and m.summary.status == "finished" and len(m.summary.skipped) == 6
    with pytest.raises(ControlRefused, match="over"):
        m.desk.request(A.SKIP)


def test_end_is_graceful_and_everything_after_it_is_refused():
    m = _machine()
    w = World(m, answer_with=lambda a: 0)
    run_until(w, in_trial(m, 3))
    m.desk.request(A.END, "fire alarm")
    with pytest.raises(ControlRefused, match="ending"):
        m.desk.request(A.PAUSE)
    w.run(max_s=0.05)
    assert m.done and m.summary.status == "ended" and m.summary.exit_code == 0
    assert events(w, TrialEvent)[-1] == (3, "aborted")
    sess = w.records(SessionEvent)[-1]
    assert sess.event == "ended" and "fire alarm" in sess.message
    assert m.desk.status().state == "finished"
    assert "resume with" in m.summary.render()
    for action in A:
        with pytest.raises(ControlRefused, match="over"):
            m.desk.request(action)


def test_start_now_without_the_missing_participant():
    m = _machine()
    w = World(m, present=(1, 2, 3, 4), answer_with=lambda a: 0)
    w.run(max_s=1)
    assert m.state == "waiting"
    with pytest.raises(ControlRefused, match="not paused"):
        m.desk.request(A.RESUME)
    with pytest.raises(ControlRefused, match="no trial has run"):
        m.desk.request(A.REPEAT)
    m.desk.request(A.START, "p5 is ill")
    w.run()
    assert m.summary.status == "finished" and m.summary.completed == 6
    op = w.records(OperatorRecord)[0]
    assert op.action == "start" and op.participants == [5] and op.state == "waiting"
    assert all(t.missing == [5] for t in w.records(TrialEvent) if t.event == "stopped")


def test_start_now_refusals():
    m = _machine()
    w = World(m, present=())
    w.run(max_s=0.1)
    with pytest.raises(ControlRefused, match="no participant is present"):
        m.desk.request(A.START)
    w.present = {1, 2, 3, 4, 5}
    run_until(w, lambda: m.state == "countdown")
    with pytest.raises(ControlRefused, match="while waiting"):
        m.desk.request(A.START)
    spec = load_protocol("demo").model_copy(update={"participant_loss": "abort"})
    m2 = _machine(spec)
    w2 = World(m2, present=(1, 2))
    w2.run(max_s=0.1)
    with pytest.raises(ControlRefused, match="participant_loss: abort"):
        m2.desk.request(A.START)


def test_reason_and_action_validation():
    m = _machine()
    World(m).run(max_s=0.1)
    with pytest.raises(ValueError, match="at most 500"):
        m.desk.request(A.PAUSE, "x" * 501)
    with pytest.raises(ValueError):
        m.desk.request("dance")
    assert m.desk.request("pause", "x" * 500)


def test_participant_information_before_the_first_trial_only():
    m = _machine()
    assert m.desk.status().participant_fields == ("age", "handedness")
    w = World(m, present=(1, 2, 3, 4))
    w.run(max_s=0.1)
    m.desk.set_participant_info(1, "S-017", {"age": "24", "handedness": "left"})
    m.desk.set_participant_info(2, "S-018", {})
    with pytest.raises(ValueError, match="unknown participant field"):
        m.desk.set_participant_info(3, "S-019", {"shoe_size": "44"})
    with pytest.raises(ValueError, match="not in this session"):
        m.desk.set_participant_info(9, "S-020", {})
    with pytest.raises(ValueError, match="empty"):
        m.desk.set_participant_info(3, "  ", {})
    with pytest.raises(ValueError, match="at most 200"):
        m.desk.set_participant_info(3, "S-021", {"age": "9" * 201})
    w.run(max_s=0.1)
    info = w.records(ParticipantInfo)
    assert [(i.participant, i.subject_code, i.fields) for i in info] == [
        (1, "S-017", {"age": "24", "handedness": "left"}), (2, "S-018", {})]
    assert m.desk.status().participant_info[1] == {"subject_code": "S-017", "age": "24", "handedness": "left"}
    w.present.add(5)
    run_until(w, lambda: m.state == "countdown")
    with pytest.raises(ControlRefused, match="first trial has started"):
        m.desk.set_participant_info(3, "S-019", {})
    # what is recorded is never in a command for the clients
    assert not any("S-017" in repr(c) for c in w.cmds if not isinstance(c, Record))


def test_event_log_joins_leaves_notices_and_the_waiting_line():
    m = _machine()
    w = World(m, present=(1, 2))
    w.run(max_s=0.1)
    w.present.add(3)
    w.run(max_s=0.1)
    w.present.discard(1)
    w.run(max_s=0.1)
    obs_notice = Notice(w.now, "refused", 7, "p7 refused: unknown_participant")
    m.step(Observation(w.now, set(w.present), notices=[obs_notice]))
    log = [(e.kind, e.pid) for e in m.desk.status().events]
    assert log == [("join", 1), ("join", 2), ("join", 3), ("leave", 1), ("refused", 7)]
    # re-announced at each join and leave; the counts travel as the event's present / expected
    waiting = [(c.message, c.expected) for c in w.cmds if isinstance(c, SetState) and c.state == "waiting"]
    assert waiting == [("Waiting for participants", 5)] * 3
    assert len([s for s in w.records(SessionEvent) if s.event == "waiting"]) == 1


def test_summary_names_who_did_not_move_or_answer():
    m = _machine()
    World(m, still=(4,), answer_with=lambda a: None if a.pid == 2 else 0).run()
    text = m.summary.render()
    assert all(o.still == [4] for o in m.summary.outcomes)
    assert "did not move in trial 1 (Solo): p4" in text
    assert "did not answer after trial 2" in text and "p2" in text.split("did not answer after trial 2")[1]
    st = m.desk.status()
    assert st.answered[2] == "no" and st.answered[1] == "yes"
    assert set(st.solo_omega) == {1, 2, 3, 4, 5} and set(st.condition_means) == set(m.spec.conditions)


def test_a_resumed_session_continues_after_repeats_and_skips(tmp_path):
    lab = tmp_path / "lab.yaml"
    (tmp_path / "pol.pt").write_bytes(b"not read here")
    lab.write_text((data_dir("protocols") / "demo.yaml").read_text().replace("file: ca_dqn.pt", "file: pol.pt"))
    plan = prepare_session(lab, tmp_path / "rec")
    m = SessionMachine(plan.protocol, plan.schedule, plan.session_id, policy_paths={"ca": "ca.pt"})
    m.desk.set_participant_info(1, "S-1", {"age": "30"})
    w = World(m, answer_with=lambda a: 0)
    run_until(w, in_trial(m, 1))
    m.desk.request(A.SKIP)  # trial 2
    w.run(max_s=0.05)
    m.desk.request(A.REPEAT)  # trial 1 again
    w.run(max_s=0.05)
    run_until(w, lambda: m.state == "rest")  # trial 1 ran once; its repeat is next
    m.desk.request(A.END)
    w.run(max_s=0.05)
    assert m.summary.status == "ended"
    with plan.open_recorder(flush_interval_s=0) as rec:
        for c in w.cmds:
            if isinstance(c, Record):
                rec.write(c.topic, c.message, c.time_ns)
    plan2 = prepare_session(None, tmp_path / "rec", resume=plan.recording_path)
    assert plan2.completed == {0, 1} and plan2.skipped == {2} and plan2.repeats == [1]
    assert plan2.first_trial == 1
    assert plan2.resume.participant_info == {1: {"subject_code": "S-1", "age": "30"}}
    m2 = SessionMachine(plan2.protocol, plan2.schedule, plan2.session_id, policy_paths={"ca": "ca.pt"},
                        completed=plan2.completed, skipped=plan2.skipped, repeats=plan2.repeats,
                        solo=plan2.resume.solo, participant_info=plan2.resume.participant_info, part=1)
    w2 = World(m2, answer_with=lambda a: 0).run()
    assert [i.subject_code for i in w2.records(ParticipantInfo)] == ["S-1"]  # every part is self-contained
    assert [i for i, e in events(w2, TrialEvent) if e == "stopped"] == [1, 3, 4, 5]
    assert m2.summary.status == "finished" and m2.summary.completed == 5


def test_a_replaced_participant_resting_is_not_named_as_not_moving():
    m = _machine()
    w = World(m, still=(1, 2, 3, 4, 5), answer_with=lambda a: 0)
    w.run()
    replaced = {t.trial_index: t.setup.avatar.replaces for t in w.records(TrialEvent)
                if t.event == "countdown" and t.setup is not None and t.setup.avatar is not None
                and t.setup.avatar.replaces}
    assert replaced, "the demo protocol has replacing conditions (CA-RC, CA-RF)"
    for o in m.summary.outcomes:
        expected = sorted({1, 2, 3, 4, 5} - {replaced.get(o.index)})
        assert o.still == expected, (o.index, o.condition, o.still)
