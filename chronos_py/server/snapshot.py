"""Read-only snapshots of the coordinator for observers (the experimenter's console, the terminal).

The tick thread builds a :class:`CoordinatorSnapshot` every few ticks from figures it already holds
and publishes it by swapping one reference (``Coordinator.latest_snapshot``). Readers in other
threads take that reference and never a lock the tick needs; a snapshot is immutable once published.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class ParticipantSnapshot:
    """One participant as the coordinator sees it.

    ``present_since_ns``: server time (ns) of the last presence change (joined or left).
    ``samples_hz``: accepted hand samples per second over the last 2 s. ``amplitude_2s``: half the
    peak-to-peak range of the accepted positions over the last 2 s (screen units; NaN before any
    sample). ``rtt_ms`` / ``offset_ms``: the latest round-trip time and client-minus-server clock
    offset (NaN until measured). ``rejected``: rejected inputs attributed to this participant,
    ``last_rejection``: the kind of the latest one (None if none).
    """

    pid: int
    present: bool
    present_since_ns: int
    instance: str | None
    rtt_ms: float
    offset_ms: float
    samples_hz: float
    amplitude_2s: float
    rejected: int
    last_rejection: str | None
    device: str | None = None


@dataclass(frozen=True, slots=True)
class CoordinatorSnapshot:
    """The coordinator at server time ``t_ns``: state, the tick, order parameters, participants.

    ``r_net`` / ``r_tot``: the latest order parameters (NaN while undefined). ``r_history``:
    ``(t_ns, r_net, r_tot)`` of the current trial, decimated to a few points per second.
    ``missed_deadlines``: ticks that started after their deadline since the coordinator started.
    ``rejected_by_kind``: every rejected input by kind, attributed or not.
    """

    t_ns: int
    session: str
    state: str
    trial_index: int | None
    tick: int
    missed_deadlines: int
    r_net: float
    r_tot: float
    r_history: tuple[tuple[int, float, float], ...]
    participants: tuple[ParticipantSnapshot, ...]
    rejected_by_kind: dict[str, int] = field(default_factory=dict)
