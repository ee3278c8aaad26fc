"""MCAP session recording -> Rerun (columnar: ``rr.send_columns`` per entity and trial).

    import rerun as rr
    from chronos_py.replay.convert import replay_recording
    rec = rr.RecordingStream("chronos-py"); rec.save("session.rrd")
    stats = replay_recording("session.mcap", rec)     # rows sent per entity

Rerun cannot decode the JSON messages of an MCAP itself (only protobuf / ROS 2), so this reads
the recording with :class:`chronos_py.recording.RecordingReader` and logs the entities of
:mod:`chronos_py.replay.entities`. A truncated recording (killed server) replays up to its last
complete chunk.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import entities as E


@dataclass
class ReplayStats:
    rows: Counter = field(default_factory=Counter)  # entity path -> rows sent
    ticks: int = 0
    trials: list[int] = field(default_factory=list)
    truncated: bool = False
    skipped: Counter = field(default_factory=Counter)  # topic -> malformed records skipped


def _ts(ns: np.ndarray) -> np.ndarray:
    return np.asarray(ns, dtype=np.int64).astype("datetime64[ns]")


def _tick_states(phases: list[dict], views_state: dict, controls: list) -> list[tuple]:
    ctl_t = np.array([c[0] for c in controls], dtype=np.int64)
    out = []
    for d in phases:
        if "state" in d:
            out.append((d.get("state"), d.get("trial_index")))
        elif int(d["tick"]) in views_state:
            out.append(views_state[int(d["tick"])])
        elif len(ctl_t):
            j = int(np.searchsorted(ctl_t, int(d["server_time_ns"]), side="right")) - 1
            out.append((controls[j][1], controls[j][2]) if j >= 0 else (None, None))
        else:
            out.append((None, None))
    return out


class _Sender:
    """Send columns of one entity, split so every trial's rows also carry its trial timeline."""

    def __init__(self, rec, trial_of_tick: dict[int, int], trial_start_ns: dict[int, int],
                 stats: ReplayStats):
        import rerun as rr

        self.rr, self.rec = rr, rec
        self.trial_of_tick, self.trial_start_ns, self.stats = trial_of_tick, trial_start_ns, stats

    def _groups(self, ticks: np.ndarray):
        labels = np.array([self.trial_of_tick.get(int(t), -1) for t in ticks])
        for lab in np.unique(labels):
            yield int(lab), np.flatnonzero(labels == lab)

    def indexes(self, ticks, times, lab):
        rr = self.rr
        idx = [rr.TimeColumn(E.WALL_CLOCK, timestamp=_ts(times)),
               rr.TimeColumn(E.TICK, sequence=np.asarray(ticks, dtype=np.int64))]
        if lab >= 0:
            rel = (np.asarray(times, dtype=np.int64) - self.trial_start_ns[lab]) * 1e-9
            idx.append(rr.TimeColumn(E.trial_timeline(lab), duration=rel))
        return idx

    def scalars(self, path: str, ticks, times, values) -> None:
        ticks, times, values = np.asarray(ticks), np.asarray(times), np.asarray(values, dtype=float)
        for lab, sel in self._groups(ticks):
            self.rr.send_columns(path, indexes=self.indexes(ticks[sel], times[sel], lab),
                                 columns=self.rr.Scalars.columns(scalars=values[sel]),
                                 recording=self.rec)
        self.stats.rows[path] += len(ticks)

    def points(self, path: str, ticks, times, rows: list[tuple[np.ndarray, np.ndarray]]) -> None:
        ticks, times = np.asarray(ticks), np.asarray(times)
        for lab, sel in self._groups(ticks):
            pos = [rows[i][0] for i in sel]
            col = [rows[i][1] for i in sel]
            lengths = np.array([len(p) for p in pos])
            positions = np.concatenate(pos) if len(pos) else np.zeros((0, 2))
            colors = np.concatenate(col) if len(col) else np.zeros((0, 4), np.uint8)
            self.rr.send_columns(
                path, indexes=self.indexes(ticks[sel], times[sel], lab),
                columns=self.rr.Points2D.columns(
                    positions=positions, colors=colors,
                    radii=np.full(len(positions), E.BALL_RADIUS, np.float32)).partition(lengths),
                recording=self.rec)
        self.stats.rows[path] += len(ticks)

    def text(self, path: str, time_ns: int, text: str, level: str = "INFO",
             trial: int | None = None) -> None:
        rr, rec = self.rr, self.rec
        rec.reset_time()
        rec.set_time(E.WALL_CLOCK, timestamp=_ts(np.array([time_ns]))[0])
        if trial is not None and trial in self.trial_start_ns:
            rec.set_time(E.trial_timeline(trial), duration=(time_ns - self.trial_start_ns[trial]) * 1e-9)
        rec.log(path, rr.TextLog(text, level=level))
        self.stats.rows[path] += 1


