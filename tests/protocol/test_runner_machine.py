"""SessionMachine driven by a simulated clock (pure logic, no network)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from chronos_py.core.angles import wrap
from chronos_py.protocol.commands import ApplyTrial
from chronos_py.protocol.records import QuestionnaireResult, SessionEvent, SoloFrequency, TrialEvent
from chronos_py.protocol.machine import SessionMachine
from chronos_py.protocol.phaselog import PhaseLog
from chronos_py.protocol.schedule import make_schedule
from chronos_py.protocol.solo import choose_replaced, mean_frequency
from chronos_py.protocol.spec import load_protocol
from chronos_py.wire.records import PhaseEstimates

from session_world import NATURAL, World

def _machine(name="demo", **kw):
    spec = load_protocol(name)
    return SessionMachine(spec, make_schedule(spec), "S", policy_paths={"ca": "ca.pt"}, **kw)


def test_demo_session_runs_every_condition_in_order_with_questionnaires():
    m = _machine()
    w = World(m, answer_with=lambda ask: ask.options[-1]).run()
    assert m.done and m.summary.status == "finished" and m.summary.exit_code == 0
    trials = w.records(TrialEvent)
    stopped = [t for t in trials if t.event == "stopped"]
    assert [t.condition for t in stopped] == [t.condition for t in m.schedule.trials]
    assert stopped[0].condition == "Solo"
    for t in stopped:  # duration as planned (to a tick)
        assert abs((t.stopped_ns - t.started_ns) / 1e9 - m.spec.trial_seconds(t.condition)) <= 0.03
        assert t.r_net_mean == 0.5 and t.r_tot_mean == 0.6
    # trial lifecycle order
    for i in range(len(m.schedule)):
        assert [t.event for t in trials if t.trial_index == i] == ["countdown", "started", "stopped"]
    assert w.states[-1] == "end"
    sess = w.records(SessionEvent)
    assert sess[0].event == "started" and sess[-1].event == "finished"


def test_solo_frequencies_and_replacement_closest_farthest():
    m = _machine()
    w = World(m, answer_with=lambda ask: 0).run()
    solo = {s.participant: s.omega for s in w.records(SoloFrequency)}
    for p, w_true in NATURAL.items():
        assert solo[p] == pytest.approx(w_true, abs=1e-6)
    setups = {c.setup.condition: c.setup for c in w.cmds if isinstance(c, ApplyTrial)}
    rc, rf = setups["CA-RC"].avatar, setups["CA-RF"].avatar
    assert rc.replaces == 3 and rf.replaces == 5
    assert rc.group_mean_frequency == pytest.approx(np.mean(list(NATURAL.values())))
    assert rc.attach == (2, 4) and rc.observes == (2, 4) and rc.replaced_behaviour == "rest"  # ring neighbours of p3
    assert setups["CA"].avatar.attach == (1, 2, 3, 4, 5) and setups["CA"].avatar.replaces is None
    assert setups["CA"].avatar.policy == "ca.pt" and setups["NA"].avatar.kind == "naive"
    assert setups["P"].avatar is None and setups["Solo"].graph == "solo"
    assert setups["Solo"].matrix().sum() == 0
    assert setups["P"].matrix().sum() == 10  # undirected 5-ring


def test_questionnaire_chance_correctness_and_timeouts():
    m = _machine()
    w = World(m, answer_with=lambda ask: ask.options[-1]).run()  # everyone picks the last ball
    res = w.records(QuestionnaireResult)
    by_cond = {}
    for r in res:
        by_cond.setdefault(r.condition, []).append(r)
    assert "Solo" not in by_cond  # questionnaire: false
    # CA: 2 neighbours + avatar = 3 balls + none -> chance 1/4
    ca = by_cond["CA"]
    assert len(ca) == 5 and all(r.n_options == 4 and r.chance_level == 0.25 for r in ca)
    assert all(r.avatar_present and r.correct_option == r.avatar_slot for r in ca)
    assert all(r.correct == (r.choice == r.avatar_slot) for r in ca)
    # P: no avatar -> correct answer is none (0); choosing a ball is wrong
    assert all(r.correct_option == 0 and r.correct is False for r in by_cond["P"])
    # CA-RC: the replaced participant sees nothing and is not asked
    rc = by_cond["CA-RC"]
    assert sorted(r.participant for r in rc) == [1, 2, 4, 5]
    assert {r.n_options for r in rc if r.participant in (2, 4)} == {3}  # avatar + 1 neighbour + none
    assert {r.n_options for r in rc if r.participant in (1, 5)} == {3}  # 2 neighbours + none


def test_unanswered_questions_time_out_and_are_recorded():
    m = _machine()
    w = World(m, answer_with=None).run()
    res = w.records(QuestionnaireResult)
    assert res and all(not r.answered and r.choice is None and r.correct is None for r in res)
    assert m.done and m.summary.status == "finished"


def test_waits_for_participants_then_times_out():
    m = _machine()  # demo: wait_timeout_s = 60
    w = World(m, present=(1, 2, 3)).run()
    assert m.done and m.summary.status == "aborted" and "missing" in m.summary.reason
    assert m.summary.exit_code == 1
    assert w.states[0] == "waiting" and w.states[-1] == "end"
    assert not [c for c in w.cmds if isinstance(c, ApplyTrial)]
    ev = w.records(SessionEvent)
    assert [e.event for e in ev] == ["started", "waiting", "aborted"]


def test_stop_request_aborts_running_trial_and_resume_skips_finished():
    m = _machine()
    w = World(m, answer_with=lambda a: 0)
    # run until the 3rd trial is running, then request a stop
    while not (m.state == "trial" and m.current.index == 2):
        w.run(max_s=0.025)
    m.request_stop("stopped by signal")
    w.run(max_s=1)
    trials = w.records(TrialEvent)
    assert trials[-1].event == "aborted" and trials[-1].trial_index == 2
    assert m.summary.status == "aborted" and m.summary.completed == 2
    done = {t.trial_index for t in trials if t.event == "stopped"}
    solo = {s.participant: dict(zip(s.trials, s.per_trial)) for s in w.records(SoloFrequency)}
    # resume: a new machine continues at trial 2 with the recorded Solo estimates
    m2 = _machine(completed=done, solo=solo, part=1, previous_file="S.mcap")
    w2 = World(m2, answer_with=lambda a: 0).run()
    t2 = w2.records(TrialEvent)
    assert t2[0].trial_index == 2 and t2[0].event == "countdown"
    assert {t.trial_index for t in t2 if t.event == "stopped"} == set(range(2, 6))
    assert m2.summary.completed == 6 and m2.summary.status == "finished"
    assert w2.records(SessionEvent)[0].event == "resumed"
    rf = [c.setup for c in w2.cmds if isinstance(c, ApplyTrial) and c.setup.condition == "CA-RF"][0]
    assert rf.avatar.replaces == 5  # from the carried-over Solo frequencies


def test_participant_loss_abort_reruns_the_trial():
    spec = load_protocol("demo").model_copy(update={"participant_loss": "abort"})
    m = SessionMachine(spec, make_schedule(spec), "S", policy_paths={"ca": "ca.pt"})
    w = World(m, answer_with=lambda a: 0)
    while not (m.state == "trial" and m.current.index == 1):
        w.run(max_s=0.025)
    w.present.discard(4)
    w.run(max_s=2)
    assert m.state == "waiting" and m.current.index == 1
    w.present.add(4)
    w.run()
    ev = [(t.trial_index, t.event) for t in w.records(TrialEvent) if t.trial_index == 1]
    assert ev == [(1, "countdown"), (1, "started"), (1, "aborted"), (1, "countdown"), (1, "started"), (1, "stopped")]
    assert m.summary.status == "finished"


def test_mean_frequency_and_choice():
    t = np.arange(0, 4, 0.025)
    t_ns = (t * 1e9).astype(np.int64) + 123
    th = np.stack([wrap(4.3 * t + 1), wrap(-2.0 * t)], 1)
    th[5, 0] = np.nan
    assert mean_frequency(th, t_ns) == pytest.approx([4.3, -2.0])
    assert math.isnan(mean_frequency(np.zeros((2, 1)), t_ns[:2])[0])
    assert choose_replaced({1: 3.0, 2: 4.0, 3: 5.5}, "closest")[0] == 2
    assert choose_replaced({1: 3.0, 2: 4.0, 3: 5.5, 4: float("nan")}, "farthest")[0] == 3
    with pytest.raises(ValueError):
        choose_replaced({1: float("nan")}, "closest")


def test_replacement_without_solo_falls_back_to_a_seeded_draw():
    spec = load_protocol("demo")
    m = SessionMachine(spec, make_schedule(spec), "S", policy_paths={"ca": "ca.pt"})
    t = [t for t in m.schedule.trials if t.condition == "CA-RC"][0]
    s1, note = m.build_setup(t)
    s2, _ = m.build_setup(t)
    assert note and "random" in note and s1 == s2 and s1.avatar.replaces in spec.ids


def test_phase_log_filters_window_and_stale():
    log = PhaseLog()
    log.add(PhaseEstimates(tick=0, server_time_ns=5, participants=[1], x=[0.0], theta=[0.1], amp_pos=[1.0],
                           amp_neg=[1.0], fresh=[True], r_net=1, r_tot=1))  # not collecting
    log.start()
    for k in range(10):
        log.add(PhaseEstimates(tick=k, server_time_ns=10 + k, participants=[1, 2], x=[0.0, 0.0],
                               theta=[0.1 * k, 0.2], amp_pos=[1.0, 1.0], amp_neg=[1.0, 1.0],
                               fresh=[True, k % 2 == 0], r_net=1, r_tot=1))
    s = log.take(12, 17)
    assert list(s[1][0]) == [12, 13, 14, 15, 16, 17] and list(s[2][0]) == [12, 14, 16]
