import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from chronos_py.core.angles import wrap
from chronos_py.core.order import (group_sync_index, order_parameter, r_net, r_tot)

finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
phases = arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(1, 9)), elements=finite)


@given(arrays(np.float64, st.integers(1, 50), elements=finite))
def test_wrap_range_and_equivalence(x):
    w = wrap(x)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    # same point on the circle
    assert np.allclose(np.exp(1j * w), np.exp(1j * x), atol=1e-8)


def test_wrap_edges():
    assert wrap(np.pi) == pytest.approx(np.pi)
    assert wrap(-np.pi) == pytest.approx(np.pi)
    assert wrap(3 * np.pi) == pytest.approx(np.pi)
    assert wrap(0.0) == 0.0


@given(phases)
def test_order_parameter_in_unit_interval(theta):
    r = order_parameter(theta)
    assert r.shape == theta.shape[:-1]
    assert np.all(r >= 0) and np.all(r <= 1)


@given(phases, st.floats(-10, 10, allow_nan=False))
def test_order_parameter_invariant_under_global_shift(theta, shift):
    assert np.allclose(order_parameter(theta), order_parameter(theta + shift), atol=1e-9)


@given(st.floats(-100, 100, allow_nan=False), st.integers(1, 12))
def test_identical_phases_give_one(phase, n):
    assert order_parameter(np.full(n, phase)) == pytest.approx(1.0)


def test_antipodal_and_splay_give_zero():
    assert order_parameter(np.array([0.0, np.pi])) == pytest.approx(0.0, abs=1e-12)
    n = 7
    assert order_parameter(2 * np.pi * np.arange(n) / n) == pytest.approx(0.0, abs=1e-12)


def test_r_net_excludes_avatar():
    theta = np.array([0.3, 0.3, 0.3, 0.3 + np.pi])  # avatar opposite
    assert r_net(theta) == pytest.approx(1.0)
    assert r_tot(theta) == pytest.approx(0.5)


def test_rho_analytic_frequency_locked_with_constant_offsets():
    """Constant frequency, constant phase offsets: every Delta phi is 0, rho = 1 exactly."""
    dt, T = 0.01, 2000
    t = np.arange(T) * dt
    offsets = np.array([0.0, 0.7, -1.1, 2.0])
    theta = wrap(4.0 * t[:, None] + offsets)
    rho = group_sync_index(theta, dt, window_s=5.0)
    assert rho.shape == (T - 500 + 1,)
    assert np.allclose(rho, 1.0, atol=1e-9)


def test_rho_analytic_two_frequencies():
    """Two oscillators at w and -w around a common mean: phi_i = +/- w t, windowed mean of
    e^{i w t} over T_w has argument w (t - T_w/2), so Delta phi = +/- w T_w / 2 and
    rho = |cos(w T_w / 2)| (with the windowed mean taken over W samples ending at t)."""
    dt, T, w, Tw = 0.001, 7000, 0.2, 5.0  # w t < pi/2: psi stays 0
    t = np.arange(T) * dt
    theta = np.stack([w * t, -w * t], axis=-1)
    rho = group_sync_index(theta, dt, window_s=Tw)
    W = int(round(Tw / dt))
    expected = abs(np.cos(w * (W - 1) * dt / 2))
    assert np.allclose(rho, expected, atol=1e-6)


def test_rho_window_too_long_is_an_error():
    with pytest.raises(ValueError, match="window"):
        group_sync_index(np.zeros((10, 3)), 0.01, window_s=1.0)
