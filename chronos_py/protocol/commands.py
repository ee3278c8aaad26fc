"""What the session machine reads each step (:class:`Observation`) and the commands it returns
for its driver to execute on the coordinator and the recording."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

from .trial import TrialSetup


class Answer(NamedTuple):
    """A questionnaire answer as the coordinator accepted it."""

    pid: int
    trial_index: int | None
    choice: int
    received_ns: int


class Notice(NamedTuple):
    """Something the coordinator reported about a participant: ``kind`` is ``refused`` (an
    admission other than accepted) or ``rejected`` (an input of a new kind was refused)."""

    t_ns: int
    kind: str
    pid: int | None
    text: str


@dataclass(frozen=True)
class ApplyTrial:
    setup: TrialSetup


@dataclass(frozen=True)
class SetState:
    """A state for the clients (a wire trial state; the session's ``paused`` is shown as ``rest``)."""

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
    """The coordinator at ``now_ns``: who is present, answers and notices since the last step,
    the trial's live (<r_net>, <r_tot>) and every viewer's slot identities."""

    now_ns: int
    present: set[int]
    answers: list[Answer] = field(default_factory=list)
    live: tuple[float, float] = (math.nan, math.nan)
    slot_identities: Callable[[int], list[str]] | None = None
    notices: list[Notice] = field(default_factory=list)
