"""The control plane: presence, admission, the session state broadcast, clock pings, and the
questionnaire.

Zenoh's callbacks here only enqueue (they never block); the tick thread handles the queue when
it prepares its views (:meth:`ControlPlane.handle_events`) and sends the periodic traffic after
its views (:meth:`ControlPlane.periodic`). The questionnaire API (``ask``, ``take_answers``) is
called from any thread.
"""

from __future__ import annotations

import logging
import secrets
import threading
from collections import Counter, deque
from dataclasses import dataclass
from typing import Callable, NamedTuple

from chronos_py.wire import keys
from chronos_py.wire.codec import WireError, decode, encode
from chronos_py.wire.messages import (TRIAL_STATES, Admission, AnswerAck, ClockPing, ClockPong, ControlEvent,
                                      HandSample, Presence, QuestionnaireAnswer, QuestionnairePrompt,
                                      QuestionOption)
from chronos_py.wire.records import LatencySample, StateChange

from .clock import ClockStats
from .rejections import RejectionBook
from .sink import SinkPump

log = logging.getLogger("chronos.server")

TOPIC_STATE = "/state"  # the StateChange records
RESEND_NS = 1_000_000_000  # control events, admissions and open prompts are re-sent this often
PING_FORGET_NS = 10_000_000_000  # a ping unanswered this long is forgotten
DEFAULT_QUESTION = "Do you think a virtual player played with you? Click the ball, or none."


class Answer(NamedTuple):
    """An accepted questionnaire answer."""

    pid: int
    trial_index: int | None
    choice: int
    recv_ns: int  # server time it was received


class PresenceChanges(NamedTuple):
    """The participants whose presence changed in one batch of events."""

    joined: list[int]
    left: list[int]


@dataclass
class _Question:
    prompt: QuestionnairePrompt
    answered: int | None = None
    last_sent_ns: int = 0
    recorded: bool = False


