"""Live Rerun view of a running session: a sink with the recorder's signature.

    from chronos_py.recording import Recorder, Tee
    from chronos_py.replay.live import LiveRerunSink
    with Recorder(path) as rec, LiveRerunSink(spawn=True) as live:      # or connect="rerun+http://HOST:9876/proxy"
        sink = Tee(rec, live)                                            # sink(topic, message, log_time_ns)

Every record the coordinator hands its recorder (``/phases``, ``/avatar``, ``/view``, ``/control``,
``/trial``, ``/questionnaire``, ``/presence``, ``/rejected``; others are ignored) is logged as the
entities of :mod:`chronos_py.replay.entities` — the same ones ``chronos-replay`` writes from the
file, with the same timelines. ``save=PATH`` writes an ``.rrd`` instead of (or as well as) streaming.
Errors inside the sink are counted in ``errors`` and reported once; they never reach the caller's
loop (the recorder's :class:`~chronos_py.recording.Tee` also shields the caller).
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from pathlib import Path

import numpy as np

from . import entities as E
from .convert import log_styles, view_points

log = logging.getLogger(__name__)


class LiveRerunSink:
    """Stream session records to Rerun as they happen (a context manager; call it as a sink)."""

    def __init__(self, *, spawn: bool = False, connect: str | None = None,
                 save: str | Path | None = None, recording_id: str | None = None,
                 application_id: str = E.APPLICATION_ID, close_timeout_s: float = 5.0):
        import rerun as rr

        if not (spawn or connect or save):
            raise ValueError("LiveRerunSink needs spawn=True, connect=URL or save=PATH")
        self.rr = rr
        self.close_timeout_s = float(close_timeout_s)
        self._streams = bool(spawn or connect)
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id)
        if save is not None:
            self.rec.save(str(save))
        if spawn:
            self.rec.spawn()
        elif connect:
            self.rec.connect_grpc(connect)
        self._lock = threading.Lock()
        self.rows: Counter[str] = Counter()
        self.errors: Counter[str] = Counter()
        self._pids: set[int] = set()
        self._own_x: dict[int, float] = {}
        self._trial_start: dict[int, int] = {}
        self._current_trial: int | None = None
        self._last_state: tuple | None = None
        self._styled = False
        self.closed = False

    # -- context manager -------------------------------------------------------------------
    def __enter__(self) -> "LiveRerunSink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Flush (at most ``close_timeout_s`` for a viewer: a viewer that went away must not hold
        the server's exit) and disconnect."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self.rec.flush(timeout_sec=self.close_timeout_s if self._streams else 1e38)
            except Exception as exc:  # noqa: BLE001
                log.warning("live view: the viewer did not take the last data (%s)", exc)
            finally:
                self.rec.disconnect()

    # -- sink ------------------------------------------------------------------------------
    def __call__(self, topic: str, message, log_time_ns: int | None = None,
                 publish_time_ns: int | None = None) -> None:
        try:
            d = message if isinstance(message, dict) else message.model_dump()
            with self._lock:
                if self.closed:
                    return
                handler = self._HANDLERS.get(topic)
                if handler is not None:
                    handler(self, d, log_time_ns)
        except Exception as exc:  # noqa: BLE001 - the live view must never disturb the session
            if not self.errors[topic]:
                log.error("live view: cannot log a %s record: %s (further errors only counted)",
                          topic, exc)
            self.errors[topic] += 1

    write = __call__

    # -- helpers ---------------------------------------------------------------------------
    def _time(self, t_ns: int, tick: int | None = None, trial: int | None = None) -> None:
        rec = self.rec
        rec.reset_time()
        rec.set_time(E.WALL_CLOCK, timestamp=np.datetime64(int(t_ns), "ns"))
        if tick is not None:
            rec.set_time(E.TICK, sequence=int(tick))
        if trial is not None and trial in self._trial_start:
            rec.set_time(E.trial_timeline(trial), duration=(int(t_ns) - self._trial_start[trial]) * 1e-9)

    def _scalar(self, path: str, value) -> None:
        if value is None:
            return
        self.rec.log(path, self.rr.Scalars(float(value)))
        self.rows[path] += 1

    def _text(self, path: str, t_ns: int, text: str, level: str = "INFO", trial: int | None = None):
        self._time(t_ns, None, trial)
        self.rec.log(path, self.rr.TextLog(text, level=level))
        self.rows[path] += 1

    def _trial_of(self, d: dict) -> int | None:
        if d.get("state") == "trial" and d.get("trial_index") is not None:
            ti = int(d["trial_index"])
            self._trial_start.setdefault(ti, int(d["server_time_ns"]))
            return ti
        return None

    # -- per topic -------------------------------------------------------------------------
    def _phases(self, d: dict, _t) -> None:
        pids = [int(p) for p in d.get("participants", [])]
        new = [p for p in pids if p not in self._pids]
        if new or not self._styled:
            self._pids.update(pids)
            log_styles(self.rec, new or pids)
            self._styled = True
            self.rec.send_blueprint(E.blueprint(self._pids))  # a view per participant seen so far
        trial = self._trial_of(d)
        self._current_trial = trial
        self._time(d["server_time_ns"], d.get("tick"), trial)
        for j, p in enumerate(pids):
            self._scalar(E.participant_position(p), d["x"][j])
            self._scalar(E.participant_phase(p), d["theta"][j])
            self._own_x[p] = d["x"][j]
        self._scalar(E.R_NET, d.get("r_net"))
        self._scalar(E.R_TOT, d.get("r_tot"))

    def _avatar(self, d: dict, _t) -> None:
        self._time(d["server_time_ns"], d.get("tick"), self._current_trial)
        self._scalar(E.AVATAR_POSITION, d.get("x"))
        self._scalar(E.AVATAR_PHASE, d.get("theta"))
        self._scalar(E.AVATAR_OMEGA, d.get("omega"))

    def _view(self, d: dict, _t) -> None:
        trial = self._trial_of(d)
        self._time(d["server_time_ns"], d.get("tick"), trial)
        p = int(d["participant"])
        pos, col = view_points(self._own_x.get(p), d.get("balls", []))
        path = E.view(p)
        self.rec.log(path, self.rr.Points2D(pos, colors=col, radii=E.BALL_RADIUS))
        self.rows[path] += 1

    def _control(self, d: dict, t) -> None:
        key = (d.get("state"), d.get("trial_index"))
        if key == self._last_state:
            return
        self._last_state = key
        trial = self._trial_of(d)
        self._text(E.EVENTS, int(d.get("server_time_ns") or t or 0), E.describe_control(d), "INFO", trial)

    def _trial_event(self, d: dict, t) -> None:
        self._text(E.EVENTS, int(d.get("time_ns") or t or 0), E.describe_trial_event(d),
                   "WARN" if d.get("event") == "aborted" else "INFO", None)

    def _answer(self, d: dict, t) -> None:
        self._text(E.EVENTS_QUESTIONNAIRE, int(d.get("answered_ns") or d.get("asked_ns") or t or 0),
                   E.describe_answer(d))

    def _presence(self, d: dict, t) -> None:
        self._text(E.EVENTS_PRESENCE, int(d.get("server_time_ns") or t or 0),
                   f"p{d.get('participant')} {'joined' if d.get('present') else 'left'}",
                   "INFO" if d.get("present") else "WARN")

    def _rejected(self, d: dict, t) -> None:
        self._text(E.EVENTS_REJECTED, int(d.get("server_time_ns") or t or 0),
                   f"rejected {d.get('kind')} on {d.get('key')}: {d.get('detail')} (#{d.get('count')})",
                   "WARN")

    _HANDLERS = {"/phases": _phases, "/avatar": _avatar, "/view": _view, "/control": _control,
                 "/state": _control, "/trial": _trial_event, "/questionnaire": _answer,
                 "/presence": _presence, "/rejected": _rejected}


__all__ = ["LiveRerunSink"]
