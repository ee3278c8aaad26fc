"""Avatar controllers with one observation mask per group (B, n) equal per-group runs."""

import numpy as np

from chronos_py.core.avatars import CAController, NaiveController, mlp_q_function
from chronos_py.core.graphs import ring, with_avatar
from chronos_py.core.kuramoto import GaussianFrequencies, coupling_matrix
from chronos_py.core.simulation import simulate_group


def _q():
    rng = np.random.default_rng(0)
    return mlp_q_function([(rng.normal(size=(16, 3)), rng.normal(size=16)),
                           (rng.normal(size=(11, 16)), rng.normal(size=11))])


def test_per_group_masks_match_separate_runs():
    n = 4
    attaches = [(0,), (1, 2), (0, 1, 2, 3), ()]
    Ks = np.stack([coupling_matrix(with_avatar(ring(n), a), 0.5) for a in attaches])
    masks = np.stack([np.r_[np.isin(np.arange(n), a), False] for a in attaches])
    means = np.array([[3.8, 4.0, 4.3, 4.6]] * len(attaches))
    theta0 = np.full((len(attaches), n + 1), np.pi / 2)
    for make in (lambda: CAController(_q()), lambda: NaiveController()):
        batch = simulate_group(Ks, theta0, GaussianFrequencies(means), 300, 0.01, make(),
                               avatar_observes=masks, store=True)
        for b in range(len(attaches)):
            one = simulate_group(Ks[b], theta0[b:b + 1], GaussianFrequencies(means[b:b + 1]), 300,
                                 0.01, make(), avatar_observes=masks[b], store=True)
            np.testing.assert_allclose(batch.omega_a[:, b], one.omega_a[:, 0], atol=1e-9)
            np.testing.assert_allclose(batch.mean_r_net[b], one.mean_r_net[0], atol=1e-9)
        assert np.all(batch.omega_a[:, -1] == 0.0)  # observing nobody: holds its initial frequency
