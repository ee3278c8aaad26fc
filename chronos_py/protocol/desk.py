"""The session machine's :class:`~chronos_py.protocol.operator.OperatorDesk`: the thread-safe
counter where an operator (the web console, a test) queues controls and enters who the
participants are, and where the machine posts its status and event log.

Requests are checked at once against the machine's latest published status (the machine says,
per action, why it does not apply now) and queued; the machine applies them at its next step, in
order, and records each one. The desk never waits on the machine or on the coordinator's tick.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import deque
from typing import Callable, NamedTuple

from .operator import ControlRefused, OperatorAction, OperatorEvent, SessionStatus

MAX_REASON = 500
MAX_SUBJECT_CODE = 64
MAX_FIELD_VALUE = 200
#: the event log keeps the latest this many entries (the recording keeps every operator action)
MAX_EVENTS = 2000

PROMISES = {
    OperatorAction.START: "the trial starts now without the missing participants",
    OperatorAction.PAUSE: "the session pauses after the current trial",
    OperatorAction.RESUME: "the session continues",
    OperatorAction.REPEAT: "the trial will run again",
    OperatorAction.SKIP: "the next trial will be skipped",
    OperatorAction.END: "the session ends now (resumable with --resume)",
}


class Request(NamedTuple):
    action: OperatorAction
    reason: str
    source: str
    requested_ns: int


class InfoEntry(NamedTuple):
    pid: int
    subject_code: str
    fields: dict[str, str]


def _check_text(what: str, value: str, limit: int) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{what} must be text, got {type(value).__name__}")
    text = value.strip()
    if len(text) > limit:
        raise ValueError(f"{what} is {len(text)} characters long (at most {limit})")
    if any(ord(c) < 32 for c in text):
        raise ValueError(f"{what} contains control characters")
    return text


class SessionDesk:
    """Implements :class:`~chronos_py.protocol.operator.OperatorDesk` for one session.

    ``participants``: the protocol's participant ids; ``fields``: its ``participant_fields``;
    ``clock``: server time in ns (stamps requests)."""

    def __init__(self, status: SessionStatus, participants: list[int], clock: Callable[[], int]):
        self._lock = threading.Lock()
        self._clock = clock
        self._participants = set(participants)
        self._fields = tuple(status.participant_fields)
        self._status = status
        self._refusals: dict[OperatorAction, str | None] = {a: "the session has not started" for a in OperatorAction}
        self._info_open = True
        self._requests: list[Request] = []
        self._info_entries: list[InfoEntry] = []
        self._info: dict[int, dict[str, str]] = dict(status.participant_info)
        self._events: deque[OperatorEvent] = deque(maxlen=MAX_EVENTS)

    # -- OperatorDesk ----------------------------------------------------------------------
    def request(self, action: OperatorAction | str, reason: str = "", *, source: str = "console") -> str:
        action = OperatorAction(action)
        reason = _check_text("the reason", reason or "", MAX_REASON)
        with self._lock:
            queued = {r.action for r in self._requests}
            if OperatorAction.END in queued:
                raise ControlRefused("the session is ending")
            why = self._refusals.get(action)
            if why:
                raise ControlRefused(why)
            if action in queued:
                raise ControlRefused(f"{action.value} is already requested")
            self._requests.append(Request(action, reason, str(source), self._clock()))
        return PROMISES[action]

    def set_participant_info(self, pid: int, subject_code: str, fields: dict[str, str]) -> None:
        if pid not in self._participants:
            raise ValueError(f"participant {pid} is not in this session ({sorted(self._participants)})")
        code = _check_text("the subject code", subject_code, MAX_SUBJECT_CODE)
        if not code:
            raise ValueError("the subject code is empty")
        unknown = sorted(set(fields) - set(self._fields))
        if unknown:
            raise ValueError(f"unknown participant field(s) {unknown} (the protocol declares "
                             f"{list(self._fields) or 'none'})")
        clean = {k: _check_text(f"field {k!r}", v, MAX_FIELD_VALUE) for k, v in fields.items()}
        with self._lock:
            if not self._info_open:
                raise ControlRefused("the first trial has started: participant information is fixed")
            self._info[pid] = {"subject_code": code, **clean}
            self._info_entries.append(InfoEntry(pid, code, clean))

    def status(self) -> SessionStatus:
        with self._lock:
            return dataclasses.replace(self._status, events=tuple(self._events),
                                       participant_info={p: dict(v) for p, v in self._info.items()})

    # -- the machine's side ----------------------------------------------------------------
    def take_requests(self) -> list[Request]:
        with self._lock:
            out, self._requests = self._requests, []
        return out

    def take_participant_info(self) -> list[InfoEntry]:
        with self._lock:
            out, self._info_entries = self._info_entries, []
        return out

    def publish(self, status: SessionStatus, refusals: dict[OperatorAction, str | None],
                info_open: bool) -> None:
        with self._lock:
            self._status, self._refusals, self._info_open = status, dict(refusals), info_open

    def log(self, event: OperatorEvent) -> None:
        with self._lock:
            self._events.append(event)
