"""The session as a state machine: pure logic, time and observations are passed in.

:meth:`SessionMachine.step` takes an :class:`~chronos_py.protocol.commands.Observation` and
returns commands (ApplyTrial, SetState, Ask, Record); no clock, no network. Per trial::

    waiting (for every expected participant not excused; timing.wait_timeout_s) -> setup (the
    coordinator applies graph and avatar) -> countdown -> trial -> questionnaire (if the condition
    asks; until all answered or timeout) -> rest -> ...

After the last trial the state is ``end`` and a ``finished`` session event is recorded. Between
states the machine applies the operator's requests from its :class:`SessionDesk` (start now,
pause after this trial, resume, repeat, skip, end) and records each on ``/operator``.
"""

from __future__ import annotations

import math
from collections import deque
import numpy as np

from .commands import Answer, ApplyTrial, Observation, Record, SetState
from .desk import SessionDesk
from .operator import OperatorAction, OperatorEvent, ScheduleEntry, SessionStatus
from .phaselog import STILL_RANGE, PhaseLog, TrialSeries
from .questionnaire import QuestionRound
from .records import OperatorRecord, ParticipantInfo, QuestionnaireResult, SessionEvent, SoloFrequency, TrialEvent
from .schedule import Schedule, ScheduledTrial
from .session import (TOPIC_OPERATOR, TOPIC_PARTICIPANT_INFO, TOPIC_QUESTIONNAIRE, TOPIC_SESSION, TOPIC_SOLO,
                      TOPIC_TRIAL)
from .setups import build_setup
from .solo import mean_frequency
from .spec import ProtocolSpec
from .summary import SessionSummary, TrialOutcome, fmt
from .trial import TrialSetup

#: a Solo frequency below this (rad/s; one cycle in more than 12 s) means the hand did not
#: oscillate: people asked to move at their own pace do so at several rad/s
STILL_OMEGA = 0.5
RUNNING = ("setup", "countdown", "trial")
TIMED = ("countdown", "trial", "questionnaire", "rest")