def _dict(msg) -> dict:
    return msg if isinstance(msg, dict) else msg.model_dump()


def _check(topic: str, d: dict) -> None:
    from chronos_py.analysis.session import _check_record

    _check_record(topic, d)
    if topic == "/view":
        int(d["participant"]), int(d["tick"]), int(d["server_time_ns"])
        [(float(b["x"]), int(b["slot"])) for b in d.get("balls", [])]
    elif topic == "/avatar":
        int(d["server_time_ns"])


def log_styles(rec, pids) -> None:
    """Static series styles (names, colours) so plots are labelled."""
    import rerun as rr

    for p in pids:
        rec.log(E.participant_position(p), rr.SeriesLines(names=f"p{p} x"), static=True)
        rec.log(E.participant_phase(p), rr.SeriesLines(names=f"p{p} θ"), static=True)
    rec.log(E.AVATAR_POSITION, rr.SeriesLines(names="avatar x", colors=[E.BALL_COLOR]), static=True)
    rec.log(E.AVATAR_PHASE, rr.SeriesLines(names="avatar θ", colors=[E.BALL_COLOR]), static=True)
    rec.log(E.AVATAR_OMEGA, rr.SeriesLines(names="ω_a (rad/s)", colors=[E.BALL_COLOR]), static=True)
    rec.log(E.R_NET, rr.SeriesLines(names="r_net"), static=True)
    rec.log(E.R_TOT, rr.SeriesLines(names="r_tot"), static=True)


