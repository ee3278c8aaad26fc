"""A delay-compensating avatar: it leads the group by a phase it finds by extremum seeking.

Why (issue 10): humans see the avatar (and each other) tau seconds late, so an avatar exactly in
phase with the group is perceived about Omega * tau behind it and drags the group instead of
pulling it together. An avatar that *leads* the group by delta ~ Omega * tau is perceived in phase.
The avatar is not told tau, and the best lead also depends on the coupling (strongly coupled
groups want less), so the lead is adapted online on the one thing the avatar can see and wants
high: the coherence r of the humans it observes.

Law, per step of ``dt`` seconds, batched over B groups (avatar last in ``theta``):

* naive frequency estimate omega_hat (the naive avatar, DESIGN §1.5: a first-order filter of the
  observed humans' mean phase velocity);
* phase tracking with a lead: ``omega_a = omega_hat + gain * wrap(delta - arg q_a)``, where
  ``arg q_a = arg mean_j e^{i(theta_a - theta_j)}`` is the avatar's phase relative to the observed
  humans (rad) and ``delta = lead + dither * s`` with a square-wave dither ``s = +-1`` that flips
  every ``window_s`` seconds;
* extremum seeking: at the end of each window the mean r of the window is stored; with the last
  three windows (r0 newest, signs s0, -s0, s0) the slope ``G = s0 (r0 - 2 r1 + r2) / (4 dither)``
  is free of a linear drift of r; ``lead <- clip(lead + step * G - decay * window_s * (lead -
  lead0), *lead_bounds)``.

With dither = 0 and step = 0 the law is a naive avatar plus phase locking at a fixed lead.
Pure numpy; every parameter may be a scalar or an array (B,) (one value per group, as the
trainer's batched search uses). Units: rad, s, rad/s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from .angles import wrap
from .avatars import OMEGA_BOUNDS, NaiveController, ca_observation


@dataclass(frozen=True)
class LeadParams:
    """Parameters of :class:`LeadSeekingController` (scalars, or arrays (B,) for a batch)."""

    gain: float = 2.0            # 1/s: phase-tracking gain on wrap(delta - arg q_a)
    dither: float = 0.25         # rad: square-wave amplitude on the lead
    window_s: float = 4.0        # s: dither half-period = one measurement window of r
    step: float = 2.0            # rad per unit slope dr/d(delta): extremum-seeking step
    decay: float = 0.003         # 1/s: pull of the lead back towards lead0
    lead0: float = 0.0           # rad: initial lead (and where decay pulls it)
    lead_min: float = -0.2       # rad
    lead_max: float = 1.6        # rad
    naive_pole_rate: float = 30.0  # 1/s: the naive frequency filter (DESIGN §1.5)

    def to_dict(self) -> dict:
        return {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "LeadParams":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown LeadParams field(s): {', '.join(sorted(unknown))}")
        return cls(**{k: (np.asarray(v, float) if np.ndim(v) else float(v)) for k, v in d.items()})

    def validate(self) -> "LeadParams":
        for f in fields(self):
            v = np.asarray(getattr(self, f.name), float)
            if not np.all(np.isfinite(v)):
                raise ValueError(f"LeadParams.{f.name} must be finite, got {v}")
        for name in ("gain", "dither", "step", "decay", "naive_pole_rate"):
            if np.any(np.asarray(getattr(self, name)) < 0):
                raise ValueError(f"LeadParams.{name} must be >= 0")
        if np.any(np.asarray(self.window_s) <= 0):
            raise ValueError("LeadParams.window_s must be > 0 (s)")
        if np.any(np.asarray(self.lead_min) > np.asarray(self.lead_max)):
            raise ValueError("LeadParams.lead_min must be <= lead_max (rad)")
        return self


class LeadSeekingController:
    """Core controller protocol: ``reset(B)``, ``step(theta (B, n), observed, dt) -> omega_a (B,)``.

    State after each step: ``omega_a`` (B,), ``lead`` (B,) the adapted lead (rad), ``delta``
    (B,) the lead plus dither used this step, ``r_window`` (B, 3) the last three windows' mean r
    (newest first, NaN until measured). ``lead`` may be set between episodes (e.g. carried over
    from the previous trial of the same people) with :meth:`set_lead`.
    """

    def __init__(self, params: LeadParams = LeadParams(), bounds: tuple[float, float] = OMEGA_BOUNDS,
                 initial_omega: float = 0.0, law=None):
        self.params = params.validate()
        # law: optional callable (B, 4) [arg q_a, 1 - |q_a|, omega_hat, delta] -> omega_a (B,), e.g.
        # a TorchScript policy module; None evaluates omega_hat + gain * wrap(delta - arg q_a) here
        self.law = law
        self._start_lead: np.ndarray | None = None  # set_lead(): where later resets start
        self.bounds = (float(bounds[0]), float(bounds[1]))
        self.initial_omega = float(initial_omega)
        self.omega_a = np.zeros(1)
        self.reset(max(int(np.size(getattr(params, f.name))) for f in fields(params)))

    def _p(self, name: str, B: int) -> np.ndarray:
        return np.broadcast_to(np.asarray(getattr(self.params, name), float), (B,)).copy()

    def reset(self, batch: int) -> None:
        B = int(batch)
        p = {f.name: self._p(f.name, B) for f in fields(self.params)}
        self._gain, self._dither, self._step = p["gain"], p["dither"], p["step"]
        self._decay, self._lead0 = p["decay"], p["lead0"]
        self._lo, self._hi = p["lead_min"], p["lead_max"]
        self._window_s = p["window_s"]
        self._naive = NaiveController(memory=None, pole_rate=float(np.mean(p["naive_pole_rate"])),
                                      initial_omega=self.initial_omega, bounds=self.bounds)
        self._naive.reset(B)
        self.omega_a = np.full(B, self.initial_omega)
        start = self._lead0.copy()
        if self._start_lead is not None:
            start = np.broadcast_to(self._start_lead, (B,)).copy() if self._start_lead.size in (1, B) else start
        self.lead = np.clip(start, self._lo, self._hi)
        self.sign = np.ones(B)
        self.delta = self.lead + self._dither * self.sign
        self.r_window = np.full((B, 3), np.nan)
        self.sign_window = np.zeros((B, 3))
        self._acc = np.zeros(B)
        self._count = np.zeros(B, dtype=np.int64)
        self.windows = np.zeros(B, dtype=np.int64)
        self.last_action = self.last_q = self.last_xi = None

    def set_lead(self, lead) -> None:
        """Continue from ``lead`` (rad, scalar or (B,)), e.g. the previous trial's; later
        ``reset`` calls start from it too (instead of ``lead0``)."""
        self._start_lead = np.atleast_1d(np.asarray(lead, float)).copy()
        self.lead = np.clip(np.broadcast_to(self._start_lead, self.lead.shape).copy(), self._lo, self._hi)
        self.delta = self.lead + self._dither * self.sign

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        theta = np.asarray(theta, float)
        others = theta[:, :-1]
        obs = np.broadcast_to(np.asarray(observed, dtype=bool)[..., : others.shape[1]], others.shape)
        any_obs = obs.any(axis=1)
        omega_hat = self._naive.step(theta, obs, dt)
        # coherence of the observed humans this step
        z = (np.exp(1j * others) * obs).sum(axis=1) / np.maximum(obs.sum(axis=1), 1)
        self._acc += np.where(any_obs, np.abs(z), 0.0)
        self._count += any_obs
        done = self._count * dt >= self._window_s - 1e-9
        if done.any():
            self._end_window(done)
        xi = ca_observation(theta[:, -1], others, obs, self.omega_a)
        self.delta = self.lead + self._dither * self.sign
        if self.law is None:
            new = omega_hat + self._gain * wrap(self.delta - xi[:, 0].astype(float))
        else:
            feats = np.column_stack([xi[:, 0], xi[:, 1], omega_hat, self.delta]).astype(np.float32)
            new = np.asarray(self.law(feats), float).reshape(-1)
            self.last_xi = feats
        new = np.clip(new, *self.bounds)
        self.omega_a = np.where(any_obs, new, self.omega_a)
        if self.law is None:
            self.last_xi = xi
        return self.omega_a

    def _end_window(self, done: np.ndarray) -> None:
        r = self._acc[done] / np.maximum(self._count[done], 1)
        self.r_window[done] = np.column_stack([r, self.r_window[done, 0], self.r_window[done, 1]])
        self.sign_window[done] = np.column_stack([self.sign[done], self.sign_window[done, 0],
                                                  self.sign_window[done, 1]])
        self.windows[done] += 1
        r0, r1, r2 = self.r_window[done].T
        s0 = self.sign_window[done, 0]
        ok = np.isfinite(r2)
        slope = np.where(ok, s0 * (r0 - 2.0 * r1 + r2) / np.maximum(4.0 * self._dither[done], 1e-12), 0.0)
        lead = self.lead[done]
        lead = lead + self._step[done] * slope - self._decay[done] * self._window_s[done] * (lead - self._lead0[done])
        self.lead[done] = np.clip(lead, self._lo[done], self._hi[done])
        self.sign[done] = -self.sign[done]
        self._acc[done] = 0.0
        self._count[done] = 0