class SessionMachine:
    """One part of a session. ``completed`` / ``skipped``: trial indices done or skipped in
    earlier parts; ``repeats``: trial indices the operator asked to run again that have not run
    yet; ``solo``: pid -> {trial index: rad/s}; ``participant_info``: pid -> subject code and
    fields entered earlier. ``stop_completes_trial``: a stop request ends a running trial as
    stopped (the free session) instead of aborting it. ``open_ended_trials``: trials last until
    the session is stopped (the free session without a duration)."""

    def __init__(self, spec: ProtocolSpec, schedule: Schedule, session_id: str, *,
                 policy_paths: dict[str, str] | None = None, completed: set[int] = frozenset(),
                 skipped: set[int] = frozenset(), repeats: list[int] = (),
                 solo: dict[int, dict[int, float]] | None = None,
                 participant_info: dict[int, dict[str, str]] | None = None, part: int = 0,
                 previous_file: str | None = None, phase_log: PhaseLog | None = None,
                 recording: str = "", stop_completes_trial: bool = False,
                 open_ended_trials: bool = False, clock=None):
        self.spec = spec
        self.schedule = schedule
        self.session_id = session_id
        self.policy_paths = dict(policy_paths or {})
        self.expected = list(spec.ids)
        self.n_trials = len(schedule)
        self.part = part
        self.previous_file = previous_file
        self.phase_log = phase_log or PhaseLog()
        self.stop_completes_trial = stop_completes_trial
        self.open_ended_trials = open_ended_trials
        by_index = {t.index: t for t in schedule.trials}
        self.pending: deque[ScheduledTrial] = deque(
            [by_index[k] for k in repeats if k in by_index]
            + [t for t in schedule.trials if t.index not in completed and t.index not in skipped])
        self.trial_status: dict[int, str] = {**{k: "done" for k in completed}, **{k: "skipped" for k in skipped}}
        self.solo: dict[int, dict[int, float]] = {int(p): dict(v) for p, v in (solo or {}).items()}
        self.state = "init"
        self.state_since_ns: int | None = None
        self.deadline_ns: int | None = None
        self.current: ScheduledTrial | None = None
        self.last: ScheduledTrial | None = None
        self.setup: TrialSetup | None = None
        self.started_ns: int | None = None
        self.missing: set[int] = set()
        self.excused: set[int] = set()
        self.questions: QuestionRound | None = None
        self.answered: dict[int, str] = {}  # the last questionnaire's, per participant
        self.wait_since_ns: int | None = None
        self._waiting_shown: frozenset[int] | None = None
        self._waiting_recorded = False
        self._note: str | None = None
        self._known_present: set[int] = set()
        self.paused = False
        self.pause_pending = False
        self.repeat_current = False
        self.first_trial_started = False
        self.stop_reason: str | None = None
        self.done = False
        self.late_answers = 0  # answers that came after their questionnaire closed
        self.summary = SessionSummary(session_id, spec.name, recording, self.n_trials,
                                      completed_before=set(completed), skipped=[])
        self.summary.solo = self.solo_means()
        self._carried_info = {int(p): dict(v) for p, v in (participant_info or {}).items()}
        self.now_ns = 0
        #: ``clock``: server time (ns) that stamps operator requests; default the latest step's
        self.desk = SessionDesk(self._status(0), self.expected, clock or (lambda: self.now_ns))
        self.events: list[str] = []  # human-readable progress lines (the driver prints them)

    # -- public ------------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        """End at the next step: abort the running trial (resumable), or, with
        ``stop_completes_trial``, finish it as stopped."""
        if self.stop_reason is None:
            self.stop_reason = reason

    def abort(self, now: int, present: set[int], reason: str) -> list:
        """End the session at once (the driver failed); returns the commands to record it."""
        out: list = []
        if not self.done:
            self._end(now, present, out, "aborted", reason)
        return out

    def solo_means(self) -> dict[int, float]:
        return {p: float(np.mean(list(v.values()))) for p, v in self.solo.items() if v}

    def asked(self, pid: int, question_id: str) -> None:
        """The driver tells the machine the coordinator's question id of an :class:`Ask`."""
        if self.questions is not None:
            self.questions.asked(pid, question_id)

    def trial_seconds(self, condition: str) -> float | None:
        """The planned length of a trial of ``condition`` (None: until stopped)."""
        return None if self.open_ended_trials else self.spec.trial_seconds(condition)

    def progress(self, now: int, live: tuple[float, float]) -> str | None:
        """A live progress line during a trial (None otherwise)."""
        if self.state != "trial" or self.started_ns is None:
            return None
        dur = self.trial_seconds(self.current.condition)
        el = (now - self.started_ns) / 1e9
        of = f"{min(el, dur):4.1f}/{dur:g} s" if dur is not None else f"{el:5.1f} s"
        return (f"{self._tag()}: {of}  <r_net>={fmt(live[0])} <r_tot>={fmt(live[1])}  "
                f"present={sorted(self._known_present)}")

    def build_setup(self, t: ScheduledTrial) -> tuple[TrialSetup, str | None]:
        setup, note = build_setup(self.spec, t, self.n_trials, self.solo_means(), self.policy_paths)
        if self.open_ended_trials:
            setup = setup.model_copy(update={"duration_s": None})
        return setup, note

    # -- the step ----------------------------------------------------------------------------
    def step(self, obs: Observation) -> list:
        """Advance with the observation; returns the commands to execute, in order."""
        if self.done:
            return []
        now, present = obs.now_ns, set(obs.present)
        self.now_ns = now
        out: list = []
        self._note_presence(now, present)
        for n in obs.notices:
            self._log(OperatorEvent(n.t_ns, n.kind, n.text, pid=n.pid))
        if self.state == "init":
            self._enter("waiting", now)
            out.append(self._session_event("resumed" if self.part else "started", now, present,
                                           f"part {self.part}" if self.part else None))
            for pid, info in sorted(self._carried_info.items()):
                out.append(self._info_record(now, pid, info.get("subject_code", ""),
                                             {k: v for k, v in info.items() if k != "subject_code"}))
            self.events.append(f"session {self.session_id}: protocol {self.spec.name}, "
                               f"{len(self.pending)} of {self.n_trials} trials to run")
            self._next(now, present, out)
        for entry in self.desk.take_participant_info():
            out.append(self._info_record(now, entry.pid, entry.subject_code, entry.fields))
            self.events.append(f"participant information for p{entry.pid}: {entry.subject_code}")
        if self.stop_reason is not None:
            self._stop(obs, now, present, out)
        for req in self.desk.take_requests():
            if self.done:
                break
            self._apply(req, now, present, out)
        if not self.done:
            if obs.answers:
                self._take_answers(obs.answers, now, out)
            handler = getattr(self, f"_on_{self.state}", None)
            if handler is not None:
                handler(obs, now, present, out)
        self._publish(now)
        return out

    # -- records and the log -----------------------------------------------------------------
    def _tag(self) -> str:
        t = self.current
        return f"[{t.index + 1}/{self.n_trials}] {t.condition}" if t else ""

    def _log(self, event: OperatorEvent) -> None:
        self.desk.log(event)
        self.events.append(event.text)

    def _trial_event(self, event: str, now: int, trial: ScheduledTrial | None = None, **kw) -> Record:
        t = trial or self.current
        return Record(TOPIC_TRIAL, TrialEvent(
            session_id=self.session_id, trial_index=t.index, n_trials=self.n_trials,
            condition=t.condition, event=event, time_ns=now, block=t.block, repetition=t.repetition,
            planned_duration_s=self.trial_seconds(t.condition), **kw), now)

    def _session_event(self, event: str, now: int, present: set[int], message: str | None = None) -> Record:
        nxt = self.current.index if self.current else (self.pending[0].index if self.pending else None)
        return Record(TOPIC_SESSION, SessionEvent(
            session_id=self.session_id, event=event, time_ns=now, next_trial=nxt,
            n_trials=self.n_trials, present=sorted(present), expected=self.expected, message=message,
            part=self.part, previous_file=self.previous_file), now)

    def _info_record(self, now: int, pid: int, code: str, fields: dict[str, str]) -> Record:
        return Record(TOPIC_PARTICIPANT_INFO, ParticipantInfo(
            session_id=self.session_id, participant=pid, subject_code=code, fields=fields, time_ns=now), now)

    def _note_presence(self, now: int, present: set[int]) -> None:
        for p in sorted(present - self._known_present):
            self._log(OperatorEvent(now, "join", f"p{p} joined (present {sorted(present)})", pid=p))
        for p in sorted(self._known_present - present):
            self._log(OperatorEvent(now, "leave", f"p{p} left (present {sorted(present)})", pid=p))
        self._known_present = set(present)

    # -- the operator ------------------------------------------------------------------------
    def _refusal(self, action: OperatorAction) -> str | None:
        """Why ``action`` does not apply now (None: it does)."""
        if self.done:
            return "the session is over"
        running = self.state in RUNNING
        if action is OperatorAction.START:
            if self.state != "waiting":
                return f"start now applies while waiting for participants (the session is {self._public_state()})"
            if self.spec.participant_loss == "abort":
                return "the protocol runs trials only with everyone (participant_loss: abort)"
            if not self._known_present & set(self.expected):
                return "no participant is present"
            if not self._waiting_for():
                return "everyone is present: the trial starts by itself"
        elif action is OperatorAction.PAUSE:
            if self.paused:
                return "the session is paused"
            if self.pause_pending:
                return "a pause is already requested"
        elif action is OperatorAction.RESUME:
            if not (self.paused or self.pause_pending):
                return "the session is not paused"
        elif action is OperatorAction.REPEAT:
            if running and self.repeat_current:
                return f"trial {self.current.index + 1} already runs again"
            if not running and self.last is None:
                return "no trial has run yet"
        elif action is OperatorAction.SKIP:
            if len(self.pending) <= (1 if running else 0):
                return "no trial is left to skip"
        return None

    def _apply(self, req, now: int, present: set[int], out: list) -> None:
        action, state = req.action, self._public_state()
        trial_index = self.current.index if self.current else None
        started_without: list[int] = []
        running = self.state in RUNNING
        if action is OperatorAction.START:
            started_without = self._waiting_for()
            self.excused |= set(started_without)
            message = f"start without {started_without}"
        elif action is OperatorAction.PAUSE:
            if self.state == "waiting":
                self._pause(now, out)
                message = "paused"
            else:
                self.pause_pending = True
                message = "pause after the current trial"
        elif action is OperatorAction.RESUME:
            if self.paused:
                self.paused = False
                self._next(now, present, out)
                message = "resumed"
            else:
                self.pause_pending = False
                message = "the requested pause is cancelled"
        elif action is OperatorAction.REPEAT:
            if running:
                self.repeat_current = True
                message = f"trial {self.current.index + 1} ({self.current.condition}) runs again after it ends"
            else:
                trial_index = self.last.index
                self.pending.appendleft(self.last)
                message = f"trial {self.last.index + 1} ({self.last.condition}) runs again next"
                if self.state == "waiting":
                    self._next(now, present, out)
                elif self.paused:
                    self.current = self.pending[0]
        elif action is OperatorAction.SKIP:
            position = 1 if running else 0
            target = self.pending[position]
            del self.pending[position]
            trial_index = target.index
            self.trial_status.setdefault(target.index, "skipped")
            self.summary.skipped.append(target.index)
            out.append(self._trial_event("skipped", now, trial=target, reason=req.reason or None))
            message = f"trial {target.index + 1} ({target.condition}) skipped"
            if self.state == "waiting" or self.paused:
                self.current = self.pending[0] if self.pending else None
                if self.state == "waiting":
                    self._next(now, present, out)
        else:
            message = "ended by the operator"
        out.append(Record(TOPIC_OPERATOR, OperatorRecord(
            session_id=self.session_id, action=action.value, time_ns=now, requested_ns=req.requested_ns,
            source=req.source, reason=req.reason, state=state, trial_index=trial_index,
            participants=started_without, message=message), now))
        self._log(OperatorEvent(now, "operator", f"operator: {action.value}: {message}"
                                + (f" ({req.reason})" if req.reason else ""),
                                action=action.value, reason=req.reason or None))
        if action is OperatorAction.END:
            self._end(now, present, out, "ended", "ended by the operator"
                      + (f": {req.reason}" if req.reason else ""))

    def _pause(self, now: int, out: list) -> None:
        self.pause_pending = False
        self.paused = True
        self.current = self.pending[0] if self.pending else None
        self._enter("paused", now)
        out.append(SetState("rest", self.current.index if self.current else None, None,
                            "Paused: the session continues shortly", n_trials=self.n_trials))
        self.events.append("session paused")

    # -- the states --------------------------------------------------------------------------
    def _enter(self, state: str, now: int, deadline_ns: int | None = None) -> None:
        self.state, self.state_since_ns, self.deadline_ns = state, now, deadline_ns

    def _next(self, now: int, present: set[int], out: list) -> None:
        """Go to the head of ``pending`` (waiting), pause, or end the session."""
        self.setup = None
        self.questions = None
        if not self.pending:
            self.current = None
            self._end(now, present, out, "finished", None)
            return
        if self.pause_pending:
            self._pause(now, out)
            return
        self.current = self.pending[0]
        self._enter("waiting", now)
        self.wait_since_ns = now
        self._waiting_shown = None
        self._waiting_recorded = False

    def _waiting_for(self) -> list[int]:
        return [p for p in self.expected if p not in self._known_present and p not in self.excused]

    def _on_waiting(self, obs, now, present, out) -> None:
        missing = self._waiting_for()
        if not missing:
            self._start_countdown(now, present, out)
            return
        shown = frozenset(present)
        if shown != self._waiting_shown:  # re-announced whenever someone joins or leaves
            self._waiting_shown = shown
            # the counts are the event's own fields (present, expected), current in every re-send;
            # a count written into the message would go stale between two announcements
            out.append(SetState("waiting", self.current.index, None, "Waiting for participants",
                                n_trials=self.n_trials, expected=len(self.expected)))
            if not self._waiting_recorded:
                self._waiting_recorded = True
                out.append(self._session_event("waiting", now, present, f"missing {missing}"))
            self.events.append(f"waiting for participants {missing} (present {sorted(present)})")
        timeout = self.spec.timing.wait_timeout_s
        if timeout is not None and now - self.wait_since_ns > timeout * 1e9:
            if self.spec.timing.on_wait_timeout == "start":
                self.excused |= set(missing)
                self.events.append(f"starting with {sorted(present)} present of {self.expected}")
                self._start_countdown(now, present, out)
            else:
                self._end(now, present, out, "aborted", f"participants {missing} missing for more "
                          f"than {timeout:g} s (timing.wait_timeout_s)")

    def _start_countdown(self, now, present, out) -> None:
        """Apply the trial's set-up; the countdown starts at the next step, so that the time the
        coordinator takes to apply it (e.g. loading a policy) does not shorten the countdown."""
        self.setup, self._note = self.build_setup(self.current)
        self.first_trial_started = True
        out.append(ApplyTrial(self.setup))
        self._enter("setup", now)

    def _on_setup(self, obs, now, present, out) -> None:
        t, note = self.current, self._note
        cd = self.spec.timing.countdown_s
        self.missing = set()
        self.started_ns = None
        self._enter("countdown", now, now + int(round(cd * 1e9)))
        out.append(SetState("countdown", t.index, self.deadline_ns, "Get ready",
                            condition=self.setup.label, n_trials=self.n_trials))
        out.append(self._trial_event("countdown", now, setup=self.setup, present=sorted(present),
                                     reason=note))
        av = self.setup.avatar
        self.events.append(f"{self._tag()}: countdown {cd:g} s"
                           + (f" (avatar {av.name}" + (f" replacing p{av.replaces}" if av.replaces else "")
                              + ")" if av else "")
                           + (f" — {note}" if note else ""))

    def _lost(self, present: set[int]) -> list[int]:
        return [p for p in self.expected if p not in present]

    def _on_countdown(self, obs, now, present, out) -> None:
        lost = self._lost(present)
        if lost and self.spec.participant_loss == "abort":
            self._abort_trial(now, present, f"participants {lost} left during the countdown", out)
            return
        self.missing |= set(lost)
        if now >= self.deadline_ns:
            t = self.current
            dur = self.trial_seconds(t.condition)
            self.started_ns = now
            self._enter("trial", now, None if dur is None else now + int(round(dur * 1e9)))
            self.phase_log.start()
            out.append(SetState("trial", t.index, self.deadline_ns, "", condition=self.setup.label,
                                n_trials=self.n_trials))
            out.append(self._trial_event("started", now, started_ns=now, present=sorted(present)))
            self.events.append(f"{self._tag()}: trial " + (f"{dur:g} s" if dur is not None else "until stopped"))

    def _on_trial(self, obs, now, present, out) -> None:
        lost = self._lost(present)
        if lost and self.spec.participant_loss == "abort":
            self._abort_trial(now, present, f"participants {lost} left during the trial", out)
            return
        self.missing |= set(lost)
        if self.deadline_ns is not None and now >= self.deadline_ns:
            self._stop_trial(obs, now, present, out, ask=True)

    def _stop_trial(self, obs, now, present, out, ask: bool) -> None:
        t = self.current
        r_net, r_tot = (float(x) if x is not None and math.isfinite(x) else None for x in obs.live)
        series = self.phase_log.take(self.started_ns, now)
        cond = self.spec.conditions[t.condition]
        if cond.estimates_frequency:
            self._estimate_solo(series, now, out)
        # a replaced participant is asked to rest while the avatar takes their place
        av = self.setup.avatar if self.setup is not None else None
        resting = {av.replaces} if av is not None and av.replaces and av.replaced_behaviour == "rest" else set()
        still = [p for p in self.expected if p not in self.missing and p not in resting
                 and (p not in series or series[p].position_range < STILL_RANGE
                      or (cond.estimates_frequency and abs(self.solo.get(p, {}).get(t.index, 0.0)) < STILL_OMEGA))]
        out.append(self._trial_event("stopped", now, started_ns=self.started_ns, stopped_ns=now,
                                     present=sorted(present), missing=sorted(self.missing),
                                     r_net_mean=r_net, r_tot_mean=r_tot))
        self.pending.popleft()
        if self.repeat_current:
            self.repeat_current = False
            self.pending.appendleft(t)
        self.last = t
        self.trial_status[t.index] = "done"
        self.summary.outcomes.append(TrialOutcome(t.index, t.condition, "stopped", r_net, r_tot,
                                                  sorted(self.missing), still))
        self.events.append(f"{self._tag()}: done  <r_net>={fmt(r_net)} <r_tot>={fmt(r_tot)}"
                           + (f"  (missing {sorted(self.missing)})" if self.missing else "")
                           + (f"  (did not move: {still})" if still else ""))
        if ask and cond.questionnaire:
            self._ask(obs, now, present, out)
        if self.state != "questionnaire":
            self._rest(now, present, out)

    def _estimate_solo(self, series: dict[int, TrialSeries], now: int, out: list) -> None:
        t = self.current
        for p in self.expected:
            if p not in series or len(series[p].t_ns) < 3:
                self.events.append(f"{self._tag()}: no phases of p{p} to estimate its frequency")
                continue
            w = float(mean_frequency(series[p].theta[:, None], series[p].t_ns)[0])
            if not math.isfinite(w):
                continue
            self.solo.setdefault(p, {})[t.index] = w
            per = self.solo[p]
            out.append(Record(TOPIC_SOLO, SoloFrequency(
                session_id=self.session_id, participant=p, omega=float(np.mean(list(per.values()))),
                per_trial=list(per.values()), trials=list(per.keys()), time_ns=now), now))
        self.summary.solo = self.solo_means()
        if self.summary.solo:
            self.events.append(f"{self._tag()}: Solo frequencies (rad/s) "
                               + ", ".join(f"p{p}={w:.2f}" for p, w in sorted(self.summary.solo.items())))

    def _ask(self, obs, now, present, out) -> None:
        t = self.current
        q = self.spec.questionnaire
        self.questions = QuestionRound(self.session_id, t, q, now,
                                       [p for p in self.expected if p in present], obs.slot_identities)
        self.answered = self.questions.answered
        if self.questions.asks:
            self._enter("questionnaire", now, now + int(round(q.timeout_s * 1e9)))
            out.append(SetState("questionnaire", t.index, self.deadline_ns, q.text, n_trials=self.n_trials))
            out.extend(self.questions.asks)

    def _results(self, results: list[QuestionnaireResult], now: int, out: list) -> None:
        self.summary.answers.extend(results)
        out.extend(Record(TOPIC_QUESTIONNAIRE, r, now) for r in results)

    def _take_answers(self, answers: list[Answer], now: int, out: list) -> None:
        if self.state != "questionnaire":
            self.late_answers += len(answers)
            return
        self._results(self.questions.take(answers, now), now, out)

    def _on_questionnaire(self, obs, now, present, out) -> None:
        if self.questions.complete or now >= self.deadline_ns:
            self._results(self.questions.close(), now, out)
            self.late_answers += self.questions.late_answers
            n_ans = sum(1 for v in self.answered.values() if v == "yes")
            self.events.append(f"{self._tag()}: questionnaire {n_ans}/{len(self.answered)} answered")
            self._rest(now, present, out)

    def _rest(self, now, present, out) -> None:
        if not self.pending or self.pause_pending:
            self._next(now, present, out)
            return
        self._enter("rest", now, now + int(round(self.spec.timing.rest_s * 1e9)))
        out.append(SetState("rest", self.current.index if self.current else None, self.deadline_ns,
                            "Rest", n_trials=self.n_trials))

    def _on_rest(self, obs, now, present, out) -> None:
        if now >= self.deadline_ns:
            self._next(now, present, out)
            if self.state == "waiting":
                self._on_waiting(obs, now, present, out)

    def _abort_trial(self, now, present, reason: str, out) -> None:
        """participant_loss = abort: the trial is recorded as aborted and runs again once
        everyone is back (it stays at the head of ``pending``)."""
        t = self.current
        self.phase_log.take(0, 0)
        out.append(self._trial_event("aborted", now, started_ns=self.started_ns, stopped_ns=now,
                                     present=sorted(present), missing=sorted(set(self._lost(present)) | self.missing),
                                     reason=reason))
        self.summary.outcomes.append(TrialOutcome(t.index, t.condition, "aborted", None, None, self._lost(present)))
        self.events.append(f"{self._tag()}: aborted ({reason}); it will run again")
        self._next(now, present, out)

    def _stop(self, obs, now, present, out) -> None:
        """A stop request (a signal): see :meth:`request_stop`."""
        if not self.stop_completes_trial:
            self._end(now, present, out, "aborted", self.stop_reason)
            return
        if self.state == "trial":
            self._stop_trial(obs, now, present, out, ask=False)
        if not self.done:
            self.pending.clear()
            self._end(now, present, out, "finished", None)

    def _end(self, now: int, present: set[int], out: list, status: str, reason: str | None) -> None:
        """End the session: ``finished`` | ``ended`` (by the operator) | ``aborted``. A running
        trial is recorded as aborted (a resumed session runs it again)."""
        if self.state in RUNNING and self.current is not None:
            self.phase_log.take(0, 0)
            out.append(self._trial_event("aborted", now, started_ns=self.started_ns, stopped_ns=now,
                                         present=sorted(present), reason=reason))
            self.summary.outcomes.append(TrialOutcome(self.current.index, self.current.condition,
                                                      "aborted", None, None, self._lost(present)))
        elif self.state == "questionnaire" and self.questions is not None:
            self._results(self.questions.close(), now, out)
        self._enter("end", now)
        self.done = True
        self.summary.status, self.summary.reason = status, reason
        text = ("The session is over. Thank you!" if status != "aborted"
                else f"The session was stopped ({reason}).")
        out.append(SetState("end", None, None, text, n_trials=self.n_trials))
        out.append(self._session_event(status, now, present, reason))
        self.events.append(f"session {status}: {self.summary.completed}/{self.n_trials} trials"
                           + (f" ({reason})" if reason else ""))

    # -- status ------------------------------------------------------------------------------
    def _public_state(self) -> str:
        if self.state == "end":
            return "aborted" if self.summary.status == "aborted" else "finished"
        return {"init": "waiting", "setup": "countdown"}.get(self.state, self.state)

    def _status(self, now: int) -> SessionStatus:
        running = self.current.index if self.current is not None and self.state in RUNNING else None
        schedule = tuple(ScheduleEntry(t.index, t.condition,
                                       "running" if t.index == running else self.trial_status.get(t.index, "pending"))
                         for t in self.schedule.trials)
        nxt = self.current or (self.pending[0] if self.pending else None)
        return SessionStatus(
            t_ns=now, session=self.session_id, protocol=self.spec.name, state=self._public_state(),
            paused=self.paused, trial_index=nxt.index if nxt else None, n_trials=self.n_trials,
            condition=nxt.condition if nxt else None,
            trial_started_ns=self.state_since_ns if self.state in TIMED else None,
            trial_ends_ns=self.deadline_ns if self.state in TIMED else None, schedule=schedule,
            answered=dict(self.answered), solo_omega=self.solo_means(),
            condition_means={c: tuple(m) for c, m in self.summary.by_condition().items()},
            participant_info=self._carried_info, participant_fields=tuple(self.spec.participant_fields),
            events=())

    def _publish(self, now: int) -> None:
        self.desk.publish(self._status(now), {a: self._refusal(a) for a in OperatorAction},
                          info_open=not self.first_trial_started and not self.done)
