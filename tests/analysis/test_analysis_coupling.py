"""Coupling estimation recovers a known c from simulated groups (docs/model.md §10)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from chronos_py.analysis.coupling import CouplingSegment, estimate_coupling
from chronos_py.core.graphs import ring, solo
from chronos_py.core.kuramoto import GaussianFrequencies, coupling_matrix
from chronos_py.core.phase_estimation import hilbert_phase
from chronos_py.core.simulation import simulate_group

OMEGA = np.array([3.0, 3.6, 4.2, 4.8, 5.4])
SIM_DT, EVERY = 0.005, 5  # simulate at 200 Hz, sample at 40 Hz as the server does


def _session(c_true, jitter, seed, n_trials=3, duration_s=30.0, normalization="none"):
    """Solo and ring trials of 5 simulated humans: list of (theta (T, 5), G) at 40 Hz."""
    rng = np.random.default_rng(seed)
    n = len(OMEGA)
    out = []
    for A in (solo(n), ring(n)):
        K = coupling_matrix(A, c_true, normalization)
        th0 = rng.uniform(-np.pi, np.pi, (n_trials, n))
        freqs = GaussianFrequencies(np.tile(OMEGA, (n_trials, 1)), jitter, rng)
        res = simulate_group(K, th0, freqs, int(duration_s / SIM_DT), SIM_DT, store=True,
                             store_every=EVERY)
        G = coupling_matrix(A, 1.0, normalization)
        out += [(res.theta[:, b, :], G) for b in range(n_trials)]
    return out


def _segments(trials, phase_fn=lambda th: th):
    ids = [f"p{i}" for i in range(len(OMEGA))]
    return [CouplingSegment(phase_fn(th), G, ids, np.ones(len(ids), bool), SIM_DT * EVERY)
            for th, G in trials]


@pytest.fixture(scope="module")
def trials():
    return _session(c_true=1.2, jitter=0.5, seed=3)


def test_recovers_c_omega_and_jitter_from_true_phases(trials):
    est = estimate_coupling(_segments(trials), window_s=0.5, sim_dt=SIM_DT)
    assert est.identifiable
    assert est.c == pytest.approx(1.2, rel=0.02)
    assert [est.omega[f"p{i}"] for i in range(5)] == pytest.approx(OMEGA.tolist(), abs=0.03)
    assert est.jitter_std == pytest.approx(0.5, rel=0.15)


def test_recovers_c_from_hilbert_phases_of_noisy_asymmetric_positions(trials):
    rng = np.random.default_rng(7)

    def positions_then_hilbert(th):
        a_pos, a_neg = rng.uniform(0.6, 1.0, th.shape[1]), rng.uniform(0.6, 1.0, th.shape[1])
        x = np.where(np.abs(th) <= np.pi / 2, a_pos, a_neg) * np.cos(th)
        x = x + 0.02 * rng.standard_normal(th.shape)
        return hilbert_phase(x)

    est = estimate_coupling(_segments(trials, positions_then_hilbert), window_s=0.5, sim_dt=SIM_DT)
    assert est.c == pytest.approx(1.2, rel=0.08)
    assert est.c_stderr < 0.1


def test_zero_coupling_is_recovered_as_zero():
    est = estimate_coupling(_segments(_session(0.0, 0.5, seed=4, n_trials=2, duration_s=20.0)),
                            sim_dt=SIM_DT)
    assert abs(est.c) < 4 * est.c_stderr + 0.02


def test_group_size_normalization_is_on_the_simulation_scale():
    trials = _session(2.5, 0.3, seed=5, n_trials=2, duration_s=20.0, normalization="group_size")
    est = estimate_coupling(_segments(trials), sim_dt=SIM_DT)
    assert est.c == pytest.approx(2.5, rel=0.03)


def test_solo_only_is_not_identifiable_and_bad_input_is_named():
    solo_trials = [t for t in _session(1.0, 0.3, seed=6, n_trials=1, duration_s=5.0)
                   if not t[1].any()]
    est = estimate_coupling(_segments(solo_trials), sim_dt=SIM_DT)
    assert not est.identifiable and np.isnan(est.c) and est.notes
    bad = CouplingSegment(np.zeros((50, 2)), np.zeros((3, 3)), ["a", "b"], np.ones(2, bool), 0.025,
                          label="trial 7")
    with pytest.raises(ValueError, match="trial 7"):
        estimate_coupling([bad])
    with pytest.raises(ValueError):
        estimate_coupling([])


def test_perception_lag_is_found_and_removes_the_bias():
    from chronos_py.analysis.coupling import estimate_coupling_and_lag

    rng = np.random.default_rng(8)
    n, c_true, delay_s = len(OMEGA), 1.2, 0.15
    trials = []
    for A in (solo(n), ring(n)):
        K = coupling_matrix(A, c_true, "none")
        res = simulate_group(K, rng.uniform(-np.pi, np.pi, (2, n)),
                             GaussianFrequencies(np.tile(OMEGA, (2, 1)), 0.5, rng), int(30 / SIM_DT),
                             SIM_DT, delay_steps=np.full(n, int(round(delay_s / SIM_DT))), store=True,
                             store_every=EVERY)
        trials += [(res.theta[:, b, :], coupling_matrix(A, 1.0, "none")) for b in range(2)]
    segs = _segments(trials)
    lags = [k * 0.025 for k in range(13)]
    est, scan = estimate_coupling_and_lag(segs, lags, sim_dt=SIM_DT)
    assert est.lag_s == pytest.approx(delay_s, abs=0.026)
    assert est.c == pytest.approx(c_true, rel=0.05)
    assert scan[0.0][0] < 0.95 * c_true  # ignoring the lag biases c low


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(shift=st.floats(-np.pi, np.pi), turns=st.lists(st.integers(-3, 3), min_size=5, max_size=5))
def test_estimate_is_invariant_to_a_global_phase_shift_and_wrapping(trials, shift, turns):
    base = estimate_coupling(_segments(trials[::2]), sim_dt=SIM_DT)
    moved = [(th + shift + 2 * np.pi * np.array(turns), G) for th, G in trials[::2]]
    est = estimate_coupling(_segments(moved, lambda th: np.angle(np.exp(1j * th))), sim_dt=SIM_DT)
    assert est.c == pytest.approx(base.c, rel=1e-9, abs=1e-12)
    assert est.omega == pytest.approx(base.omega, rel=1e-9)
