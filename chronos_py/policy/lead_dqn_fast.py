"""One group's step of :class:`chronos_py.policy.lead_dqn.LeadDQNController` in plain Python floats.

Why: a server hosts one avatar per group, and for B = 1 the batched numpy step spends its time in
~150 array operations on 5-element arrays (about 0.1-0.2 ms). The same arithmetic on Python
floats (``math``/``cmath``) is several times cheaper. This is the batched law, estimator and
observation line by line, in the same order (agreement with the batched path is tested to 1e-9).
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from chronos_py.core.lead import OFF_FREQUENCY_RATIO

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    return _PI - (_PI - a) % _TWO_PI


class ScalarState:
    """The state of one group (floats; complex demodulates)."""

    __slots__ = ("nv_omega", "nv_prev", "omega_a", "lead", "delta", "amp", "lag_s", "gain_G",
                 "t", "x_mean", "v_mean", "X", "V", "N", "snr", "prev", "gate", "action",
                 "r_fast", "r_slow", "vel", "watched", "target")

    def __init__(self, initial_omega: float):
        self.nv_omega = initial_omega
        self.nv_prev = None
        self.omega_a = initial_omega
        self.lead = self.delta = self.target = 0.0
        self.amp = 0.0
        self.lag_s = self.gain_G = 0.0
        self.t = 0.0
        self.x_mean = self.v_mean = 0.0
        self.X = self.V = self.N = 0j
        self.snr = 0.0
        self.prev = None
        self.gate = 0.0
        self.action = 0
        self.r_fast = self.r_slow = None
        self.vel = None
        self.watched = 0.0

    def copy(self) -> "ScalarState":
        s = ScalarState.__new__(ScalarState)
        for k in self.__slots__:
            v = getattr(self, k)
            setattr(s, k, list(v) if isinstance(v, list) else v)
        return s


def features_row(s: ScalarState, log_c: float, deg: float, n_actions: int) -> list:
    """The observation row of :meth:`LeadDQNController.features` for one group, as floats (one
    float32 array is made of it by the caller)."""
    if s.vel is None:
        spread = 0.0
    else:
        m = sum(s.vel) / len(s.vel)
        spread = math.sqrt(sum((u - m) ** 2 for u in s.vel) / len(s.vel))
    regime = [0.0] * n_actions
    regime[s.action] = 1.0
    return [0.0 if s.r_fast is None else s.r_fast, 0.0 if s.r_slow is None else s.r_slow,
            min(spread, 5.0), s.nv_omega / 5.0, s.lag_s * 5.0, max(s.nv_omega, 0.0) * s.lag_s,
            math.log10(s.gain_G + 0.01), log_c, deg, s.watched, 1.0 if s.snr >= 1.0 else 0.0,
            *regime]


class ScalarStepper:
    """``step(state, theta (n + 1 floats, avatar last), observed (n bools), dt) -> omega_a``."""

    def __init__(self, est, params, bounds: tuple[float, float]):
        # est: the estimator's LeadParams (scalars); params: LeadDQNParams
        g = lambda name: float(np.mean(getattr(est, name)))  # noqa: E731 - scalar views
        self.gain, self.dither, self.dither_response = g("gain"), g("dither"), g("dither_response")
        self.dither_min, self.min_snr = g("dither_min"), g("min_snr")
        self.wd = 2.0 * math.pi / g("dither_period_s")
        self.response_time, self.warmup, self.max_lag = g("response_time_s"), g("warmup_s"), g("max_lag_s")
        self.kappa, self.cs, self.lead_time = g("kappa"), g("coupling_scale"), g("lead_time_s")
        self.lead_min, self.lead_max, self.hold = g("lead_min"), g("lead_max"), g("hold_implausible")
        self.pole = g("naive_pole_rate")
        self.fast_s, self.slow_s, self.watch_s = params.fast_s, params.slow_s, params.watch_s
        self.lo, self.hi = bounds

    def step(self, s: ScalarState, theta, obs, dt: float) -> float:
        n = len(obs)
        others = theta[:n]
        th_a = theta[n]
        idx = [j for j in range(n) if obs[j]]
        cnt = len(idx)
        prev = s.prev  # the previous step's phases (the naive filter's too: both are set together)
        # each human's phase step, wrapped, computed once for the naive filter, the estimator and
        # the velocities
        d = None if prev is None or len(prev) != n else [_wrap(others[j] - prev[j]) for j in range(n)]
        # naive frequency (core.avatars.NaiveController, one mask per group)
        if d is not None and cnt:
            a = max(0.0, 1.0 - self.pole * dt)
            mv = sum(d[j] for j in idx) / dt / cnt
            s.nv_omega = min(max(a * s.nv_omega + (1.0 - a) * mv, self.lo), self.hi)
        omega_hat = s.nv_omega
        # x = arg q_a (core.avatars.ca_observation, float32 as there), q_a = e^{i th_a} conj(z) / cnt
        z = sum(cmath.exp(1j * others[j]) for j in idx) if cnt else 0j
        x = float(np.float32(_wrap(th_a - cmath.phase(z)))) if cnt else 0.0
        if d is not None:
            v = sum(d[j] for j in idx) / max(cnt, 1) / dt
            self._estimate(s, x, v, omega_hat, cnt > 0 and s.gate > 0, dt)
        s.prev = s.nv_prev = list(others)
        s.t += dt
        G = s.gain_G
        amp = min(self.dither, self.dither_response / max(G, 1e-9)) if G > 0 else self.dither
        s.amp = max(amp, self.dither_min)
        s.delta = s.lead + s.amp * math.sin(self.wd * s.t)
        new = omega_hat + s.gate * self.gain * _wrap(s.delta - x)
        if cnt:
            s.omega_a = min(max(new, self.lo), self.hi)
        self._observe(s, abs(z) / max(cnt, 1), d, dt)
        return s.omega_a

    def _estimate(self, s: ScalarState, x, v, omega_hat, ok: bool, dt) -> None:
        a = dt / self.response_time if ok else 0.0
        s.x_mean += a * (x - s.x_mean)
        s.v_mean += a * (v - s.v_mean)
        ref = cmath.exp(-1j * self.wd * s.t)
        s.X += a * ((x - s.x_mean) * ref - s.X)
        s.V += a * ((v - s.v_mean) * ref - s.V)
        s.N += a * ((v - s.v_mean) * cmath.exp(-1j * OFF_FREQUENCY_RATIO * self.wd * s.t) - s.N)
        if s.t < self.warmup:
            return
        floor = self.min_snr > 0
        v2, n2 = abs(s.V) ** 2, abs(s.N) ** 2
        s.snr = v2 / max(n2, 1e-300)
        live = (ok and abs(s.X) > 1e-9 and (self.dither > 0 or self.dither_min > 0)
                and (not floor or v2 >= self.min_snr * n2))
        H = s.V / (s.X if live else 1.0)
        lag_phase = (-cmath.phase(H)) % _TWO_PI
        plausible = lag_phase < _PI
        lag = lag_phase / self.wd if plausible else 0.0
        live = live and (plausible or self.hold <= 0)
        if not live:
            return
        s.lag_s = min(max(lag, 0.0), self.max_lag)
        ax = abs(s.X)
        s.gain_G = math.sqrt(max(v2 - n2, 0.0)) / max(ax, 1e-9) if floor else abs(H)
        target = (s.gate * self.kappa * max(omega_hat, 0.0) * s.lag_s
                  / (1.0 + (s.gain_G / self.cs) ** 2))
        s.target = min(max(target, self.lead_min), self.lead_max)
        s.lead = s.lead + (dt / self.lead_time) * (s.target - s.lead)

    def _observe(self, s: ScalarState, r: float, d, dt) -> None:
        af, as_ = min(dt / self.fast_s, 1.0), min(dt / self.slow_s, 1.0)
        if s.r_fast is None:
            s.r_fast = s.r_slow = r
        else:
            s.r_fast += af * (r - s.r_fast)
            s.r_slow += as_ * (r - s.r_slow)
        if d is not None:
            if s.vel is None or len(s.vel) != len(d):
                s.vel = [w / dt for w in d]
            else:
                s.vel = [u + as_ * (w / dt - u) for u, w in zip(s.vel, d)]
        s.watched = min(s.watched + dt / self.watch_s, 1.0)
