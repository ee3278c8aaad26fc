"""load_policy(path).make_controller() is an AvatarController for every shipped policy and every
kind (real TorchScript files loaded back), its capabilities declared and working; the studies'
and the server's wrappers keep the interface."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import chronos_py.policy as policy_pkg
from chronos_py import resources
from chronos_py.core import graphs, kuramoto
from chronos_py.core.controller import AvatarController, Capability, check_controller, supports
from chronos_py.core.planner import PlanParams
from chronos_py.policy import load_policy
from chronos_py.policy.export import build_metadata, lead_law_module, save_policy
from chronos_py.policy.kinds import KIND_DQN_LEAD, KIND_PAPER, KIND_PLAN, SHIPPED_KINDS, is_law_kind
from chronos_py.policy.lead_dqn import LeadDQNParams
from chronos_py.policy.lead_dqn_trainer import DuelingQ
from chronos_py.policy.network import QNetwork
from chronos_py.server.avatar import AvatarHost
from chronos_py.server.trial import AvatarSpec
from chronos_py.studies.common import MultiController, RowFixedController

SHIPPED = sorted(p.name for p in resources.data_dir("policies").glob("*.pt"))

#: what the controller of each kind declares
KIND_CAPABILITIES = {
    KIND_PAPER: {Capability.ROW_MASKS, Capability.FEATURES, Capability.Q_VALUES},
    KIND_PLAN: {Capability.COUPLING, Capability.CONTINUE, Capability.FEATURES},
    KIND_DQN_LEAD: {Capability.COUPLING, Capability.CONTINUE, Capability.FEATURES},
}


def _write(tmp_path, kind):
    """A real TorchScript policy file of ``kind`` (and its metadata), as the trainers write them."""
    torch.manual_seed(0)
    contract, extra = None, {}
    if kind == KIND_PAPER:
        module = QNetwork(3)
    elif kind == KIND_PLAN:
        params = PlanParams(warmup_s=0.0)
        extra = {"plan_params": params.to_dict()}
        module = lead_law_module(kind, params.gain)
    else:
        extra = {"lead_dqn_params": LeadDQNParams().to_dict()}
        module = DuelingQ()
    meta = build_metadata(kind=kind, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={}, seed=0, name=kind, input_contract=contract, **extra)
    path, _ = save_policy(module, tmp_path / f"{kind}.pt", meta)
    return path


def _coupling(B, n_h):
    K = kuramoto.coupling_matrix(graphs.with_avatar(graphs.ring(n_h)), 0.5, "none")
    return np.broadcast_to(K, (B,) + K.shape).copy()


def _exercise(make, B, n_h, rng, steps=8):
    """Step a controller from ``make()`` through the protocol and every capability it declares."""
    ctrl = check_controller(make())
    ctrl.reset(B)
    assert ctrl.omega_a.shape == (B,)
    if supports(ctrl, Capability.COUPLING):
        ctrl.bind_coupling(_coupling(B, n_h))
    theta = rng.uniform(-np.pi, np.pi, (B, n_h + 1))
    mask = np.r_[np.ones(n_h, bool), False]
    outs = []
    for _ in range(steps):
        outs.append(np.array(ctrl.step(theta, mask, 0.01), copy=True))
        theta = np.angle(np.exp(1j * (theta + 0.04)))
    out = np.array(outs)
    assert out.shape == (steps, B) and np.all(np.isfinite(out))
    np.testing.assert_array_equal(ctrl.omega_a, out[-1])
    if supports(ctrl, Capability.FEATURES):
        assert ctrl.last_xi.shape[0] == B
    if supports(ctrl, Capability.Q_VALUES):
        assert ctrl.last_q.shape == (B, len(ctrl.actions))
        np.testing.assert_array_equal(ctrl.last_action, np.argmax(ctrl.last_q, axis=1))
    if supports(ctrl, Capability.CONTINUE):  # the next trial's controller of the same policy
        nxt = make()
        nxt.continue_from(ctrl)
        nxt.reset(B)
        if supports(nxt, Capability.COUPLING):
            nxt.bind_coupling(_coupling(B, n_h))
        assert np.all(np.isfinite(nxt.step(theta, mask, 0.01)))


def test_every_kind_is_covered():
    assert set(KIND_CAPABILITIES) == set(SHIPPED_KINDS) == {KIND_PAPER, KIND_PLAN, KIND_DQN_LEAD}


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_policy_gives_an_avatar_controller(name):
    pol = load_policy(name)
    ctrl = check_controller(pol.make_controller(initial_omega=1.5))
    assert isinstance(ctrl, AvatarController)
    assert ctrl.capabilities == frozenset(KIND_CAPABILITIES[pol.kind])
    ctrl.reset(2)
    assert np.all(ctrl.omega_a == 1.5)
    _exercise(pol.make_controller, 2, 5, np.random.default_rng(0))


@pytest.mark.parametrize("kind", SHIPPED_KINDS)
@settings(max_examples=5, deadline=None)
@given(B=st.integers(1, 3), n_h=st.integers(2, 6), seed=st.integers(0, 2**16))
def test_every_kind_written_and_loaded_back_follows_the_protocol(tmp_path_factory, kind, B, n_h, seed):
    path = _write(tmp_path_factory.mktemp(kind), kind)
    pol = load_policy(path)
    assert pol.make_controller().capabilities == frozenset(KIND_CAPABILITIES[kind])
    _exercise(pol.make_controller, B, n_h, np.random.default_rng(seed))


@pytest.mark.parametrize("kind", SHIPPED_KINDS)
def test_forward_names_what_the_module_returns(tmp_path, kind):
    pol = load_policy(_write(tmp_path, kind))
    x = np.zeros((3, pol.input_dim), np.float32)
    assert pol.forward(x).shape == (3, pol.output_dim)
    if not is_law_kind(kind):
        np.testing.assert_array_equal(pol.q_values(x), pol.forward(x))
    else:
        with pytest.raises(TypeError, match="frequencies"):
            pol.q_values(x)


def test_load_policy_is_the_package_loader():
    from chronos_py.policy import runtime

    assert policy_pkg.load_policy is runtime.load_policy


@pytest.mark.parametrize("name", SHIPPED)
def test_the_server_hosts_every_shipped_policy_through_the_interface(name):
    pol = load_policy(name)
    ctrl = pol.make_controller()
    spec = AvatarSpec(kind="ca", policy=name)
    host = AvatarHost(spec, 0.025, 4, controller=ctrl, policy_dt=pol.dt)
    if supports(ctrl, Capability.COUPLING):
        ctrl.bind_coupling(host.coupling_matrix(graphs.ring(4), np.ones(4, bool)))
    th = np.linspace(-1.0, 1.0, 4)
    for k in range(8):
        st_ = host.step(np.angle(np.exp(1j * (th + 0.1 * k))), np.ones(4, bool), np.ones(4), np.ones(4),
                        np.ones(4, bool))
    assert np.isfinite(st_.omega) and st_.substeps in (2, 3)
    assert (st_.q_values is not None) == supports(ctrl, Capability.Q_VALUES)
    assert (st_.xi is not None) == supports(ctrl, Capability.FEATURES)
    if st_.q_values is not None:
        assert len(st_.q_values) == 11 and st_.delta_omega == pytest.approx(ctrl.actions[st_.action])


def test_multi_controller_declares_what_its_parts_do(tmp_path):
    plan = load_policy(_write(tmp_path, KIND_PLAN)).make_controller()
    ca = load_policy(_write(tmp_path, KIND_PAPER)).make_controller()
    fixed = RowFixedController([1.0, 2.0])
    assert check_controller(MultiController([(ca, 2), (fixed, 2)])).capabilities == {Capability.ROW_MASKS}
    both = check_controller(MultiController([(plan, 2), (fixed, 2)]))
    assert both.capabilities == {Capability.COUPLING}
    both.reset(4)
    K = _coupling(4, 3)
    K[2:] *= 2.0
    both.bind_coupling(K)
    np.testing.assert_array_equal(plan._K, K[:2])  # the planner's rows of the matrix
