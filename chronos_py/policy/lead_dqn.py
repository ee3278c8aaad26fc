"""The learned lead-choosing CA (kind ``ca_dqn_lead_v1``): a dueling double DQN picks the avatar's lead.

Why this design. Humans perceive the avatar (and each other) tau late. The naive avatar follows
the humans' mean velocity and sits at their mean phase, so it is perceived about Omega * tau
*behind* them and drags the group. An avatar that leads by delta is perceived at delta - Omega tau:
the best constant lead is a property of the group (tau, its coupling, its spread; measured on the
literature groups: from 0.3 rad at tau = 0 to 1.2 rad at tau = 0.2 s in a weakly coupled ring, none
at all in a strongly coupled one). The naive avatar lacks exactly two numbers: how late the
humans react to it, and whether the group is one a lead helps. So the policy does not choose
frequencies every 10 ms (the paper's DQN, a 0.1 s horizon); it chooses, every ``decision_s``
seconds, one of a few *regimes* - the naive avatar, or phase-locking a lead delta ahead of the
observed humans - from a compact observation of what the avatar can measure:

* the loop lag L (s) and response gain G, measured from the humans' response to a small phase
  dither (the estimator of :mod:`chronos_py.core.lead` with its noise floor, built for Algorithm 1's
  noisy 40 Hz estimates); it runs only while the avatar leads, the naive regime is exactly naive;
* the observed humans' synchrony r over a short and a long window, the spread of their mean
  velocities (an outlier shows), the group frequency omega_hat, Omega * L;
* what its host tells it (``bind_coupling``): its own gain to the humans and the graph's density;
* the time it has watched the group (saturating), and its current regime.

Under the regime, every step: ``omega_a = omega_hat + g * gain * wrap(delta + dither - x)``,
``g`` = 0 (naive) or 1 (lead delta), ``x = arg q_a``. The TorchScript module maps the observation
(B, N_FEATURES) float32 to Q-values (B, N_ACTIONS) for the regimes in order (naive, then the leads
of ``LEADS``); the controller takes the first maximum every ``decision_s`` s.

Batched over B groups; pure numpy apart from the Q function given (any callable (B, F) -> (B, A)).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np

from chronos_py.core.angles import wrap
from chronos_py.core.avatars import OMEGA_BOUNDS
from chronos_py.core.controller import Capability
from chronos_py.core.fields import reject_unknown_fields
from chronos_py.core.lead import LeadParams, LeadSeekingController

from .lead_dqn_fast import ScalarState, ScalarStepper, features_row

KIND_DQN_LEAD = "ca_dqn_lead_v1"
#: the leads (rad) of actions 1.. ; action 0 is the naive avatar
LEADS: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9, 1.2, 1.5)
N_ACTIONS = 1 + len(LEADS)
FEATURE_NAMES: tuple[str, ...] = (
    "r_fast", "r_slow", "velocity_spread", "omega_hat/5", "lag_s*5", "omega_hat*lag",
    "log10(response_gain+0.01)", "log10(avatar_gain)", "human_degree/n", "watched", "snr>=1",
) + tuple(f"regime_{i}" for i in range(N_ACTIONS))
N_FEATURES = len(FEATURE_NAMES)
#: the lag estimator's settings, searched (by the lead trainer's CEM) for the server's Algorithm 1 estimates
ESTIMATOR_DEFAULTS = dict(dither=0.376, dither_response=0.0643, dither_min=0.0881, min_snr=0.186,
                          dither_period_s=0.931, response_time_s=10.9, warmup_s=5.0, max_lag_s=0.6,
                          hold_implausible=1.0)
INPUT_CONTRACT = (f"float32 (B, {N_FEATURES}) = [" + ", ".join(FEATURE_NAMES) + "]; output "
                  f"(B, {N_ACTIONS}) Q-values for the regimes [naive, lead " +
                  ", ".join(f"{d:g}" for d in LEADS) + " rad]; decision every decision_s")


@dataclass(frozen=True)
class LeadDQNParams:
    """The controller's fixed settings (metadata ``lead_dqn_params``)."""

    gain: float = 5.3               # 1/s, phase tracking on wrap(delta - x) while leading
    decision_s: float = 1.0         # s between two decisions of the Q network
    fast_s: float = 3.0             # s, averaging time of r_fast
    slow_s: float = 15.0            # s, averaging time of r_slow and of the per-human velocities
    watch_s: float = 60.0           # s at which the 'watched' feature saturates at 1
    naive_pole_rate: float = 30.0   # 1/s, the naive frequency filter (DESIGN §1.5)
    leads: tuple = LEADS
    estimator: dict = field(default_factory=lambda: dict(ESTIMATOR_DEFAULTS))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["leads"] = [float(x) for x in self.leads]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "LeadDQNParams":
        reject_unknown_fields(cls, d, "LeadDQNParams")
        d = dict(d)
        if "leads" in d:
            d["leads"] = tuple(float(x) for x in d["leads"])
        p = cls(**d)
        return p.validate()

    def validate(self) -> "LeadDQNParams":
        if tuple(float(x) for x in self.leads) != LEADS:
            raise ValueError(f"leads must be {list(LEADS)} (the module's actions), got {list(self.leads)}")
        for name in ("gain", "decision_s", "fast_s", "slow_s", "watch_s", "naive_pole_rate"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"lead_dqn_params.{name} must be > 0, got {v}")
        self.estimator_params()  # raises on bad estimator fields
        return self

    def estimator_params(self) -> LeadParams:
        est = dict(self.estimator)
        for k in ("gain", "kappa", "lead_time_s", "sync_gate", "naive_pole_rate", "lead0",
                  "lead_min", "lead_max"):
            if k in est:
                raise ValueError(f"lead_dqn_params.estimator.{k} is set by the controller")
        return LeadParams(gain=self.gain, kappa=0.0, lead_time_s=1e12, sync_gate=0.0,
                          naive_pole_rate=self.naive_pole_rate, lead0=0.0, lead_min=0.0,
                          lead_max=max(LEADS), **est).validate()


