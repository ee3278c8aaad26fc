"""A delay-compensating avatar: it measures how late the humans react to it and leads them by that.

Why: humans see the avatar (and each other) tau seconds late, so an avatar exactly in
phase with the group is perceived about Omega * tau behind it and drags the group instead of
pulling it together. An avatar that *leads* the group by delta ~ Omega * tau is perceived in phase.
The avatar is not told tau: it measures the loop lag L (perception + reaction + whatever lag its
own view of the humans has) from the humans' response to a small phase dither it applies to itself.

Law, per step of ``dt`` seconds, batched over B groups (avatar last in ``theta``):

* ``omega_hat``: the naive avatar's frequency estimate (docs/model.md §4: a first-order filter of the
  observed humans' mean phase velocity);
* ``x = arg q_a``, ``q_a = mean_j e^{i(theta_a - theta_j)}``: the avatar's phase relative to the
  observed humans (rad); ``omega_a = omega_hat + gain * wrap(delta - x)``, with
  ``delta = lead + a * sin(2 pi t / dither_period_s)``; the dither amplitude
  ``a = max(dither_min, min(dither, dither_response / G))`` keeps the humans' response G a (rad/s)
  - the signal of the lag estimate - near ``dither_response``: weakly coupled groups get up to
  ``dither``, strongly coupled ones (whose response is strong) less, never below ``dither_min``;
* lag estimate: the humans' mean phase velocity v responds to x after the loop lag L, with a gain
  G (the avatar's effective coupling): at the dither frequency w_d, V = G e^{-i w_d L} X, where X
  and V are the complex demodulates of x and v (exponential averages over ``response_time_s``
  of (x - mean) e^{-i w_d t} and (v - mean) e^{-i w_d t}). So ``L = -arg(V / X) / w_d`` and
  ``G = |V / X|`` (rad/s per rad). With ``min_snr > 0`` a noise floor is used as well (measured
  velocities are noisy; over the network they are differences of Algorithm 1's 40 Hz phase
  estimates, and noise inflates |V|): N = the same demodulate of v at an off frequency
  1.37 w_d that nothing drives, ``G = sqrt(max(|V|^2 - |N|^2, 0)) / |X|``, and L, G and the lead
  are only updated while ``|V|^2 >= min_snr |N|^2`` (they hold otherwise);
* lead target ``kappa * max(omega_hat, 0) * L / (1 + (G / coupling_scale)^2)`` (rad), clipped
  to [lead_min, lead_max]; ``lead`` follows it with time constant ``lead_time_s`` after
  ``warmup_s``. The 1 / (1 + (G / coupling_scale)^2) factor gives strongly coupled groups (large G),
  whose own coupling holds them together, less lead; a huge ``coupling_scale`` disables it.

* synchrony gate (``sync_gate = 1``; kind ``ca_lead_sync_v1``): r_bar, the observed humans' order
  parameter |mean_j e^{i theta_j}| averaged over ``sync_time_s``, sets
  ``g = clip((sync_low + sync_width - r_bar) / sync_width, 0, 1)``, and the law becomes
  ``omega_a = omega_hat + g * gain * wrap(delta - x)`` with the lead target scaled by g as well.
  A group that is already synchronized (r_bar >= sync_low + sync_width) gets exactly the naive
  avatar; why: a strongly coupled group holds itself together, and there both the lead and the
  phase tracking lower its synchrony (the Calabrese 2022 group,
  docs/notes/policies-ca-lead-sync.md), while a poorly synchronized group (r_bar <= sync_low) gets
  the full lead.

With dither = 0 the lead stays at ``lead0`` (no estimate); with gain = 0 (or g = 0) the law is
the naive avatar. Pure numpy; every parameter may be a scalar or an array (B,) (one value per group,
as the trainer's batched search uses). Units: rad, s, rad/s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from .angles import wrap
from .avatars import OMEGA_BOUNDS, NaiveController, ca_observation
from .controller import Capability
from .fields import reject_unknown_fields

#: the noise floor of the lag estimate is measured at this multiple of the dither frequency
#: (not a harmonic of it, close enough for the velocity noise to be about as strong)
OFF_FREQUENCY_RATIO = 1.37


def gated_law_frequency(law, feats: np.ndarray, omega_hat: np.ndarray) -> np.ndarray:
    """omega_a (B,) from a float32 law module (e.g. TorchScript) on ``feats`` (B, 5) [x, 1 - |q_a|,
    omega_hat, delta, g]: the module's correction added to the float64 ``omega_hat``, so that g = 0
    (a zero correction) leaves the naive avatar's frequency exact, not rounded to float32."""
    return omega_hat + (np.asarray(law(feats), float).reshape(-1) - feats[:, 2].astype(float))


