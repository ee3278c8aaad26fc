"""LSL streams of a live session: a recording sink ``(topic, message, log_time_ns)``.

Four streams (docs/lsl.md has the channel tables), each sample stamped with its record's server
time mapped to LSL's clock:

- ``hands`` (type ``MoCap``, 40 Hz): per tick the latest hand position of every rostered
  participant (from ``/phases``), NaN for one absent, and the tick index;
- ``avatar`` (``MoCap``, 40 Hz while an avatar plays): position, phase, frequency, tick (``/avatar``);
- ``phases`` (``Phase``, 40 Hz): Algorithm 1 phase per participant, r_net, r_tot, tick (``/phases``);
- ``markers`` (``Markers``, irregular, strings): one JSON object per trial event (``/trial``) and
  session event (``/session``).

pylsl pushes are thread-safe; the clock mapping is re-measured every ``resync_s`` from whichever
thread is writing, and every measurement is handed to ``record`` as an ``/lsl_clock`` record.
"""

from __future__ import annotations

import json
import logging
import math
import socket
import threading
from typing import Callable, Iterable

from chronos_py.recording import topics
from chronos_py.wire import keys

from .clock import ClockMapping, measure_mapping
from .records import LslClockSync

log = logging.getLogger("chronos.lsl")

STREAM_KINDS = ("hands", "avatar", "phases", "markers")
TOPIC_LSL_CLOCK = topics.LSL_CLOCK.name
_TOPIC_TRIAL, _TOPIC_SESSION = topics.TRIAL.name, topics.SESSION.name
AVATAR_CHANNELS = ("x", "theta", "omega", "tick")


class LslUnavailable(RuntimeError):
    """pylsl (or its liblsl) cannot be loaded: what to install."""


def source_id(session_id: str, kind: str, host: str | None = None) -> str:
    """The LSL source_id of stream ``kind`` of ``session_id`` on ``host`` (default this host):
    stable across restarts and resumes, so LabRecorder picks a restarted stream up again."""
    return f"chronos:{host or socket.gethostname()}:{session_id}:{kind}"


def require_pylsl():
    try:
        import pylsl
    except ImportError as exc:
        raise LslUnavailable(f"--lsl needs pylsl (pip install 'chronos-py[lsl]'): {exc}") from None
    except (OSError, RuntimeError) as exc:  # pylsl raises RuntimeError when liblsl cannot be loaded
        raise LslUnavailable(f"--lsl: pylsl cannot load liblsl: {exc}") from None
    return pylsl


def _num(v) -> float:
    return float("nan") if v is None else float(v)


