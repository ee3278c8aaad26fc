"""DQN training of the CA (CleanRL ``dqn.py`` style: one config object, one loop, explicit seeds).

Defaults are the paper's (§4.2): network 3-128-64-11 ReLU, epsilon-greedy 0.1 (constant), Adam with
lr 1e-3, gamma = 0.9, replay 100 000, batch 32, MSE loss, 500 episodes of 5 s. Choices the paper
does not state (each a field): a target network copied from the online one every
``target_update_interval`` gradient steps (500, CleanRL's default; ``0`` = no target network, the
online net bootstraps itself); learning starts after ``learning_starts`` transitions; one gradient
step per environment step (``train_frequency`` = 1); episodes end by a time limit, so the TD
target bootstraps through the last step (no terminal state); vanilla DQN targets (``double_dqn``
optional). ``ignore_omega_input``: the Kuramoto dynamics, the order parameters and the CA state's
first two entries are invariant under a common shift of every frequency, so omega_a alone says
nothing about the right action when the group frequency is unknown; masking it (a zero in the
network's ``input_mask`` buffer, shipped in the TorchScript file) makes the learned law
frequency-independent. The input contract is unchanged (omega_a is still passed).

Determinism: ``torch.manual_seed(seed)``, ``torch.use_deterministic_algorithms(True)``, one torch
thread, and numpy Generators spawned from ``seed`` for the environment, the exploration and the
replay sampling. The same config and seed give the same weights on the same machine.
"""

from __future__ import annotations

import csv
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from chronos_py.core.fields import reject_unknown_fields

from .env import EnvConfig, VecAvatarEnv
from .network import QNetwork


@dataclass(frozen=True)
class TrainConfig:
    name: str = "ca_dqn"
    seed: int = 1
    env: EnvConfig = field(default_factory=EnvConfig)
    episodes: int = 500                      # env episodes in total (num_envs per vector episode)
    num_envs: int = 1
    hidden: tuple[int, int] = (128, 64)
    learning_rate: float = 1e-3
    gamma: float = 0.9
    buffer_size: int = 100_000
    batch_size: int = 32
    epsilon_start: float = 0.1
    epsilon_end: float = 0.1
    epsilon_decay_fraction: float = 0.0      # fraction of training over which epsilon decays linearly
    learning_starts: int = 1_000             # transitions stored before the first gradient step
    train_frequency: int = 4                 # vector steps between gradient phases (paper: unstated)
    gradient_steps: int = 1                  # gradient steps per phase
    target_update_interval: int = 500        # gradient steps between target copies; 0 = none
    double_dqn: bool = False
    loss: str = "mse"                        # mse | huber
    max_grad_norm: float = 0.0               # 0 = no clipping
    torch_threads: int = 1
    ignore_omega_input: bool = False         # mask omega_a out of the input (shift invariance)
    eval_seconds: float = 300.0              # literature-group evaluation written into the metadata
    eval_jitter_std: float = 0.3

    def __post_init__(self) -> None:
        if isinstance(self.env, dict):
            object.__setattr__(self, "env", EnvConfig.from_dict(self.env))
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if self.episodes < 1 or self.num_envs < 1 or self.batch_size < 1:
            raise ValueError("TrainConfig: episodes, num_envs and batch_size must be >= 1")
        if self.loss not in ("mse", "huber"):
            raise ValueError("TrainConfig.loss must be 'mse' or 'huber'")
        if not 0 <= self.epsilon_end <= 1 or not 0 <= self.epsilon_start <= 1:
            raise ValueError("TrainConfig: epsilon must be in [0, 1]")

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["env"] = self.env.to_dict()
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        reject_unknown_fields(cls, d, "training config")
        return cls(**d)