class _LagEstimator(LeadSeekingController):
    """The lead law with its loop-lag estimate updated only while the regime leads (gate 1), so the
    naive regime is exactly the naive avatar and its quiet spells do not feed the estimate."""

    def _estimate(self, x, v, omega_hat, ok, dt) -> None:
        super()._estimate(x, v, omega_hat, ok & (self.gate > 0), dt)


class LeadDQNController:
    """Core controller protocol (``reset(B)``, ``step(theta (B, n), observed, dt) -> omega_a (B,)``),
    plus ``bind_coupling(K)`` (its gain to the humans and the graph) and ``continue_from(previous)``
    (the same people's next trial starts from the previous avatar's estimates and regime).

    ``q_function``: (B, N_FEATURES) float32 -> (B, N_ACTIONS). ``chooser`` (optional, training):
    (features (B, F)) -> actions (B,) used instead of the greedy choice. State: ``omega_a``,
    ``action`` (B,) the regime, ``lead`` (rad), ``lag_s``, ``last_features``, ``last_q``.
    """

    def __init__(self, params: LeadDQNParams, q_function, bounds=OMEGA_BOUNDS,
                 initial_omega: float = 0.0, chooser=None, scalar_path: bool = True):
        self.params = params.validate()
        self.scalar_path = bool(scalar_path)  # False: one group runs the batched path too
        self._s = None
        self.q_function = q_function
        self.chooser = chooser
        self.bounds = (float(bounds[0]), float(bounds[1]))
        self.initial_omega = float(initial_omega)
        self._leads = np.asarray((0.0,) + LEADS)
        self._K: np.ndarray | None = None
        self._carry: dict | None = None
        self.omega_a = np.zeros(1)
        self.reset(1)

    # ---- capabilities ------------------------------------------------------------------------
    def bind_coupling(self, K: np.ndarray) -> None:
        """The coupling matrix (n, n) or (B, n, n), avatar last: its last row is the avatar's gain to
        each human; the humans' block gives the graph (only which entries are nonzero is used)."""
        self._K = np.asarray(K, float)
        self._cf_cache = {}

    def continue_from(self, previous: "LeadDQNController") -> None:
        """Start (now and at later resets of the same batch size) from ``previous``'s estimates."""
        if previous._s is not None:
            self._carry = {"scalar": previous._s.copy()}
            self.reset(1)
            return
        est = previous._est
        self._carry = {"est": {k: (v.copy() if isinstance(v, np.ndarray) else v)
                               for k, v in ((k, getattr(est, k)) for k in est._STATE)},
                       **{k: (None if getattr(previous, k) is None else getattr(previous, k).copy())
                          for k in self._STATE}}
        self.reset(len(previous.action))

    capabilities = frozenset({Capability.COUPLING, Capability.CONTINUE, Capability.FEATURES})

    _STATE = ("_action", "_r_fast", "_r_slow", "_vel", "_watched")

    # ---- protocol ----------------------------------------------------------------------------
    def reset(self, batch: int) -> None:
        B = int(batch)
        self._s = None  # one group: the plain-float path of lead_dqn_fast (same arithmetic)
        if B == 1 and self.scalar_path:
            c = self._carry
            self._s = c["scalar"].copy() if c is not None and "scalar" in c else ScalarState(self.initial_omega)
            self._stepper = ScalarStepper(self.params.estimator_params(), self.params, self.bounds)
            self.omega_a = np.full(1, self._s.omega_a)
            self._k = 0
            self.last_features = self.last_xi = self.last_q = None
            return
        self._est = _LagEstimator(self.params.estimator_params(), bounds=self.bounds,
                                  initial_omega=self.initial_omega)
        self._est.reset(B)
        self._est.gate = np.zeros(B)
        self.omega_a = np.full(B, self.initial_omega)
        self._action = np.zeros(B, np.int64)
        self._r_fast = np.full(B, np.nan)
        self._r_slow = np.full(B, np.nan)
        self._vel: np.ndarray | None = None
        self._watched = np.zeros(B)
        self._prev: np.ndarray | None = None
        self._k = 0
        self.last_features = self.last_xi = self.last_q = None
        c = self._carry
        if c is not None and "_action" in c and c["_action"].shape == (B,):
            for k, v in c["est"].items():
                setattr(self._est, k, v.copy() if isinstance(v, np.ndarray) else v)
            for k in self._STATE:
                setattr(self, k, None if c[k] is None else c[k].copy())
                self._set_regime(self._action)

    @property
    def action(self) -> np.ndarray:
        """The current regime (B,): 0 naive, i > 0 the lead LEADS[i - 1]."""
        return np.array([self._s.action]) if self._s is not None else self._action

    @property
    def lead(self) -> np.ndarray:
        """The current lead (B,) rad, NaN in the naive regime."""
        if self._s is not None:
            return np.array([self._s.lead if self._s.action > 0 else np.nan])
        return np.where(self._action > 0, self._est.lead, np.nan)

    @property
    def lag_s(self) -> np.ndarray:
        """The measured loop lag (B,) s."""
        return np.array([self._s.lag_s]) if self._s is not None else self._est.lag_s

    def _set_regime(self, a: np.ndarray) -> None:
        self._action = np.asarray(a, np.int64)
        self._est.gate = (self._action > 0).astype(float)
        self._est.lead = self._leads[self._action]

    def _coupling_features(self, B: int, n_h: int) -> tuple[np.ndarray, np.ndarray]:
        hit = getattr(self, "_cf_cache", {}).get((B, n_h))
        if hit is not None:
            return hit
        if self._K is None:
            raise RuntimeError("LeadDQNController needs bind_coupling(K) before its first step "
                               "(its own gain to the humans and the graph)")
        K = self._K if self._K.ndim == 3 else self._K[None]
        if K.shape[-1] != n_h + 1:
            raise ValueError(f"bound coupling matrix is {K.shape[-2:]}, the group has {n_h} humans + avatar")
        row = K[:, -1, :n_h]
        gain = np.where(row > 0, row, np.nan)
        c_a = np.nan_to_num(np.nanmean(np.where(np.isfinite(gain), gain, np.nan), axis=1)
                            if np.isfinite(gain).any() else np.zeros(K.shape[0]), nan=1e-3)
        deg = (K[:, :n_h, :n_h] != 0).sum(axis=2).mean(axis=1) / max(n_h - 1, 1)
        out = (np.broadcast_to(np.log10(np.maximum(c_a, 1e-3)), (B,)), np.broadcast_to(deg, (B,)))
        self._cf_cache[(B, n_h)] = out
        return out

    def features(self, n_h: int) -> np.ndarray:
        """The observation (B, N_FEATURES) float32 of the current state."""
        if self._s is not None:
            log_c, deg = self._coupling_features(1, n_h)
            return np.array([features_row(self._s, float(log_c[0]), float(deg[0]), N_ACTIONS)],
                            np.float32)
        B = len(self._action)
        est = self._est
        log_c, deg = self._coupling_features(B, n_h)
        omega_hat = est._naive.omega_a
        spread = np.zeros(B) if self._vel is None else self._vel.std(axis=1)
        f = np.zeros((B, N_FEATURES), np.float32)
        f[:, 0] = np.nan_to_num(self._r_fast, nan=0.0)
        f[:, 1] = np.nan_to_num(self._r_slow, nan=0.0)
        f[:, 2] = np.minimum(spread, 5.0)
        f[:, 3] = omega_hat / 5.0
        f[:, 4] = est.lag_s * 5.0
        f[:, 5] = np.maximum(omega_hat, 0.0) * est.lag_s
        f[:, 6] = np.log10(est.response_gain + 0.01)
        f[:, 7] = log_c
        f[:, 8] = deg
        f[:, 9] = self._watched
        f[:, 10] = est.snr >= 1.0
        f[np.arange(B), 11 + self._action] = 1.0
        return f

    def _choose(self, feats: np.ndarray) -> np.ndarray:
        if self.chooser is not None:
            return np.asarray(self.chooser(feats), np.int64)
        q = np.asarray(self.q_function(feats))
        self.last_q = q
        return np.argmax(q, axis=1)

    def _step_one(self, theta, observed, dt) -> np.ndarray:
        s = self._s
        th = np.asarray(theta, float).reshape(-1).tolist()
        n_h = len(th) - 1
        ob = np.asarray(observed, bool).reshape(-1)[:n_h].tolist()
        every = max(1, int(round(self.params.decision_s / dt)))
        if self._k % every == 0:
            feats = self.features(n_h)
            a = int(self._choose(feats)[0])
            self.last_features = self.last_xi = feats
            s.action, s.gate, s.lead = a, (1.0 if a > 0 else 0.0), float(self._leads[a])
        self._k += 1
        self.omega_a = np.array([self._stepper.step(s, th, ob, dt)])
        return self.omega_a

    def step(self, theta: np.ndarray, observed: np.ndarray, dt: float) -> np.ndarray:
        if self._s is not None:
            return self._step_one(theta, observed, dt)
        theta = np.asarray(theta, float)
        others = theta[:, :-1]
        B, n_h = others.shape
        obs = np.broadcast_to(np.asarray(observed, bool)[..., :n_h], others.shape)
        every = max(1, int(round(self.params.decision_s / dt)))
        if self._k % every == 0:
            feats = self.features(n_h)
            a = self._choose(feats)
            self.last_features = self.last_xi = feats
            self._set_regime(a)
        self._k += 1
        omega = self._est.step(theta, obs, dt)
        self._observe(others, obs, dt)
        self.omega_a = omega
        return omega

    def _observe(self, others, obs, dt) -> None:
        p = self.params
        cnt = np.maximum(obs.sum(axis=1), 1)
        z = (np.exp(1j * others) * obs).sum(axis=1) / cnt
        r = np.abs(z)
        first = np.isnan(self._r_fast)
        af, as_ = min(dt / p.fast_s, 1.0), min(dt / p.slow_s, 1.0)
        self._r_fast = np.where(first, r, self._r_fast + af * (r - self._r_fast))
        self._r_slow = np.where(first, r, self._r_slow + as_ * (r - self._r_slow))
        if self._prev is not None and self._prev.shape == others.shape:
            v = wrap(others - self._prev) / dt
            if self._vel is None or self._vel.shape != v.shape:
                self._vel = v.copy()
            else:
                self._vel += as_ * (v - self._vel)
        self._prev = others.copy()
        self._watched = np.minimum(self._watched + dt / p.watch_s, 1.0)


def params_field_names() -> tuple[str, ...]:
    return tuple(f.name for f in fields(LeadDQNParams))
