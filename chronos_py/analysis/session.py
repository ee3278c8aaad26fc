"""A recorded session, read into per-trial arrays for analysis and replay.

    from chronos_py.analysis.session import load_session
    s = load_session("recordings/session-….mcap")
    for tr in s.trials:
        tr.condition, tr.theta.shape   # (T, n) phases (rad): network humans in tr.humans order, avatar last

Sources, all on the recording topics of docs/recording.md (read with
:class:`chronos_py.recording.RecordingReader`, untyped, so a lab's extra fields do not matter):

* ``/trial_config`` (TrialConfig): the graph over ``participants``, the avatar, whom it replaces.
* ``/phases`` (PhaseEstimates, one per tick): positions, Algorithm-1 phases, amplitudes, the
  server's online r_net/r_tot. Ticks belong to a trial when they are in state ``trial`` with its
  index (read from the record when it carries ``state``/``trial_index``, else from the views of
  that tick, else from ``/control`` state changes).
* ``/avatar`` (AvatarState): the avatar's phase, omega_a and shown position per tick.
* ``/hand`` (HandSample, log time = receive time): the raw positions. They are resampled on the
  tick grid (the last sample received at or before each tick, as the server does) and Algorithm 1
  is run again over the whole session (``theta_alg1``).
* ``/questionnaire`` (the runner's results; fields read by name, see :class:`Answer`).
* ``/solo_frequency`` (the runner's estimate, if any).

Trial node order: the network humans (``humans``: participants minus the replaced one), then the
avatar when there is one, as in :mod:`chronos_py.core`. Shapes: T ticks of one trial, n nodes.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from chronos_py.core.phase_estimation import PhaseEstimatorParams, estimator_step, init_state

log = logging.getLogger(__name__)

AVATAR = "avatar"
DEFAULT_TICK_DT = 0.025
#: A participant with no sample for this long is out of the order parameters at that tick (the
#: coordinator's ``stale_after_s``, so the analysis' r equals the server's online r).
STALE_AFTER_S = 0.5

T_TRIAL_CONFIG = "/trial_config"
T_PHASES = "/phases"
T_AVATAR = "/avatar"
T_HAND = "/hand"
T_VIEW = "/view"
T_CONTROL = "/control"
T_SLOTS = "/slots"
T_TRIAL = "/trial"
T_QUESTIONNAIRE = "/questionnaire"
T_SOLO = "/solo_frequency"
T_STATE = "/state"


def _as_dict(msg: Any) -> dict:
    if isinstance(msg, dict):
        return msg
    if hasattr(msg, "model_dump"):
        return msg.model_dump()
    return dict(msg)


def _first(d: dict, *names, default=None):
    for n in names:
        if n in d and d[n] is not None:
            return d[n]
    return default


@dataclass
class Answer:
    """One questionnaire answer. ``choice`` 0 = "none"; ``correct`` None when unknown."""

    participant: int
    trial_index: int
    choice: int | None
    correct: bool | None
    chance: float | None
    n_options: int | None
    condition: str | None = None
    timed_out: bool = False


@dataclass
class TrialData:
    """One trial of a recorded session (see the module docstring for node order)."""

    index: int
    condition: str | None
    humans: list[int]
    replaced: int | None
    avatar: str  # none | ca | naive | fixed
    adjacency: np.ndarray  # (n, n), A[i, j] = 1: node i sees node j
    avatar_coupling: float | None
    policy: str | None
    tick: np.ndarray  # (T,)
    time_ns: np.ndarray  # (T,) server clock
    theta: np.ndarray  # (T, n) recorded (server's Algorithm 1; the avatar's own phase)
    x: np.ndarray  # (T, n) positions the server used at each tick (avatar: the shown one)
    x_raw: np.ndarray  # (T, n) raw hand samples resampled on the tick grid (avatar: shown x)
    theta_alg1: np.ndarray  # (T, n) Algorithm 1 re-run on x_raw (avatar: its own phase)
    fresh: np.ndarray  # (T, n) bool: a new sample since the previous tick
    live: np.ndarray  # (T, n) bool: a sample in the last STALE_AFTER_S (the server's rule); avatar True
    online_r_net: np.ndarray  # (T,)
    online_r_tot: np.ndarray  # (T,)
    omega_a: np.ndarray | None  # (T,)
    dt: float
    replaced_theta: np.ndarray | None = None  # (T,) phases of the replaced participant
    config: dict = field(default_factory=dict)
    #: the runner recorded the trial as stopped normally (False: aborted, or cut by a kill);
    #: True when the recording has no runner events at all (a free session)
    complete: bool = True
    source: str = ""  # the recording file it came from

    @property
    def has_avatar(self) -> bool:
        return self.avatar not in (None, "none")

    @property
    def n_humans(self) -> int:
        return len(self.humans)

    @property
    def nodes(self) -> list[str]:
        return [f"p{p}" for p in self.humans] + ([AVATAR] if self.has_avatar else [])

    @property
    def is_solo(self) -> bool:
        return not self.has_avatar and not np.any(self.adjacency)

    @property
    def adds_avatar(self) -> bool:
        return self.has_avatar and self.replaced is None

    @property
    def duration_s(self) -> float:
        return len(self.tick) * self.dt


@dataclass
class SessionData:
    path: str
    session_id: str | None
    metadata: dict
    trials: list[TrialData]
    answers: list[Answer]
    solo_frequency_recorded: dict[int, float]
    truncated: bool
    truncation_reason: str | None
    dt: float
    notes: list[str] = field(default_factory=list)
    devices: list[str] = field(default_factory=list)  # input devices of the hand samples

    @property
    def group(self) -> str:
        return self.session_id or Path(self.path).stem

    def solo_frequencies(self) -> dict[int, float]:
        """Natural frequency per participant (rad/s): mean phase velocity over the Solo trials
        (unwrapped recorded phases, end minus start over duration); falls back to the runner's
        recorded estimate for a participant without Solo data."""
        acc: dict[int, list[float]] = {}
        for tr in self.trials:
            if not tr.is_solo or len(tr.tick) < 2:
                continue
            un = np.unwrap(tr.theta, axis=0)
            span = (len(tr.tick) - 1) * tr.dt
            for k, p in enumerate(tr.humans):
                acc.setdefault(p, []).append(float((un[-1, k] - un[0, k]) / span))
        out = {p: float(np.mean(v)) for p, v in acc.items()}
        for p, w in self.solo_frequency_recorded.items():
            out.setdefault(p, w)
        return out


def _trial_nodes(cfg: dict) -> tuple[list[int], int | None, str, np.ndarray]:
    pids = [int(p) for p in cfg.get("participants", [])]
    A_all = np.asarray(cfg.get("adjacency") or np.zeros((len(pids), len(pids))), dtype=float)
    if A_all.shape != (len(pids), len(pids)):
        raise ValueError(f"trial {cfg.get('trial_index')}: adjacency {A_all.shape} does not match "
                         f"{len(pids)} participants")
    replaced = cfg.get("replaced")
    avatar = str(cfg.get("avatar") or "none")
    humans = [p for p in pids if p != replaced]
    idx = [pids.index(p) for p in humans]
    has_av = avatar != "none"
    n = len(humans) + int(has_av)
    A = np.zeros((n, n))
    A[:len(humans), :len(humans)] = A_all[np.ix_(idx, idx)]
    if has_av:
        attach = {int(p) for p in cfg.get("avatar_attach", [])}
        observes = {int(p) for p in cfg.get("avatar_observes", [])}
        for k, p in enumerate(humans):
            A[k, -1] = 1.0 if p in attach else 0.0
            A[-1, k] = 1.0 if p in observes else 0.0
    np.fill_diagonal(A, 0.0)
    return humans, (int(replaced) if replaced is not None else None), avatar, A


def load_session(path: str | Path, alg1_params: PhaseEstimatorParams | None = None) -> SessionData:
    """Read a recording (finished, or truncated by a killed server) into :class:`SessionData`."""
    from chronos_py.recording import RecordingReader

    rec = RecordingReader(path, typed=False)
    notes: list[str] = []
    if rec.truncated:
        notes.append(f"recording is truncated ({rec.truncation_reason}); analysed up to its last "
                     "complete chunk")
    configs: dict[int, dict] = {}
    phases: list[dict] = []
    avatar_by_tick: dict[int, dict] = {}
    hands: dict[int, list[tuple[int, float]]] = {}
    view_state: dict[int, tuple[str, int | None]] = {}
    controls: list[tuple[int, str, int | None]] = []
    answers_raw: list[dict] = []
    devices: set[str] = set()
    solo_rec: dict[int, float] = {}
    trial_events: list[dict] = []
    want = [T_TRIAL_CONFIG, T_PHASES, T_AVATAR, T_HAND, T_VIEW, T_CONTROL, T_QUESTIONNAIRE,
            T_SOLO, T_TRIAL, T_STATE]
    bad: dict[str, int] = {}
    first_bad: dict[str, str] = {}
    for m in rec.messages(topics=want):
        t = m.topic
        try:
            d = _as_dict(m.message)
            _check_record(t, d)
        except (KeyError, TypeError, ValueError) as exc:
            # a malformed record is skipped, counted and named once; the rest is analysed
            bad[t] = bad.get(t, 0) + 1
            first_bad.setdefault(t, f"log time {m.log_time_ns}: {type(exc).__name__}: {exc}")
            continue
        if t == T_PHASES:
            phases.append(d)
        elif t == T_HAND:
            hands.setdefault(int(d["participant"]), []).append(
                (int(m.log_time_ns), int(d.get("client_time_ns") or 0), float(d["x"])))
            devices.add(str(d.get("device") or "other"))
        elif t == T_AVATAR:
            avatar_by_tick[int(d["tick"])] = d
        elif t == T_VIEW:
            tick = d.get("tick")
            if tick is not None and int(tick) not in view_state:
                view_state[int(tick)] = (str(d.get("state")), d.get("trial_index"))
        elif t == T_TRIAL_CONFIG:
            if d.get("trial_index") is not None:
                configs[int(d["trial_index"])] = d
        elif t in (T_CONTROL, T_STATE):
            if "state" in d and "server_time_ns" in d:
                controls.append((int(d["server_time_ns"]), str(d["state"]), d.get("trial_index")))
        elif t == T_QUESTIONNAIRE:
            answers_raw.append(d)
        elif t == T_SOLO:
            p, w = _first(d, "participant"), _first(d, "omega", "frequency", "omega_rad_s")
            if p is not None and w is not None:
                solo_rec[int(p)] = float(w)
        elif t == T_TRIAL:
            trial_events.append(d)

    for t, k in bad.items():
        notes.append(f"{k} malformed {t} record(s) skipped (first: {first_bad[t]})")
        log.warning("%s: %d malformed %s record(s) skipped (first: %s)", path, k, t, first_bad[t])

    # The runner's trial events carry its TrialSetup (avatar details the TrialConfig lacks).
    for ev in trial_events:
        setup = ev.get("setup")
        ti = ev.get("trial_index")
        if not isinstance(setup, dict) or ti is None or int(ti) not in configs:
            continue
        av = setup.get("avatar") or {}
        cfg = configs[int(ti)]
        for k in ("naive_coefficient", "fixed_omega", "coupling_normalization", "mode"):
            if av.get(k) is not None and k not in cfg:
                cfg[k] = av[k]
        if setup.get("duration_s") is not None:
            cfg.setdefault("duration_s", setup["duration_s"])

    phases.sort(key=lambda d: int(d["tick"]))
    if not phases:
        notes.append("no /phases records: nothing to analyse")
    ticks = np.array([int(d["tick"]) for d in phases], dtype=np.int64)
    times = np.array([int(d["server_time_ns"]) for d in phases], dtype=np.int64)
    dt = float(np.median(np.diff(times)) * 1e-9) if len(times) > 2 else DEFAULT_TICK_DT
    if not math.isfinite(dt) or dt <= 0:
        dt = DEFAULT_TICK_DT

    # --- state and trial index of every tick -------------------------------------------------
    controls.sort()
    ctl_t = np.array([c[0] for c in controls], dtype=np.int64)

    def tick_state(k: int, d: dict) -> tuple[str | None, int | None]:
        if "state" in d:
            return d.get("state"), d.get("trial_index")
        if int(d["tick"]) in view_state:
            return view_state[int(d["tick"])]
        if len(ctl_t):
            j = int(np.searchsorted(ctl_t, times[k], side="right")) - 1
            if j >= 0:
                return controls[j][1], controls[j][2]
        return None, None

    states = [tick_state(k, d) for k, d in enumerate(phases)]

    # --- per-participant columns over the whole session -----------------------------------------
    all_pids = sorted({int(p) for d in phases for p in d.get("participants", [])} | set(hands))
    col = {p: i for i, p in enumerate(all_pids)}
    T_all, P = len(phases), len(all_pids)
    th_rec = np.full((T_all, P), np.nan)
    x_rec = np.full((T_all, P), np.nan)
    fresh = np.zeros((T_all, P), dtype=bool)
    for k, d in enumerate(phases):
        for j, p in enumerate(d.get("participants", [])):
            c = col[int(p)]
            th_rec[k, c] = _num(d["theta"][j])
            x_rec[k, c] = _num(d["x"][j])
            fr = d.get("fresh")
            fresh[k, c] = bool(fr[j]) if fr is not None else True
    # raw: the last hand sample received at or before each tick; re-run Algorithm 1 on it
    # (the server's rule: the step is the client-clock interval between the samples used,
    # clipped to [dt/4, 4 dt]; dt when unknown)
    x_raw = np.full((T_all, P), np.nan)
    new_raw = np.zeros((T_all, P), dtype=bool)
    live_all = np.zeros((T_all, P), dtype=bool)
    dts = np.full((T_all, P), dt)
    for p, samples in hands.items():
        samples.sort()
        recv = np.array([s_[0] for s_ in samples], dtype=np.int64)
        client = np.array([s_[1] for s_ in samples], dtype=np.int64)
        xs = np.array([s_[2] for s_ in samples])
        idx = np.searchsorted(recv, times, side="right") - 1
        ok = idx >= 0
        c = col[p]
        x_raw[ok, c] = xs[idx[ok]]
        live_all[ok, c] = (times[ok] - recv[idx[ok]]) < int(STALE_AFTER_S * 1e9)
        prev = np.concatenate([[-1], idx[:-1]])
        new = ok & (idx != prev)
        new_raw[:, c] = new
        used = np.flatnonzero(new)
        if len(used) > 1:
            cl = client[idx[used]]
            step = np.diff(cl) * 1e-9
            good = (cl[1:] > cl[:-1]) & (cl[:-1] > 0)
            dts[used[1:], c] = np.where(good, np.clip(step, 0.25 * dt, 4 * dt), dt)
    params = alg1_params or PhaseEstimatorParams()
    theta_alg1 = _run_alg1(x_raw, new_raw, dts if params.centre_time_constant_s is None else dt, params)

    # --- which trials the runner finished --------------------------------------------------------
    stopped = {int(ev["trial_index"]) for ev in trial_events
               if ev.get("event") == "stopped" and ev.get("trial_index") is not None}
    has_runner = bool(trial_events)

    # --- assemble trials --------------------------------------------------------------------
    trials: list[TrialData] = []
    trial_ticks: dict[int, list[int]] = {}
    for k, (state, ti) in enumerate(states):
        if state == "trial" and ti is not None:
            trial_ticks.setdefault(int(ti), []).append(k)
    for ti in sorted(trial_ticks):
        tick_rows = np.array(trial_ticks[ti])
        cfg = configs.get(ti)
        if cfg is None:
            notes.append(f"trial {ti}: no /trial_config record; skipped")
            continue
        try:
            humans, replaced, avatar, A = _trial_nodes(cfg)
        except ValueError as exc:
            notes.append(str(exc) + "; skipped")
            continue
        human_cols = [col[p] for p in humans if p in col]
        if len(human_cols) != len(humans):
            notes.append(f"trial {ti}: participants {humans} not all in the phase records; skipped")
            continue
        n = len(humans) + int(avatar != "none")
        T = len(tick_rows)
        theta = np.empty((T, n))
        x_trial = np.empty((T, n))
        x_raw_trial = np.empty((T, n))
        theta_alg1_trial = np.empty((T, n))
        fresh_trial = np.ones((T, n), dtype=bool)
        live_trial = np.ones((T, n), dtype=bool)
        live_trial[:, :len(human_cols)] = live_all[np.ix_(tick_rows, human_cols)] if hands else True
        theta[:, :len(human_cols)] = th_rec[np.ix_(tick_rows, human_cols)]
        x_trial[:, :len(human_cols)] = x_rec[np.ix_(tick_rows, human_cols)]
        x_raw_trial[:, :len(human_cols)] = x_raw[np.ix_(tick_rows, human_cols)]
        theta_alg1_trial[:, :len(human_cols)] = theta_alg1[np.ix_(tick_rows, human_cols)]
        fresh_trial[:, :len(human_cols)] = fresh[np.ix_(tick_rows, human_cols)]
        omega_a = None
        if avatar != "none":
            avatar_recs = [avatar_by_tick.get(int(ticks[k])) for k in tick_rows]
            missing = sum(a is None for a in avatar_recs)
            if missing:
                notes.append(f"trial {ti}: {missing} ticks without an /avatar record (held)")
            avatar_recs = _fill_forward(avatar_recs)
            theta[:, -1] = [_num(a.get("theta")) if a else np.nan for a in avatar_recs]
            x_trial[:, -1] = [_num(a.get("x")) if a else np.nan for a in avatar_recs]
            x_raw_trial[:, -1] = x_trial[:, -1]
            theta_alg1_trial[:, -1] = theta[:, -1]
            omega_a = np.array([_num(a.get("omega")) if a else np.nan for a in avatar_recs])
        replaced_theta = (th_rec[tick_rows, col[replaced]]
                          if replaced is not None and replaced in col else None)
        trials.append(TrialData(
            index=ti, condition=cfg.get("condition"), humans=humans, replaced=replaced,
            avatar=avatar, adjacency=A, avatar_coupling=cfg.get("coupling"),
            policy=cfg.get("policy"), tick=ticks[tick_rows], time_ns=times[tick_rows], theta=theta, x=x_trial,
            x_raw=x_raw_trial, theta_alg1=theta_alg1_trial, fresh=fresh_trial, live=live_trial,
            online_r_net=np.array([_num(phases[k].get("r_net")) for k in tick_rows]),
            online_r_tot=np.array([_num(phases[k].get("r_tot")) for k in tick_rows]),
            omega_a=omega_a, dt=dt, replaced_theta=replaced_theta, config=cfg,
            complete=(ti in stopped) or not has_runner, source=str(path)))
        if not trials[-1].complete:
            notes.append(f"trial {ti} ({cfg.get('condition')}) was not finished in {Path(path).name} "
                         f"({len(tick_rows)} ticks): left out of the statistics")

    cond_of = {tr.index: tr.condition for tr in trials}
    for ti, cfg in configs.items():
        cond_of.setdefault(ti, cfg.get("condition"))
    answers = [_answer(d, cond_of) for d in answers_raw]
    answers = [a for a in answers if a is not None]
    return SessionData(path=str(path), session_id=rec.session_id, metadata=dict(rec.metadata),
                       trials=trials, answers=answers, solo_frequency_recorded=solo_rec,
                       truncated=rec.truncated, truncation_reason=rec.truncation_reason, dt=dt,
                       notes=notes, devices=sorted(devices))


def _check_record(topic: str, d: dict) -> None:
    """Raise KeyError/TypeError/ValueError if a record lacks what the analysis reads from it."""
    if "_undecodable" in d:
        raise ValueError("not JSON")
    if topic == T_PHASES:
        int(d["tick"]), int(d["server_time_ns"])
        n = len(d["participants"])
        for k in ("x", "theta"):
            if len(d[k]) != n:
                raise ValueError(f"{k} has {len(d[k])} entries for {n} participants")
        [int(p) for p in d["participants"]]
        [float(v) if v is not None else 0.0 for v in d["x"] + d["theta"]]
    elif topic == T_HAND:
        int(d["participant"]), float(d["x"]), int(d.get("client_time_ns") or 0)
    elif topic == T_AVATAR:
        int(d["tick"])
    elif topic == T_TRIAL_CONFIG:
        if d.get("trial_index") is not None:
            int(d["trial_index"])
            [int(p) for p in d["participants"]]


def _num(v) -> float:
    try:
        return float(v) if v is not None else float("nan")
    except (TypeError, ValueError):
        return float("nan")


def _fill_forward(items: list):
    last = None
    out = []
    for it in items:
        last = it if it is not None else last
        out.append(last)
    first = next((it for it in out if it is not None), None)
    return [it if it is not None else first for it in out]


def _run_alg1(x: np.ndarray, new: np.ndarray, dt, params: PhaseEstimatorParams) -> np.ndarray:
    """Algorithm 1 over (T, P) positions, a participant stepping only on ticks with a new sample.

    ``dt``: a scalar (s) or (T, P) per-step intervals."""
    T, P = x.shape
    out = np.full((T, P), np.nan)
    state = init_state(P, params)
    per_step = np.ndim(dt) == 2
    for k in range(T):
        active = new[k] & np.isfinite(x[k])
        state = estimator_step(state, np.nan_to_num(x[k]), dt[k] if per_step else dt, params,
                               active=active)
        seen = state.n_samples > 0
        out[k, seen] = state.theta[seen]
    return out


def _answer(d: dict, cond_of: dict) -> Answer | None:
    p = _first(d, "participant")
    ti = _first(d, "trial_index")
    if p is None or ti is None:
        return None
    choice = _first(d, "choice", "answer")
    n_opt = _first(d, "n_options")
    opts = d.get("options")
    if n_opt is None and isinstance(opts, list):
        n_opt = len(opts)
    chance = _first(d, "chance", "chance_level")
    if chance is None and n_opt:
        chance = 1.0 / float(n_opt)
    correct = d.get("correct")
    return Answer(participant=int(p), trial_index=int(ti),
                  choice=int(choice) if choice is not None else None,
                  correct=bool(correct) if correct is not None else None,
                  chance=float(chance) if chance is not None else None,
                  n_options=int(n_opt) if n_opt is not None else None,
                  condition=_first(d, "condition") or cond_of.get(int(ti)),
                  timed_out=not bool(d.get("answered", choice is not None)))


def merge_sessions(parts: list[SessionData]) -> SessionData:
    """One session from the files of a resumed session (``<sid>.mcap``, ``<sid>.resume1.mcap``, …,
    given in order): per trial index the finished copy wins (a trial cut by the kill in one file is
    run again in the next), else the latest; answers per (participant, trial) the latest."""
    if len(parts) == 1:
        return parts[0]
    by_index: dict[int, TrialData] = {}
    for part in parts:
        for tr in part.trials:
            old = by_index.get(tr.index)
            if old is None or tr.complete or not old.complete:
                by_index[tr.index] = tr
    answers: dict[tuple[int, int], Answer] = {}
    solo: dict[int, float] = {}
    notes: list[str] = []
    for part in parts:
        for a in part.answers:
            answers[(a.participant, a.trial_index)] = a
        solo.update(part.solo_frequency_recorded)
        notes += [f"{Path(part.path).name}: {n}" for n in part.notes]
    first = parts[0]
    return SessionData(path=" + ".join(p.path for p in parts), session_id=first.session_id,
                       metadata=first.metadata, trials=[by_index[k] for k in sorted(by_index)],
                       answers=list(answers.values()), solo_frequency_recorded=solo,
                       truncated=any(p.truncated for p in parts),
                       truncation_reason="; ".join(p.truncation_reason for p in parts if p.truncation_reason) or None,
                       dt=first.dt, notes=notes + [f"merged {len(parts)} files of session {first.session_id}"],
                       devices=sorted({d for p in parts for d in p.devices}))


__all__ = ["Answer", "TrialData", "SessionData", "load_session", "merge_sessions", "AVATAR"]