class ReplayBuffer:
    """Uniform replay of (obs, action, reward, next_obs) in preallocated numpy arrays."""

    def __init__(self, capacity: int, obs_dim: int):
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros(capacity, np.int64)
        self.rew = np.zeros(capacity, np.float32)
        self.done = np.zeros(capacity, np.float32)
        self.capacity, self.pos, self.size = capacity, 0, 0

    def add(self, obs, act, rew, next_obs, done) -> None:
        n = len(act)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx], self.act[idx], self.rew[idx] = obs, act, rew
        self.next_obs[idx], self.done[idx] = next_obs, done
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int):
        i = rng.integers(0, self.size, size=batch)
        return (torch.from_numpy(self.obs[i]), torch.from_numpy(self.act[i]),
                torch.from_numpy(self.rew[i]), torch.from_numpy(self.next_obs[i]),
                torch.from_numpy(self.done[i]))


@dataclass
class TrainResult:
    network: QNetwork
    curves: list[dict]
    wall_seconds: float
    gradient_steps: int
    transitions: int


def epsilon_at(cfg: TrainConfig, frac: float) -> float:
    if cfg.epsilon_decay_fraction <= 0:
        return cfg.epsilon_end
    t = min(1.0, frac / cfg.epsilon_decay_fraction)
    return cfg.epsilon_start + t * (cfg.epsilon_end - cfg.epsilon_start)


def train(cfg: TrainConfig, progress: bool = False,
          callback: Callable[[dict], None] | None = None) -> TrainResult:
    """Train a Q network; returns it with per-episode curves."""
    torch.manual_seed(cfg.seed)
    torch.use_deterministic_algorithms(True)
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(cfg.torch_threads)
    ss = np.random.SeedSequence(cfg.seed)
    env_seed, explore_ss, replay_ss = ss.spawn(3)
    rng_explore = np.random.default_rng(explore_ss)
    rng_replay = np.random.default_rng(replay_ss)
    env = VecAvatarEnv(cfg.env, cfg.num_envs)
    B, T = cfg.num_envs, cfg.env.episode_steps
    n_vec_episodes = int(np.ceil(cfg.episodes / B))
    env_seeds = np.random.default_rng(env_seed).integers(0, 2**63 - 1, size=n_vec_episodes)
    total_vec_steps = n_vec_episodes * T
    mask = None
    if cfg.ignore_omega_input:
        mask = [0.0 if i % 3 == 2 else 1.0 for i in range(cfg.env.input_dim)]
    q_net = QNetwork(cfg.env.input_dim, env.n_actions, cfg.hidden, mask)
    target = QNetwork(cfg.env.input_dim, env.n_actions, cfg.hidden, mask)
    target.load_state_dict(q_net.state_dict())
    optim = torch.optim.Adam(q_net.parameters(), lr=cfg.learning_rate, foreach=True)
    loss_fn = nn.MSELoss() if cfg.loss == "mse" else nn.SmoothL1Loss()
    rb = ReplayBuffer(cfg.buffer_size, cfg.env.input_dim)

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_vec_episodes * B, desc=f"train {cfg.name}", unit="ep")
    curves: list[dict] = []
    grad_steps = 0
    t0 = time.perf_counter()
    step_global = 0
    try:
        for ep in range(n_vec_episodes):
            obs, _ = env.reset(seed=int(env_seeds[ep]))
            ep_rew = np.zeros(B)
            ep_rnet = np.zeros(B)
            ep_rtot = np.zeros(B)
            losses: list[float] = []
            for _t in range(T):
                eps = epsilon_at(cfg, step_global / total_vec_steps)
                with torch.no_grad():
                    greedy = q_net(torch.from_numpy(obs)).argmax(dim=1).numpy()
                explore = rng_explore.random(B) < eps
                act = np.where(explore, rng_explore.integers(0, env.n_actions, size=B), greedy)
                next_obs, rew, term, trunc, info = env.step(act)
                rb.add(obs, act, rew, next_obs, term.astype(np.float32))
                obs = next_obs
                ep_rew += rew
                ep_rnet += info["r_net"]
                ep_rtot += info["r_tot"]
                step_global += 1
                if rb.size >= cfg.learning_starts and step_global % cfg.train_frequency == 0:
                    for _g in range(cfg.gradient_steps):
                        o, a, r, no, d = rb.sample(rng_replay, cfg.batch_size)
                        with torch.no_grad():
                            if cfg.target_update_interval > 0:
                                tq = target(no)
                            else:
                                tq = q_net(no)
                            if cfg.double_dqn:
                                best = q_net(no).argmax(dim=1, keepdim=True)
                                nxt = tq.gather(1, best).squeeze(1)
                            else:
                                nxt = tq.max(dim=1).values
                            td_target = r + cfg.gamma * nxt * (1.0 - d)
                        pred = q_net(o).gather(1, a[:, None]).squeeze(1)
                        loss = loss_fn(pred, td_target)
                        optim.zero_grad()
                        loss.backward()
                        if cfg.max_grad_norm > 0:
                            nn.utils.clip_grad_norm_(q_net.parameters(), cfg.max_grad_norm)
                        optim.step()
                        grad_steps += 1
                        losses.append(loss.item())
                        if cfg.target_update_interval > 0 and grad_steps % cfg.target_update_interval == 0:
                            target.load_state_dict(q_net.state_dict())
            wall = time.perf_counter() - t0
            for b in range(B):
                e = ep * B + b
                if e >= cfg.episodes:
                    break
                row = {"episode": e + 1, "return": float(ep_rew[b]), "mean_reward": float(ep_rew[b] / T),
                       "mean_r_net": float(ep_rnet[b] / T), "mean_r_tot": float(ep_rtot[b] / T),
                       "final_omega_a": float(info["omega_a"][b]), "n_humans": int(env.n_h[b]),
                       "mean_loss": float(np.mean(losses)) if losses else float("nan"),
                       "epsilon": float(eps), "gradient_steps": grad_steps, "wall_s": round(wall, 3)}
                curves.append(row)
                if callback:
                    callback(row)
            if bar is not None:
                bar.update(min(B, cfg.episodes - ep * B))
                bar.set_postfix(r_net=f"{ep_rnet.mean() / T:.3f}", loss=f"{np.mean(losses) if losses else 0:.4f}")
    finally:
        if bar is not None:
            bar.close()
        torch.set_num_threads(prev_threads)
    q_net.eval()
    return TrainResult(q_net, curves, time.perf_counter() - t0, grad_steps, step_global * B)


