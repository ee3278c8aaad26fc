"""Server-side record messages: not sent to clients, passed to the recording sink.

Same conventions as :mod:`chronos_py.wire.messages` (frozen, extra="forbid", integer-ns times,
radians in (-pi, pi], rad/s). Arrays are JSON lists ordered like ``participants``. A value that
may be undefined is typed ``float | None`` (JSON ``null``, and ``number | null`` in the schema);
a non-finite float is serialized as the JSON-invalid token ``NaN``/``Infinity`` rather than as a
silent ``null``, so the recorder refuses it (:class:`chronos_py.recording.Recorder`) instead of
writing a value its schema does not allow.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from .messages import PROTOCOL_VERSION, TrialState


class RecordModel(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=True, ser_json_inf_nan="constants")


class PhaseEstimates(RecordModel):
    """Algorithm 1 output of one tick for every present participant (by participant id)."""

    v: Literal[1] = PROTOCOL_VERSION
    tick: int
    server_time_ns: int
    trial_index: int | None = None
    state: TrialState = "waiting"
    participants: list[int]
    x: list[float] = Field(description="latest received position per participant (screen units)")
    theta: list[float] = Field(description="estimated phase (rad)")
    amp_pos: list[float] = Field(description="A^{p>0} amplitude estimate")
    amp_neg: list[float] = Field(description="A^{p<0} amplitude estimate")
    fresh: list[bool] = Field(description="a new sample arrived since the previous tick")
    r_net: float | None = Field(description="order parameter over the trial's live network humans (the "
                                            "participant the avatar replaces excluded) at this tick; "
                                            "null while no trial is set up (before the first, "
                                            "after the end)")
    r_tot: float | None = Field(description="order parameter over humans and avatar at this tick; null "
                                            "when r_net is")


class AvatarState(RecordModel):
    """The avatar as this tick's views show it: its state at this tick, integrated during the
    previous tick from that tick's estimates (``substeps``, ``action``, ``q_values``, ``xi`` are of
    that integration; ``substeps`` = 0 on a trial's first ball tick, the initial state)."""

    v: Literal[1] = PROTOCOL_VERSION
    tick: int
    server_time_ns: int
    kind: str = Field(description="ca | naive | fixed")
    theta: float = Field(description="avatar phase (rad)")
    omega: float = Field(description="avatar frequency omega_a (rad/s)")
    x: float = Field(description="avatar position shown (screen units)")
    amp_pos: float
    amp_neg: float
    substeps: int = Field(description="controller steps integrated to reach this state (during the previous tick)")
    action: int | None = Field(default=None, description="action index of the last substep (CA)")
    delta_omega: float | None = None
    q_values: list[float] | None = Field(default=None, description="Q-values of the last substep (CA)")
    xi: list[float] | None = Field(default=None, description="CA input of the last substep (a ca_lead_v1 "
                                   "policy: [arg q_a, 1 - |q_a|, omega_hat, delta]; ca_lead_sync_v1: "
                                   "the same and the synchrony gate g; ca_plan_v1: the same with g = 1 "
                                   "while a planned lead is chosen, 0 while naive)")


class SlotAssignment(RecordModel):
    """Who each anonymous slot of each participant's view is, for one trial (server-only)."""

    v: Literal[1] = PROTOCOL_VERSION
    trial_index: int | None
    server_time_ns: int
    slot_seed: int
    #: viewer participant id (as str, JSON keys) -> {slot number (str) -> identity}
    #: identity: "p<pid>" for a participant, "avatar" for the avatar
    slots: dict[str, dict[str, str]]


class TrialConfig(RecordModel):
    """The interaction set-up applied by ``apply_trial``."""

    v: Literal[1] = PROTOCOL_VERSION
    trial_index: int | None
    server_time_ns: int
    condition: str | None
    graph: str
    directed: bool
    participants: list[int]
    adjacency: list[list[int]] = Field(description="A[i][j] = 1: participants[i] sees participants[j]")
    avatar: str = Field(description="none | ca | naive | fixed")
    avatar_attach: list[int] = Field(description="participants that see the avatar")
    avatar_observes: list[int] = Field(description="participants the avatar observes")
    replaced: int | None = Field(default=None, description="participant whose slot the avatar takes")
    policy: str | None = None
    policy_dt: float | None = None
    substeps: int = 1
    coupling: float | None = None
    coupling_normalization: str | None = None
    naive_coefficient: float | None = None
    fixed_omega: float | None = None
    slot_seed: int = 0


class StateChange(RecordModel):
    """A session state change as applied (same content as the ControlEvent broadcast)."""

    v: Literal[1] = PROTOCOL_VERSION
    state: TrialState
    server_time_ns: int
    trial_index: int | None = None
    ends_at_ns: int | None = None


class LatencySample(RecordModel):
    """One clock probe round: round-trip time and client clock offset (client - server)."""

    v: Literal[1] = PROTOCOL_VERSION
    participant: int
    seq: int
    server_time_ns: int
    rtt_ns: int
    offset_ns: int = Field(description="client clock - server clock, ns (NTP estimate)")
    rtt_min_ns: int = Field(description="smallest RTT seen recently")
    offset_best_ns: int = Field(description="offset of the probe with the smallest recent RTT")


class RejectedInput(RecordModel):
    """A payload the server refused (with the reason); the payload is kept (truncated) for audit."""

    v: Literal[1] = PROTOCOL_VERSION
    server_time_ns: int
    key: str
    kind: str
    detail: str
    payload: str = Field(description="the first 512 bytes, decoded with replacement")
    count: int = Field(description="how many of this kind so far")


class RejectedCounts(RecordModel):
    """Rejected inputs of one participant and kind that were counted, not recorded in full.

    The server records the first few rejections per participant and kind in full on ``/rejected``
    (:class:`RejectedInput`); after that, at most one of these per participant and kind per second
    says how many more arrived, so that a flood costs the recording a fixed amount."""

    v: Literal[1] = PROTOCOL_VERSION
    server_time_ns: int
    participant: int | None = Field(description="the participant the key names (None: no participant "
                                                "id in the key, or beyond the number of participants "
                                                "tracked one by one)")
    kind: str
    key: str = Field(description="the key of the latest one")
    count: int = Field(description="how many since the previous record of this participant and kind")
    total: int = Field(description="how many of this participant and kind since the start, in full or not")
    first_ns: int = Field(description="server time of the first one counted here")
    last_ns: int = Field(description="server time of the latest one counted here")
    detail: str = Field(description="the reason given for the latest one")


class TickStats(RecordModel):
    """Once per second: tick pacing statistics."""

    v: Literal[1] = PROTOCOL_VERSION
    server_time_ns: int
    tick: int
    missed_deadlines: int
    late_p99_ns: int = Field(description="p99 of (wake-up - deadline) over the last second")
    processing_p99_ns: int
    rejected_total: int


RECORD_MODELS: tuple[type[RecordModel], ...] = (
    PhaseEstimates, AvatarState, SlotAssignment, TrialConfig, StateChange, LatencySample,
    RejectedInput, RejectedCounts, TickStats,
)
