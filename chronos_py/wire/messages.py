"""Wire messages: one frozen pydantic model per message type, the single source of truth.

Every message is a JSON object (UTF-8) carrying ``v`` (the protocol version, currently 1).
Times are integer nanoseconds (``*_ns``): ``server_time_ns`` is the server's clock (Unix-epoch
nanoseconds, advanced monotonically from the server's start), ``client_time_ns`` the sending
client's own clock (any epoch; the server measures each client's offset, see ``ClockPing``).
Positions are horizontal screen coordinates in ``[-X_LIMIT, X_LIMIT]`` (= [-5, 5], the original
Chronos mapping of the hand). Models are strict (no type coercion: ``"1"`` is not an int), reject
unknown fields (``extra="forbid"``) and non-finite numbers. A float field accepts a JSON integer
(``2`` for 2.0, as JavaScript writes it); an integer field accepts only an integral JSON number
without a fraction (``5.0`` is refused). ``Model.model_json_schema()`` gives the
JSON schema (used for the MCAP channels and ``docs/schemas/``; each message is described in
``docs/wire-messages.md``).

Key expressions for each message are in :mod:`chronos_py.wire.keys`.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

PROTOCOL_VERSION = 1
X_LIMIT = 5.0
MAX_PARTICIPANT_ID = 9999

ParticipantId = Annotated[int, Field(ge=1, le=MAX_PARTICIPANT_ID,
                                     description="participant number, 1-based")]
TimeNs = Annotated[int, Field(description="integer nanoseconds")]
Position = Annotated[float, Field(ge=-X_LIMIT, le=X_LIMIT,
                                  description="horizontal position, screen units in [-5, 5]")]
Version = Annotated[Literal[1], Field(description="protocol version")]

TrialState = Literal["waiting", "countdown", "trial", "rest", "questionnaire", "end"]
TRIAL_STATES: tuple[str, ...] = ("waiting", "countdown", "trial", "rest", "questionnaire", "end")
# "browser-mouse" / "browser-touch": a participant in a web browser, through the server's bridge
Device = Literal["mouse", "keyboard", "leap", "file", "synthetic", "browser-mouse", "browser-touch", "other"]


class WireModel(BaseModel):
    """Base of every message: frozen, strict, no unknown fields, finite numbers only."""

    # a non-finite number that slipped past validation (model_construct) is written as the invalid
    # JSON token NaN / Infinity, never as a null the schema does not allow
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False,
                              ser_json_inf_nan="constants")


# --------------------------------------------------------------------------- client -> server
class HandSample(WireModel):
    """One hand position, published by participant ``participant`` at 40 Hz on ``hand/<pid>``.

    ``seq`` increases by 1 per sample from 0 (a restarted client may start again from 0 after
    it re-declares its presence); the server drops a sample whose seq is not larger than the
    last one accepted from that participant (replayed / out of order).
    """

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    seq: int = Field(ge=0, description="sample sequence number, +1 per sample")
    client_time_ns: TimeNs
    x: Position
    device: Device = "other"
    instance: int | None = Field(default=None, ge=1, le=2**53 - 1,
                                 description="random id of the client process (set it: the server "
                                             "uses it to refuse a second client with the same pid)")


class QuestionnaireAnswer(WireModel):
    """A participant's answer to a :class:`QuestionnairePrompt`, on ``answer/<pid>``.

    ``choice`` is one of the prompt's option values (a slot number, or 0 = "none").
    The server replies with an :class:`AnswerAck` on ``ack/<pid>``; resend until acknowledged.
    """

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    question_id: str = Field(min_length=1, max_length=128)
    choice: int = Field(ge=0, le=1000)
    client_time_ns: TimeNs


class ClockPong(WireModel):
    """Reply to a :class:`ClockPing`, on ``clock/pong/<pid>``: echoes the ping, adds client times."""

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    seq: int = Field(ge=0)
    server_time_ns: TimeNs = Field(description="echo of the ping's server_time_ns")
    client_receive_ns: TimeNs = Field(description="client clock when the ping arrived")
    client_send_ns: TimeNs = Field(description="client clock when this pong was sent")


# --------------------------------------------------------------------------- server -> client
class BallSlot(WireModel):
    """One ball to draw: an anonymous slot (1-based row number, stable within a trial) and x."""

    slot: int = Field(ge=1, le=1000)
    x: Position


class View(WireModel):
    """What participant ``participant`` sees this tick, on ``view/<pid>`` at 40 Hz.

    ``balls`` are the participant's graph neighbours and the avatar (when it is attached to this
    participant), as anonymous slots sorted by slot number; nothing says which is the avatar or
    whose a ball is. The participant's own ball is not included (the client draws it from its
    device with no network delay). ``instruction`` is "rest" when the participant's place is
    taken by the avatar in this trial (their screen should ask them to rest).
    """

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    tick: int = Field(ge=0)
    server_time_ns: TimeNs
    state: TrialState
    trial_index: int | None = Field(default=None, ge=0)
    balls: list[BallSlot] = Field(default_factory=list)
    instruction: Literal["move", "rest"] = "move"


class ControlEvent(WireModel):
    """Session/trial state change, broadcast on ``control`` (also re-sent every second).

    ``condition`` is a label that never reveals the avatar's identity or whether there is one
    (the runner may blank it). ``starts_at_ns`` / ``ends_at_ns`` are server-clock deadlines of the
    current state (e.g. the countdown's end = the trial's start).
    """

    v: Version = PROTOCOL_VERSION
    state: TrialState
    server_time_ns: TimeNs
    trial_index: int | None = Field(default=None, ge=0, description="0-based")
    n_trials: int | None = Field(default=None, ge=0)
    trial_id: str | None = Field(default=None, max_length=128)
    condition: str | None = Field(default=None, max_length=128)
    starts_at_ns: TimeNs | None = None
    ends_at_ns: TimeNs | None = None
    present: list[ParticipantId] = Field(default_factory=list)
    expected: int | None = Field(default=None, ge=0)
    message: str | None = Field(default=None, max_length=1000)


class QuestionOption(WireModel):
    """One answer option: ``value`` (slot number, 0 = none) and its label."""

    value: int = Field(ge=0, le=1000)
    label: str = Field(max_length=200)


class QuestionnairePrompt(WireModel):
    """A question for one participant, on ``prompt/<pid>`` (re-sent until answered or timed out)."""

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    question_id: str = Field(min_length=1, max_length=128)
    trial_index: int | None = Field(default=None, ge=0)
    text: str = Field(max_length=2000)
    options: list[QuestionOption]
    server_time_ns: TimeNs
    deadline_ns: TimeNs


class AnswerAck(WireModel):
    """The server's acknowledgement of a :class:`QuestionnaireAnswer`, on ``ack/<pid>``.

    ``choice`` echoes the answer's choice this acknowledges (so a client that changed its answer
    knows which one an ack is about). ``accepted: false`` comes with a ``reason``.
    """

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    question_id: str = Field(min_length=1, max_length=128)
    choice: int | None = Field(default=None, ge=0, le=1000,
                               description="the choice of the answer acknowledged (null: not echoed)")
    accepted: bool
    reason: str | None = Field(default=None, max_length=500)
    server_time_ns: TimeNs


class ClockPing(WireModel):
    """Clock probe on ``clock/ping/<pid>`` (about 2 per second); answer with :class:`ClockPong`."""

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    seq: int = Field(ge=0)
    server_time_ns: TimeNs


class Presence(WireModel):
    """A presence change seen by the server (liveliness token ``presence/<pid>`` put/deleted).

    Not sent by clients (a client declares the liveliness token); the server records it and the
    current roster is in every :class:`ControlEvent`'s ``present``.
    """

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    present: bool
    server_time_ns: TimeNs


class Admission(WireModel):
    """The server's word on a participant's presence, on ``status/<pid>`` (on join, then 1/s).

    ``accepted``: you are in. ``unknown_participant``: the number is not in this session's roster.
    ``taken``: another client already plays this number. ``late_join``: you are in from the next
    trial (a trial is running). Every client that claims the number receives what is sent on
    ``status/<pid>``: ``instance`` says which client a status is about (``taken``: the refused
    one; ``accepted`` / ``late_join``: the one admitted, once its first hand sample has arrived),
    and a status whose ``instance`` is set and is not yours is about another client.
    """

    v: Version = PROTOCOL_VERSION
    participant: ParticipantId
    status: Literal["accepted", "unknown_participant", "taken", "late_join"]
    message: str | None = Field(default=None, max_length=500)
    instance: int | None = Field(default=None, ge=1, le=2**53 - 1,
                                 description="the client instance this is about (taken: the one refused; "
                                             "accepted, late_join: the one admitted); null: whoever holds "
                                             "the pid (before its first hand sample)")
    server_time_ns: TimeNs


WIRE_MODELS: tuple[type[WireModel], ...] = (
    HandSample, QuestionnaireAnswer, ClockPong, View, ControlEvent, QuestionnairePrompt,
    AnswerAck, ClockPing, Presence, Admission,
)