def replay_recording(path: str | Path, rec) -> ReplayStats:
    """Log the recording at ``path`` into the Rerun RecordingStream ``rec``; returns row counts."""
    from chronos_py.recording import RecordingReader

    reader = RecordingReader(path, typed=False)
    stats = ReplayStats(truncated=reader.truncated)
    phases: list[dict] = []
    avatar: list[dict] = []
    views: list[dict] = []
    views_state: dict[int, tuple] = {}
    controls: list[tuple[int, str, int | None, dict]] = []
    texts: list[tuple[str, int, str, str, int | None]] = []
    for m in reader.messages():
        t = m.topic
        try:
            d = _dict(m.message)
            _check(t, d)
        except (KeyError, TypeError, ValueError):
            stats.skipped[t] += 1  # malformed: counted (and said by the CLI), the rest replayed
            continue
        if t == "/phases":
            phases.append(d)
        elif t == "/avatar":
            avatar.append(d)
        elif t == "/view":
            views.append(d)
            if d.get("tick") is not None:
                views_state.setdefault(int(d["tick"]), (d.get("state"), d.get("trial_index")))
        elif t in ("/control", "/state"):
            if "state" in d and "server_time_ns" in d:
                controls.append((int(d["server_time_ns"]), str(d["state"]), d.get("trial_index"), d))
        elif t == "/trial":
            texts.append((E.EVENTS, int(d.get("time_ns") or m.log_time_ns), E.describe_trial_event(d),
                          "WARN" if d.get("event") == "aborted" else "INFO", d.get("trial_index")))
        elif t == "/questionnaire":
            texts.append((E.EVENTS_QUESTIONNAIRE, int(d.get("answered_ns") or d.get("asked_ns") or m.log_time_ns),
                          E.describe_answer(d), "INFO", d.get("trial_index")))
        elif t == "/presence":
            texts.append((E.EVENTS_PRESENCE, int(d.get("server_time_ns") or m.log_time_ns),
                          f"p{d.get('participant')} {'joined' if d.get('present') else 'left'}",
                          "INFO" if d.get("present") else "WARN", None))
        elif t == "/rejected":
            texts.append((E.EVENTS_REJECTED, int(d.get("server_time_ns") or m.log_time_ns),
                          f"rejected {d.get('kind')} on {d.get('key')}: {d.get('detail')} "
                          f"(#{d.get('count')})", "WARN", None))
    phases.sort(key=lambda d: int(d["tick"]))
    controls.sort(key=lambda c: c[0])
    states = _tick_states(phases, views_state, [(c[0], c[1], c[2]) for c in controls])
    trial_of_tick: dict[int, int] = {}
    trial_start: dict[int, int] = {}
    for d, (state, ti) in zip(phases, states):
        if state == "trial" and ti is not None:
            trial_of_tick[int(d["tick"])] = int(ti)
            trial_start.setdefault(int(ti), int(d["server_time_ns"]))
    stats.ticks, stats.trials = len(phases), sorted(trial_start)
    send = _Sender(rec, trial_of_tick, trial_start, stats)

    # per-participant series
    per: dict[int, dict[str, list]] = defaultdict(lambda: {"tick": [], "t": [], "x": [], "th": []})
    own_x: dict[tuple[int, int], float] = {}
    for d in phases:
        for j, p in enumerate(d.get("participants", [])):
            s = per[int(p)]
            s["tick"].append(int(d["tick"]))
            s["t"].append(int(d["server_time_ns"]))
            s["x"].append(d["x"][j])
            s["th"].append(d["theta"][j])
            own_x[(int(d["tick"]), int(p))] = d["x"][j]
    log_styles(rec, sorted(per))
    try:
        rec.send_blueprint(E.blueprint(per))
    except Exception:  # noqa: BLE001 - a layout is a nicety; the data matter
        pass
    for p, s in sorted(per.items()):
        send.scalars(E.participant_position(p), s["tick"], s["t"], s["x"])
        send.scalars(E.participant_phase(p), s["tick"], s["t"], s["th"])
    if phases:
        tk = [int(d["tick"]) for d in phases]
        tt = [int(d["server_time_ns"]) for d in phases]
        send.scalars(E.R_NET, tk, tt, [d.get("r_net", np.nan) for d in phases])
        send.scalars(E.R_TOT, tk, tt, [d.get("r_tot", np.nan) for d in phases])
    if avatar:
        avatar.sort(key=lambda d: int(d["tick"]))
        tk = [int(d["tick"]) for d in avatar]
        tt = [int(d["server_time_ns"]) for d in avatar]
        send.scalars(E.AVATAR_POSITION, tk, tt, [d.get("x", np.nan) for d in avatar])
        send.scalars(E.AVATAR_PHASE, tk, tt, [d.get("theta", np.nan) for d in avatar])
        send.scalars(E.AVATAR_OMEGA, tk, tt, [d.get("omega", np.nan) for d in avatar])

    # what each participant saw
    by_viewer: dict[int, list[dict]] = defaultdict(list)
    for v in views:
        by_viewer[int(v["participant"])].append(v)
    for p, vs in sorted(by_viewer.items()):
        vs.sort(key=lambda v: int(v["tick"]))
        rows = [view_points(own_x.get((int(v["tick"]), p)), v.get("balls", [])) for v in vs]
        send.points(E.view(p), [int(v["tick"]) for v in vs], [int(v["server_time_ns"]) for v in vs], rows)

    # events: state changes (only the transitions; ControlEvents are re-sent every second)
    last = None
    for t_ns, state, ti, d in controls:
        key = (state, ti)
        if key == last:
            continue
        last = key
        send.text(E.EVENTS, t_ns, E.describe_control(d), "INFO", ti if state == "trial" else None)
    for path_, t_ns, text, level, ti in sorted(texts, key=lambda x: x[1]):
        send.text(path_, t_ns, text, level, ti)
    return stats


def view_points(own: float | None, balls: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Positions (k, 2) and colours (k, 4) of one view: own ball at (x, 0), slot s at (x, -s)."""
    pos, col = [], []
    if own is not None and np.isfinite(own):
        pos.append((float(own), 0.0))
        col.append(E.OWN_COLOR)
    for b in balls:
        pos.append((float(b["x"]), -float(b["slot"])))
        col.append(E.BALL_COLOR)
    return (np.array(pos, dtype=np.float32).reshape(-1, 2),
            np.array(col, dtype=np.uint8).reshape(-1, 4))


__all__ = ["replay_recording", "ReplayStats", "view_points", "log_styles"]
