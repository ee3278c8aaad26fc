import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chronos_py.core import avatars, graphs, kuramoto, simulation, theorem
from chronos_py.core.angles import wrap


def _loop_rhs(theta, omega, K):
    n = len(theta)
    out = np.empty(n)
    for i in range(n):
        out[i] = omega[i] + sum(K[i, j] * np.sin(theta[j] - theta[i]) for j in range(n))
    return out


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5), st.integers(2, 7), st.integers(0, 2**31 - 1),
       st.sampled_from(kuramoto.NORMALIZATIONS))
def test_batched_step_equals_per_simulation_loop(B, n, seed, norm):
    rng = np.random.default_rng(seed)
    A = (rng.random((n, n)) < 0.5).astype(float)
    np.fill_diagonal(A, 0)
    K = kuramoto.coupling_matrix(A, 1.3, norm)
    theta = rng.uniform(-np.pi, np.pi, (B, n))
    omega = rng.uniform(2, 6, (B, n))
    batched = kuramoto.euler_step(theta, omega, K, 0.01)
    for b in range(B):
        ref = wrap(theta[b] + 0.01 * _loop_rhs(theta[b], omega[b], K))
        assert np.allclose(batched[b], ref, atol=1e-12)
    assert np.all(batched > -np.pi) and np.all(batched <= np.pi)


def test_batched_per_simulation_gains_match_shared_gains():
    rng = np.random.default_rng(1)
    K = kuramoto.coupling_matrix(graphs.ring(5), 2.0, "none")
    theta = rng.uniform(-np.pi, np.pi, (3, 5))
    a = kuramoto.coupling_term(theta, K)
    b = kuramoto.coupling_term(theta, np.broadcast_to(K, (3, 5, 5)).copy())
    assert np.allclose(a, b)


def test_coupling_normalizations():
    A = graphs.star(4)
    assert np.allclose(kuramoto.coupling_matrix(A, 2.0, "none"), 2 * A)
    assert np.allclose(kuramoto.coupling_matrix(A, 2.0, "group_size", group_size=8), A / 4)
    Kd = kuramoto.coupling_matrix(A, 2.0, "degree")
    assert np.allclose(Kd.sum(axis=1), 2.0)  # every node with neighbours gets c in total
    with pytest.raises(ValueError, match="normalization"):
        kuramoto.coupling_matrix(A, 1.0, "bogus")


def test_gaussian_frequencies_seeded_and_constant_when_std_zero():
    mean = np.array([[4.0, 5.0]])
    f = kuramoto.GaussianFrequencies(mean, 0.0)
    assert np.array_equal(f(0), mean) and np.array_equal(f(10), mean)
    g1 = kuramoto.GaussianFrequencies(mean, 0.3, np.random.default_rng(7))
    g2 = kuramoto.GaussianFrequencies(mean, 0.3, np.random.default_rng(7))
    x1, x2 = np.array([g1(k) for k in range(2000)]), np.array([g2(k) for k in range(2000)])
    assert np.array_equal(x1, x2)
    assert x1.std(axis=0).ravel() == pytest.approx([0.3, 0.3], rel=0.1)


def test_simulation_reaches_theorem1_locked_state():
    w1, w2, c = 4.6, 3.4, 0.5
    K = kuramoto.coupling_matrix(graphs.complete(3), c, "none")
    ctrl = avatars.FixedFrequencyController((w1 + w2) / 2)
    rng = np.random.default_rng(0)
    theta0 = rng.uniform(np.pi / 4, 3 * np.pi / 4, (4, 3))
    res = simulation.simulate_group(K, theta0, lambda k: np.array([[w1, w2]] * 4), 6000, 0.01,
                                    controller=ctrl, store=True, store_every=100)
    th = res.theta[-1]
    t12 = wrap(th[:, 0] - th[:, 1])
    t1a = wrap(th[:, 0] - th[:, 2])
    expected = theorem.locked_theta12(w1, w2, c)
    assert np.allclose(t12, expected, atol=1e-3)
    assert np.allclose(t1a, expected / 2, atol=1e-3)


def test_delayed_simulation_with_zero_delay_equals_undelayed():
    K = kuramoto.coupling_matrix(graphs.ring(5), 1.25, "group_size")
    theta0 = np.full((2, 5), np.pi / 2)
    om = np.array([[4.2, 4.3, 4.6, 2.9, 4.1]] * 2)
    a = simulation.simulate_group(K, theta0, lambda k: om, 500, 0.01)
    b = simulation.simulate_group(K, theta0, lambda k: om, 500, 0.01, delay_steps=np.zeros(5, int))
    assert np.allclose(a.mean_r_net, b.mean_r_net)
    c = simulation.simulate_group(K, theta0, lambda k: om, 500, 0.01, delay_steps=np.full(5, 20))
    assert not np.allclose(a.mean_r_net, c.mean_r_net)


def test_delay_line_reads_the_past():
    """Two oscillators, one-way: 0 sees 1 delayed by d steps. With omega_1 const, the coupling
    felt by 0 at step k must use theta_1(k - d)."""
    d, dt = 5, 0.01
    K = np.array([[0.0, 1.0], [0.0, 0.0]])
    theta0 = np.array([[0.0, 1.0]])
    om = np.array([[0.0, 2.0]])
    res = simulation.simulate_group(K, theta0, lambda k: om, 20, dt, delay_steps=np.array([d, 0]),
                                    store=True)
    th = res.theta[:, 0]
    k = 12
    expected = wrap(th[k, 0] + dt * np.sin(th[k - d, 1] - th[k, 0]))
    assert th[k + 1, 0] == pytest.approx(expected, abs=1e-6)  # float32 trig in the coupling


def test_per_batch_delays_equal_separate_runs():
    K = kuramoto.coupling_matrix(graphs.ring(4), 2.0, "none")
    om = np.array([[3.5, 4.0, 4.5, 5.0]])
    theta0 = np.array([[0.1, 0.5, 1.0, 2.0]])
    d = np.array([[0, 3, 5, 10], [8, 8, 8, 8]])
    both = simulation.simulate_group(K, np.repeat(theta0, 2, 0), lambda k: np.repeat(om, 2, 0), 300,
                                     0.01, delay_steps=d)
    for b in range(2):
        one = simulation.simulate_group(K, theta0, lambda k: om, 300, 0.01, delay_steps=d[b])
        assert one.mean_r_net[0] == pytest.approx(both.mean_r_net[b], abs=1e-12)
