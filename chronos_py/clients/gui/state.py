"""What the participant's screen shows, derived from the messages received (no pygame, no zenoh).

:class:`ClientModel` is updated from the network threads (``on_view``, ``on_control``,
``on_prompt``, ``on_ack``, ``on_admission``, ``set_link``) and read by the GUI thread with
:meth:`ClientModel.snapshot`, which returns an immutable :class:`Snapshot` naming the screen to
draw. All times are the client's monotonic clock in ns (``now_ns``), passed in; server deadlines
are converted with the offset measured on the last message received (server clock − local clock;
the one-way delay, < 1 ms on a lab LAN, is neglected).

Screens (``Snapshot.screen``): ``connecting`` (no server yet), ``rejected`` (a wrong or taken
participant number: the client cannot take part), ``waiting``, ``countdown``, ``trial``, ``rest``,
``questionnaire``, ``end``. ``Snapshot.link`` is the connection status shown in every screen:
``connecting``, ``connected``, ``lost`` (the server went away; the client reconnects by itself),
``ended`` (the server went away after the session's end).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

from chronos_py.wire.messages import Admission, AnswerAck, ControlEvent, QuestionnairePrompt, View

__all__ = ["ClientModel", "Snapshot", "AnswerStatus", "STALE_NS", "SCREENS"]

SCREENS = ("connecting", "rejected", "waiting", "countdown", "trial", "rest", "questionnaire", "end")
#: Nothing from the server for this long (views come at 40 Hz, control at >= 1 Hz) -> "lost".
STALE_NS = 2_500_000_000


@dataclass(frozen=True)
class AnswerStatus:
    """The participant's answer to the current prompt: ``choice`` (slot, 0 = none)."""

    question_id: str
    choice: int
    sent_ns: int
    acked: bool = False
    accepted: bool = False
    reason: str | None = None


@dataclass(frozen=True)
class Snapshot:
    """One immutable picture of the client state for the renderer (see the module docstring)."""

    screen: str
    link: str
    participant: int
    balls: tuple[tuple[int, float], ...] = ()
    n_rows: int = 0
    instruction: str = "move"
    trial_index: int | None = None
    n_trials: int | None = None
    remaining_s: float | None = None
    present: int | None = None
    expected: int | None = None
    message: str | None = None
    prompt: QuestionnairePrompt | None = None
    answer: AnswerStatus | None = None
    admission: str | None = None
    admission_message: str | None = None
    endpoint: str = ""
    connect_attempts: int = 0
    link_error: str | None = None
    tracking: bool = True
    tick: int | None = None


@dataclass
class _Seen:
    view: View | None = None
    view_ns: int = 0
    control: ControlEvent | None = None
    control_ns: int = 0
    offset_ns: int | None = None  # server clock - local monotonic clock
    last_ns: int = 0  # last message of any kind from the server
    server_alive: bool | None = None  # the server's liveliness token (None: not known)
    ever_connected: bool = False
    max_slot: int = 0
    rows_trial: int | None = None
    prompt: QuestionnairePrompt | None = None
    answer: AnswerStatus | None = None
    admission: Admission | None = None
    was_accepted: bool = False
    late_join_trial: int | None = None
    session_open: bool = False
    attempts: int = 0
    link_error: str | None = None
    extra: dict = field(default_factory=dict)


