"""The experimenter's controls over a running session: the contract between the session machine
and whatever steers it (the web console, tests).

The session machine owns an :class:`OperatorDesk`. Callers in any thread call :meth:`request`,
:meth:`set_participant_info` and :meth:`status`; the machine applies requests at its own safe
points (between states) and records every accepted action as an operator event.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol


class OperatorAction(str, Enum):
    """``start``: start now without the missing participants (where the protocol allows);
    ``pause``: pause after the current trial; ``resume``; ``repeat``: run the current (or last)
    trial again; ``skip``: skip the next trial; ``end``: end the session gracefully."""

    START = "start"
    PAUSE = "pause"
    RESUME = "resume"
    REPEAT = "repeat"
    SKIP = "skip"
    END = "end"


class ControlRefused(Exception):
    """A well-formed request that does not apply now (e.g. ``resume`` while not paused, anything
    after the end). The message says why; nothing changed."""


@dataclass(frozen=True, slots=True)
class ScheduleEntry:
    """One trial of the schedule: ``index`` (0-based), ``condition`` (P, CA, NA, CA-RC, CA-RF,
    Solo), ``status``: ``pending`` | ``running`` | ``done`` | ``skipped``."""

    index: int
    condition: str
    status: str


@dataclass(frozen=True, slots=True)
class OperatorEvent:
    """An entry of the session's event log: ``kind`` (``operator``, ``join``, ``leave``,
    ``refused``, ``rejected``, ...), server time, participant (if any), text."""

    t_ns: int
    kind: str
    text: str
    pid: int | None = None
    action: str | None = None
    reason: str | None = None


@dataclass(frozen=True, slots=True)
class SessionStatus:
    """The session machine at ``t_ns``. ``state``: waiting | countdown | trial | questionnaire |
    rest | paused | finished | aborted. ``trial_index`` / ``n_trials``: 0-based index of the
    current (or next) trial and the schedule's length; ``trial_started_ns`` / ``trial_ends_ns``:
    server times (ns) of the current state's start and planned end (None outside a timed state).
    ``answered``: per participant id, ``yes`` | ``no`` | ``pending`` for the last questionnaire.
    ``solo_omega``: Solo frequency per participant (rad/s) once known. ``condition_means``:
    condition -> (mean <r_net>, mean <r_tot>, trials) over the trials done. ``participant_info``:
    per participant id, ``subject_code`` and the protocol's declared fields."""

    t_ns: int
    session: str
    protocol: str
    state: str
    paused: bool
    trial_index: int | None
    n_trials: int
    condition: str | None
    trial_started_ns: int | None
    trial_ends_ns: int | None
    schedule: tuple[ScheduleEntry, ...]
    answered: dict[int, str]
    solo_omega: dict[int, float]
    condition_means: dict[str, tuple[float, float, int]]
    participant_info: dict[int, dict[str, str]]
    participant_fields: tuple[str, ...]
    events: tuple[OperatorEvent, ...]


class OperatorDesk(Protocol):
    """What the session machine offers its operator. Thread-safe; never blocks on the tick."""

    def request(self, action: OperatorAction, reason: str = "", *, source: str = "console") -> str:
        """Queue ``action``; return a one-line message of what will happen. Raises
        :class:`ControlRefused` when it does not apply now, ``ValueError`` on a reason over 500
        characters."""
        ...

    def set_participant_info(self, pid: int, subject_code: str, fields: dict[str, str]) -> None:
        """Record who participant ``pid`` is (never sent to participants). Raises ``ValueError``
        on an unknown participant or field, or a value that fails validation, and
        :class:`ControlRefused` once the first trial has started."""
        ...

    def status(self) -> SessionStatus:
        """An immutable copy of the session's state for display."""
        ...
