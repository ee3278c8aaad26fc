"""The console's view of a session: one JSON-ready dict built from the coordinator's latest
:class:`~chronos_py.server.snapshot.CoordinatorSnapshot` and the session machine's latest
:class:`~chronos_py.protocol.operator.SessionStatus` (either may be missing).

Pure: no I/O, no clocks (``now_ns`` is given), no locks. Non-finite floats become ``None`` (JSON
has no NaN). ``trial.index`` is 1-based ("trial k of N"); the schedule keeps the 0-based
``index`` of the recording.

*Moving*: a participant is moving when the half peak-to-peak range of the accepted positions
over the last 2 s (``ParticipantSnapshot.amplitude_2s``) exceeds :data:`MOVING_THRESHOLD`.
Positions are screen units on [-5, 5] (the Leap's +-150 mm and the mouse's window width both
map onto it: 1 unit = 30 mm of fingertip travel). Algorithm 1 floors the amplitudes it
normalizes by at 0.2 units: below that the estimated phase follows the floor, not the hand.
A resting hand stays below it too (Leap jitter about 1 mm = 0.03 units; motor noise of
0.05-0.08 units spans about +-3 sigma = 0.25 over 80 samples). 0.5 units (15 mm) clears both
with margin while staying five times below the smallest deliberate oscillations (2.5-3.6 units
in the bundled profiles and the recorded groups).
"""

from __future__ import annotations

import math
from typing import Any, Callable

MOVING_THRESHOLD = 0.5
"""Half peak-to-peak hand range over 2 s (screen units) above which a participant is *moving*."""

MAX_EVENTS = 200
"""Newest events of the log sent to the page."""


_SCALE = {1: 10.0, 2: 100.0, 3: 1000.0}


def _num(x: Any, nd: int = 3) -> float | None:
    """A finite float rounded to ``nd`` (1-3) decimals for display, else None."""
    if x is None:
        return None
    if type(x) is not float:
        try:
            x = float(x)
        except (TypeError, ValueError):
            return None
    if not math.isfinite(x):
        return None
    scale = _SCALE[nd]
    return round(x * scale) / scale


def _since_s(now_ns: int, t_ns: int | None) -> float | None:
    return None if not t_ns else _num(max(0.0, (now_ns - t_ns) / 1e9), 1)


def _participant(p, status, threshold: float, now_ns: int) -> dict:
    amp = _num(p.amplitude_2s) if p is not None else None
    pid = p.pid
    return {
        "id": pid,
        "present": bool(p.present),
        "since_s": _since_s(now_ns, p.present_since_ns),
        "instance": p.instance,
        "device": p.device,
        "rtt_ms": _num(p.rtt_ms, 2),
        "offset_ms": _num(p.offset_ms, 2),
        "samples_hz": _num(p.samples_hz, 1),
        "amplitude": amp,
        "moving": bool(p.present and amp is not None and amp > threshold),
        "rejected": int(p.rejected),
        "last_rejection": p.last_rejection,
        "solo_omega": _num(status.solo_omega.get(pid)) if status is not None else None,
        "answered": status.answered.get(pid) if status is not None else None,
        "info": dict(status.participant_info.get(pid, {})) if status is not None else {},
    }


def _bare_participant(pid: int, status) -> dict:
    """A participant the session knows (roster, information) that the coordinator has not seen."""
    return {"id": pid, "present": False, "since_s": None, "instance": None, "device": None,
            "rtt_ms": None, "offset_ms": None, "samples_hz": None, "amplitude": None, "moving": False,
            "rejected": 0, "last_rejection": None,
            "solo_omega": _num(status.solo_omega.get(pid)),
            "answered": status.answered.get(pid), "info": dict(status.participant_info.get(pid, {}))}


def _trial(status, snap, now_ns: int) -> dict:
    if status is None:
        idx = snap.trial_index if snap is not None else None
        return {"index": None if idx is None else idx + 1, "of": None, "condition": None,
                "elapsed_s": None, "remaining_s": None}
    start, end = status.trial_started_ns, status.trial_ends_ns
    return {
        "index": None if status.trial_index is None else status.trial_index + 1,
        "of": status.n_trials,
        "condition": status.condition,
        "elapsed_s": None if start is None else _num(max(0.0, (now_ns - start) / 1e9), 1),
        "remaining_s": None if end is None else _num(max(0.0, (end - now_ns) / 1e9), 1),
    }


def _event(e) -> dict:
    return {"t_ns": e.t_ns, "kind": e.kind, "text": e.text, "pid": e.pid, "action": e.action,
            "reason": e.reason}


def build_state(snap, status, now_ns: int, *, threshold: float = MOVING_THRESHOLD,
                console: dict | None = None, pause: Callable[[], None] | None = None,
                chunk: int = 25) -> dict:
    """The console's JSON state (see the module docstring and docs/console.md). ``pause`` is
    called after every ``chunk`` participants (the console yields the interpreter there)."""
    state = status.state if status is not None else (snap.state if snap is not None else "starting")
    parts: list[dict] = []
    seen: set[int] = set()
    if snap is not None:
        for i, p in enumerate(sorted(snap.participants, key=lambda q: q.pid)):
            parts.append(_participant(p, status, threshold, now_ns))
            seen.add(p.pid)
            if pause is not None and i % chunk == chunk - 1:
                pause()
    if status is not None:
        known = set(status.participant_info) | set(status.answered) | set(status.solo_omega)
        for pid in sorted(known - seen):
            parts.append(_bare_participant(pid, status))
        parts.sort(key=lambda d: d["id"])
    hist = []
    if snap is not None and snap.r_history:
        t0 = snap.r_history[0][0]
        hist = [[round((t - t0) / 1e9, 2), _num(rn), _num(rt)] for t, rn, rt in snap.r_history]
    means = {}
    if status is not None:
        means = {c: {"r_net": _num(m[0]), "r_tot": _num(m[1]), "trials": int(m[2])}
                 for c, m in status.condition_means.items()}
    return {
        "t_ns": now_ns,
        "session": status.session if status is not None else (snap.session if snap is not None else None),
        "protocol": status.protocol if status is not None else None,
        "state": state,
        "paused": bool(status.paused) if status is not None else False,
        "trial": _trial(status, snap, now_ns),
        "schedule": [{"index": s.index, "condition": s.condition, "status": s.status}
                     for s in status.schedule] if status is not None else [],
        "participants": parts,
        "participant_fields": list(status.participant_fields) if status is not None else [],
        "r_net": _num(snap.r_net) if snap is not None else None,
        "r_tot": _num(snap.r_tot) if snap is not None else None,
        "r_history": hist,
        "condition_means": means,
        "events": [_event(e) for e in status.events[-MAX_EVENTS:]] if status is not None else [],
        "tick": snap.tick if snap is not None else None,
        "missed_deadlines": snap.missed_deadlines if snap is not None else None,
        "rejected_by_kind": dict(snap.rejected_by_kind) if snap is not None else {},
        "snapshot_age_s": _num((now_ns - snap.t_ns) / 1e9, 2) if snap is not None else None,
        "moving_threshold": threshold,
        "console": console or {},
    }
