"""Every core avatar controller implements AvatarController with the capabilities it declares."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chronos_py.core import graphs, kuramoto
from chronos_py.core.avatars import (OMEGA_BOUNDS, CAController, FixedFrequencyController,
                                     NaiveController, mlp_q_function)
from chronos_py.core.controller import (AvatarController, Capability, check_controller, supports)
from chronos_py.core.lead import LeadParams, LeadSeekingController
from chronos_py.core.observation import EstimatedObservation
from chronos_py.core.planner import PlanningController, PlanParams
from chronos_py.core.simulation import simulate_group

_rng = np.random.default_rng(7)
_W = [(_rng.normal(size=(16, 3)), _rng.normal(size=16)), (_rng.normal(size=(11, 16)), _rng.normal(size=11))]

FACTORIES = {
    "fixed": lambda: FixedFrequencyController(3.0),
    "naive": lambda: NaiveController(),
    "ca": lambda: CAController(mlp_q_function(_W)),
    "lead": lambda: LeadSeekingController(LeadParams(warmup_s=0.05, response_time_s=0.5)),
    "lead_sync": lambda: LeadSeekingController(LeadParams(sync_gate=1.0, warmup_s=0.05)),
    "planner": lambda: PlanningController(PlanParams(warmup_s=0.0)),
}

EXPECTED = {
    "fixed": {Capability.ROW_MASKS},
    "naive": {Capability.ROW_MASKS},
    "ca": {Capability.ROW_MASKS, Capability.FEATURES, Capability.Q_VALUES},
    "lead": {Capability.CONTINUE, Capability.ROW_MASKS, Capability.FEATURES},
    "lead_sync": {Capability.CONTINUE, Capability.ROW_MASKS, Capability.FEATURES},
    "planner": {Capability.COUPLING, Capability.CONTINUE, Capability.FEATURES},
}


def _coupling(B, n_h):
    K = kuramoto.coupling_matrix(graphs.with_avatar(graphs.ring(n_h)), 0.5, "none")
    return np.broadcast_to(K, (B,) + K.shape).copy()


def _run(ctrl, theta0, masks, steps, dt=0.01, omega=4.0):
    """Step ``ctrl`` on phases advancing at ``omega`` plus a row-dependent offset; the outputs (steps, B)."""
    B = theta0.shape[0]
    ctrl.reset(B)
    if supports(ctrl, Capability.COUPLING):
        ctrl.bind_coupling(_coupling(B, theta0.shape[1] - 1))
    out = []
    th = theta0.copy()
    for k in range(steps):
        out.append(np.array(ctrl.step(th, masks, dt), copy=True))
        th = th + dt * (omega + 0.3 * np.arange(th.shape[1]))
        th = np.angle(np.exp(1j * th))
    return np.array(out)


@pytest.mark.parametrize("name", FACTORIES)
def test_declares_its_capabilities_and_has_their_members(name):
    ctrl = check_controller(FACTORIES[name]())
    assert isinstance(ctrl, AvatarController)
    assert ctrl.capabilities == frozenset(EXPECTED[name])


@pytest.mark.parametrize("name", FACTORIES)
@settings(max_examples=8, deadline=None)
@given(B=st.integers(1, 4), n_h=st.integers(2, 6), seed=st.integers(0, 2**16))
def test_reset_and_step_follow_the_protocol(name, B, n_h, seed):
    rng = np.random.default_rng(seed)
    ctrl = FACTORIES[name]()
    theta0 = rng.uniform(-np.pi, np.pi, (B, n_h + 1))
    mask = np.r_[np.ones(n_h, bool), False]
    ctrl.reset(B)
    assert ctrl.omega_a.shape == (B,)
    out = _run(ctrl, theta0, mask, 12)
    assert out.shape == (12, B) and np.all(np.isfinite(out))
    assert np.all(out >= OMEGA_BOUNDS[0]) and np.all(out <= OMEGA_BOUNDS[1])
    np.testing.assert_array_equal(ctrl.omega_a, out[-1])  # omega_a is what step returned
    if supports(ctrl, Capability.FEATURES):
        assert ctrl.last_xi.shape[0] == B and np.all(np.isfinite(ctrl.last_xi))
    if supports(ctrl, Capability.Q_VALUES):
        assert ctrl.last_q.shape == (B, len(ctrl.actions))
        assert np.all((0 <= ctrl.last_action) & (ctrl.last_action < len(ctrl.actions)))
        np.testing.assert_array_equal(ctrl.last_action, np.argmax(ctrl.last_q, axis=1))


@pytest.mark.parametrize("name", [n for n in FACTORIES if Capability.ROW_MASKS in EXPECTED[n]])
@settings(max_examples=6, deadline=None)
@given(n_h=st.integers(2, 6), seed=st.integers(0, 2**16))
def test_row_masks_step_every_row_as_it_would_alone(name, n_h, seed):
    """ROW_MASKS: a batch with one mask per row gives each row what a run of that row alone gives."""
    rng = np.random.default_rng(seed)
    B = 3
    theta0 = rng.uniform(-np.pi, np.pi, (B, n_h + 1))
    masks = rng.uniform(size=(B, n_h + 1)) < 0.6
    masks[:, -1] = False
    masks[0, :n_h] = True  # one row that sees everyone, one that may see nobody
    masks[1, :n_h] = False
    together = _run(FACTORIES[name](), theta0, masks, 30)
    for b in range(B):
        alone = _run(FACTORIES[name](), theta0[b:b + 1], masks[b], 30)
        np.testing.assert_allclose(together[:, b], alone[:, 0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", [n for n in FACTORIES if Capability.CONTINUE in EXPECTED[n]])
def test_continue_from_starts_where_the_previous_controller_left(name):
    theta0 = np.random.default_rng(1).uniform(-np.pi, np.pi, (2, 5))
    mask = np.r_[np.ones(4, bool), False]
    first = FACTORIES[name]()
    _run(first, theta0, mask, 40)
    second = FACTORIES[name]()
    second.continue_from(first)
    fresh = FACTORIES[name]()
    # the carried state survives the reset every run starts with (same batch size)
    second.reset(2)
    fresh.reset(2)
    carried = "t" if isinstance(first, LeadSeekingController) else "_k"  # its clock: the dither and plan schedule
    assert np.all(np.asarray(getattr(second, carried)) == np.asarray(getattr(first, carried)))
    assert not np.all(np.asarray(getattr(fresh, carried)) == np.asarray(getattr(first, carried)))


def test_planner_without_its_coupling_capability_used_says_so():
    ctrl = PlanningController(PlanParams(warmup_s=0.0))
    ctrl.reset(1)
    th = np.zeros((1, 5))
    with pytest.raises(ValueError, match="bind_coupling"):
        for _ in range(400):
            ctrl.step(th, np.r_[np.ones(4, bool), False], 0.01)


@pytest.mark.parametrize("name", FACTORIES)
def test_estimated_observation_declares_coupling_exactly_when_its_inner_does(name):
    inner = FACTORIES[name]()
    wrapped = check_controller(EstimatedObservation(inner, np.ones((1, 4)), np.ones((1, 4)), 0.0,
                                                    np.random.default_rng(0)))
    assert wrapped.capabilities == inner.capabilities & {Capability.COUPLING}


def test_simulate_group_binds_the_coupling_of_a_controller_that_declares_it():
    bound = []

    class Probe(FixedFrequencyController):
        capabilities = frozenset({Capability.COUPLING})

        def bind_coupling(self, K):
            bound.append(np.array(K))

    class Silent(FixedFrequencyController):
        capabilities = frozenset()

        def bind_coupling(self, K):  # present but not declared: never called
            bound.append(None)

    K = _coupling(1, 4)[0]
    for cls in (Probe, Silent):
        simulate_group(K, np.zeros((1, 5)), lambda k: np.full((1, 4), 4.0), 2, 0.01, controller=cls(4.0))
    assert len(bound) == 1 and np.array_equal(bound[0], K)


def test_check_controller_names_what_is_missing():
    class NoCaps:
        omega_a = np.zeros(1)

        def reset(self, batch):
            pass

        def step(self, theta, observed, dt):
            return self.omega_a

    with pytest.raises(TypeError, match="NoCaps is not an AvatarController: lacks capabilities"):
        check_controller(NoCaps())

    class Liar(FixedFrequencyController):
        capabilities = frozenset({Capability.CONTINUE})

    with pytest.raises(TypeError, match="Liar declares continue but lacks continue_from"):
        check_controller(Liar(1.0))
