"""The protocol runner: a session state machine and the loop that drives a coordinator with it.

    from chronos_py.protocol.runner import run_protocol
    summary = run_protocol(coordinator, plan, recorder, stop=stop_event)   # blocks; main thread
    print(summary.render()); sys.exit(summary.exit_code)

:class:`SessionMachine` is pure logic: :meth:`SessionMachine.step` takes an
:class:`Observation` (server time, who is present, answers received, live ⟨r⟩) and returns
commands (:class:`ApplyTrial`, :class:`SetState`, :class:`Ask`, :class:`Record`); no clock, no
network. :func:`run_protocol` polls the coordinator every ``poll_s``, feeds the machine and
executes its commands. Per trial::

    waiting (until all expected participants are present; wait_timeout_s) -> setup (the
    coordinator applies graph and avatar) -> countdown -> trial -> questionnaire (if the condition asks; until all answered or timeout) -> rest -> …

After the last trial the state is ``end``, a ``finished`` session event is recorded and the loop
returns. A stop request (SIGINT/SIGTERM via :func:`chronos_py.protocol.signals.stop_on_signals`)
aborts the running trial (recorded as ``aborted``) and ends the session; it can be resumed.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, TextIO

import numpy as np

from .records import QuestionnaireResult, SessionEvent, SoloFrequency, TrialEvent
from .schedule import Schedule, ScheduledTrial
from .session import TOPIC_QUESTIONNAIRE, TOPIC_SESSION, TOPIC_SOLO, TOPIC_TRIAL, SessionPlan
from .solo import choose_replaced, mean_frequency
from .spec import ProtocolSpec
from .trial import AvatarSetup, TrialSetup, graph_adjacency, replacement

Answer = tuple  # (pid, trial_index | None, choice, received_ns)


# ---------------------------------------------------------------------------- commands
@dataclass(frozen=True)
class ApplyTrial:
    setup: TrialSetup


@dataclass(frozen=True)
class SetState:
    state: str
    trial_index: int | None
    until_ns: int | None
    message: str = ""
    condition: str | None = None
    n_trials: int | None = None
    expected: int | None = None


@dataclass(frozen=True)
class Ask:
    pid: int
    trial_index: int
    options: list[int]
    text: str
    timeout_s: float
    labels: dict[int, str]


@dataclass(frozen=True)
class Record:
    topic: str
    message: object
    time_ns: int


@dataclass
class Observation:
    now_ns: int
    present: set[int]
    answers: list[Answer] = field(default_factory=list)
    live: tuple[float, float] = (math.nan, math.nan)
    slot_identities: Callable[[int], list[str]] | None = None


# ---------------------------------------------------------------------------- phase log
class PhaseLog:
    """Collects (time, participant, phase) from the coordinator's ``/phases`` records while a
    frequency-estimating trial runs (thread-safe: fed by the recorder tap, read by the runner)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._on = False
        self._rows: list[tuple[int, list[int], list[float], list[bool] | None]] = []

    def start(self) -> None:
        with self._lock:
            self._on, self._rows = True, []

    def add(self, msg) -> None:
        if not self._on:
            return
        try:
            row = (int(msg.server_time_ns), list(msg.participants), list(msg.theta),
                   list(getattr(msg, "fresh", None) or []) or None)
        except (AttributeError, TypeError, ValueError):
            return
        with self._lock:
            if self._on:
                self._rows.append(row)

    def take(self, t0_ns: int, t1_ns: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Stop collecting; per participant (t_ns (T,), theta (T,)) of fresh samples in [t0, t1]."""
        with self._lock:
            self._on, rows = False, self._rows
            self._rows = []
        series: dict[int, tuple[list[int], list[float]]] = {}
        for t, pids, theta, fresh in rows:
            if not t0_ns <= t <= t1_ns:
                continue
            for k, p in enumerate(pids):
                if fresh is not None and k < len(fresh) and not fresh[k]:
                    continue
                if k < len(theta):
                    s = series.setdefault(int(p), ([], []))
                    s[0].append(t)
                    s[1].append(theta[k])
        return {p: (np.asarray(ts, dtype=np.int64), np.asarray(th, dtype=float))
                for p, (ts, th) in series.items()}


# ---------------------------------------------------------------------------- summaries
@dataclass
class TrialOutcome:
    index: int
    condition: str
    status: str  # stopped | aborted
    r_net: float | None
    r_tot: float | None
    missing: list[int]


@dataclass
class SessionSummary:
    session_id: str
    protocol: str
    recording: str
    n_trials: int
    outcomes: list[TrialOutcome] = field(default_factory=list)
    answers: list[QuestionnaireResult] = field(default_factory=list)
    solo: dict[int, float] = field(default_factory=dict)
    completed_before: int = 0
    status: str = "running"  # finished | aborted | running
    reason: str | None = None

    @property
    def exit_code(self) -> int:
        return 0 if self.status == "finished" else 1

    @property
    def completed(self) -> int:
        return self.completed_before + sum(o.status == "stopped" for o in self.outcomes)

    def by_condition(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict] = {}
        for o in self.outcomes:
            if o.status != "stopped":
                continue
            d = out.setdefault(o.condition, {"trials": 0, "r_net": [], "r_tot": []})
            d["trials"] += 1
            if o.r_net is not None and math.isfinite(o.r_net):
                d["r_net"].append(o.r_net)
            if o.r_tot is not None and math.isfinite(o.r_tot):
                d["r_tot"].append(o.r_tot)
        return {c: {"trials": d["trials"],
                    "r_net": float(np.mean(d["r_net"])) if d["r_net"] else math.nan,
                    "r_tot": float(np.mean(d["r_tot"])) if d["r_tot"] else math.nan}
                for c, d in out.items()}

    def render(self) -> str:
        lines = [f"session {self.session_id} ({self.protocol}): {self.status}"
                 + (f" ({self.reason})" if self.reason else ""),
                 f"  recording: {self.recording}",
                 f"  trials: {self.completed}/{self.n_trials} finished"
                 + (f" ({self.completed_before} in earlier parts)" if self.completed_before else "")]
        by = self.by_condition()
        if by:
            lines.append("  condition   trials  <r_net>  <r_tot>")
            for c, d in by.items():
                lines.append(f"  {c:<10} {d['trials']:>6}  {_f(d['r_net']):>7}  {_f(d['r_tot']):>7}")
        if self.solo:
            lines.append("  Solo frequencies (rad/s): "
                         + ", ".join(f"p{p}={w:.3f}" for p, w in sorted(self.solo.items())))
        if self.answers:
            answered = [a for a in self.answers if a.answered]
            correct = sum(bool(a.correct) for a in answered)
            chance = np.mean([a.chance_level for a in self.answers])
            lines.append(f"  questionnaire: {len(answered)}/{len(self.answers)} answered, "
                         f"{correct} correct (mean chance level {chance:.2f})")
        if self.status != "finished":
            lines.append(f"  resume with: chronos-server --resume {self.recording}")
        return "\n".join(lines)


def _f(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.3f}"


# ---------------------------------------------------------------------------- state machine
@dataclass
class _Question:
    pid: int
    options: list[int]
    identities: list[str]
    asked_ns: int
    question_id: str | None = None
    done: bool = False


class SessionMachine:
    """The session as a state machine (pure: time and observations are passed in)."""

    def __init__(self, spec: ProtocolSpec, schedule: Schedule, session_id: str, *,
                 policy_paths: dict[str, str] | None = None, completed: set[int] = frozenset(),
                 solo: dict[int, dict[int, float]] | None = None, part: int = 0,
                 previous_file: str | None = None, phase_log: PhaseLog | None = None,
                 recording: str = ""):
        self.spec = spec
        self.schedule = schedule
        self.session_id = session_id
        self.policy_paths = dict(policy_paths or {})
        self.expected = list(spec.ids)
        self.n_trials = len(schedule)
        self.part = part
        self.previous_file = previous_file
        self.phase_log = phase_log or PhaseLog()
        self.pending: deque[ScheduledTrial] = deque(t for t in schedule.trials if t.index not in completed)
        self.solo: dict[int, dict[int, float]] = {int(p): dict(v) for p, v in (solo or {}).items()}
        self.state = "init"
        self.deadline_ns: int | None = None
        self.current: ScheduledTrial | None = None
        self.setup: TrialSetup | None = None
        self.started_ns: int | None = None
        self.missing: set[int] = set()
        self.questions: dict[int, _Question] = {}
        self.wait_since_ns: int | None = None
        self._waiting_announced = False
        self._note: str | None = None
        self.stop_reason: str | None = None
        self.done = False
        self.late_answers = 0
        self.summary = SessionSummary(session_id, spec.name, recording, self.n_trials,
                                      completed_before=len(set(completed)))
        self.summary.solo = self.solo_means()
        self.events: list[str] = []  # human-readable progress lines (the driver prints them)

    # -- helpers --------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        if self.stop_reason is None:
            self.stop_reason = reason

    def solo_means(self) -> dict[int, float]:
        return {p: float(np.mean(list(v.values()))) for p, v in self.solo.items() if v}

    def _tag(self) -> str:
        t = self.current
        return f"[{t.index + 1}/{self.n_trials}] {t.condition}" if t else ""

    def _trial_event(self, event: str, now: int, **kw) -> Record:
        t = self.current
        return Record(TOPIC_TRIAL, TrialEvent(
            session_id=self.session_id, trial_index=t.index, n_trials=self.n_trials,
            condition=t.condition, event=event, time_ns=now, block=t.block, repetition=t.repetition,
            planned_duration_s=self.spec.trial_seconds(t.condition), **kw), now)

    def _session_event(self, event: str, now: int, present: set[int], message: str | None = None) -> Record:
        nxt = self.current.index if self.current else (self.pending[0].index if self.pending else None)
        return Record(TOPIC_SESSION, SessionEvent(
            session_id=self.session_id, event=event, time_ns=now, next_trial=nxt,
            n_trials=self.n_trials, present=sorted(present), expected=self.expected, message=message,
            part=self.part, previous_file=self.previous_file), now)

    def build_setup(self, t: ScheduledTrial) -> tuple[TrialSetup, str | None]:
        """The coordinator set-up of trial ``t`` (and a note when a fallback was used)."""
        spec = self.spec
        cond = spec.conditions[t.condition]
        g = spec.graphs[cond.graph]
        ids = self.expected
        A = graph_adjacency(g.kind, ids, g.directed, g.edges, g.center)
        avatar = None
        note = None
        if cond.avatar is not None:
            a = spec.avatars[cond.avatar]
            replaced = rule = mean = rep_freq = None
            if cond.replace is not None:
                if isinstance(cond.replace, int):
                    replaced, rule = cond.replace, "fixed"
                else:
                    rule = cond.replace
                    means = self.solo_means()
                    try:
                        replaced, mean = choose_replaced({p: means.get(p, math.nan) for p in ids}, rule)
                        rep_freq = means[replaced]
                    except ValueError:
                        rng = np.random.default_rng(t.slot_seed)
                        replaced = int(ids[int(rng.integers(len(ids)))])
                        note = (f"no Solo frequency estimate: the replaced participant p{replaced} "
                                f"was drawn at random (seed {t.slot_seed})")
                        rule = f"{rule} (fallback: random)"
                attach, observes = replacement(A, ids, replaced)
            else:
                attach = list(ids) if cond.attach == "all" else list(cond.attach)
                observes = list(attach)
            if a.mode == "pacemaker":
                observes = []
            avatar = AvatarSetup(
                kind=a.kind, name=cond.avatar,
                policy=self.policy_paths.get(a.policy) if a.policy else None,
                fixed_omega=a.omega, naive_coefficient=a.coefficient, coupling=a.coupling,
                coupling_normalization=a.coupling_normalization, mode=a.mode, attach=attach,
                observes=observes, replaces=replaced,
                replaced_behaviour=(cond.replaced_behaviour or spec.replaced_behaviour) if replaced else None,
                replacement_rule=rule, group_mean_frequency=mean, replaced_frequency=rep_freq)
        setup = TrialSetup(trial_index=t.index, n_trials=self.n_trials, condition=t.condition,
                           label=cond.label, graph=g.kind, graph_name=cond.graph, directed=g.directed,
                           participant_ids=ids, graph_adjacency=A.tolist(), avatar=avatar,
                           slot_seed=t.slot_seed, duration_s=spec.trial_seconds(t.condition),
                           questionnaire=cond.questionnaire)
        return setup, note

    # -- the step ---------------------------------------------------------------------------
    def step(self, obs: Observation) -> list:
        """Advance with the observation; returns the commands to execute, in order."""
        if self.done:
            return []
        now, present = obs.now_ns, set(obs.present)
        out: list = []
        if self.state == "init":
            out.append(self._session_event("resumed" if self.part else "started", now, present,
                                           f"part {self.part}" if self.part else None))
            self.events.append(f"session {self.session_id}: protocol {self.spec.name}, "
                               f"{len(self.pending)} of {self.n_trials} trials to run")
            self._next(now, present, out)
        if self.stop_reason is not None:
            self._abort_session(now, present, self.stop_reason, out)
            return out
        if self.state == "questionnaire" or obs.answers:
            self._take_answers(obs.answers, now, out)
        handler = getattr(self, f"_on_{self.state}", None)
        if handler is not None:
            handler(obs, now, present, out)
        return out

    def _next(self, now: int, present: set[int], out: list) -> None:
        """Go to the next trial (waiting/countdown) or end the session."""
        self.current = self.setup = None
        self.questions = {}
        if not self.pending:
            self.state = "end"
            self.done = True
            self.summary.status = "finished"
            out.append(SetState("end", None, None, "The session is over. Thank you!",
                                n_trials=self.n_trials))
            out.append(self._session_event("finished", now, present))
            self.events.append(f"session finished: {self.summary.completed}/{self.n_trials} trials")
            return
        self.current = self.pending[0]
        self.state = "waiting"
        self.wait_since_ns = now
        self._waiting_announced = False

    def _on_waiting(self, obs, now, present, out) -> None:
        missing = [p for p in self.expected if p not in present]
        if not missing:
            self._start_countdown(now, present, out)
            return
        if not self._waiting_announced:
            self._waiting_announced = True
            out.append(SetState("waiting", self.current.index, None,
                                f"Waiting for participants ({len(present & set(self.expected))}/"
                                f"{len(self.expected)} present)", n_trials=self.n_trials,
                                expected=len(self.expected)))
            out.append(self._session_event("waiting", now, present,
                                           f"missing {missing}"))
            self.events.append(f"waiting for participants {missing} (present {sorted(present)})")
        timeout = self.spec.timing.wait_timeout_s
        if timeout is not None and now - self.wait_since_ns > timeout * 1e9:
            self._abort_session(now, present, f"participants {missing} missing for more than "
                                f"{timeout:g} s (timing.wait_timeout_s)", out)

    def _start_countdown(self, now, present, out) -> None:
        """Apply the trial's set-up; the countdown starts at the next step, so that the time the
        coordinator takes to apply it (e.g. loading a policy) does not shorten the countdown."""
        t = self.current
        self.setup, self._note = self.build_setup(t)
        out.append(ApplyTrial(self.setup))
        self.state = "setup"

    def _on_setup(self, obs, now, present, out) -> None:
        t, note = self.current, self._note
        cd = self.spec.timing.countdown_s
        self.deadline_ns = now + int(round(cd * 1e9))
        self.missing = set()
        self.started_ns = None
        self.state = "countdown"
        out.append(SetState("countdown", t.index, self.deadline_ns, "Get ready",
                            condition=self.setup.label, n_trials=self.n_trials))
        out.append(self._trial_event("countdown", now, setup=self.setup, present=sorted(present),
                                     reason=note))
        self.events.append(f"{self._tag()}: countdown {cd:g} s"
                           + (f" (avatar {self.setup.avatar.name}"
                              + (f" replacing p{self.setup.avatar.replaces}" if self.setup.avatar.replaces else "")
                              + ")" if self.setup.avatar else "")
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
            dur = self.spec.trial_seconds(t.condition)
            self.started_ns = now
            self.deadline_ns = now + int(round(dur * 1e9))
            self.state = "trial"
            if self.spec.conditions[t.condition].estimates_frequency:
                self.phase_log.start()
            out.append(SetState("trial", t.index, self.deadline_ns, "", condition=self.setup.label,
                                n_trials=self.n_trials))
            out.append(self._trial_event("started", now, started_ns=now, present=sorted(present)))
            self.events.append(f"{self._tag()}: trial {dur:g} s")

    def _on_trial(self, obs, now, present, out) -> None:
        lost = self._lost(present)
        if lost and self.spec.participant_loss == "abort":
            self._abort_trial(now, present, f"participants {lost} left during the trial", out)
            return
        self.missing |= set(lost)
        if now < self.deadline_ns:
            return
        t = self.current
        r_net, r_tot = obs.live
        fin = lambda x: float(x) if x is not None and math.isfinite(x) else None  # noqa: E731
        out.append(self._trial_event("stopped", now, started_ns=self.started_ns, stopped_ns=now,
                                     present=sorted(present), missing=sorted(self.missing),
                                     r_net_mean=fin(r_net), r_tot_mean=fin(r_tot)))
        self.pending.popleft()
        self.summary.outcomes.append(TrialOutcome(t.index, t.condition, "stopped", fin(r_net), fin(r_tot),
                                                  sorted(self.missing)))
        self.events.append(f"{self._tag()}: done  <r_net>={_f(fin(r_net))} <r_tot>={_f(fin(r_tot))}"
                           + (f"  (missing {sorted(self.missing)})" if self.missing else ""))
        if self.spec.conditions[t.condition].estimates_frequency:
            self._estimate_solo(now, out)
        cond = self.spec.conditions[t.condition]
        if cond.questionnaire:
            self._ask(obs, now, present, out)
        if not self.questions:
            self._rest(now, present, out)

    def _estimate_solo(self, now: int, out: list) -> None:
        t = self.current
        series = self.phase_log.take(self.started_ns, now)
        for p in self.expected:
            if p not in series or len(series[p][0]) < 3:
                self.events.append(f"{self._tag()}: no phases of p{p} to estimate its frequency")
                continue
            ts, th = series[p]
            w = float(mean_frequency(th[:, None], ts)[0])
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
        self.questions = {}
        asks: list[Ask] = []
        for p in self.expected:
            if p not in present:
                continue
            ids = list(obs.slot_identities(p)) if obs.slot_identities else []
            if not ids:
                continue  # nothing shown (e.g. the replaced participant): nothing to ask
            options = [0] + list(range(1, len(ids) + 1))
            self.questions[p] = _Question(p, options, ids, now)
            labels = {0: q.none_label, **{k: f"ball {k}" for k in options[1:]}}
            asks.append(Ask(p, t.index, options, q.text, q.timeout_s, labels))
        if self.questions:
            self.deadline_ns = now + int(round(q.timeout_s * 1e9))
            self.state = "questionnaire"
            out.append(SetState("questionnaire", t.index, self.deadline_ns, q.text,
                                n_trials=self.n_trials))
            out.extend(asks)

    def asked(self, pid: int, question_id: str) -> None:
        """The driver tells the machine the coordinator's question id of an :class:`Ask`."""
        if pid in self.questions:
            self.questions[pid].question_id = question_id

    def _result(self, qs: _Question, now: int, choice: int | None, answered_ns: int | None) -> Record:
        t = self.current
        slot = qs.identities.index("avatar") + 1 if "avatar" in qs.identities else None
        correct_option = slot if slot is not None else 0
        res = QuestionnaireResult(
            session_id=self.session_id, trial_index=t.index, condition=t.condition, participant=qs.pid,
            question_id=qs.question_id, options=qs.options, n_options=len(qs.options),
            chance_level=1.0 / len(qs.options), choice=choice, answered=choice is not None,
            avatar_present=slot is not None, avatar_slot=slot, correct_option=correct_option,
            correct=None if choice is None else choice == correct_option,
            slot_identities=qs.identities, asked_ns=qs.asked_ns, answered_ns=answered_ns)
        self.summary.answers.append(res)
        return Record(TOPIC_QUESTIONNAIRE, res, now)

    def _take_answers(self, answers: list[Answer], now: int, out: list) -> None:
        for a in answers:
            pid, tidx, choice, recv = (list(a) + [None] * 4)[:4]
            qs = self.questions.get(int(pid)) if self.state == "questionnaire" else None
            if qs is None or qs.done or (tidx is not None and self.current and tidx != self.current.index) \
                    or choice not in qs.options:
                self.late_answers += 1
                continue
            qs.done = True
            out.append(self._result(qs, now, int(choice), int(recv) if recv is not None else now))

    def _on_questionnaire(self, obs, now, present, out) -> None:
        if all(q.done for q in self.questions.values()) or now >= self.deadline_ns:
            for qs in self.questions.values():
                if not qs.done:
                    qs.done = True
                    out.append(self._result(qs, now, None, None))
            n_ans = sum(1 for a in self.summary.answers if a.trial_index == self.current.index and a.answered)
            self.events.append(f"{self._tag()}: questionnaire {n_ans}/{len(self.questions)} answered")
            self._rest(now, present, out)

    def _rest(self, now, present, out) -> None:
        if not self.pending:
            self._next(now, present, out)
            return
        rest = self.spec.timing.rest_s
        self.deadline_ns = now + int(round(rest * 1e9))
        self.state = "rest"
        out.append(SetState("rest", self.current.index if self.current else None, self.deadline_ns,
                            "Rest", n_trials=self.n_trials))

    def _on_rest(self, obs, now, present, out) -> None:
        if now >= self.deadline_ns:
            self._next(now, present, out)
            if self.state == "waiting":
                self._on_waiting(obs, now, present, out)

    def _abort_trial(self, now, present, reason: str, out) -> None:
        """participant_loss = abort: the trial is recorded as aborted and run again later."""
        t = self.current
        out.append(self._trial_event("aborted", now, started_ns=self.started_ns, stopped_ns=now,
                                     present=sorted(present), missing=sorted(set(self._lost(present)) | self.missing),
                                     reason=reason))
        self.summary.outcomes.append(TrialOutcome(t.index, t.condition, "aborted", None, None,
                                                  self._lost(present)))
        self.phase_log.take(0, 0)
        self.events.append(f"{self._tag()}: aborted ({reason}); it will run again")
        # the trial stays at the head of `pending`: it runs again once everyone is back
        self._next(now, present, out)

    def _abort_session(self, now, present, reason: str, out) -> None:
        if self.state in ("setup", "countdown", "trial") and self.current is not None:
            out.append(self._trial_event("aborted", now, started_ns=self.started_ns, stopped_ns=now,
                                         present=sorted(present), reason=reason))
            self.summary.outcomes.append(TrialOutcome(self.current.index, self.current.condition,
                                                      "aborted", None, None, self._lost(present)))
        elif self.state == "questionnaire":
            for qs in self.questions.values():
                if not qs.done:
                    qs.done = True
                    out.append(self._result(qs, now, None, None))
        self.state = "end"
        self.done = True
        self.summary.status, self.summary.reason = "aborted", reason
        out.append(SetState("end", None, None, f"The session was stopped ({reason}).",
                            n_trials=self.n_trials))
        out.append(self._session_event("aborted", now, present, reason))
        self.events.append(f"session aborted: {reason}")

    def progress(self, now: int, live: tuple[float, float]) -> str | None:
        """A live progress line during a trial (None otherwise)."""
        if self.state != "trial" or self.started_ns is None:
            return None
        dur = self.spec.trial_seconds(self.current.condition)
        el = (now - self.started_ns) / 1e9
        return f"{self._tag()}: {min(el, dur):4.1f}/{dur:g} s  <r_net>={_f(live[0])} <r_tot>={_f(live[1])}"


# ---------------------------------------------------------------------------- driver
def run_protocol(coordinator, plan: SessionPlan, recorder, *, stop: threading.Event | None = None,
                 console: TextIO | None = sys.stdout, poll_s: float = 0.01,
                 progress_every_s: float | None = None, linger_s: float = 1.0) -> SessionSummary:
    """Run ``plan`` on ``coordinator`` until the protocol ends or ``stop`` is set (blocking).

    ``recorder``: the session's recorder (runner records go to it; if it has ``add_tap`` the
    coordinator's ``/phases`` records feed the Solo frequency estimate). ``console``: progress
    lines (None: silent). ``linger_s``: time the coordinator keeps running after the end so the
    clients receive the "end" state. Returns the summary; ``summary.exit_code`` is 0 when finished.
    """
    phase_log = PhaseLog()
    resume = plan.resume
    machine = SessionMachine(
        plan.protocol, plan.schedule, plan.session_id,
        policy_paths={k: v["path"] for k, v in plan.policies.items()},
        completed=plan.completed, solo=resume.solo if resume else None, part=plan.part,
        previous_file=resume.source.name if resume else None, phase_log=phase_log,
        recording=str(plan.recording_path))
    tap = getattr(recorder, "add_tap", None)
    if tap is not None:
        tap("/phases", phase_log.add)
    tty = bool(console is not None and getattr(console, "isatty", lambda: False)())
    every = progress_every_s if progress_every_s is not None else (1.0 if tty else 2.0)

    def say(line: str, end: str = "\n") -> None:
        if console is not None:
            console.write(line + end)
            console.flush()

    say(f"chronos-server: session {plan.session_id}, protocol {plan.protocol.name} "
        f"({len(plan.schedule)} trials), recording {plan.recording_path}")
    if resume is not None:
        where = ("nothing left to run" if plan.first_trial is None
                 else f"starting at trial {plan.first_trial + 1}")
        say(f"chronos-server: resuming from {resume.source.name} (part {plan.part}): "
            f"{len(resume.completed)} trials already done, {where}")
        # carry the Solo estimates over into this file, so every part is self-contained
        now = coordinator.now_ns()
        for p, per in sorted(machine.solo.items()):
            recorder.write(TOPIC_SOLO, SoloFrequency(
                session_id=plan.session_id, participant=p, omega=float(np.mean(list(per.values()))),
                per_trial=list(per.values()), trials=list(per.keys()), time_ns=now), now)
    last_progress: tuple = ()
    try:
        while not machine.done:
            if stop is not None and stop.is_set():
                machine.request_stop("stopped by signal")
            obs = Observation(now_ns=coordinator.now_ns(), present=set(coordinator.present()),
                              answers=list(coordinator.take_answers()),
                              live=tuple(coordinator.live_order()),
                              slot_identities=coordinator.slot_identities)
            for cmd in machine.step(obs):
                _execute(coordinator, recorder, machine, cmd)
            for line in machine.events:
                say(line)
            machine.events.clear()
            if machine.state == "trial" and machine.started_ns is not None:
                k = int((obs.now_ns - machine.started_ns) / 1e9 // every)
                if k >= 1 and (machine.current.index, k) != last_progress:
                    line = machine.progress(obs.now_ns, obs.live)
                    if line:
                        say(line)
                    last_progress = (machine.current.index, k)
            if machine.done:
                break
            if stop is not None:
                stop.wait(poll_s)
            else:
                time.sleep(poll_s)
        # keep the coordinator running a moment so that every client receives the "end" state
        t_end = time.monotonic() + max(0.0, linger_s)
        while time.monotonic() < t_end:
            time.sleep(min(0.05, max(0.0, t_end - time.monotonic())))
    except BaseException as exc:
        if not machine.done:
            reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            try:
                out: list = []
                machine._abort_session(coordinator.now_ns(), set(coordinator.present()), reason, out)
                for cmd in out:
                    _execute(coordinator, recorder, machine, cmd)
            except Exception:  # noqa: BLE001 - already failing: keep the original error
                pass
        raise
    finally:
        remove = getattr(recorder, "remove_tap", None)
        if remove is not None:
            remove("/phases", phase_log.add)
    return machine.summary


def _execute(coordinator, recorder, machine: SessionMachine, cmd) -> None:
    if isinstance(cmd, Record):
        recorder.write(cmd.topic, cmd.message, cmd.time_ns)
    elif isinstance(cmd, ApplyTrial):
        coordinator.apply_trial(cmd.setup)
    elif isinstance(cmd, SetState):
        coordinator.set_state(cmd.state, cmd.trial_index, cmd.until_ns, cmd.message,
                              n_trials=cmd.n_trials, condition=cmd.condition,
                              **({"expected": cmd.expected} if cmd.expected is not None else {}))
    elif isinstance(cmd, Ask):
        qid = coordinator.ask(cmd.pid, cmd.trial_index, cmd.options, text=cmd.text,
                              timeout_s=cmd.timeout_s, labels=cmd.labels)
        machine.asked(cmd.pid, qid)
    else:  # pragma: no cover
        raise TypeError(f"unknown command {cmd!r}")
