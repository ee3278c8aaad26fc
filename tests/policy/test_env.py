"""Training env: agrees with the core simulator, seeded, configurable."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from chronos_py.core.avatars import ACTIONS, FixedFrequencyController
from chronos_py.core.simulation import simulate_group
from chronos_py.policy.env import AvatarEnv, EnvConfig, VecAvatarEnv


def _wrapdiff(a, b):
    return np.abs(np.angle(np.exp(1j * (a - b))))


def test_defaults_are_the_paper():
    c = EnvConfig()
    assert (c.dt, c.episode_seconds, c.n_humans, c.graphs, c.coupling) == (0.01, 5.0, (2, 2), ("complete",), (1.25, 1.25))
    assert c.omega_ranges == ((3.4, 4.6),) and c.reward == "r_tot2" and c.omega_bounds == (-15.0, 15.0)
    assert c.theta0 == pytest.approx((np.pi / 4, 3 * np.pi / 4)) and c.episode_steps == 500
    assert c.kind == "ca_dqn_v1" and c.input_dim == 3


@pytest.mark.parametrize("delay", [0.0, 0.15])
def test_matches_core_simulation(delay):
    cfg = EnvConfig(n_humans=(4, 4), graphs=("ring",), delay_seconds=(delay, delay))
    env = VecAvatarEnv(cfg, 3)
    env.reset(seed=5)
    th0, K, om = env.theta.copy(), env.K[0].copy(), env.omega_mean.copy()
    for _ in range(200):
        env.step(np.full(3, 5))  # Delta omega = 0: a fixed avatar at omega_a(0) = 0
    res = simulate_group(K, th0, lambda k: om, 200, 0.01, controller=FixedFrequencyController(0.0),
                         delay_steps=np.full(4, int(round(delay / 0.01))), store=True)
    assert _wrapdiff(res.theta[-1], env.theta).max() < 1e-6  # summation order differs


def test_seeded_and_episode_ends_by_truncation():
    env = AvatarEnv(EnvConfig(episode_seconds=0.5))
    o1, _ = env.reset(seed=3)
    traj1 = [env.step(a)[:4] for a in range(11) for _ in range(4)]
    o2, _ = env.reset(seed=3)
    traj2 = [env.step(a)[:4] for a in range(11) for _ in range(4)]
    np.testing.assert_array_equal(o1, o2)
    assert all(np.array_equal(a[0], b[0]) and a[1] == b[1] for a, b in zip(traj1, traj2))
    env.reset(seed=0)
    flags = [env.step(5)[2:4] for _ in range(50)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10), st.floats(-15, 15))
def test_action_saturates(a, w0):
    env = VecAvatarEnv(EnvConfig(omega_a0=(w0, w0)), 1)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([a]))
    assert env.omega_a[0] == pytest.approx(np.clip(w0 + ACTIONS[a], -15, 15))
    assert obs[0, 2] == pytest.approx(env.omega_a[0], abs=1e-5)


def test_reward_and_observation_consistent():
    env = VecAvatarEnv(EnvConfig(n_humans=(2, 6), graphs=("ring", "complete")), 8)
    obs, info = env.reset(seed=1)
    _, r, _, _, info = env.step(np.zeros(8, int))
    assert np.allclose(r, info["r_tot"] ** 2)
    # padded humans do not count: r_net of b from its own humans only
    b = int(np.argmin(env.n_h))
    th = env.theta[b, : env.n_h[b]]
    assert info["r_net"][b] == pytest.approx(abs(np.exp(1j * th).mean()))
    q = np.exp(1j * (env.theta[b, -1] - th)).mean()
    assert env.last_xi[b, 0] == pytest.approx(np.angle(q), abs=1e-5)
    assert env.last_xi[b, 1] == pytest.approx(1 - abs(q), abs=1e-5)


def test_estimated_history_noise_drift_options_run():
    cfg = EnvConfig(n_humans=(3, 5), observation="estimated", position_amplitude=(0.5, 2.0),
                    position_noise_std=0.01, omega_jitter_std=(0.3, 0.3), omega_drift_std=(0.2, 0.2),
                    delay_seconds=(0.0, 0.3), history_length=3, history_stride=2, reward="r_net")
    env = VecAvatarEnv(cfg, 4)
    obs, _ = env.reset(seed=2)
    assert obs.shape == (4, 9) and obs.dtype == np.float32
    m0 = env.omega_mean.copy()
    for _ in range(100):
        obs, r, *_ = env.step(np.full(4, 5))
    assert np.all(np.isfinite(obs)) and np.all((r >= 0) & (r <= 1))
    assert not np.allclose(env.omega_mean, m0)  # drift moved the means


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="reward"):
        EnvConfig(reward="bogus")
    with pytest.raises(ValueError, match="graphs"):
        EnvConfig(graphs=("moebius",))
    with pytest.raises(ValueError, match="unknown env config"):
        EnvConfig.from_dict({"dtt": 0.1})
    env = VecAvatarEnv(EnvConfig(), 2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        env.step(np.array([0, 11]))


def test_perceived_rewards():
    # without delays r_tot2_perceived is exactly r_tot^2
    env = VecAvatarEnv(EnvConfig(reward="r_tot2_perceived", n_humans=(2, 5)), 4)
    env.reset(seed=0)
    for _ in range(20):
        _, r, _, _, info = env.step(np.full(4, 7))
    assert np.allclose(r, info["r_tot"] ** 2)
    # with a delay the humans perceive the avatar's phase of d steps ago
    cfg = EnvConfig(reward="r_tot2_perceived", n_humans=(3, 3), delay_seconds=(0.1, 0.1))
    env = VecAvatarEnv(cfg, 2)
    env.reset(seed=1)
    past = []
    for _ in range(30):
        _, r, *_ = env.step(np.full(2, 10))
        past.append(env.theta[:, -1].copy())
    z = (np.exp(1j * env.theta[:, :3]).sum(1) + np.exp(1j * past[-11])) / 4
    assert np.allclose(r, np.abs(z) ** 2)