@dataclass(frozen=True)
class LeadParams:
    """Parameters of :class:`LeadSeekingController` (scalars, or arrays (B,) for a batch)."""

    gain: float = 4.0              # 1/s: phase-tracking gain on wrap(delta - x)
    dither: float = 0.1            # rad: largest sinusoidal dither amplitude on the lead
    dither_response: float = 1e9   # rad/s: amplitude a = max(dither_min, min(dither, dither_response / G))
    dither_min: float = 0.0        # rad
    min_snr: float = 0.0           # > 0: noise floor on; update only while |V|^2 >= min_snr |N|^2
    dither_period_s: float = 2.0   # s
    response_time_s: float = 20.0  # s: averaging time of the lag estimate
    kappa: float = 1.0             # lead per unit omega_hat * L
    coupling_scale: float = 1e9    # rad/s: lead shrinks as 1 / (1 + (G / coupling_scale)^2)
    lead_time_s: float = 5.0       # s: the lead follows its target with this time constant
    warmup_s: float = 5.0          # s: no target before this much time
    max_lag_s: float = 0.6         # s: longer estimated lags are clipped
    lead0: float = 0.0             # rad: the lead before the first estimate
    lead_min: float = 0.0          # rad
    lead_max: float = 1.6          # rad
    naive_pole_rate: float = 30.0  # 1/s: the naive frequency filter (docs/model.md §4)
    hold_implausible: float = 0.0  # 1: a response phase that is no lag (w_d L outside [0, pi)) keeps
    #                                the previous L; 0: it reads as L = 0 (the first policies' law)
    sync_gate: float = 0.0         # 1: gain and lead scaled by the synchrony gate g (kind ca_lead_sync_v1)
    sync_low: float = 0.7          # r_bar at or below which g = 1
    sync_width: float = 0.1        # g falls linearly to 0 at r_bar = sync_low + sync_width
    sync_time_s: float = 5.0       # s: averaging time of r_bar

    def to_dict(self) -> dict:
        return {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "LeadParams":
        reject_unknown_fields(cls, d, "LeadParams")
        return cls(**{k: (np.asarray(v, float) if np.ndim(v) else float(v)) for k, v in d.items()})

    def validate(self) -> "LeadParams":
        for f in fields(self):
            v = np.asarray(getattr(self, f.name), float)
            if not np.all(np.isfinite(v)):
                raise ValueError(f"LeadParams.{f.name} must be finite, got {v}")
        for name in ("gain", "dither", "dither_min", "min_snr", "kappa", "warmup_s", "max_lag_s",
                     "naive_pole_rate", "hold_implausible", "sync_gate"):
            if np.any(np.asarray(getattr(self, name)) < 0):
                raise ValueError(f"LeadParams.{name} must be >= 0")
        for name in ("dither_period_s", "response_time_s", "lead_time_s", "coupling_scale",
                     "dither_response", "sync_width", "sync_time_s"):
            if np.any(np.asarray(getattr(self, name)) <= 0):
                raise ValueError(f"LeadParams.{name} must be > 0")
        if np.any(np.asarray(self.lead_min) > np.asarray(self.lead_max)):
            raise ValueError("LeadParams.lead_min must be <= lead_max (rad)")
        return self


class LeadSeekingController:
    """An :class:`~chronos_py.core.controller.AvatarController` (``reset(B)``, ``step(theta (B, n),
    observed, dt) -> omega_a (B,)``) that continues from a previous one and records its features
    ``last_xi`` (B, 4 or 5), the law's input.

    State after each step (all (B,)): ``omega_a`` (rad/s), ``lead`` the current lead (rad),
    ``sync`` r_bar and ``gate`` g (1 without the synchrony gate),
    ``delta`` lead plus dither (rad), ``dither_amplitude`` (rad), ``lag_s`` the estimated loop lag L (s), ``response_gain``
    G (rad/s per rad), ``target`` the lead target (rad). ``lead`` may be carried into the next
    trial of the same people with :meth:`continue_from`.
    """

    def __init__(self, params: LeadParams = LeadParams(), bounds: tuple[float, float] = OMEGA_BOUNDS,
                 initial_omega: float = 0.0, law=None):
        self.params = params.validate()
        self.bounds = (float(bounds[0]), float(bounds[1]))
        self.initial_omega = float(initial_omega)
        # law: optional callable (B, 4) [x, 1 - |q_a|, omega_hat, delta] (with the synchrony gate
        # (B, 5) [..., g]) -> omega_a (B,), e.g. a TorchScript policy module; None evaluates
        # omega_hat + g * gain * wrap(delta - x) here
        self.law = law
        self._start_state: dict | None = None  # continue_from(): the estimator state resets restore
        self.omega_a = np.zeros(1)
        self.reset(max(int(np.size(getattr(params, f.name))) for f in fields(params)))

    def reset(self, batch: int) -> None:
        B = int(batch)
        self._p = {f.name: np.broadcast_to(np.asarray(getattr(self.params, f.name), float), (B,)).copy()
                   for f in fields(self.params)}
        p = self._p
        self._naive = NaiveController(memory=None, pole_rate=float(np.mean(p["naive_pole_rate"])),
                                      initial_omega=self.initial_omega, bounds=self.bounds)
        self._naive.reset(B)
        self._wd = 2.0 * np.pi / p["dither_period_s"]
        self.omega_a = np.full(B, self.initial_omega)
        self.lead = np.clip(p["lead0"].copy(), p["lead_min"], p["lead_max"])
        self.delta = self.lead.copy()
        self.dither_amplitude = p["dither"].copy()
        self.target = self.lead.copy()
        self.lag_s = np.zeros(B)
        self.response_gain = np.zeros(B)
        self.t = 0.0
        self._x_mean = np.zeros(B)
        self._v_mean = np.zeros(B)
        self._X = np.zeros(B, complex)
        self._V = np.zeros(B, complex)
        self._N = np.zeros(B, complex)  # noise-floor demodulate (off frequency)
        self.snr = np.zeros(B)
        self.sync = np.full(B, np.nan)   # r_bar; NaN until the first observation
        self.gate = np.ones(B)
        self._gated = p["sync_gate"] > 0  # per row
        self._any_gated = bool(np.any(self._gated))  # then the module takes the gate as a fifth input
        self._prev: np.ndarray | None = None
        self.last_xi = None
        st = self._start_state
        if st is not None and st["lead"].shape == (B,):
            for k, v in st.items():
                setattr(self, k, v.copy() if isinstance(v, np.ndarray) else v)

    capabilities = frozenset({Capability.CONTINUE, Capability.ROW_MASKS, Capability.FEATURES})

    _STATE = ("lead", "target", "lag_s", "response_gain", "t", "_x_mean", "_v_mean", "_X", "_V", "_N",
              "sync", "gate")

    def continue_from(self, other: "LeadSeekingController") -> None:
        """Start (now and at every later ``reset`` of the same batch size) from ``other``'s lead and
        lag estimate, e.g. the previous trial's avatar with the same people: the estimate then
        needs no new warm-up and the dither keeps its phase."""
        self._start_state = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                             for k, v in ((k, getattr(other, k)) for k in self._STATE)}
        self.reset(len(self.lead))

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        p = self._p
        theta = np.asarray(theta, float)
        others = theta[:, :-1]
        obs = np.broadcast_to(np.asarray(observed, dtype=bool)[..., : others.shape[1]], others.shape)
        n_obs = obs.sum(axis=1)
        any_obs = n_obs > 0
        omega_hat = self._naive.step(theta, obs, dt)
        if self._any_gated:
            self._update_gate(others, obs, any_obs, dt)
        xi = ca_observation(theta[:, -1], others, obs, self.omega_a)
        x = xi[:, 0].astype(float)
        if self._prev is not None and self._prev.shape == others.shape:
            v = (wrap(others - self._prev) * obs).sum(axis=1) / np.maximum(n_obs, 1) / dt
            self._estimate(x, v, omega_hat, any_obs, dt)
        self._prev = others.copy()
        self.t += dt
        amp = np.minimum(p["dither"], p["dither_response"] / np.maximum(self.response_gain, 1e-9))
        amp = np.where(self.response_gain > 0, amp, p["dither"])
        self.dither_amplitude = np.maximum(amp, p["dither_min"])
        self.delta = self.lead + self.dither_amplitude * np.sin(self._wd * self.t)
        if self.law is None:
            new = omega_hat + self.gate * p["gain"] * wrap(self.delta - x)
            self.last_xi = xi
        else:
            cols = [x, xi[:, 1], omega_hat, self.delta] + ([self.gate] if self._any_gated else [])
            feats = np.column_stack(cols).astype(np.float32)
            if self._any_gated:
                new = gated_law_frequency(self.law, feats, omega_hat)
            else:
                new = np.asarray(self.law(feats), float).reshape(-1)
            self.last_xi = feats
        self.omega_a = np.where(any_obs, np.clip(new, *self.bounds), self.omega_a)
        return self.omega_a

    def _update_gate(self, others, obs, ok, dt) -> None:
        p = self._p
        r = np.abs((np.exp(1j * others) * obs).sum(axis=1)) / np.maximum(obs.sum(axis=1), 1)
        first = np.isnan(self.sync)
        a = np.minimum(dt / p["sync_time_s"], 1.0)
        self.sync = np.where(ok, np.where(first, r, self.sync + a * (r - self.sync)), self.sync)
        g = np.clip((p["sync_low"] + p["sync_width"] - self.sync) / p["sync_width"], 0.0, 1.0)
        self.gate = np.where(self._gated, np.where(np.isnan(g), 1.0, g), 1.0)

    def _estimate(self, x, v, omega_hat, ok, dt) -> None:
        p = self._p
        a = np.where(ok, dt / p["response_time_s"], 0.0)
        self._x_mean += a * (x - self._x_mean)
        self._v_mean += a * (v - self._v_mean)
        ref = np.exp(-1j * self._wd * self.t)
        self._X += a * ((x - self._x_mean) * ref - self._X)
        self._V += a * ((v - self._v_mean) * ref - self._V)
        self._N += a * ((v - self._v_mean) * np.exp(-1j * OFF_FREQUENCY_RATIO * self._wd * self.t) - self._N)
        if self.t < float(np.min(p["warmup_s"])):
            return
        floor = p["min_snr"] > 0
        v2, n2 = np.abs(self._V) ** 2, np.abs(self._N) ** 2
        self.snr = v2 / np.maximum(n2, 1e-300)
        live = (ok & (self.t >= p["warmup_s"]) & (np.abs(self._X) > 1e-9)
                & ((p["dither"] > 0) | (p["dither_min"] > 0)) & (~floor | (v2 >= p["min_snr"] * n2)))
        H = self._V / np.where(live, self._X, 1.0)
        # the response lags the dither by w_d L in [0, pi): a phase beyond that is not a lag
        lag_phase = np.mod(-np.angle(H), 2.0 * np.pi)
        plausible = lag_phase < np.pi
        lag = np.where(plausible, lag_phase / self._wd, 0.0)
        live &= plausible | (p["hold_implausible"] <= 0)  # hold: noise, not a lag - keep L, G, lead
        self.lag_s = np.where(live, np.clip(lag, 0.0, p["max_lag_s"]), self.lag_s)
        gain = np.where(floor, np.sqrt(np.maximum(v2 - n2, 0.0)) / np.maximum(np.abs(self._X), 1e-9),
                        np.abs(H))
        self.response_gain = np.where(live, gain, self.response_gain)
        target = (self.gate * p["kappa"] * np.maximum(omega_hat, 0.0) * self.lag_s
                  / (1.0 + (self.response_gain / p["coupling_scale"]) ** 2))
        self.target = np.where(live, np.clip(target, p["lead_min"], p["lead_max"]), self.target)
        self.lead = np.where(live, self.lead + (dt / p["lead_time_s"]) * (self.target - self.lead), self.lead)
