"""Training of the lead-choosing CA (``ca_dqn_lead_v1``): dueling double DQN on random delayed groups.

    chronos-train --config policies/ca_dqn_lead.yaml --out policies/ca_dqn_lead.pt

Every iteration simulates a batch of fresh random groups (``sample_groups``: ring or complete,
5 or 7 humans, per-edge gain 0.1-2 rad/s log-uniform, frequencies uniform or a tight cluster with
one outlier, per-step jitter, a reaction delay per group - none in a fraction of them - plus a
little per human, random or common initial phases) for ``episode_seconds``; each group runs twice
in the same batch with the same noise: once with the CA (epsilon-greedy on the online network),
once with the naive avatar. The reward of a decision is the humans' <r_net> over its interval
minus the naive twin's, less ``lead_cost`` for a decision spent leading (times ``reward_scale``): the twin does not depend on the action, so the
greedy policy is unchanged while the group-to-group variance leaves the targets. Then
``grad_steps_per_iteration`` steps of double DQN (dueling head, Huber loss, target network copied
every ``target_update`` steps) on a replay of past transitions. Seeded: numpy Generators spawned
from ``seed`` for groups, noise and exploration; ``torch.manual_seed``; one torch thread.
The literature groups are never trained on (they are the test).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from chronos_py.core import graphs
from chronos_py.core.avatars import NaiveController
from chronos_py.core.simulation import simulate_group
from chronos_py.studies.common import MultiController

from .lead_dqn import N_ACTIONS, N_FEATURES, LeadDQNController, LeadDQNParams


@dataclass
class LeadDQNConfig:
    name: str = "ca_dqn_lead"
    seed: int = 0
    iterations: int = 200
    time_budget_s: float = 1500.0   # training stops after this much wall time, whatever is left
    groups: int = 32                # groups per iteration (each also run with the naive twin)
    episode_seconds: float = 90.0
    dt: float = 0.01
    n_humans: tuple = (5, 7)
    ring_probability: float = 0.7
    coupling: tuple = (0.1, 2.0)    # per-edge gain (rad/s), log-uniform; the avatar's edges too
    omega_center: tuple = (2.5, 6.0)
    omega_spread: tuple = (0.2, 3.5)        # half-width of uniform frequencies (rad/s)
    outlier_probability: float = 0.5        # a tight cluster and one outlier instead
    cluster_spread: tuple = (0.1, 0.8)
    outlier_offset: tuple = (0.8, 3.0)
    jitter_std: tuple = (0.1, 0.4)
    delay_seconds: tuple = (0.0, 0.35)      # the group's delay, uniform
    zero_delay_probability: float = 0.2
    delay_spread_s: float = 0.03            # each human's own +- on top
    random_phase_probability: float = 0.5   # else every oscillator starts at one common phase
    strong_probability: float = 0.0         # a strongly coupled, widely spread group instead: its own
    strong_coupling: tuple = (0.8, 2.5)     # per-edge gain (log-uniform) and half-width of its
    strong_spread: tuple = (1.5, 4.0)       # uniform frequencies (rad/s); holds together by itself
    gamma: float = 0.9                      # per decision
    lr: float = 5e-4
    batch_size: int = 256
    replay_size: int = 300_000
    hidden: tuple = (64, 64)
    grad_steps_per_iteration: int = 300
    learning_starts: int = 5000
    target_update: int = 500
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_fraction: float = 0.5               # of the iterations
    eps_decay_iterations: int | None = None  # the decay's length in iterations (overrides eps_fraction)
    reward_scale: float = 10.0
    lead_cost: float = 0.0                  # <r_net> charged per decision spent leading: the naive
    #                                         avatar unless a lead measurably pays
    store_every: int = 10                   # steps between reward samples
    params: dict = field(default_factory=dict)  # LeadDQNParams fields

    def controller_params(self) -> LeadDQNParams:
        return LeadDQNParams.from_dict(self.params)

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


class DuelingQ(nn.Module):
    """in -> hidden ReLU -> hidden ReLU -> V + (A - mean A); float32 (B, in) -> (B, n_actions).

    ``scale``/``shift`` (buffers) normalise nothing by default; the features are designed O(1)."""

    def __init__(self, in_dim: int = N_FEATURES, n_actions: int = N_ACTIONS, hidden=(64, 64)):
        super().__init__()
        self.l1 = nn.Linear(in_dim, hidden[0])
        self.l2 = nn.Linear(hidden[0], hidden[1])
        self.value = nn.Linear(hidden[1], 1)
        self.advantage = nn.Linear(hidden[1], n_actions)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.l2(torch.relu(self.l1(x))))
        a = self.advantage(h)
        return self.value(h) + a - a.mean(dim=1, keepdim=True)


class FoldedQ(nn.Module):
    """The exported form of :class:`DuelingQ`: in -> hidden ReLU -> hidden ReLU -> Q, where the
    dueling head V + A - mean(A), linear in the last hidden layer, is one linear layer. The same
    function with fewer operations per call (the decision on the server's tick)."""

    def __init__(self, in_dim: int = N_FEATURES, n_actions: int = N_ACTIONS, hidden=(64, 64)):
        super().__init__()
        self.l1 = nn.Linear(in_dim, hidden[0])
        self.l2 = nn.Linear(hidden[0], hidden[1])
        self.q = nn.Linear(hidden[1], n_actions)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.q(torch.relu(self.l2(torch.relu(self.l1(x)))))


def fold_dueling(net: DuelingQ) -> FoldedQ:
    """The :class:`FoldedQ` computing ``net``'s Q-values: W_q = W_A - mean_rows(W_A) + W_V,
    b_q = b_A - mean(b_A) + b_V."""
    out = FoldedQ(net.l1.in_features, net.advantage.out_features,
                  (net.l1.out_features, net.l2.out_features))
    with torch.no_grad():
        out.l1.load_state_dict(net.l1.state_dict())
        out.l2.load_state_dict(net.l2.state_dict())
        wa, ba = net.advantage.weight, net.advantage.bias
        out.q.weight.copy_(wa - wa.mean(dim=0, keepdim=True) + net.value.weight)
        out.q.bias.copy_(ba - ba.mean() + net.value.bias)
    return out.eval()


# ---- groups ------------------------------------------------------------------------------------
@dataclass
class GroupBatch:
    K: np.ndarray          # (B, n + 1, n + 1), avatar last
    omega: np.ndarray      # (B, n) mean natural frequencies
    jitter: np.ndarray     # (B,)
    delay_steps: np.ndarray  # (B, n)
    theta0: np.ndarray     # (B, n + 1)


def sample_groups(cfg: LeadDQNConfig, n: int, rng: np.random.Generator) -> GroupBatch:
    B = cfg.groups
    K = np.zeros((B, n + 1, n + 1))
    omega = np.zeros((B, n))
    ring, comp = graphs.with_avatar(graphs.ring(n)), graphs.with_avatar(graphs.complete(n))
    lo, hi = np.log(cfg.coupling[0]), np.log(cfg.coupling[1])
    slo, shi = np.log(cfg.strong_coupling[0]), np.log(cfg.strong_coupling[1])
    for b in range(B):
        A = ring if rng.random() < cfg.ring_probability else comp
        # the strong family's draw only when it is on: a config without it samples as before
        strong = cfg.strong_probability > 0 and rng.random() < cfg.strong_probability
        K[b] = A * math.exp(rng.uniform(slo, shi) if strong else rng.uniform(lo, hi))
        c = rng.uniform(*cfg.omega_center)
        if strong:
            w = c + rng.uniform(-1, 1, n) * rng.uniform(*cfg.strong_spread)
        elif rng.random() < cfg.outlier_probability:
            w = c + rng.uniform(-1, 1, n) * rng.uniform(*cfg.cluster_spread)
            w[rng.integers(n)] = c + rng.choice([-1.0, 1.0]) * rng.uniform(*cfg.outlier_offset)
        else:
            w = c + rng.uniform(-1, 1, n) * rng.uniform(*cfg.omega_spread)
        omega[b] = rng.permutation(w)
    jitter = rng.uniform(*cfg.jitter_std, B)
    tau = np.where(rng.random(B) < cfg.zero_delay_probability, 0.0, rng.uniform(*cfg.delay_seconds, B))
    d = np.clip(tau[:, None] + np.where(tau[:, None] > 0, rng.uniform(-1, 1, (B, n)) * cfg.delay_spread_s, 0.0),
                0.0, None)
    delay_steps = np.round(d / cfg.dt).astype(np.int64)
    common = rng.uniform(-np.pi, np.pi, (B, 1))
    rand = rng.uniform(-np.pi, np.pi, (B, n + 1))
    theta0 = np.where(rng.random((B, 1)) < cfg.random_phase_probability, rand, common)
    return GroupBatch(K, omega, jitter, delay_steps, theta0)


class _TwinNoise:
    """omega(k) (2B, n): the groups' means + jitter, rows b and B + b with the same draw."""

    def __init__(self, g: GroupBatch, rng: np.random.Generator):
        self.g, self.rng = g, rng

    def __call__(self, k: int) -> np.ndarray:
        w = self.g.omega + self.g.jitter[:, None] * self.rng.standard_normal(self.g.omega.shape)
        return np.concatenate([w, w], axis=0)


# ---- training ------------------------------------------------------------------------------------
@dataclass
class TrainResult:
    module: nn.Module
    wall_seconds: float
    iterations: int
    transitions: int
    gradient_steps: int
    curve: list = field(default_factory=list)  # per iteration: eps, mean reward, mean advantage, loss


def run_episode(cfg: LeadDQNConfig, g: GroupBatch, q_net: nn.Module | None, eps: float,
                rng: np.random.Generator, noise_rng: np.random.Generator):
    """One batch of groups with the CA (epsilon-greedy) and their naive twins. Returns features
    (D, B, F), actions (D, B) and per-decision rewards (D, B) (<r_net> CA - naive)."""
    B, n = g.omega.shape
    params = cfg.controller_params()
    feats_log, acts_log = [], []

    def q_function(x):
        with torch.no_grad():
            return q_net(torch.from_numpy(x)).numpy()

    # exploration is sticky: a random regime is held for 2-5 decisions (a lead shows in r only
    # after seconds), drawn at a rate that keeps the explored share of decisions near eps
    held = np.zeros(B, np.int64)
    held_a = np.zeros(B, np.int64)

    def chooser(x):
        greedy = (np.argmax(q_function(x), axis=1) if q_net is not None
                  else np.zeros(len(x), np.int64))
        start = (held == 0) & (rng.random(len(x)) < eps / 3.5)
        held_a[start] = rng.integers(0, N_ACTIONS, int(start.sum()))
        held[start] = rng.integers(2, 6, int(start.sum()))
        a = np.where(held > 0, held_a, greedy)
        np.subtract(held, 1, out=held, where=held > 0)
        feats_log.append(x.copy())
        acts_log.append(a.copy())
        return a

    ca = LeadDQNController(params, q_function, chooser=chooser)
    ctrl = MultiController([(ca, B), (NaiveController(pole_rate=params.naive_pole_rate), B)])
    K2 = np.concatenate([g.K, g.K], axis=0)
    ca.bind_coupling(g.K)
    steps = int(round(cfg.episode_seconds / cfg.dt))
    res = simulate_group(K2, np.concatenate([g.theta0, g.theta0]), _TwinNoise(g, noise_rng), steps,
                         cfg.dt, controller=_NoRebind(ctrl, ca, g.K),
                         delay_steps=np.concatenate([g.delay_steps, g.delay_steps]),
                         store=True, store_every=cfg.store_every)
    r = res.r_net  # (S, 2B), S = steps / store_every + 1
    every = int(round(params.decision_s / cfg.dt)) // cfg.store_every
    D = len(acts_log)
    adv = r[1:, :B] - r[1:, B:]
    rew = np.stack([adv[i * every:(i + 1) * every].mean(axis=0) for i in range(D)])
    return np.stack(feats_log), np.stack(acts_log), rew, r[1:, :B].mean(axis=0), r[1:, B:].mean(axis=0)


class _NoRebind:
    """The MultiController with the CA's coupling bound to the groups' own matrices (not the twin
    batch's): simulate_group binds K (2B, ...) to every part that takes it, so this wrapper
    declares no capability."""

    capabilities = frozenset()

    def __init__(self, inner: MultiController, ca: LeadDQNController, K: np.ndarray):
        self.inner, self.ca, self.K = inner, ca, K

    def reset(self, batch):
        self.inner.reset(batch)
        self.omega_a = self.inner.omega_a

    def step(self, theta, observed, dt):
        out = self.inner.step(theta, observed, dt)
        self.omega_a = self.inner.omega_a
        return out


class Replay:
    def __init__(self, size: int, dim: int, rng: np.random.Generator):
        self.s = np.zeros((size, dim), np.float32)
        self.s2 = np.zeros((size, dim), np.float32)
        self.a = np.zeros(size, np.int64)
        self.r = np.zeros(size, np.float32)
        self.n, self.i, self.size, self.rng = 0, 0, size, rng

    def add(self, s, a, r, s2) -> None:
        for j in range(len(a)):
            k = self.i
            self.s[k], self.a[k], self.r[k], self.s2[k] = s[j], a[j], r[j], s2[j]
            self.i = (self.i + 1) % self.size
            self.n = min(self.n + 1, self.size)

    def sample(self, m: int):
        idx = self.rng.integers(0, self.n, m)
        return (torch.from_numpy(self.s[idx]), torch.from_numpy(self.a[idx]),
                torch.from_numpy(self.r[idx]), torch.from_numpy(self.s2[idx]))


def train(cfg: LeadDQNConfig, progress: bool = True) -> TrainResult:
    torch.set_num_threads(1)
    torch.manual_seed(cfg.seed)
    torch.use_deterministic_algorithms(True)
    ss = np.random.SeedSequence(cfg.seed)
    g_rng, n_rng, x_rng, r_rng = (np.random.default_rng(s) for s in ss.spawn(4))
    q = DuelingQ(hidden=tuple(cfg.hidden))
    q_t = DuelingQ(hidden=tuple(cfg.hidden))
    q_t.load_state_dict(q.state_dict())
    opt = torch.optim.Adam(q.parameters(), lr=cfg.lr)
    replay = Replay(cfg.replay_size, N_FEATURES, r_rng)
    bar = _bar(cfg.iterations, progress)
    t0 = time.perf_counter()
    curve, grad_steps, transitions, it = [], 0, 0, 0
    for it in range(cfg.iterations):
        if time.perf_counter() - t0 > cfg.time_budget_s:
            break
        decay = (cfg.eps_decay_iterations if cfg.eps_decay_iterations is not None
                 else cfg.eps_fraction * cfg.iterations)
        frac = min(it / max(decay, 1), 1.0)
        eps = cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)
        n = int(cfg.n_humans[it % len(cfg.n_humans)])
        g = sample_groups(cfg, n, g_rng)
        f, a, rew, r_ca, r_nv = run_episode(cfg, g, q, eps, x_rng, n_rng)
        D = len(a)
        for d in range(D - 1):
            r = rew[d] - cfg.lead_cost * (a[d] > 0)
            replay.add(f[d], a[d], r * cfg.reward_scale, f[d + 1])
        transitions += (D - 1) * len(a[0])
        losses = []
        if replay.n >= cfg.learning_starts:
            for _ in range(cfg.grad_steps_per_iteration):
                s, aa, r, s2 = replay.sample(cfg.batch_size)
                with torch.no_grad():
                    a2 = q(s2).argmax(dim=1, keepdim=True)
                    target = r + cfg.gamma * q_t(s2).gather(1, a2).squeeze(1)
                pred = q(s).gather(1, aa[:, None]).squeeze(1)
                loss = nn.functional.smooth_l1_loss(pred, target)
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(q.parameters(), 10.0)
                opt.step()
                grad_steps += 1
                losses.append(float(loss.detach()))
                if grad_steps % cfg.target_update == 0:
                    q_t.load_state_dict(q.state_dict())
        row = {"iteration": it, "n_humans": n, "eps": round(eps, 4),
               "r_net_ca": float(r_ca.mean()), "r_net_naive": float(r_nv.mean()),
               "advantage": float((r_ca - r_nv).mean()),
               "naive_share": float((a == 0).mean()),
               "loss": float(np.mean(losses)) if losses else float("nan"),
               "wall_s": round(time.perf_counter() - t0, 1)}
        curve.append(row)
        bar.set_postfix(eps=f"{eps:.2f}", adv=f"{row['advantage']:+.4f}", naive=f"{row['naive_share']:.2f}")
        bar.update(1)
    bar.close()
    return TrainResult(q.eval(), time.perf_counter() - t0, len(curve), transitions, grad_steps, curve)


