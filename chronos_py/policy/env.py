"""Gymnasium-style training environment for the CA, on ``chronos_py.core``, vectorized.

    env = VecAvatarEnv(EnvConfig(), num_envs=16)
    obs, info = env.reset(seed=0)                 # obs (B, input_dim) float32
    obs, reward, terminated, truncated, info = env.step(actions)   # actions (B,) int in 0..10

:class:`AvatarEnv` is the single-environment view (obs (input_dim,), scalar reward, bools).

Per step k (the order of :func:`chronos_py.core.simulation.simulate_group`): the avatar reads its
state xi(k) (from the true or the Algorithm-1-estimated phases of its human neighbours, optionally
noisy), the action sets ``omega_a <- clip(omega_a + ACTIONS[a], *omega_bounds)`` which is used in
this very step; the humans' natural frequencies omega_i(k) are their per-episode means plus a slow
random-walk drift plus per-step Gaussian jitter; all phases advance by forward Euler, each human
perceiving the others (the avatar included) ``delay_i`` steps late. The reward is computed on the
new phases (paper: r_tot^2; ``mix2`` = |w e^{i theta_a~} + (1 - w) q_net|^2 rewards the humans'
coherence and the avatar's alignment with their mean phase *as the humans perceive the avatar*,
i.e. delayed by their reaction delay; ``align`` = r_net^2 - beta |arg(e^{i theta_a~} / q_net)| / pi
penalizes that misalignment linearly; ``r_tot2_perceived`` is r_tot^2 with the avatar's phase as
the humans perceive it, = r_tot^2 without delays). Episodes last ``episode_seconds``; they end by *truncation* (a time
limit), never termination.

Groups of different sizes share one batch by padding to the largest size: absent humans have no
edges, are not observed and do not count in the order parameters. The avatar is the last node.

Every randomized quantity is a ``(low, high)`` range drawn uniformly per episode (and per human
where it says so); a range with ``low == high`` is a fixed value. Defaults are the paper's training
set-up (docs/model.md §7): dt = 0.01 s, c = 1.25 (eq. (1), no normalization), 2 humans + avatar, complete
graph, 5 s episodes, omega_i ~ U[3.4, 4.6], theta_i(0) ~ U[pi/4, 3pi/4], reward r_tot^2, 11
actions, omega_a in [-15, 15]. Choices the paper does not state: omega_a(0) = 0 (as the original
code), theta_a(0) drawn like the humans', the avatar sees and is seen by everybody (bidirectional).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from chronos_py.core import graphs
from chronos_py.core.angles import wrap
from chronos_py.core.avatars import ACTIONS, apply_action, ca_observation
from chronos_py.core.fields import reject_unknown_fields
from chronos_py.core.kuramoto import NORMALIZATIONS, coupling_matrix, coupling_term
from chronos_py.core.phase_estimation import PhaseEstimatorParams, estimator_step, init_state

from .kinds import KIND_PAPER

#: the kind of a policy trained with history_length > 1 (the retired history DQN); the package does
#: not load it, ``research/retired_kinds.py`` registers it
KIND_HISTORY = "ca_dqn_hist_v1"

REWARDS: tuple[str, ...] = ("r_tot2", "r_net2", "r_tot", "r_net", "mix2", "align", "r_tot2_perceived")
GRAPH_KINDS: tuple[str, ...] = ("complete", "ring", "path", "star")

Range = tuple[float, float]


def _range(v: Any, name: str) -> Range:
    if isinstance(v, (int, float)):
        return (float(v), float(v))
    lo, hi = (float(x) for x in v)
    if hi < lo:
        raise ValueError(f"EnvConfig.{name}: range [{lo}, {hi}] has high < low")
    return (lo, hi)


class HistoryFeatures:
    """Ring buffer of past ca_dqn_v1 states, batched; builds the ca_dqn_hist_v1 input (B, 3 H)."""

    def __init__(self, history_length: int, history_stride: int):
        if history_length < 1 or history_stride < 1:
            raise ValueError("history_length and history_stride must be >= 1")
        self.H, self.s = int(history_length), int(history_stride)
        self.buf: np.ndarray | None = None  # (L, B, 3), L = (H - 1) s + 1, newest at index `pos`
        self.count = 0
        self.pos = 0

    def reset(self, batch: int) -> None:
        self.buf = np.zeros(((self.H - 1) * self.s + 1, batch, 3), np.float32)
        self.count = 0
        self.pos = 0

    def push(self, xi: np.ndarray) -> np.ndarray:
        """Store xi (B, 3) as the newest state and return the features (B, 3 H) float32."""
        L = self.buf.shape[0]
        self.pos = (self.pos + 1) % L
        self.buf[self.pos] = xi
        self.count = min(self.count + 1, L)
        lags = np.minimum(np.arange(self.H) * self.s, self.count - 1)
        rows = self.buf[(self.pos - lags) % L]  # (H, B, 3)
        return np.ascontiguousarray(rows.transpose(1, 0, 2).reshape(rows.shape[1], -1))


@dataclass(frozen=True)
class EnvConfig:
    """Training set-up; units: seconds, rad, rad/s. Defaults = the paper's training."""

    dt: float = 0.01
    episode_seconds: float = 5.0
    n_humans: tuple[int, int] = (2, 2)            # group size, drawn per episode (inclusive)
    graphs: tuple[str, ...] = ("complete",)       # drawn per episode (humans' graph)
    coupling: Range = (1.25, 1.25)                # c, drawn per episode (log-uniform)
    normalization: str = "none"                   # none | group_size (c/N) | degree (c/deg)
    omega_ranges: tuple[Range, ...] = ((3.4, 4.6),)  # one range drawn per episode, omega_i ~ U[range]
    omega_center: Range | None = None             # if set: omega_i ~ m + U[-h, h], m ~ U[omega_center],
    omega_spread: Range = (0.6, 0.6)              #   h ~ U[omega_spread] per episode (overrides ranges)
    omega_jitter_std: Range = (0.0, 0.0)          # per-step Gaussian jitter sigma (rad/s), per episode
    omega_drift_std: Range = (0.0, 0.0)           # random-walk drift of the means (rad/s per sqrt(s))
    theta0: Range = (np.pi / 4, 3 * np.pi / 4)    # theta_i(0) ~ U[range] per human
    avatar_theta0: Range | None = None            # None: drawn like the humans'
    omega_a0: Range = (0.0, 0.0)
    omega_bounds: tuple[float, float] = (-15.0, 15.0)
    reward: str = "r_tot2"                        # r_tot2 | r_net2 | r_tot | r_net | mix2 | align | r_tot2_perceived
    reward_avatar_weight: float = 0.5             # w of the mix2 reward, beta of the align reward
    observation: str = "true"                     # true phases | "estimated" (Algorithm 1 on x = A cos theta)
    estimated_fraction: float = 1.0               # with "estimated": share of episodes that use it
    position_amplitude: Range = (1.0, 1.0)        # per-human A for the estimated observation
    position_noise_std: float = 0.0               # additive noise on positions (position units)
    phase_noise_std: float = 0.0                  # additive noise on the phases the avatar sees (rad)
    delay_seconds: Range = (0.0, 0.0)             # humans' reaction delay, drawn per human
    history_length: int = 1                       # >1: ca_dqn_hist_v1 observation
    history_stride: int = 1

    def __post_init__(self) -> None:
        for f in ("coupling", "omega_jitter_std", "omega_drift_std", "theta0", "omega_a0",
                  "position_amplitude", "delay_seconds"):
            object.__setattr__(self, f, _range(getattr(self, f), f))
        if self.avatar_theta0 is not None:
            object.__setattr__(self, "avatar_theta0", _range(self.avatar_theta0, "avatar_theta0"))
        if self.omega_center is not None:
            object.__setattr__(self, "omega_center", _range(self.omega_center, "omega_center"))
        object.__setattr__(self, "omega_spread", _range(self.omega_spread, "omega_spread"))
        n = self.n_humans
        n = (int(n), int(n)) if isinstance(n, (int, float)) else tuple(int(x) for x in n)
        if not 1 <= n[0] <= n[1]:
            raise ValueError(f"EnvConfig.n_humans: need 1 <= low <= high, got {n}")
        object.__setattr__(self, "n_humans", n)
        object.__setattr__(self, "graphs", tuple(self.graphs) if not isinstance(self.graphs, str) else (self.graphs,))
        for g in self.graphs:
            if g not in GRAPH_KINDS:
                raise ValueError(f"EnvConfig.graphs: unknown graph {g!r} (one of {GRAPH_KINDS})")
        rs = self.omega_ranges
        if len(rs) and isinstance(rs[0], (int, float)):
            rs = (rs,)
        object.__setattr__(self, "omega_ranges", tuple(_range(r, "omega_ranges") for r in rs))
        object.__setattr__(self, "omega_bounds", tuple(float(x) for x in self.omega_bounds))
        if self.normalization not in NORMALIZATIONS:
            raise ValueError(f"EnvConfig.normalization must be one of {NORMALIZATIONS}")
        if self.reward not in REWARDS:
            raise ValueError(f"EnvConfig.reward must be one of {REWARDS}, got {self.reward!r}")
        if self.observation not in ("true", "estimated"):
            raise ValueError("EnvConfig.observation must be 'true' or 'estimated'")
        if self.dt <= 0 or self.episode_seconds < self.dt:
            raise ValueError("EnvConfig: need dt > 0 and episode_seconds >= dt")
        if self.coupling[0] <= 0:
            raise ValueError("EnvConfig.coupling must be > 0")
        if self.history_length < 1 or self.history_stride < 1:
            raise ValueError("EnvConfig.history_length and history_stride must be >= 1")

    @property
    def episode_steps(self) -> int:
        return int(round(self.episode_seconds / self.dt))

    @property
    def kind(self) -> str:
        return KIND_PAPER if self.history_length == 1 else KIND_HISTORY

    @property
    def input_dim(self) -> int:
        return 3 * self.history_length

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: (list(map(list, v)) if k == "omega_ranges" else list(v) if isinstance(v, tuple) else v)
                for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "EnvConfig":
        reject_unknown_fields(cls, d, "env config")
        return cls(**d)


