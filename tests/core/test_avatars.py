import numpy as np
import pytest

from chronos_py.core import avatars, graphs, kuramoto, simulation


def test_actions_and_saturation():
    assert avatars.ACTIONS.tolist() == [-0.5, -0.4, -0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert avatars.apply_action(np.array([14.8, -14.9]), np.array([0.5, -0.5])).tolist() == [15.0, -15.0]


def test_ca_observation():
    th_a = np.array([0.5])
    others = np.array([[0.5, 0.5, 3.0]])
    xi = avatars.ca_observation(th_a, others, np.array([True, True, False]), np.array([4.0]))
    assert xi.dtype == np.float32 and xi.shape == (1, 3)
    assert xi[0].tolist() == pytest.approx([0.0, 0.0, 4.0], abs=1e-6)
    xi2 = avatars.ca_observation(np.array([0.0]), np.array([[-0.3]]), np.array([True]), np.array([1.0]))
    assert xi2[0, 0] == pytest.approx(0.3, abs=1e-6)  # arg q_a = theta_a - theta_j


def test_ca_controller_greedy_and_first_on_ties():
    q = lambda xi: np.tile(np.arange(11.0), (len(xi), 1))  # noqa: E731 - always +0.5
    ctrl = avatars.CAController(q)
    ctrl.reset(2)
    theta = np.zeros((2, 3))
    for _ in range(3):
        om = ctrl.step(theta, np.array([True, True, False]), 0.01)
    assert om.tolist() == pytest.approx([1.5, 1.5])
    ties = avatars.greedy_actions(np.zeros((1, 11)))
    assert ties.tolist() == [0]


def test_naive_controller_tracks_mean_velocity():
    ctrl = avatars.NaiveController()
    ctrl.reset(1)
    dt = 0.025
    assert ctrl.coefficient(dt) == pytest.approx(0.25)
    for k in range(50):
        theta = np.array([[4.0 * k * dt, 5.0 * k * dt, 0.0]])
        om = ctrl.step(np.angle(np.exp(1j * theta)), np.array([True, True, False]), dt)
    assert om[0] == pytest.approx(4.5, abs=1e-6)


def test_mlp_q_function_matches_manual():
    rng = np.random.default_rng(0)
    W1, b1, W2, b2 = rng.normal(size=(4, 3)), rng.normal(size=4), rng.normal(size=(2, 4)), rng.normal(size=2)
    q = avatars.mlp_q_function([(W1, b1), (W2, b2)])
    x = rng.normal(size=(5, 3))
    assert np.allclose(q(x), np.maximum(x @ W1.T + b1, 0) @ W2.T + b2)


def test_fixed_avatar_at_mean_frequency_improves_group1_sync():
    """Alderisio group 1, ring, c/N: an avatar connected to all at the group's mean raises r_net."""
    om = np.array([4.2568, 4.3143, 4.6691, 4.2951, 4.3623, 2.9433, 4.2184])
    A = graphs.ring(7)
    K0 = kuramoto.coupling_matrix(A, 1.25, "group_size", group_size=7)
    K1 = kuramoto.coupling_matrix(graphs.with_avatar(A), 1.25, "group_size", group_size=7)
    f = lambda k: om[None]  # noqa: E731
    base = simulation.simulate_group(K0, np.full((1, 7), np.pi / 2), f, 10000, 0.01)
    fixed = simulation.simulate_group(K1, np.full((1, 8), np.pi / 2), f, 10000, 0.01,
                                      controller=avatars.FixedFrequencyController(om.mean()))
    assert fixed.mean_r_net[0] > base.mean_r_net[0] + 0.05


def test_default_observation_mask_with_one_gain_matrix_per_group():
    """K (B, n, n): the avatar observes, per group, the humans it is coupled to."""
    A = graphs.ring(4)
    K = np.stack([kuramoto.coupling_matrix(graphs.with_avatar(A, att), 1.0) for att in ([0], [1, 2])])
    seen = []

    class Probe(avatars.FixedFrequencyController):
        def step(self, theta, observed, dt):
            seen.append(np.array(observed))
            return super().step(theta, observed, dt)

    simulation.simulate_group(K, np.zeros((2, 5)), lambda k: np.full((2, 4), 4.0), 1, 0.01,
                              controller=Probe(4.0))
    assert seen[0].tolist() == [[True, False, False, False, False], [False, True, True, False, False]]
