"""DQN trainer and chronos-train: tiny real trainings, real TorchScript files."""

import csv
import json

import numpy as np
import pytest
import torch

from chronos_py.policy.env import EnvConfig
from chronos_py.policy.runtime import load_policy
from chronos_py.policy.trainer import ReplayBuffer, TrainConfig, train

TINY_ENV = EnvConfig(episode_seconds=0.3)


def _tiny(**kw):
    base = dict(episodes=4, env=TINY_ENV, learning_starts=20, train_frequency=1, batch_size=16,
                target_update_interval=10, eval_seconds=0)
    base.update(kw)
    return TrainConfig(**base)


def test_seeded_training_is_deterministic():
    r1, r2 = train(_tiny(seed=3, episodes=2)), train(_tiny(seed=3, episodes=2))
    r3 = train(_tiny(seed=4, episodes=2))
    s1, s2, s3 = (r.network.state_dict() for r in (r1, r2, r3))
    assert all(torch.equal(s1[k], s2[k]) for k in s1)
    assert not all(torch.equal(s1[k], s3[k]) for k in s1)
    assert len(r1.curves) == 2 and r1.gradient_steps > 0
    assert r1.transitions == 2 * TINY_ENV.episode_steps


def test_training_reduces_td_loss_on_fixed_problem():
    """A real learning signal: on the paper's set-up, the TD loss falls as Q fits the rewards."""
    cfg = _tiny(episodes=6, env=EnvConfig(episode_seconds=1.0), learning_starts=32,
                target_update_interval=50, seed=0)
    res = train(cfg)
    first, last = res.curves[0]["mean_loss"], res.curves[-1]["mean_loss"]
    assert np.isfinite(last) and last < first


def test_vectorized_double_dqn_and_history_kind():
    env = EnvConfig(episode_seconds=0.2, n_humans=(2, 4), graphs=("ring", "complete"),
                    history_length=3, history_stride=2)
    res = train(_tiny(env=env, num_envs=4, episodes=8, double_dqn=True, loss="huber"))
    assert len(res.curves) == 8 and res.network.l1.in_features == 9


def test_replay_buffer_wraps():
    rb = ReplayBuffer(5, 3)
    for i in range(3):
        rb.add(np.full((2, 3), i, np.float32), np.array([i, i]), np.array([i, i]),
               np.zeros((2, 3), np.float32), np.zeros(2))
    assert rb.size == 5 and rb.pos == 1
    assert rb.act.tolist() == [2, 0, 1, 1, 2]


@pytest.mark.integration
def test_chronos_train_cli_writes_policy(tmp_path, chronos_train):
    p, out = chronos_train("name: tiny\nseed: 2\nepisodes: 2\nlearning_starts: 10\nbatch_size: 8\n"
                           "eval_seconds: 0\nenv:\n  episode_seconds: 0.2\n", out_name="tiny.pt", timeout=120)
    assert p.returncode == 0, p.stderr
    pol = load_policy(out)
    assert pol.kind == "ca_dqn_v1" and pol.metadata["seed"] == 2
    assert pol.metadata["training_config"]["env"]["episode_seconds"] == 0.2
    assert pol.metadata["git_commit"]
    rows = list(csv.DictReader((tmp_path / "tiny.curves.csv").open()))
    assert len(rows) == 2 and (tmp_path / "tiny.curves.png").stat().st_size > 1000
    assert pol.q_values(np.zeros((1, 3))).shape == (1, 11)
    p, _ = chronos_train("episodez: 3\n", out_name="tiny.pt", progress=True, timeout=60)
    assert p.returncode == 2 and "episodez" in p.stderr