class ClientModel:
    """Thread-safe state of one participant client (see the module docstring)."""

    def __init__(self, participant: int, endpoint: str = "", stale_ns: int = STALE_NS):
        self.participant = int(participant)
        self.endpoint = endpoint
        self.stale_ns = int(stale_ns)
        self._s = _Seen()
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ updates (any thread)
    def _contact(self, now_ns: int, server_time_ns: int | None) -> None:
        s = self._s
        s.last_ns = now_ns
        s.ever_connected = True
        if server_time_ns is not None:
            s.offset_ns = server_time_ns - now_ns

    def _note_trial(self, trial_index: int | None) -> None:
        s = self._s
        if s.admission is not None and s.admission.status == "late_join" and s.late_join_trial is None:
            s.late_join_trial = trial_index  # the trial that was running when we joined

    def on_view(self, view: View, now_ns: int) -> None:
        with self._lock:
            s = self._s
            self._contact(now_ns, view.server_time_ns)
            if s.view is not None and view.trial_index != s.view.trial_index:
                s.max_slot = 0
            s.view, s.view_ns = view, now_ns
            self._note_trial(view.trial_index)
            if view.state in ("countdown", "trial"):
                s.prompt = s.answer = None  # questions come after a trial; a new one has begun
            if view.balls:
                s.max_slot = max(s.max_slot, max(b.slot for b in view.balls))

    def on_control(self, ctrl: ControlEvent, now_ns: int) -> None:
        with self._lock:
            self._contact(now_ns, ctrl.server_time_ns)
            self._s.control, self._s.control_ns = ctrl, now_ns
            self._note_trial(ctrl.trial_index)

    def on_prompt(self, prompt: QuestionnairePrompt, now_ns: int) -> None:
        with self._lock:
            s = self._s
            self._contact(now_ns, prompt.server_time_ns)
            if s.prompt is None or s.prompt.question_id != prompt.question_id:
                s.prompt = prompt
                if s.answer is not None and s.answer.question_id != prompt.question_id:
                    s.answer = None

    def on_ack(self, ack: AnswerAck, now_ns: int) -> None:
        with self._lock:
            s = self._s
            self._contact(now_ns, ack.server_time_ns)
            a = s.answer
            # an ack that echoes another choice is about an earlier answer to the same question
            if a is not None and a.question_id == ack.question_id and ack.choice in (None, a.choice):
                s.answer = AnswerStatus(a.question_id, a.choice, a.sent_ns, True, ack.accepted, ack.reason)

    def on_admission(self, adm: Admission, now_ns: int, instance: int | None = None) -> None:
        """Record the server's word; a ``taken`` about another instance is ignored."""
        with self._lock:
            s = self._s
            self._contact(now_ns, adm.server_time_ns)
            about = getattr(adm, "instance", None)
            if s.admission is not None and s.admission.status == "taken" and \
                    (about is None or instance is None or about != instance):
                return  # refused as a duplicate: the holder's status (broadcast on our key) is not ours
            if adm.status == "taken":
                if about is not None and instance is not None and about != instance:
                    return  # the other client holding our number is told, not us
                if about is None and s.was_accepted:
                    return  # we hold the number; the newcomer is the one rejected
            if adm.status in ("accepted", "late_join"):
                if about is not None and instance is not None and about != instance:
                    return  # another client holding our number was admitted, not us
                s.was_accepted = True
            if adm.status == "late_join" and (s.admission is None or s.admission.status != "late_join"):
                cur = s.view.trial_index if s.view is not None else None
                if s.control is not None and s.control_ns > s.view_ns:
                    cur = s.control.trial_index
                s.late_join_trial = cur
            s.admission = adm

    def reject_locally(self, status: str, message: str) -> None:
        """A rejection found by the client itself (e.g. the number's presence token is held)."""
        with self._lock:
            # not validated: a local status ("several_sessions") is not one the server sends
            self._s.admission = Admission.model_construct(v=1, participant=self.participant, status=status,
                                                          message=message, instance=None, server_time_ns=0)

    def set_server_alive(self, alive: bool, now_ns: int) -> None:
        with self._lock:
            self._s.server_alive = alive
            if alive:
                self._s.last_ns = now_ns

    def set_link(self, session_open: bool, attempts: int = 0, error: str | None = None) -> None:
        with self._lock:
            self._s.session_open = session_open
            self._s.attempts = attempts
            self._s.link_error = error

    def begin_answer(self, choice: int, now_ns: int) -> AnswerStatus | None:
        """Record the participant's click; returns the answer to send (None if nothing is asked,
        or it is already acknowledged)."""
        with self._lock:
            s = self._s
            if s.prompt is None or (s.answer is not None and s.answer.acked and s.answer.accepted):
                return None
            s.answer = AnswerStatus(s.prompt.question_id, int(choice), now_ns)
            return s.answer

    def pending_answer(self) -> AnswerStatus | None:
        """The answer still waiting for an acknowledgement (to resend), if any."""
        with self._lock:
            a = self._s.answer
            return a if a is not None and not a.acked else None

    @property
    def rejected(self) -> bool:
        """True once the server (or the client itself) refused this participant number."""
        adm = self._s.admission
        return adm is not None and adm.status in ("unknown_participant", "taken", "several_sessions")

    def server_offset_ns(self) -> int | None:
        with self._lock:
            return self._s.offset_ns

    # ------------------------------------------------------------------ reading (GUI thread)
    def _link(self, now_ns: int) -> str:
        s = self._s
        if not s.session_open:
            return "lost" if s.ever_connected else "connecting"
        if s.server_alive is False:
            return "lost" if s.ever_connected else "connecting"
        if not s.ever_connected:
            return "connecting"
        return "lost" if now_ns - s.last_ns > self.stale_ns else "connected"

    def snapshot(self, now_ns: int, tracking: bool = True) -> Snapshot:
        with self._lock:
            s = self._s
            link = self._link(now_ns)
            last_state = (s.view.state if s.view is not None and (s.control is None or s.view_ns >= s.control_ns)
                          else (s.control.state if s.control is not None else None))
            if link == "lost" and last_state == "end":
                link = "ended"  # the server closed after the session's end: nothing to reconnect to
            common = dict(link=link, participant=self.participant, endpoint=self.endpoint,
                          connect_attempts=s.attempts, link_error=s.link_error, tracking=tracking)
            adm = s.admission
            if adm is not None:
                common.update(admission=adm.status, admission_message=adm.message)
            if adm is not None and adm.status in ("unknown_participant", "taken", "several_sessions"):
                return Snapshot(screen="rejected", **common)
            if not s.ever_connected:
                return Snapshot(screen="connecting", **common)
            # The freshest of the view (40 Hz) and the control event says the state.
            ctrl, view = s.control, s.view
            state = None
            if view is not None and (ctrl is None or s.view_ns >= s.control_ns):
                state = view.state
            elif ctrl is not None:
                state = ctrl.state
            state = state or "waiting"
            trial_index = (view.trial_index if view is not None else None)
            if ctrl is not None and ctrl.trial_index is not None:
                trial_index = ctrl.trial_index if trial_index is None else trial_index
            remaining = None
            if ctrl is not None and ctrl.ends_at_ns is not None and s.offset_ns is not None \
                    and ctrl.state == state:
                remaining = max(0.0, (ctrl.ends_at_ns - (now_ns + s.offset_ns)) * 1e-9)
            prompt, answer = s.prompt, s.answer
            if prompt is not None and s.offset_ns is not None and \
                    now_ns + s.offset_ns > prompt.deadline_ns and not (answer and answer.acked):
                prompt = None  # the question timed out
            if adm is not None and adm.status == "late_join" and s.late_join_trial is not None \
                    and trial_index is not None and trial_index != s.late_join_trial:
                common["admission"] = "accepted"  # the trial joined late is over: playing now
            screen = state
            if prompt is not None and state not in ("countdown", "trial", "end"):
                screen = "questionnaire"
            elif state == "questionnaire":
                screen = "rest"  # nothing asked of this participant (yet): wait quietly
            balls: tuple[tuple[int, float], ...] = ()
            instruction = "move"
            if view is not None and screen in ("countdown", "trial"):
                balls = tuple((b.slot, b.x) for b in sorted(view.balls, key=lambda b: b.slot))
                instruction = view.instruction
            n_rows = s.max_slot
            if prompt is not None:
                n_rows = max(n_rows, max((o.value for o in prompt.options), default=0))
            return Snapshot(
                screen=screen, balls=balls, n_rows=n_rows, instruction=instruction,
                tick=view.tick if view is not None else None,
                trial_index=trial_index, n_trials=ctrl.n_trials if ctrl else None,
                remaining_s=remaining,
                present=len(ctrl.present) if ctrl else None, expected=ctrl.expected if ctrl else None,
                message=ctrl.message if ctrl else None,
                prompt=prompt if screen == "questionnaire" else None,
                answer=answer if screen == "questionnaire" else None, **common)
