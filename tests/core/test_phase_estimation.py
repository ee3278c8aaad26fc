import numpy as np
import pytest

from chronos_py.core import phase_estimation as pe
from chronos_py.core.angles import wrap


def _chirp(T_s=60.0, fs=40.0):
    """A 40 Hz signal with slowly varying frequency (0.55-0.75 Hz) and amplitude (2-4)."""
    t = np.arange(int(T_s * fs)) / fs
    omega = 2 * np.pi * (0.65 + 0.1 * np.sin(2 * np.pi * t / 40.0))
    phase = np.cumsum(omega) / fs
    amp = 3.0 + 1.0 * np.sin(2 * np.pi * t / 25.0)
    return t, amp * np.cos(phase), wrap(phase)


def test_algorithm1_tracks_true_phase_and_hilbert():
    t, x, true_phase = _chirp()
    theta, a_pos, a_neg = pe.estimate_phases(x, 1 / 40.0)
    hil = pe.hilbert_phase(x)
    settle = 80  # first two seconds: amplitudes start at 1
    core = slice(settle, len(t) - 80)  # Hilbert has edge effects at both ends
    err_true = np.abs(wrap(theta[core, 0] - true_phase[core]))
    err_hil = np.abs(wrap(theta[core, 0] - hil[core]))
    # Measured on this signal: mean |error| 0.030 rad vs truth (p95 0.064), 0.030 rad vs Hilbert.
    assert err_true.mean() < 0.08 and np.percentile(err_true, 95) < 0.2
    assert err_hil.mean() < 0.1
    # amplitudes follow the envelope (2..4)
    assert 1.8 < a_pos[settle:].min() and a_pos[settle:].max() < 4.2


def test_streaming_equals_batch_and_vectorized_over_participants():
    _, x, _ = _chirp(10.0)
    X = np.stack([x, 0.5 * x, -x], axis=1)
    theta, _, _ = pe.estimate_phases(X, 0.025)
    state = pe.init_state(3)
    for k in range(len(x)):
        state = pe.estimator_step(state, X[k], 0.025)
        assert np.allclose(state.theta, theta[k])
    single, _, _ = pe.estimate_phases(x, 0.025)
    assert np.allclose(single[:, 0], theta[:, 0])


def test_missing_and_nan_samples_keep_state():
    state = pe.init_state(2)
    state = pe.estimator_step(state, np.array([1.0, 1.0]), 0.025)
    state = pe.estimator_step(state, np.array([0.9, 0.9]), 0.025)
    before = state
    after = pe.estimator_step(state, np.array([np.nan, 0.8]), 0.025)
    assert after.theta[0] == before.theta[0] and after.n_samples[0] == before.n_samples[0]
    assert after.n_samples[1] == before.n_samples[1] + 1


def test_amplitude_floor():
    params = pe.PhaseEstimatorParams(amplitude_floor=0.2)
    x = 0.01 * np.cos(np.arange(400) * 2 * np.pi / 60)
    _, a_pos, a_neg = pe.estimate_phases(x, 0.025, params)
    assert a_pos.min() >= 0.2 and a_neg.min() >= 0.2


def test_centring_removes_offset():
    t, x, true_phase = _chirp(60.0)
    params = pe.PhaseEstimatorParams(centre_time_constant_s=3.0)
    theta, _, _ = pe.estimate_phases(x + 2.5, 1 / 40.0, params)
    core = slice(800, None)
    assert np.abs(wrap(theta[core, 0] - true_phase[core])).mean() < 0.2


def test_phase_to_position_half_cycles():
    assert pe.phase_to_position(0.0, 3.0, 2.0) == pytest.approx(3.0)
    assert pe.phase_to_position(np.pi, 3.0, 2.0) == pytest.approx(-2.0)
    assert pe.phase_to_position(np.pi / 2, 3.0, 2.0) == pytest.approx(0.0, abs=1e-12)
    assert pe.phase_to_position(0.0, 9.0, 9.0, limit=5.0) == 5.0
    assert pe.averaged_amplitudes(np.array([1.0, 3.0]), np.array([2.0, 4.0])) == (2.0, 3.0)
