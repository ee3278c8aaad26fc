"""Hand-built snapshots and a small operator desk for testing the console's web layer on a real
uvicorn server (the session machine's own desk is tested with the protocol runner)."""

from __future__ import annotations

import json
import math
import threading
import time
import urllib.error
import urllib.request

from chronos_py.protocol.operator import (ControlRefused, OperatorAction, OperatorEvent, ScheduleEntry,
                                          SessionStatus)
from chronos_py.server.snapshot import CoordinatorSnapshot, ParticipantSnapshot

T0 = 1_800_000_000 * 10**9


def participant(pid: int, *, present=True, samples_hz=40.0, amplitude=3.0, rejected=0, last=None):
    return ParticipantSnapshot(pid=pid, present=present, present_since_ns=T0, instance=f"host-{pid}",
                               rtt_ms=1.5 + pid, offset_ms=-0.2 * pid, samples_hz=samples_hz,
                               amplitude_2s=amplitude, rejected=rejected, last_rejection=last, device="mouse")


def snapshot(n: int = 5, *, t_ns: int = T0 + 10**10, state="trial", **kw) -> CoordinatorSnapshot:
    hist = tuple((T0 + k * 250_000_000, 0.5 + 0.04 * math.sin(k / 3), 0.6 + 0.03 * math.cos(k / 4))
                 for k in range(40))
    parts = tuple(participant(p, **kw) for p in range(1, n + 1))
    return CoordinatorSnapshot(t_ns=t_ns, session="s1", state=state, trial_index=2, tick=400,
                               missed_deadlines=0, r_net=0.51, r_tot=0.62, r_history=hist,
                               participants=parts, rejected_by_kind={"rate": 1})


class Desk:
    """A minimal OperatorDesk: a schedule of 4 trials, pause/resume/end/skip/repeat/start with
    the contract's refusals, participant information before the first trial."""

    def __init__(self, n: int = 5, fields=("age", "handedness")):
        self.lock = threading.Lock()
        self.n = n
        self.fields = tuple(fields)
        self.state, self.paused, self.ended = "trial", False, False
        self.trial_index = 2
        self.started = False
        self.info: dict[int, dict[str, str]] = {}
        self.events: list[OperatorEvent] = [OperatorEvent(T0, "join", "joined", pid=1)]
        self.requests: list[tuple[str, str]] = []

    def request(self, action: OperatorAction, reason: str = "", *, source: str = "console") -> str:
        if len(reason) > 500:
            raise ValueError("reason over 500 characters")
        with self.lock:
            a = OperatorAction(action).value
            if self.ended:
                raise ControlRefused("the session has ended")
            if a == "resume" and not self.paused:
                raise ControlRefused("not paused")
            if a == "pause" and self.paused:
                raise ControlRefused("already pausing")
            if a == "start" and self.started:
                raise ControlRefused("the session has started")
            self.paused = {"pause": True, "resume": False}.get(a, self.paused)
            if a == "end":
                self.ended, self.state = True, "finished"
            self.requests.append((a, reason))
            self.events.append(OperatorEvent(time.time_ns(), "operator", f"{a} ({source})",
                                             action=a, reason=reason or None))
            return f"{a}: accepted"

    def set_participant_info(self, pid: int, subject_code: str, fields: dict[str, str]) -> None:
        if pid not in range(1, self.n + 1):
            raise ValueError(f"unknown participant {pid}")
        bad = set(fields) - set(self.fields)
        if bad:
            raise ValueError(f"unknown field(s) {sorted(bad)}")
        if "age" in fields and not fields["age"].isdigit():
            raise ValueError("age: expected a whole number")
        with self.lock:
            if self.started:
                raise ControlRefused("the first trial has started")
            self.info[pid] = {"subject_code": subject_code, **fields}

    def status(self) -> SessionStatus:
        with self.lock:
            sched = tuple(ScheduleEntry(i, c, "done" if i < self.trial_index else
                                        ("running" if i == self.trial_index else "pending"))
                          for i, c in enumerate(["Solo", "P", "CA", "NA"]))
            return SessionStatus(
                t_ns=time.time_ns(), session="s1", protocol="five_conditions", state=self.state,
                paused=self.paused, trial_index=self.trial_index, n_trials=4, condition="CA",
                trial_started_ns=T0, trial_ends_ns=T0 + 30 * 10**9, schedule=sched,
                answered={p: "pending" for p in range(1, self.n + 1)},
                solo_omega={p: 3.5 + 0.1 * p for p in range(1, self.n + 1)},
                condition_means={"Solo": (0.2, 0.21, 1), "P": (0.55, 0.56, 1)},
                participant_info={p: dict(v) for p, v in self.info.items()},
                participant_fields=self.fields, events=tuple(self.events))


def http(url: str, *, method="GET", body=None, token=None, raw: bytes | None = None, headers=None):
    """(status, parsed JSON or text) of one request."""
    h = dict(headers or {})
    if token is not None:
        h["Authorization"] = f"Bearer {token}"
    data = raw
    if body is not None:
        data = json.dumps(body).encode()
    if data is not None:
        h.setdefault("Content-Type", "application/json")
    req = urllib.request.Request(url, data=data, method=method, headers=h)
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            status, text, ctype = r.status, r.read().decode(), r.headers.get("content-type", "")
    except urllib.error.HTTPError as e:
        status, text, ctype = e.code, e.read().decode(), e.headers.get("content-type", "")
    return status, (json.loads(text) if "json" in ctype else text)
