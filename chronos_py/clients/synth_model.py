"""Synthetic humans, the model: a person at the screen, modelled (no Zenoh, no clock).

Each synthetic human (one per participant id):

- perceives the balls of its own view with a visuomotor reaction delay (``reaction_delay_s``,
  jittered per view by ``reaction_delay_jitter_s``): at time t it acts on the newest view received
  no later than t - delay;
- estimates the phase of every ball it sees from its positions with Algorithm 1 (one estimator
  per slot, restarted when the trial changes);
- integrates its own Kuramoto dynamics at 40 Hz (forward Euler):
  dθ/dt = ω(k) + g Σ_j sin(θ̂_j − θ), ω(k) ~ N(ω_mean, σ²) drawn every step (the profile's
  ``frequency_jitter_std``), g = c (normalization none), c / n_humans (group_size) or
  c / number of balls seen (degree);
- moves its hand to x = A⁺ cos θ when cos θ ≥ 0, A⁻ cos θ otherwise (asymmetric half-cycle
  amplitudes) plus Gaussian motor noise, clipped to [-5, 5], and publishes it at 40 Hz.

It waits still at its initial phase until the first countdown/trial view arrives (the start
is not delayed, only the perception of the balls); it holds still (x = 0) when
its view says "rest"; it answers each questionnaire prompt with a seeded random option after
``answer_delay_s``, and re-sends until acknowledged. Everything random is seeded by
``(seed, participant id)``.

:class:`SynthGroup` is the pure model of several humans (time passed in; one batched Algorithm 1
state), :class:`SyntheticHuman` one of them; :func:`view_arrays` reads a view's payload into the
arrays they work on. :class:`chronos_py.clients.synth.SynthRunner` connects a group to a session
over Zenoh.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
import pydantic_core

from chronos_py.core.angles import wrap
from chronos_py.core.phase_estimation import PhaseEstimatorParams, estimator_step, init_state
from chronos_py.wire.codec import MAX_PAYLOAD_BYTES, decode
from chronos_py.wire.messages import MAX_PARTICIPANT_ID, TRIAL_STATES, X_LIMIT, View
from chronos_py.wire.viewbuf import read_fixed_balls

MOVING_STATES = ("countdown", "trial")


class ViewArrays(NamedTuple):
    """A :class:`View` with its balls as arrays (what the synthetic humans work on)."""

    participant: int
    tick: int
    state: str
    trial_index: int | None
    instruction: str
    slots: np.ndarray  # (m,) int64
    x: np.ndarray  # (m,) float

    @classmethod
    def from_view(cls, v: View) -> "ViewArrays":
        n = len(v.balls)
        return cls(v.participant, v.tick, v.state, v.trial_index, v.instruction,
                   np.fromiter((b.slot for b in v.balls), np.int64, n),
                   np.fromiter((b.x for b in v.balls), float, n))


_VIEW_KEYS = frozenset(View.model_fields)
_VIEW_REQUIRED = frozenset(k for k, f in View.model_fields.items() if f.is_required())
_STATES = frozenset(TRIAL_STATES)
_NO_SLOTS, _NO_X = np.zeros(0, np.int64), np.zeros(0)
_NO_SLOTS.flags.writeable = _NO_X.flags.writeable = False


def _fast_view(d) -> ViewArrays | None:
    """The arrays of a parsed View JSON object when it plainly satisfies the model, else None."""
    if type(d) is not dict or not (_VIEW_REQUIRED <= d.keys() <= _VIEW_KEYS):
        return None
    v, pid, tick, t_ns = d.get("v", 1), d["participant"], d["tick"], d["server_time_ns"]
    state, ti, instr = d["state"], d.get("trial_index"), d.get("instruction", "move")
    if not (type(v) is int and v == 1 and type(pid) is int and 1 <= pid <= MAX_PARTICIPANT_ID
            and type(tick) is int and tick >= 0 and type(t_ns) is int and type(state) is str
            and state in _STATES and (ti is None or (type(ti) is int and ti >= 0))
            and type(instr) is str and instr in ("move", "rest")):
        return None
    balls = d.get("balls", [])
    if type(balls) is not list:
        return None
    if balls:
        try:
            if max(map(len, balls)) != 2:
                return None
            sl = [b["slot"] for b in balls]
            xl = [b["x"] for b in balls]
        except (TypeError, KeyError):
            return None
        # the parser refused NaN / inf; bools are not ints here (type(True) is bool)
        if (set(map(type, sl)) != {int} or set(map(type, xl)) != {float} or min(sl) < 1
                or max(sl) > 1000 or min(xl) < -X_LIMIT or max(xl) > X_LIMIT):
            return None
        n = len(sl)
        slots, x = np.fromiter(sl, np.int64, n), np.fromiter(xl, float, n)
    else:
        slots, x = _NO_SLOTS, _NO_X
    return ViewArrays(pid, tick, state, ti, instr, slots, x)


_VIEW_ENDS = (b'],"instruction":"move"}', b'],"instruction":"rest"}')
_BALLS_KEY = b'"balls":['


def _block_view(payload: bytes) -> ViewArrays | None:
    """A View exactly as the server's ViewBlock writes it (``chronos_py.wire.viewbuf``): the
    balls read from their fixed layout with numpy, the rest parsed as JSON; else None.

    The balls must be the last array before the closing ``"instruction"``, so no later key can
    override them (a JSON object's last duplicate key wins, as in the model)."""
    end = next((e for e in _VIEW_ENDS if payload.endswith(e)), None)
    if end is None:
        return None
    i = payload.rfind(_BALLS_KEY)
    if i < 0:
        return None
    balls = read_fixed_balls(payload[i + len(_BALLS_KEY):len(payload) - len(end)])
    if balls is None:
        return None
    try:
        rest = _fast_view(pydantic_core.from_json(payload[:i + len(_BALLS_KEY)] + end, allow_inf_nan=False))
    except ValueError:
        return None
    if rest is None or rest.slots.size:
        return None
    return rest._replace(slots=balls[0], x=balls[1])


def view_arrays(payload: bytes, where: str = "?") -> ViewArrays:
    """Decode a View payload straight to arrays: the server's own fixed layout read with numpy
    (:func:`_block_view`), else a fast path (one JSON parse, checks done on whole lists) for
    payloads that plainly satisfy the model; anything else goes through the model, so the same
    payloads are refused with the same :class:`WireError` as ``decode(payload, View)``."""
    if len(payload) <= MAX_PAYLOAD_BYTES:
        fast = _block_view(payload)
        if fast is not None:
            return fast
        try:
            fast = _fast_view(pydantic_core.from_json(payload, allow_inf_nan=False))
        except ValueError:
            fast = None
        if fast is not None:
            return fast
    return ViewArrays.from_view(decode(payload, View, where=where))


@dataclass(frozen=True)
class HumanParams:
    """One synthetic human. Frequencies rad/s, times s, positions screen units."""

    omega_mean: float = 4.0
    jitter_std: float = 0.0
    coupling: float = 1.25
    normalization: str = "degree"
    n_humans: int = 5
    theta0: float = math.pi / 2
    amplitude_pos: float = 3.0
    amplitude_neg: float = 3.0
    reaction_delay_s: float = 0.0
    reaction_delay_jitter_s: float = 0.0
    motor_noise_std: float = 0.0


def humans_from_profile(profile, pids: Sequence[int], seed: int) -> dict[int, HumanParams]:
    """HumanParams for each pid from a :mod:`chronos_py.profiles` profile (pid k = human (k-1) mod n).

    The group's mean frequencies and initial phases are drawn once from ``seed`` (the same draw
    an offline simulation of the profile with that seed makes).
    """
    n = profile.n_humans
    means = profile.mean_frequencies(np.random.default_rng([seed, 1]), 1)[0]
    theta0 = profile.initial_theta(np.random.default_rng([seed, 2]), 1)[0]
    out = {}
    for pid in pids:
        i = (pid - 1) % n
        t = profile.human(i)
        out[pid] = HumanParams(
            omega_mean=float(means[i]), jitter_std=float(profile.frequency_jitter_std),
            coupling=float(profile.coupling.c), normalization=profile.coupling.normalization,
            n_humans=n, theta0=float(theta0[i]), amplitude_pos=t.amplitude_pos,
            amplitude_neg=t.amplitude_neg, reaction_delay_s=t.reaction_delay_s,
            reaction_delay_jitter_s=t.reaction_delay_jitter_s, motor_noise_std=t.motor_noise_std)
    return out


def default_humans(pids: Sequence[int], seed: int) -> dict[int, HumanParams]:
    """Built-in default when no profile is given: ω ~ U[3.4, 4.6], c = 1.25 (degree), jitter 0.3,
    delay 0.15 ± 0.03 s, amplitudes A⁺ ∈ [2.6, 3.6], A⁻ ∈ [2.4, 3.2], motor noise 0.05."""
    rng = np.random.default_rng([seed, 3])
    out = {}
    for pid in pids:
        out[pid] = HumanParams(
            omega_mean=float(rng.uniform(3.4, 4.6)), jitter_std=0.3, coupling=1.25, normalization="degree",
            n_humans=len(pids), theta0=float(rng.uniform(math.pi / 4, 3 * math.pi / 4)),
            amplitude_pos=float(rng.uniform(2.6, 3.6)), amplitude_neg=float(rng.uniform(2.4, 3.2)),
            reaction_delay_s=0.15, reaction_delay_jitter_s=0.03, motor_noise_std=0.05)
    return out


class SynthGroup:
    """Several synthetic humans with one batched Algorithm 1 state (pure: times in ns passed in).

    Every (human, slot) pair is one row of a shared estimator, so a step costs one vectorized
    Algorithm 1 call for the whole group plus a few scalar operations per human.
    """

    def __init__(self, humans: dict[int, HumanParams], rngs: dict[int, np.random.Generator],
                 dt: float = 0.025, estimator: PhaseEstimatorParams = PhaseEstimatorParams()):
        self.p = dict(humans)
        self.rng = dict(rngs)
        self.dt = float(dt)
        self.est_params = estimator
        self.theta = {pid: float(wrap(h.theta0)) for pid, h in humans.items()}
        self.started = {pid: False for pid in humans}
        self.state = {pid: "waiting" for pid in humans}
        self.instruction = {pid: "move" for pid in humans}
        self._views = {pid: deque(maxlen=400) for pid in humans}  # (perceive_at_ns, View)
        self.last_view: dict[int, ViewArrays | None] = {pid: None for pid in humans}
        self._last_tick: dict[int, int | None] = {pid: None for pid in humans}
        self._trial_key: dict[int, object] = {pid: None for pid in humans}
        self._slot_rows: dict[int, np.ndarray] = {}  # pid -> row of each slot number (-1: none)
        self._arrays: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # pid -> (slots, x) of its view
        self._n_rows = 0
        self._est = init_state(0, estimator)

    def observe(self, pid: int, view: View | ViewArrays, t_ns: int) -> None:
        """``pid``'s view arrived at ``t_ns``; it will be perceived after the reaction delay."""
        if not isinstance(view, ViewArrays):
            view = ViewArrays.from_view(view)
        p = self.p[pid]
        d = p.reaction_delay_s
        if p.reaction_delay_jitter_s:
            d = max(0.0, d + p.reaction_delay_jitter_s * float(self.rng[pid].standard_normal()))
        self._views[pid].append((t_ns + int(d * 1e9), view))
        if view.state in MOVING_STATES:
            self.started[pid] = True  # the countdown is heard at once; the balls are perceived late

    def _rows_for(self, pid: int, slots: np.ndarray) -> np.ndarray:
        """Estimator rows of ``pid``'s slots (new rows appended for slots not seen before)."""
        m = self._slot_rows.get(pid)
        top = int(slots.max()) + 1
        if m is None or m.size < top:
            grown = np.full(max(top, 2 * (m.size if m is not None else 0)), -1, np.int64)
            if m is not None:
                grown[: m.size] = m
            m = self._slot_rows[pid] = grown
        rows = m[slots]
        missing = rows < 0
        if missing.any():
            n_old = self._n_rows
            new = np.arange(n_old, n_old + int(missing.sum()))
            m[slots[missing]] = new
            self._n_rows += new.size
            more = init_state(new.size, self.est_params)
            self._est = type(self._est)(*(np.concatenate([getattr(self._est, f), getattr(more, f)])
                                          for f in self._est.__dataclass_fields__))
            rows = m[slots]
        return rows

    def step(self, t_ns: int) -> dict[int, float]:
        """Advance every human one 40 Hz step at ``t_ns``; returns their hand positions x."""
        coupled: dict[int, np.ndarray] = {}
        upd_rows, upd_x, upd_dt, reset_rows = [], [], [], []
        for pid, q in self._views.items():
            v = None
            while q and q[0][0] <= t_ns:
                v = q.popleft()[1]
            if v is not None:
                self.last_view[pid] = v
                self.state[pid], self.instruction[pid] = v.state, v.instruction
                if v.x.size:
                    self._arrays[pid] = (v.slots, v.x)
            v = self.last_view[pid]
            if v is None or v.state not in MOVING_STATES or not v.x.size or self.instruction[pid] == "rest":
                continue
            key = v.trial_index
            if key != self._trial_key[pid]:  # a new trial: new slots, restart their estimators
                self._trial_key[pid] = key
                self._last_tick[pid] = None
                m = self._slot_rows.get(pid)
                if m is not None:
                    reset_rows.append(m[m >= 0])
            slots, xs = self._arrays[pid]
            rows = self._rows_for(pid, slots)
            if v.tick != self._last_tick[pid]:  # a new view: one Algorithm 1 step over the ticks elapsed
                last = self._last_tick[pid]
                gap = min(max(v.tick - last, 1), 4) if last is not None else 1
                upd_rows.append(rows)
                upd_x.append(xs)
                upd_dt.append(np.full(rows.size, self.dt * gap))
                self._last_tick[pid] = v.tick
            coupled[pid] = rows
        n = self._n_rows
        if reset_rows:
            ns = self._est.n_samples.copy()
            ns[np.concatenate(reset_rows)] = 0
            self._est = type(self._est)(*(ns if f == "n_samples" else getattr(self._est, f)
                                          for f in self._est.__dataclass_fields__))
        if upd_rows and n:
            r = np.concatenate(upd_rows)
            pos = np.zeros(n)
            dts = np.full(n, self.dt)
            active = np.zeros(n, bool)
            pos[r] = np.concatenate(upd_x)
            dts[r] = np.concatenate(upd_dt)
            active[r] = True
            self._est = estimator_step(self._est, pos, dts, self.est_params, active=active)
        theta_est = self._est.theta
        out = {}
        for pid, p in self.p.items():
            moving = self.state[pid] in MOVING_STATES
            if self.instruction[pid] == "rest" and moving:
                out[pid] = 0.0
                continue
            th = self.theta[pid]
            coupling = 0.0
            rows = coupled.get(pid)
            if rows is not None and rows.size:
                if p.normalization == "degree":
                    g = p.coupling / len(rows)
                elif p.normalization == "group_size":
                    g = p.coupling / p.n_humans
                else:
                    g = p.coupling
                coupling = g * float(np.sin(theta_est[rows] - th).sum())
            rng = self.rng[pid]
            if self.started[pid]:
                omega = p.omega_mean + (p.jitter_std * float(rng.standard_normal()) if p.jitter_std else 0.0)
                th = float(wrap(th + self.dt * (omega + coupling)))
                self.theta[pid] = th
            c = math.cos(th)
            x = (p.amplitude_pos if c >= 0 else p.amplitude_neg) * c
            if p.motor_noise_std:
                x += p.motor_noise_std * float(rng.standard_normal())
            out[pid] = float(min(X_LIMIT, max(-X_LIMIT, x)))
        return out


class SyntheticHuman:
    """One synthetic human (a :class:`SynthGroup` of one), for tests and single use."""

    def __init__(self, pid: int, params: HumanParams, rng: np.random.Generator, dt: float = 0.025,
                 estimator: PhaseEstimatorParams = PhaseEstimatorParams()):
        self.pid = pid
        self.group = SynthGroup({pid: params}, {pid: rng}, dt, estimator)

    @property
    def theta(self) -> float:
        return self.group.theta[self.pid]

    def observe(self, view: View, t_ns: int) -> None:
        self.group.observe(self.pid, view, t_ns)

    def step(self, t_ns: int) -> float:
        return self.group.step(t_ns)[self.pid]