class VecAvatarEnv:
    """B independent groups stepped together; all episodes start and end together."""

    def __init__(self, config: EnvConfig = EnvConfig(), num_envs: int = 1):
        if num_envs < 1:
            raise ValueError("num_envs must be >= 1")
        self.cfg = config
        self.B = int(num_envs)
        self.n_max = config.n_humans[1]
        self.n = self.n_max + 1
        self.rng = np.random.default_rng()
        self._est_params = PhaseEstimatorParams()
        self.n_actions = len(ACTIONS)
        self.actions = ACTIONS.copy()
        self._hist = HistoryFeatures(config.history_length, config.history_stride) \
            if config.history_length > 1 else None

    # --- episode set-up -------------------------------------------------------------------
    def _draw_graph(self, b: int, n_b: int) -> None:
        cfg, rng = self.cfg, self.rng
        kind = cfg.graphs[rng.integers(len(cfg.graphs))]
        A = graphs.make_graph(kind, n_b) if n_b > 1 else np.zeros((1, 1))
        Aa = graphs.with_avatar(A)  # (n_b + 1) square, avatar last, bidirectional to all
        lo, hi = cfg.coupling
        c = lo if lo == hi else float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        Kb = coupling_matrix(Aa, c, cfg.normalization, group_size=n_b)
        K = np.zeros((self.n, self.n))
        idx = list(range(n_b)) + [self.n - 1]
        K[np.ix_(idx, idx)] = Kb
        self.K[b] = K
        self.graph_kind[b] = kind
        self.c[b] = c

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start new episodes in every env. Returns (obs (B, input_dim) float32, info)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        cfg, rng, B, n = self.cfg, self.rng, self.B, self.n
        self.k = 0
        self.n_h = rng.integers(cfg.n_humans[0], cfg.n_humans[1] + 1, size=B)
        self.active = np.arange(self.n_max)[None, :] < self.n_h[:, None]  # (B, n_max)
        self.mask_tot = np.concatenate([self.active, np.ones((B, 1), bool)], axis=1)
        self.K = np.zeros((B, n, n))
        self.graph_kind = np.empty(B, dtype=object)
        self.c = np.zeros(B)
        for b in range(B):
            self._draw_graph(b, int(self.n_h[b]))
        if cfg.omega_center is None:
            rr = np.array(cfg.omega_ranges)[rng.integers(len(cfg.omega_ranges), size=B)]  # (B, 2)
            self.omega_mean = rng.uniform(rr[:, :1], rr[:, 1:], size=(B, self.n_max))
        else:
            m = rng.uniform(*cfg.omega_center, size=(B, 1))
            h = rng.uniform(*cfg.omega_spread, size=(B, 1))
            self.omega_mean = m + h * rng.uniform(-1.0, 1.0, size=(B, self.n_max))
        self.jitter = rng.uniform(*cfg.omega_jitter_std, size=(B, 1))
        self.drift = rng.uniform(*cfg.omega_drift_std, size=(B, 1))
        theta = rng.uniform(*cfg.theta0, size=(B, n))
        if cfg.avatar_theta0 is not None:
            theta[:, -1] = rng.uniform(*cfg.avatar_theta0, size=B)
        self.theta = wrap(theta)
        self.omega_a = rng.uniform(*cfg.omega_a0, size=B)
        d = np.round(rng.uniform(*cfg.delay_seconds, size=(B, self.n_max)) / cfg.dt).astype(np.int64)
        self.delay = np.zeros((B, n), np.int64)
        self.delay[:, : self.n_max] = d
        if self.delay.any():
            L = int(self.delay.max()) + 1
            self._L = L
            self._theta_hist = np.repeat(self.theta[None], L, axis=0)  # (L, B, n)
        else:
            self._theta_hist = None
        if cfg.observation == "estimated":
            self.amp = rng.uniform(*cfg.position_amplitude, size=(B, self.n_max))
            self._est = init_state(B * self.n_max, self._est_params)
            self.uses_estimate = rng.random(B) < cfg.estimated_fraction
            self._update_estimate()
        if self._hist is not None:
            self._hist.reset(B)
        obs = self._observe()
        return obs, self._info()

    # --- observation ------------------------------------------------------------------------
    def _update_estimate(self) -> None:
        cfg = self.cfg
        x = self.amp * np.cos(self.theta[:, : self.n_max])
        if cfg.position_noise_std > 0:
            x = x + cfg.position_noise_std * self.rng.standard_normal(x.shape)
        self._est = estimator_step(self._est, x.reshape(-1), cfg.dt, self._est_params)

    def observed_phases(self) -> np.ndarray:
        """The humans' phases (B, n_max) as the avatar perceives them."""
        if self.cfg.observation == "estimated":
            est = self._est.theta.reshape(self.B, self.n_max)
            th = np.where(self.uses_estimate[:, None], est, self.theta[:, : self.n_max])
        else:
            th = self.theta[:, : self.n_max]
        if self.cfg.phase_noise_std > 0:
            th = wrap(th + self.cfg.phase_noise_std * self.rng.standard_normal(th.shape))
        return th

    def _observe(self) -> np.ndarray:
        xi = ca_observation(self.theta[:, -1], self.observed_phases(), self.active, self.omega_a)
        self.last_xi = xi
        return self._hist.push(xi) if self._hist is not None else xi

    def _order(self) -> tuple[np.ndarray, np.ndarray]:
        z = np.exp(1j * self.theta)
        r_net = np.abs((z[:, :-1] * self.active).sum(1)) / self.n_h
        r_tot = np.abs((z * self.mask_tot).sum(1)) / (self.n_h + 1)
        return np.clip(r_net, 0, 1), np.clip(r_tot, 0, 1)

    def _info(self) -> dict:
        r_net, r_tot = self._order()
        return {"r_net": r_net, "r_tot": r_tot, "omega_a": self.omega_a.copy(), "k": self.k}

    def _mix2(self, align: bool = False, perceived_tot: bool = False) -> np.ndarray:
        """|w e^{i theta_a~} + (1 - w) q_net|^2: theta_a~ the avatar's phase as each human
        perceives it (``delay_i`` steps late), averaged over the humans; q_net their phasor.
        ``align``: r_net^2 - beta |arg(e^{i theta_a~} / q_net)| / pi instead (beta = w)."""
        z = np.exp(1j * self.theta[:, :-1]) * self.active
        q_net = z.sum(1) / self.n_h
        if self._theta_hist is None:
            za = np.exp(1j * self.theta[:, -1])
        else:
            idx = (self.k - self.delay[:, : self.n_max]) % self._L  # (B, n_max)
            seen_a = self._theta_hist[idx, np.arange(self.B)[:, None], -1]
            za = (np.exp(1j * seen_a) * self.active).sum(1) / self.n_h
        w = self.cfg.reward_avatar_weight if not perceived_tot else 1.0 / (self.n_h + 1)
        if align:
            lag = np.abs(np.angle(za * np.conj(q_net)))
            return np.abs(q_net) ** 2 - w * lag / np.pi
        return np.abs(w * za + (1 - w) * q_net) ** 2

    # --- dynamics ---------------------------------------------------------------------------
    def _coupling(self) -> np.ndarray:
        if self._theta_hist is None:
            return coupling_term(self.theta, self.K)
        # node i perceives every node delay_i steps late (the avatar, delay 0, sees current phases)
        idx = (self.k - self.delay) % self._L  # (B, n)
        seen = self._theta_hist[idx, np.arange(self.B)[:, None], :]  # (B, n, n): row i = what i sees
        return np.einsum("bij,bij->bi", self.K, np.sin(seen - self.theta[:, :, None]))

    def step(self, actions):
        """Advance one dt. ``actions`` (B,) ints. Returns obs, reward (B,), terminated (B,),
        truncated (B,), info."""
        cfg = self.cfg
        a = np.asarray(actions, dtype=np.int64).reshape(self.B)
        if a.min() < 0 or a.max() >= self.n_actions:
            raise ValueError(f"actions must be in 0..{self.n_actions - 1}, got {a.min()}..{a.max()}")
        self.omega_a = apply_action(self.omega_a, self.actions[a], cfg.omega_bounds)
        if self.drift.any():
            self.omega_mean = self.omega_mean + self.drift * np.sqrt(cfg.dt) * \
                self.rng.standard_normal(self.omega_mean.shape)
        omega_h = self.omega_mean
        if self.jitter.any():
            omega_h = omega_h + self.jitter * self.rng.standard_normal(omega_h.shape)
        omega = np.concatenate([omega_h * self.active, self.omega_a[:, None]], axis=1)
        theta = self.theta + cfg.dt * (omega + self._coupling())
        theta[:, : self.n_max] = np.where(self.active, theta[:, : self.n_max], self.theta[:, : self.n_max])
        self.theta = wrap(theta)
        self.k += 1
        if self._theta_hist is not None:
            self._theta_hist[self.k % self._L] = self.theta
        if cfg.observation == "estimated":
            self._update_estimate()
        obs = self._observe()
        info = self._info()
        if cfg.reward in ("mix2", "align", "r_tot2_perceived"):
            reward = self._mix2(align=cfg.reward == "align",
                                perceived_tot=cfg.reward == "r_tot2_perceived")
        else:
            reward = {"r_tot2": info["r_tot"] ** 2, "r_net2": info["r_net"] ** 2,
                      "r_tot": info["r_tot"], "r_net": info["r_net"]}[cfg.reward]
        done = self.k >= cfg.episode_steps
        terminated = np.zeros(self.B, bool)
        truncated = np.full(self.B, done)
        return obs, reward.astype(np.float64), terminated, truncated, info


class AvatarEnv:
    """Single-environment Gymnasium-style view of :class:`VecAvatarEnv` (B = 1)."""

    def __init__(self, config: EnvConfig = EnvConfig()):
        self.vec = VecAvatarEnv(config, 1)
        self.cfg = config
        self.n_actions = self.vec.n_actions

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, info = self.vec.reset(seed=seed, options=options)
        return obs[0], {k: (v[0] if isinstance(v, np.ndarray) else v) for k, v in info.items()}

    def step(self, action: int):
        obs, r, term, trunc, info = self.vec.step(np.array([action]))
        return (obs[0], float(r[0]), bool(term[0]), bool(trunc[0]),
                {k: (v[0] if isinstance(v, np.ndarray) else v) for k, v in info.items()})