class ControlPlane:
    """Owns presence, admission, the broadcast session state, clock pings and the questionnaire."""

    def __init__(self, session_id: str, sink: SinkPump, now_ns: Callable[[], int], tick_hz: float,
                 ping_interval_ns: int, roster: set[int] | None,
                 instance_of: Callable[[int], int | None] = lambda pid: None,
                 rejection_book: RejectionBook | None = None):
        self.session_id = session_id
        #: the client instance whose hand samples are accepted for a pid (None: none yet)
        self._instance_of = instance_of
        self.rejection_book = rejection_book or RejectionBook()  # what refused answers cost the recording
        self.counts: Counter = Counter()
        self._sink, self._now_ns, self._roster = sink, now_ns, roster
        self._ping_ticks = max(1, int(round(ping_interval_ns / 1e9 * tick_hz)))
        self._admission_ticks = max(1, int(round(tick_hz)))
        self._z = None
        self._subs: list = []
        self._token = None
        self._control_pub = None
        self._events: deque = deque()
        self._lock = threading.Lock()
        self._present: set[int] = set()
        self._present_sorted: tuple[int, ...] | None = None  # cache, reset on presence changes
        self._present_since: dict[int, int] = {}
        self.presence_version = 0  # counts the presence changes
        self._admission: dict[int, Admission] = {}
        self._state, self._trial_index = "waiting", None
        self._control = ControlEvent(state="waiting", server_time_ns=now_ns())
        # nothing is broadcast on control until the session sets its first state (a placeholder
        # would go out without the session's n_trials, message or expected count)
        self._control_set = False
        self._control_dirty = False
        self._last_control_ns = 0
        self._clock_stats: dict[int, ClockStats] = {}
        self._ping_seq = 0
        self._pending_pings: dict[tuple[int, int], int] = {}
        self._questions: dict[str, _Question] = {}
        self._answers: list[Answer] = []
        self._question_seq = 0

    # ------------------------------------------------------------------ lifecycle
    def open(self, z) -> None:
        """Subscribe to answers, pongs and presence; announce the server; declare the control
        publisher."""
        s = self.session_id
        self._z = z
        self._subs.append(z.declare_subscriber(keys.answer_all(s), self._on_answer))
        self._subs.append(z.declare_subscriber(keys.clock_pong_all(s), self._on_pong))
        self._subs.append(z.liveliness().declare_subscriber(keys.presence_all(s), self._on_presence, history=True))
        self._token = z.liveliness().declare_token(keys.server_presence(s))
        self._control_pub = z.declare_publisher(keys.control(s))

    def close(self) -> None:
        for handle in [*self._subs, self._token]:
            if handle is not None:
                try:
                    handle.undeclare()
                except Exception:  # noqa: BLE001
                    pass
        self._subs.clear()
        self._token = None

    # ------------------------------------------------------------------ Zenoh callbacks (never block)
    def _on_answer(self, sample) -> None:
        self._events.append(("answer", str(sample.key_expr), sample.payload.to_bytes(), self._now_ns()))

    def _on_pong(self, sample) -> None:
        self._events.append(("pong", str(sample.key_expr), sample.payload.to_bytes(), self._now_ns()))

    def _on_presence(self, sample) -> None:
        import zenoh

        present = sample.kind == zenoh.SampleKind.PUT
        self._events.append(("presence", str(sample.key_expr), present, self._now_ns()))

    def taken(self, key: str, payload: bytes, recv_ns: int) -> None:
        """A hand sample from a second client instance of a participant (from the ingest thread)."""
        self._events.append(("taken", key, payload, recv_ns))

    # ------------------------------------------------------------------ read from any thread
    def present(self) -> set[int]:
        with self._lock:
            return set(self._present)

    def present_sorted(self) -> tuple[int, ...]:
        """The present participants, sorted; the same object until presence changes."""
        present = self._present_sorted
        if present is None:
            with self._lock:
                present = self._present_sorted = tuple(sorted(self._present))
        return present

    def present_since(self) -> dict[int, int]:
        """pid -> server time of its last presence change."""
        return dict(self._present_since)

    def latency(self) -> dict[int, dict]:
        with self._lock:
            return {p: {"rtt_ns": c.last_rtt_ns, "offset_ns": c.best_offset_ns}
                    for p, c in self._clock_stats.items()}

    def clock_figures(self) -> dict[int, tuple[int | None, int | None]]:
        """pid -> (last RTT, best clock offset), ns."""
        return {p: (c.last_rtt_ns, c.best_offset_ns) for p, c in list(self._clock_stats.items())}

    # ------------------------------------------------------------------ session state
    def state(self) -> tuple[str, int | None]:
        """(session state, trial index)."""
        with self._lock:
            return self._state, self._trial_index

    def set_state(self, state: str, now: int, *, trial_index, n_trials, trial_id, condition, starts_at_ns,
                  until_ns, expected, message: str) -> tuple[ControlEvent, bool]:
        """Enter ``state`` (recorded; broadcast at the next tick and every second). Returns its
        control event and whether a trial (state "trial" of another trial index) starts."""
        if state not in TRIAL_STATES:
            raise ValueError(f"unknown state {state!r} (one of {', '.join(TRIAL_STATES)})")
        with self._lock:
            ev = ControlEvent(state=state, server_time_ns=now, trial_index=trial_index,
                              n_trials=n_trials if n_trials is not None else self._control.n_trials,
                              trial_id=trial_id, condition=condition,
                              starts_at_ns=starts_at_ns if starts_at_ns is not None else now,
                              ends_at_ns=until_ns, present=sorted(self._present),
                              expected=expected if expected is not None else self._control.expected,
                              message=message or None)
            starts = state == "trial" and (self._state != "trial" or trial_index != self._trial_index)
            self._state, self._trial_index, self._control = state, trial_index, ev
            self._control_dirty = self._control_set = True
        self._sink.put(keys.TOPIC_CONTROL, ev, now)
        self._sink.put(TOPIC_STATE, StateChange(state=state, server_time_ns=now, trial_index=trial_index,
                                                     ends_at_ns=until_ns), now)
        return ev, starts

    # ------------------------------------------------------------------ the tick's side
    def handle_events(self, now: int, trial_running: bool, trial_members: set[int]) -> PresenceChanges:
        """Handle the queued presence changes, answers and pongs. ``trial_running``: the session
        is in a ball state, so a participant joining outside ``trial_members`` plays from the next
        trial."""
        changes = PresenceChanges([], [])
        while self._events:
            kind, key, payload, recv = self._events.popleft()
            if kind == "presence":
                self._presence(key, payload, recv, now, trial_running, trial_members, changes)
            elif kind == "taken":
                self._taken(key, payload, now)
            elif kind == "pong":
                self._pong(key, payload, recv)
            elif kind == "answer":
                self._answer(key, payload, recv)
        return changes

    def periodic(self, now: int, k: int) -> None:
        """Tick ``k``'s periodic traffic: the control event, admission re-sends and clock pings
        (spread over the ticks by participant id, so no tick carries all of them), prompts."""
        ping_ticks, adm_ticks = self._ping_ticks, self._admission_ticks
        if self._control_set and (self._control_dirty or now - self._last_control_ns >= RESEND_NS):
            with self._lock:
                ev = self._control.model_copy(update={"server_time_ns": now, "present": sorted(self._present)})
                self._control_dirty = False
            self._control_pub.put(encode(ev))
            self._last_control_ns = now
        for pid in self._present:
            if pid % adm_ticks == k % adm_ticks:
                adm = self._admission.get(pid)
                if adm is not None:
                    adm = self._admitted_instance(pid, adm, now)
                    self._z.put(keys.status(self.session_id, pid),
                                encode(adm.model_copy(update={"server_time_ns": now})))
            if pid % ping_ticks == k % ping_ticks:
                self._ping_seq += 1
                t0 = self._now_ns()
                self._pending_pings[(pid, self._ping_seq)] = t0
                self._z.put(keys.clock_ping(self.session_id, pid),
                            encode(ClockPing(participant=pid, seq=self._ping_seq, server_time_ns=t0)))
        if k % adm_ticks == 0 and self._pending_pings:
            old = now - PING_FORGET_NS
            for key in [key for key, t0 in self._pending_pings.items() if t0 < old]:
                del self._pending_pings[key]
        for qid in self.open_questions():
            if now - self._questions[qid].last_sent_ns >= RESEND_NS:
                self._send_prompt(qid, now)

    def _presence(self, key, present: bool, recv: int, now: int, trial_running: bool, trial_members: set[int],
                  changes: PresenceChanges) -> None:
        try:
            pid = keys.participant_of(key)
        except ValueError:
            self.counts["bad_presence_key"] += 1
            return
        with self._lock:
            was = pid in self._present
            if present:
                self._present.add(pid)
            else:
                self._present.discard(pid)
            self._present_sorted = None
            self._control_dirty = True
        if present == was:
            return
        self._present_since[pid] = recv
        self.presence_version += 1
        self._sink.put(keys.TOPIC_PRESENCE, Presence(participant=pid, present=present, server_time_ns=recv), recv)
        if present:
            changes.joined.append(pid)
            self._admit(pid, now, trial_running, trial_members)
            log.info("participant %d present", pid)
        else:
            changes.left.append(pid)
            self._admission.pop(pid, None)
            log.info("participant %d left", pid)

    def _admitted_instance(self, pid: int, adm: Admission, now: int) -> Admission:
        """``adm`` with the admitted client's instance once its first hand sample has arrived
        (recorded once, when it is learnt): a client tells an accepted that is about it."""
        if adm.status not in ("accepted", "late_join") or adm.instance is not None:
            return adm
        inst = self._instance_of(pid)
        if inst is None:
            return adm
        adm = adm.model_copy(update={"instance": inst, "server_time_ns": now})
        self._admission[pid] = adm
        self._sink.put(keys.TOPIC_ADMISSION, adm, now)
        return adm

    def _admit(self, pid: int, now: int, trial_running: bool, trial_members: set[int]) -> None:
        roster = self._roster
        if roster is not None and pid not in roster:
            adm = Admission(participant=pid, status="unknown_participant", server_time_ns=now,
                            message=f"participant {pid} is not in this session (expected {sorted(roster)})")
        elif trial_running and pid not in trial_members:
            adm = Admission(participant=pid, status="late_join", server_time_ns=now,
                            message="a trial is running: you will play from the next one")
        else:
            adm = Admission(participant=pid, status="accepted", server_time_ns=now)
        self._admission[pid] = adm
        self._z.put(keys.status(self.session_id, pid), encode(adm))
        self._sink.put(keys.TOPIC_ADMISSION, adm, now)

    def _taken(self, key: str, payload: bytes, now: int) -> None:
        try:
            pid = keys.participant_of(key)
            instance = decode(payload, HandSample).instance
        except (ValueError, WireError):
            return
        self._z.put(keys.status(self.session_id, pid), encode(Admission(
            participant=pid, status="taken", instance=instance, server_time_ns=now,
            message=f"participant {pid} is already being played by another client")))

    def _pong(self, key: str, payload: bytes, recv: int) -> None:
        try:
            pid = keys.participant_of(key)
            pong = decode(payload, ClockPong, where=key)
        except (ValueError, WireError) as e:
            self.counts["bad_pong"] += 1
            if self.counts["bad_pong"] == 1:
                log.warning("bad clock pong on %s: %s", key, e)
            return
        t0 = self._pending_pings.pop((pid, pong.seq), None)
        if t0 is None or t0 != pong.server_time_ns or pong.participant != pid:
            self.counts["unmatched_pong"] += 1
            return
        with self._lock:
            cs = self._clock_stats.setdefault(pid, ClockStats())
        rtt, off, rtt_min, offset_best = cs.add(t0, pong.client_receive_ns, pong.client_send_ns, recv)
        self._sink.put(keys.TOPIC_LATENCY, LatencySample(
            participant=pid, seq=pong.seq, server_time_ns=recv, rtt_ns=rtt, offset_ns=off,
            rtt_min_ns=rtt_min, offset_best_ns=offset_best), recv)

    # ------------------------------------------------------------------ questionnaire
    def ask(self, pid: int, trial_index: int | None, options: list[int], text: str | None,
            timeout_s: float, labels: dict[int, str] | None) -> str:
        now = self._now_ns()
        with self._lock:
            self._question_seq += 1
            qid = new_question_id()
            opts = [QuestionOption(value=int(o), label=(labels or {}).get(int(o), "none" if int(o) == 0
                                                                          else f"ball {int(o)}"))
                    for o in options]
            prompt = QuestionnairePrompt(
                participant=pid, question_id=qid, trial_index=trial_index, text=text or DEFAULT_QUESTION,
                options=opts, server_time_ns=now, deadline_ns=now + int(timeout_s * 1e9))
            self._questions[qid] = _Question(prompt)
        self._send_prompt(qid, now)
        return qid

    def take_answers(self) -> list[Answer]:
        with self._lock:
            out, self._answers = self._answers, []
        return out

    def open_questions(self) -> list[str]:
        now = self._now_ns()
        with self._lock:
            return [q for q, d in self._questions.items() if d.answered is None and d.prompt.deadline_ns > now]

    def _send_prompt(self, qid: str, now: int) -> None:
        q = self._questions[qid]
        q.last_sent_ns = now
        if self._z is not None:
            self._z.put(keys.prompt(self.session_id, q.prompt.participant), encode(q.prompt))
        if not q.recorded:
            q.recorded = True
            self._sink.put(keys.TOPIC_PROMPT, q.prompt, now)

    def _answer(self, key: str, payload: bytes, recv: int) -> None:
        """Check an answer and acknowledge it. It is recorded (/answer, /ack) when accepted the first
        time; a refused or repeated one only while the rejection book records that participant's
        kind in full, then counted on /rejected_counts (a flood of answers costs a fixed amount)."""
        try:
            pid = keys.participant_of(key)
            a = decode(payload, QuestionnaireAnswer, where=key)
        except (ValueError, WireError) as e:
            self.counts["bad_answer"] += 1
            if self.counts["bad_answer"] == 1:
                log.warning("bad questionnaire answer: %s", e)
            return
        reason = kind = None
        with self._lock:
            q = self._questions.get(a.question_id)
            if a.participant != pid:
                reason, kind = f"payload participant {a.participant} does not match the key's {pid}", "answer_mismatch"
            elif q is None or q.prompt.participant != pid:
                reason, kind = f"unknown question {a.question_id!r}", "answer_unknown_question"
            elif q.answered is not None:
                kind = "answer_repeated"
                if q.answered != a.choice:
                    reason = f"already answered ({q.answered})"
            elif recv > q.prompt.deadline_ns:
                reason, kind = "the question timed out", "answer_timed_out"
            elif a.choice not in {o.value for o in q.prompt.options}:
                reason, kind = f"choice {a.choice} is not one of the options", "answer_bad_choice"
            else:
                q.answered = a.choice
                self._answers.append(Answer(pid, q.prompt.trial_index, a.choice, recv))
        ack = AnswerAck(participant=pid, question_id=a.question_id, choice=a.choice, accepted=reason is None,
                        reason=reason, server_time_ns=recv)
        self._z.put(keys.ack(self.session_id, pid), encode(ack))
        record = True
        if kind is not None:
            self.counts[kind] += 1
            record, summaries = self.rejection_book.add(pid, kind, key, reason or "repeated", recv)
            for rc in summaries:
                self._sink.put(keys.TOPIC_REJECTED_COUNTS, rc, recv)
        if record:
            self._sink.put(keys.TOPIC_ANSWER, a, recv)
            self._sink.put(keys.TOPIC_ACK, ack, recv)


def new_question_id() -> str:
    """A questionnaire prompt's id: 128 random bits from the operating system (``secrets``, not a
    seeded generator: the id must not be predictable), so that nobody answers a prompt not sent to
    them or answers ahead of it."""
    return "q-" + secrets.token_urlsafe(16)
