"""EstimatedObservation: the avatar sees Algorithm 1's tick-rate estimates, as on the server."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from chronos_py.core.angles import wrap
from chronos_py.core.observation import EstimatedObservation, extrapolate, tick_velocity
from chronos_py.core.phase_estimation import estimator_step, init_state, phase_to_position


class Recorder:
    """A controller that records what it is shown and outputs a constant omega."""

    capabilities = frozenset()

    def __init__(self):
        self.omega_a = np.zeros(1)

    def reset(self, batch):
        self.omega_a = np.zeros(batch)
        self.seen = []

    def step(self, theta, observed, dt):
        self.seen.append(np.array(theta, copy=True))
        return self.omega_a


def _run(obs, omegas, steps, dt=0.01, avatar_phase=0.3):
    B, n = omegas.shape
    obs.reset(B)
    true = []
    for k in range(steps):
        th = np.concatenate([wrap(omegas * k * dt), np.full((B, 1), avatar_phase)], axis=1)
        obs.step(th, np.ones(n + 1, bool), dt)
        true.append(th)
    return np.array(obs.inner.seen), np.array(true)


def test_noise_free_estimates_track_the_phases_and_the_avatar_is_exact():
    omegas = np.array([[4.0, 4.5, 3.0]])
    obs = EstimatedObservation(Recorder(), np.full((1, 3), 3.0), np.full((1, 3), 2.6), 0.0,
                               np.random.default_rng(0))
    seen, true = _run(obs, omegas, 2000)
    assert np.all(seen[:, :, -1] == 0.3)  # the avatar's own phase is passed through
    err = wrap(seen[500:, 0, :3] - true[500:, 0, :3])
    assert abs(err.mean()) < 0.05 and np.sqrt((err ** 2).mean()) < 0.25  # rad, after warm-up


def test_one_estimator_step_per_tick_extrapolated_inside_it():
    """The humans' phases the controller sees are the server's: one Algorithm 1 estimate per 25 ms
    tick on the positions, then that estimate moved on with its tick-to-tick velocity."""
    amp = np.full((1, 2), 3.0)
    omegas = np.array([[4.0, 5.0]])
    obs = EstimatedObservation(Recorder(), amp, amp, 0.0, np.random.default_rng(0))
    seen, true = _run(obs, omegas, 400)
    # reproduce by hand: ticks at t = 0, 0.025, ... (steps 0, 2.5, 5 -> the step whose time reaches it)
    est, held, vel = init_state(2), None, None
    t_tick = -np.inf
    for k in range(400):
        t = k * 0.01
        if t + 1e-9 >= t_tick + 0.025 or k == 0:
            t_tick = 0.0 if k == 0 else t_tick + 0.025
            est = estimator_step(est, phase_to_position(true[k, 0, :2], 3.0, 3.0), 0.025)
            vel = np.zeros(2) if held is None else wrap(est.theta - held) / 0.025
            held = est.theta.copy()
        want = wrap(held + vel * (t - t_tick))
        np.testing.assert_allclose(wrap(seen[k, 0, :2] - want), 0.0, atol=1e-9)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), noise=st.floats(0.01, 0.2))
def test_rows_of_one_group_see_the_same_noise_and_runs_repeat(seed, noise):
    """Candidates evaluated on the same group (rows sharing group_of_row) get the same estimates:
    common random numbers; the same seed gives the same run."""
    amp = np.array([[3.0, 2.8], [2.6, 3.1]])
    omegas = np.array([[4.0, 4.4], [3.0, 5.0], [4.0, 4.4], [3.0, 5.0]])  # rows 0, 2 = group 0

    def run():
        o = EstimatedObservation(Recorder(), amp, amp[::-1], np.array([noise, 2 * noise]),
                                 np.random.default_rng(seed), group_of_row=[0, 1, 0, 1])
        return _run(o, omegas, 60)[0]

    a, b = run(), run()
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[:, 0], a[:, 2])
    assert not np.allclose(a[:, 0], a[:, 1])


angles = st.floats(-50.0, 50.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(prev=st.lists(angles, min_size=1, max_size=6), step=st.floats(-3.0, 3.0), tick_s=st.floats(0.005, 0.1),
       frac=st.floats(0.0, 1.0))
def test_extrapolating_the_tick_velocity_goes_from_one_estimate_to_the_next(prev, step, tick_s, frac):
    prev = np.array(prev)
    now = prev + step  # less than pi apart: the velocity is the short way round
    vel = tick_velocity(prev, now, tick_s)
    assert np.allclose(vel, step / tick_s, rtol=1e-9, atol=1e-6)
    mid = extrapolate(prev, vel, frac * tick_s)  # frac of the way, wrapped to (-pi, pi]
    assert np.all((mid > -np.pi) & (mid <= np.pi))
    assert np.allclose(np.cos(mid - (prev + frac * step)), 1.0, atol=1e-9)
    assert np.array_equal(tick_velocity(None, now, tick_s), np.zeros_like(now))
