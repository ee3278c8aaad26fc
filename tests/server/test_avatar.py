import logging

import numpy as np
import pytest

from chronos_py.core.angles import wrap
from chronos_py.core.avatars import CAController, mlp_q_function
from chronos_py.server.avatar import AvatarHost, integration_note
from chronos_py.server.trial import AvatarSpec


def _q_fn(seed=0):
    rng = np.random.default_rng(seed)
    return mlp_q_function([(rng.normal(size=(16, 3)), rng.normal(size=16)),
                           (rng.normal(size=(11, 16)), rng.normal(size=11))])


def test_fixed_avatar_integrates_at_the_tick_and_maps_position():
    host = AvatarHost(AvatarSpec(kind="fixed", fixed_omega=4.0, initial_theta=0.0), 0.025, 3)
    amp_p, amp_n = np.array([2.0, 2.0, 2.0]), np.array([1.0, 1.0, 1.0])
    obs = np.zeros(3, bool)
    for k in range(10):
        st = host.step(np.zeros(3), obs, amp_p, amp_n, np.ones(3, bool))
        assert st.substeps == 1
    assert st.theta == pytest.approx(float(wrap(4.0 * 0.25)))
    assert st.x == pytest.approx(2.0 * np.cos(1.0))  # theta in [-pi/2, pi/2]: the x > 0 amplitude


def test_coupling_pulls_the_avatar_to_its_neighbours():
    spec = AvatarSpec(kind="fixed", fixed_omega=0.0, initial_theta=0.0, coupling=2.0)
    host = AvatarHost(spec, 0.025, 2)
    for _ in range(400):
        st = host.step(np.array([1.0, 1.0]), np.ones(2, bool), np.ones(2), np.ones(2), np.ones(2, bool))
    assert st.theta == pytest.approx(1.0, abs=1e-3)


def test_ca_substeps_at_policy_dt_average_2_5_per_tick(caplog):
    ctrl = CAController(_q_fn())
    with caplog.at_level(logging.INFO):
        host = AvatarHost(AvatarSpec(kind="ca", policy="p"), 0.025, 5, controller=ctrl, policy_dt=0.01)
    assert not caplog.records  # nothing to warn about: the session prints the note once
    assert "2.5 of its steps per update" in integration_note(0.01, 0.025, "policy")
    th = np.linspace(-1, 1, 5)
    total = 0
    for k in range(40):
        st = host.step(wrap(th + 4.0 * 0.025 * k), np.ones(5, bool), np.ones(5) * 3, np.ones(5) * 2,
                       np.ones(5, bool))
        total += st.substeps
        assert st.substeps in (2, 3)
        assert st.q_values is not None and len(st.q_values) == 11 and st.action is not None
        assert -15 <= st.omega <= 15
    assert total == 100  # one second at 0.01 s


def test_ca_tick_integration_note_says_it_differs_from_training():
    host = AvatarHost(AvatarSpec(kind="ca", policy="p"), 0.025, 5, controller=CAController(_q_fn()),
                      policy_dt=0.01, integration="tick")
    assert host.step_dt == 0.025
    note = integration_note(0.01, 0.025, "tick", "the avatar's policy p.pt")
    assert "trained with 10 ms steps" in note and "one 25 ms step" in note
    assert "differently from its training" in note
    assert integration_note(0.025, 0.025, "tick") is None and integration_note(None, 0.025, "policy") is None


def test_ca_same_as_core_controller_with_one_substep():
    """At the tick (dt = policy dt) the host's omega sequence equals the core CA on the same input."""
    q = _q_fn(3)
    host = AvatarHost(AvatarSpec(kind="ca", policy="p", initial_theta=0.5, coupling=0.0), 0.025, 2,
                      controller=CAController(q), policy_dt=0.025)
    ref = CAController(q)
    ref.reset(1)
    theta_a = 0.5
    for k in range(30):
        th = np.array([0.1 * k, -0.2 * k])
        st = host.step(th, np.ones(2, bool), np.ones(2), np.ones(2), np.ones(2, bool))
        w = ref.step(np.append(th, theta_a)[None], np.array([True, True, False]), 0.025)[0]
        theta_a = float(wrap(theta_a + 0.025 * w))
        assert st.omega == pytest.approx(w) and st.theta == pytest.approx(theta_a)