class LslOutlet:
    """Publish a session's records as LSL streams (a context manager; a sink once started).

    ``session_id``: names the streams (source ids); ``roster``: the participants, one channel each,
    in this order; ``record``: where ``/lsl_clock`` records go (e.g. the recorder's ``write``).
    """

    def __init__(self, session_id: str, roster: Iterable[int], *, tick_hz: float = 40.0,
                 resync_s: float = 10.0, record: Callable | None = None, name_prefix: str = "chronos"):
        self.session_id = str(session_id)
        self.roster = [int(p) for p in roster]
        self._index = {p: i for i, p in enumerate(self.roster)}
        self.tick_hz = float(tick_hz)
        self.resync_s = float(resync_s)
        self.record = record
        self.name_prefix = name_prefix
        self.mapping: ClockMapping | None = None
        self.first: ClockMapping | None = None
        self.syncs: list[LslClockSync] = []
        self.pushed = {k: 0 for k in STREAM_KINDS}
        self.errors = 0
        self._outlets: dict = {}
        self._server_now: Callable[[], int] | None = None
        self._lock = threading.Lock()
        self._pylsl = None

    # -- life cycle -----------------------------------------------------------------------
    def start(self, server_now: Callable[[], int]) -> "LslOutlet":
        """Create the outlets and measure the clock mapping; ``server_now``: the server clock
        (``Coordinator.now_ns``). Raises LslUnavailable."""
        pylsl = self._pylsl = require_pylsl()
        self._server_now = server_now
        n = len(self.roster)
        labels = {"hands": [f"p{p}" for p in self.roster] + ["tick"],
                  "avatar": list(AVATAR_CHANNELS),
                  "phases": [f"theta_p{p}" for p in self.roster] + ["r_net", "r_tot", "tick"],
                  "markers": ["event"]}
        units = {"hands": ["screen units"] * n + ["count"],
                 "avatar": ["screen units", "radians", "radians/second", "count"],
                 "phases": ["radians"] * n + ["ratio", "ratio", "count"],
                 "markers": ["json"]}
        types = {"hands": "MoCap", "avatar": "MoCap", "phases": "Phase", "markers": "Markers"}
        for kind in STREAM_KINDS:
            marker = kind == "markers"
            info = pylsl.StreamInfo(f"{self.name_prefix}-{kind}", types[kind], len(labels[kind]),
                                    pylsl.IRREGULAR_RATE if marker else self.tick_hz,
                                    pylsl.cf_string if marker else pylsl.cf_double64,
                                    source_id(self.session_id, kind))
            desc = info.desc()
            chans = desc.append_child("channels")
            for lab, unit in zip(labels[kind], units[kind]):
                ch = chans.append_child("channel")
                ch.append_child_value("label", lab)
                ch.append_child_value("unit", unit)
            meta = desc.append_child("chronos")
            meta.append_child_value("session_id", self.session_id)
            meta.append_child_value("roster", ",".join(map(str, self.roster)))
            meta.append_child_value("clock", "timestamps are the server's record times mapped to "
                                             "local_clock(); the recording's /lsl_clock holds the mapping")
            self._outlets[kind] = pylsl.StreamOutlet(info, chunk_size=1 if not marker else 0)
        self.resync()
        return self

    def __enter__(self) -> "LslOutlet":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Measure the mapping a last time and drop the outlets (their consumers see them end)."""
        with self._lock:
            outlets, self._outlets = self._outlets, {}
        if outlets and self._server_now is not None:
            try:
                self.resync()
            except Exception as exc:  # noqa: BLE001 - closing: say so, go on
                log.warning("lsl: last clock measurement failed: %s", exc)
        outlets.clear()

    @property
    def source_ids(self) -> list[str]:
        return [source_id(self.session_id, k) for k in STREAM_KINDS]

    # -- the clock ------------------------------------------------------------------------
    def resync(self) -> ClockMapping:
        """Measure the server -> LSL mapping now, use it from now on, and record it."""
        m = measure_mapping(self._server_now, self._pylsl.local_clock)
        with self._lock:
            if self.first is None:
                self.first = m
            drift = int(round((m.lsl_s - self.first.to_lsl(m.server_ns)) * 1e9))
            self.mapping = m
            sync = LslClockSync(server_time_ns=m.server_ns, lsl_time_s=m.lsl_s,
                                uncertainty_ns=m.uncertainty_ns, drift_ns=drift,
                                session_id=self.session_id, source_ids=self.source_ids)
            self.syncs.append(sync)
        if abs(drift) > 1_000_000:
            log.warning("lsl: LSL's clock moved %.3f ms against the server's since the start; "
                        "timestamps follow the latest measurement", drift / 1e6)
        if self.record is not None:
            self.record(TOPIC_LSL_CLOCK, sync, m.server_ns)
        return m

    def to_lsl(self, server_ns: int) -> float:
        return self.mapping.to_lsl(server_ns)

    # -- the sink -------------------------------------------------------------------------
    def __call__(self, topic: str, message, log_time_ns: int | None = None):
        if not self._outlets:
            return True
        try:
            if topic == keys.TOPIC_PHASES:
                self._phases(message)
            elif topic == keys.TOPIC_AVATAR:
                self._push("avatar", [float(message.x), float(message.theta), float(message.omega),
                                      float(message.tick)], message.server_time_ns)
            elif topic in (_TOPIC_TRIAL, _TOPIC_SESSION):
                self._marker(topic, message)
            else:
                return True
            m = self.mapping
            if m is not None and self.resync_s > 0 and \
                    self._server_now() - m.server_ns >= self.resync_s * 1e9:
                self.resync()
        except Exception as exc:  # noqa: BLE001 - the outlet must never disturb the recording
            if not self.errors:
                log.error("lsl: cannot publish a %s record: %s (further errors only counted)", topic, exc)
            self.errors += 1
        return True

    write = __call__

    def _push(self, kind: str, sample, server_ns: int) -> None:
        outlet = self._outlets.get(kind)
        if outlet is None:
            return
        outlet.push_sample(sample, self.mapping.to_lsl(server_ns))
        self.pushed[kind] += 1

    def _phases(self, msg) -> None:
        n = len(self.roster)
        x, th = [math.nan] * n, [math.nan] * n
        for p, xi, ti in zip(msg.participants, msg.x, msg.theta):
            i = self._index.get(int(p))
            if i is not None:
                x[i], th[i] = float(xi), float(ti)
        tick = float(msg.tick)
        self._push("hands", x + [tick], msg.server_time_ns)
        self._push("phases", th + [_num(msg.r_net), _num(msg.r_tot), tick], msg.server_time_ns)

    def _marker(self, topic: str, msg) -> None:
        if topic == _TOPIC_TRIAL:
            d = {"event": f"trial_{msg.event}", "trial": msg.trial_index, "n_trials": msg.n_trials,
                 "condition": msg.condition, "block": msg.block, "repetition": msg.repetition}
            if msg.event == "stopped":
                d.update(r_net_mean=msg.r_net_mean, r_tot_mean=msg.r_tot_mean)
            if msg.reason:
                d["reason"] = msg.reason
        else:
            d = {"event": f"session_{msg.event}", "next_trial": msg.next_trial,
                 "n_trials": msg.n_trials, "part": msg.part}
        d.update(session=msg.session_id, server_time_ns=msg.time_ns)
        self._push("markers", [json.dumps(d, separators=(",", ":"))], msg.time_ns)
