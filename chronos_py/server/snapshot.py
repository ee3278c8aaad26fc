"""Read-only snapshots of the coordinator for observers (the experimenter's console, the terminal).

The tick thread builds a :class:`CoordinatorSnapshot` every few ticks from figures it already holds
and publishes it by swapping one reference (``Coordinator.latest_snapshot``). Readers in other
threads take that reference and never a lock the tick needs; a snapshot is immutable once published.
"""

from __future__ import annotations

import math
from collections import deque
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


HISTORY_EVERY_NS = 250_000_000  # r_history: one point per this much server time
HISTORY_POINTS = 7200  # at most this many (half an hour of a trial)


class SnapshotBuilder:
    """Builds the snapshots in the tick thread from figures the coordinator's parts already hold;
    keeps the decimated order-parameter history of the current trial.

    The participants' entries are rebuilt when their window figures move (every bucket of the
    participant table's window), when presence changes, when an input is rejected or a row is
    added; between those, a snapshot reuses the previous one's entries (their clock probes and
    client identities are then up to one bucket old)."""

    def __init__(self, session: str):
        self.session = session
        self._history: deque = deque(maxlen=HISTORY_POINTS)
        self._history_tuple: tuple = ()
        self._last_point_ns: int | None = None
        self._participants: dict[int, tuple[tuple, ParticipantSnapshot]] = {}  # pid -> (its fields, it)
        self._entries: tuple[ParticipantSnapshot, ...] = ()
        self._entries_key: tuple | None = None  # what the entries were built from

    def new_trial(self) -> None:
        """The order-parameter history starts over."""
        self._history.clear()
        self._history_tuple = ()
        self._last_point_ns = None

    def build(self, t_ns: int, state: str, trial_index: int | None, tick: int, missed_deadlines: int,
              r: tuple[float, float], table, control, staging) -> CoordinatorSnapshot:
        """The snapshot at server time ``t_ns`` from the coordinator's figures and those of its
        participant ``table`` (rows, windowed rates and amplitudes), ``control`` plane (presence,
        clock probes) and ingest ``staging`` (rejections, client identities)."""
        r_net, r_tot = r
        if state == "trial" and (self._last_point_ns is None or t_ns - self._last_point_ns >= HISTORY_EVERY_NS):
            self._history.append((t_ns, r_net, r_tot))
            self._history_tuple = tuple(self._history)
            self._last_point_ns = t_ns
        key = (table.window_index(t_ns), len(table), control.presence_version, staging.rejection_version)
        if key != self._entries_key:
            self._entries, self._entries_key = self._participant_entries(t_ns, table, control, staging), key
        return CoordinatorSnapshot(t_ns=t_ns, session=self.session, state=state, trial_index=trial_index,
                                   tick=tick, missed_deadlines=missed_deadlines, r_net=r_net, r_tot=r_tot,
                                   r_history=self._history_tuple, participants=self._entries,
                                   rejected_by_kind=staging.rejected_by_kind())

    def _participant_entries(self, t_ns: int, table, control, staging) -> tuple[ParticipantSnapshot, ...]:
        samples_hz, amplitude = table.window_figures(t_ns)
        rows, present = table.rows, control.present_sorted()
        present_since, clock, rejections = control.present_since(), control.clock_figures(), staging.rejections()
        identity = staging.identity
        present_set = set(present)
        participants = []
        cache = self._participants
        for pid in sorted(present_set.union(rows)):
            row = rows.get(pid)
            rtt, offset = clock.get(pid, (None, None))
            rejected = rejections.get(pid)
            instance, device = identity(pid)
            fields = (pid, pid in present_set, present_since.get(pid, 0), None if instance is None else str(instance),
                      math.nan if rtt is None else rtt / 1e6, math.nan if offset is None else offset / 1e6,
                      0.0 if row is None else samples_hz[row], math.nan if row is None else amplitude[row],
                      rejected[0] if rejected else 0, rejected[1] if rejected else None, device)
            cached = cache.get(pid)
            if cached is not None and cached[0] == fields:  # unchanged: the same (immutable) object
                participants.append(cached[1])
            else:
                snap = ParticipantSnapshot(*fields)
                cache[pid] = (fields, snap)
                participants.append(snap)
        return tuple(participants)