def _bar(total: int, enabled: bool):
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc="ca_dqn_lead", unit="it", disable=not enabled, file=sys.stderr,
                mininterval=2.0)


# ---- config and export -----------------------------------------------------------------------------
def config_from_dict(raw: dict) -> LeadDQNConfig:
    """A :class:`LeadDQNConfig` from a YAML mapping (``algorithm: dqn_lead``); unknown keys refused."""
    d = {k: v for k, v in raw.items() if k != "algorithm"}
    known = {f for f in LeadDQNConfig.__dataclass_fields__}
    extra = sorted(set(d) - known)
    if extra:
        raise ValueError(f"unknown field(s) {', '.join(extra)} (known: {', '.join(sorted(known))})")
    for k, v in d.items():
        if isinstance(v, list):
            d[k] = tuple(v)
    cfg = LeadDQNConfig(**d)
    cfg.controller_params()  # validates the controller's parameters
    if cfg.iterations < 1 or cfg.groups < 1 or cfg.episode_seconds <= 0:
        raise ValueError("iterations and groups must be >= 1, episode_seconds > 0")
    return cfg


def export(res: TrainResult, cfg: LeadDQNConfig, out: str | Path) -> Path:
    """Write ``out`` (.pt, the scripted network, its dueling head folded: :func:`fold_dueling`)
    and its metadata JSON (kind ``ca_dqn_lead_v1``)."""
    from chronos_py.core.avatars import OMEGA_BOUNDS

    from .export import build_metadata, save_policy
    from .lead_dqn import KIND_DQN_LEAD

    out = Path(out)
    tail = res.curve[-20:]
    summary = {"iterations": res.iterations, "groups_per_iteration": cfg.groups,
               "episode_seconds": cfg.episode_seconds, "transitions": res.transitions,
               "gradient_steps": res.gradient_steps, "wall_seconds": round(res.wall_seconds, 1),
               "last_20_advantage_over_naive": (float(np.mean([c["advantage"] for c in tail]))
                                                if tail else None)}
    meta = build_metadata(kind=KIND_DQN_LEAD, dt=cfg.dt, omega_bounds=OMEGA_BOUNDS,
                          normalization="none", training_config=cfg.to_dict(), seed=cfg.seed,
                          name=out.stem, training_summary=summary,
                          lead_dqn_params=cfg.controller_params().to_dict())
    save_policy(fold_dueling(res.module), out, meta)
    return out