CURVE_FIELDS = ("episode", "return", "mean_reward", "mean_r_net", "mean_r_tot", "final_omega_a",
                "n_humans", "mean_loss", "epsilon", "gradient_steps", "wall_s")


def write_curves(curves: list[dict], csv_path: Path, png_path: Path | None = None,
                 title: str = "") -> None:
    """Training curves as CSV (one row per episode) and, optionally, a PNG figure."""
    csv_path = Path(csv_path)
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        w.writeheader()
        w.writerows(curves)
    if png_path is None:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = np.array([c["episode"] for c in curves])

    def smooth(x, w=max(1, len(curves) // 50)):
        x = np.asarray(x, float)
        k = np.ones(w) / w
        return np.convolve(x, k, mode="valid"), ep[w - 1:]

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for key, ax in zip(("mean_reward", "mean_r_net", "mean_loss"), axes):
        y = np.array([c[key] for c in curves], float)
        ax.plot(ep, y, lw=0.5, alpha=0.35, color="C0")
        ok = np.isfinite(y)
        if ok.sum() > 1:
            ys, xs = smooth(np.where(ok, y, np.nanmean(y)))
            ax.plot(xs, ys, color="C1", lw=1.5)
        ax.set_xlabel("episode")
        ax.set_title(key)
        if key == "mean_loss":
            ax.set_yscale("log")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
