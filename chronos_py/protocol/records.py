"""The session machine's recording messages (MCAP topics /session, /trial, /questionnaire,
/solo_frequency, /operator, /participant_info).

Times are server-clock integer ns (``coordinator.now_ns()``, Unix epoch), frequencies rad/s.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from .trial import TrialSetup


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=True)


class SessionEvent(_Record):
    """Session-level state: waiting for participants, started, resumed (a new part of the
    session from its recording), finished, ended (by the operator; resumable), aborted."""

    session_id: str
    event: Literal["waiting", "started", "resumed", "finished", "ended", "aborted"]
    time_ns: int
    next_trial: int | None = Field(default=None, description="index of the next trial to run")
    n_trials: int
    present: list[int] = Field(default_factory=list)
    expected: list[int] = Field(default_factory=list)
    message: str | None = None
    part: int = Field(default=0, description="0 for the first file of a session, k for its k-th resume")
    previous_file: str | None = Field(default=None, description="resumed: the recording continued")


class TrialEvent(_Record):
    """One trial's bookkeeping. ``countdown`` carries the applied setup; ``stopped`` the outcome;
    ``skipped``: the operator skipped it (it is not run, and not run on resume either)."""

    session_id: str
    trial_index: int
    n_trials: int
    condition: str
    event: Literal["countdown", "started", "stopped", "aborted", "skipped"]
    time_ns: int
    block: int
    repetition: int
    setup: TrialSetup | None = None
    planned_duration_s: float | None = Field(description="None: until the session is stopped")
    started_ns: int | None = None
    stopped_ns: int | None = None
    present: list[int] = Field(default_factory=list)
    missing: list[int] = Field(default_factory=list, description="expected participants absent at any time of the trial")
    r_net_mean: float | None = Field(default=None, description="server's online mean r_net over the trial")
    r_tot_mean: float | None = None
    reason: str | None = None


class QuestionnaireResult(_Record):
    """One participant's answer to "which ball was the avatar?" after one trial."""

    session_id: str
    trial_index: int
    condition: str
    participant: int
    question_id: str | None
    options: list[int] = Field(description="option values shown: 0 = none, k = slot k")
    n_options: int
    chance_level: float = Field(description="1 / n_options")
    choice: int | None = Field(description="the option chosen, None if no answer before the timeout")
    answered: bool
    avatar_present: bool = Field(description="an avatar was in this participant's view")
    avatar_slot: int | None = Field(description="the avatar's slot in this participant's view")
    correct_option: int = Field(description="avatar_slot, or 0 (none) when no avatar was shown")
    correct: bool | None = Field(description="choice == correct_option (None if unanswered)")
    slot_identities: list[str] = Field(default_factory=list, description="slot k-1 -> p<id> | avatar")
    asked_ns: int
    answered_ns: int | None = None


class SoloFrequency(_Record):
    """A participant's natural frequency from the frequency-estimating (Solo) trials."""

    session_id: str
    participant: int
    omega: float = Field(description="mean over trials of the per-trial mean frequency (rad/s)")
    per_trial: list[float]
    trials: list[int]
    time_ns: int


class OperatorRecord(_Record):
    """An operator action the session machine accepted and applied (the web console, a test)."""

    session_id: str
    action: Literal["start", "pause", "resume", "repeat", "skip", "end"]
    time_ns: int = Field(description="server time the machine applied it")
    requested_ns: int = Field(description="server time it was requested")
    source: str = Field(description="who asked: console, terminal, test, ...")
    reason: str = Field(default="", max_length=500)
    state: str = Field(description="the session's state when it was applied")
    trial_index: int | None = Field(default=None, description="the trial it concerns: the one "
                                    "repeated or skipped; the current one otherwise")
    participants: list[int] = Field(default_factory=list,
                                    description="start: the missing participants started without")
    message: str = Field(default="", description="what the machine did, in words")


class ParticipantInfo(_Record):
    """Who a participant is, as the experimenter entered it before the first trial. Recorded
    only; never sent to participants."""

    session_id: str
    participant: int
    subject_code: str
    fields: dict[str, str] = Field(default_factory=dict,
                                   description="the protocol's participant_fields, by name")
    time_ns: int
