"""Runtime: real TorchScript files written to tmp_path and loaded back."""

import json

import numpy as np
import pytest
import torch

from chronos_py.core.avatars import ACTIONS, CAController
from chronos_py.core.simulation import simulate_group
from chronos_py.core import graphs, kuramoto
from chronos_py.policy.export import build_metadata, save_policy
from chronos_py.policy.network import QNetwork
from chronos_py.policy.runtime import PolicyError, load_policy


def _save(tmp_path, name="p", kind="ca_dqn_v1", contract=None, in_dim=3, seed=0):
    torch.manual_seed(seed)
    net = QNetwork(in_dim)
    meta = build_metadata(kind=kind, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="degree",
                          training_config={"x": 1}, seed=seed, name=name, input_contract=contract)
    path, mp = save_policy(net, tmp_path / f"{name}.pt", meta)
    return net, path, mp


def test_scripted_equals_eager_and_roundtrip(tmp_path):
    net, path, _ = _save(tmp_path)
    pol = load_policy(path)
    xi = np.random.default_rng(1).uniform([-np.pi, 0, -15], [np.pi, 1, 15], size=(64, 3)).astype(np.float32)
    with torch.no_grad():
        eager = net(torch.from_numpy(xi)).numpy()
    got = pol.q_values(xi)
    assert got.shape == (64, 11) and got.dtype == np.float32
    np.testing.assert_allclose(got, eager, rtol=1e-6, atol=1e-6)
    assert pol.kind == "ca_dqn_v1" and pol.dt == 0.01 and pol.omega_bounds == (-15.0, 15.0)
    np.testing.assert_allclose(pol.actions, ACTIONS)
    assert pol.normalization == "degree"
    assert pol.metadata["training_config"] == {"x": 1}


def test_controller_obeys_core_protocol(tmp_path):
    _, path, _ = _save(tmp_path)
    pol = load_policy(path)
    ctrl = pol.make_controller()
    assert isinstance(ctrl, CAController)
    ctrl.reset(4)
    theta = np.random.default_rng(0).uniform(-np.pi, np.pi, size=(4, 3))
    om = ctrl.step(theta, np.array([True, True, False]), 0.01)
    assert om.shape == (4,)
    assert ctrl.last_q.shape == (4, 11) and ctrl.last_action.shape == (4,)
    # the chosen increment is the greedy action of the Q-values
    np.testing.assert_allclose(om, ACTIONS[np.argmax(ctrl.last_q, axis=1)])
    # it runs inside the core simulator
    K = kuramoto.coupling_matrix(graphs.with_avatar(graphs.complete(2)), 1.25)
    res = simulate_group(K, np.full((4, 3), np.pi / 2), lambda k: np.full((4, 2), 4.0), 20, 0.01,
                         controller=pol.make_controller())
    assert res.mean_r_net.shape == (4,)


def test_a_retired_kind_is_unknown_to_the_package(tmp_path, monkeypatch):
    """The retired kinds (research/retired_kinds.py registers them) are not read by the package."""
    from chronos_py.policy import kinds

    # the package alone: research/tests registers the retired kinds for its whole process
    monkeypatch.setattr(kinds, "_REGISTERED", {})
    _, path, _ = _save(tmp_path, name="hist", in_dim=12)
    mp = path.with_suffix(".json")
    meta = json.loads(mp.read_text())
    meta.update(kind="ca_dqn_hist_v1", input_contract={"history_length": 4, "history_stride": 5})
    mp.write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="unknown kind 'ca_dqn_hist_v1'.*research/retired_kinds.py"):
        load_policy(path)


@pytest.mark.parametrize("field,value,msg", [
    ("actions", [0.1] * 11, "actions"),
    ("kind", "weird_v9", "unknown kind"),
    ("dt", -1, "dt"),
    ("omega_bounds", [15, -15], "omega_bounds"),
    ("coupling_normalization", "bogus", "coupling_normalization"),
])
def test_refuses_inconsistent_metadata(tmp_path, field, value, msg):
    _, path, mp = _save(tmp_path)
    meta = json.loads(mp.read_text())
    meta[field] = value
    mp.write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match=msg):
        load_policy(path)


def test_refuses_missing_metadata_and_wrong_shape(tmp_path):
    _, path, mp = _save(tmp_path)
    meta = json.loads(mp.read_text())
    del meta["seed"]
    mp.write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="seed"):
        load_policy(path)
    mp.unlink()
    with pytest.raises(PolicyError, match="metadata file .* missing"):
        load_policy(path)
    # a module that takes 4 inputs under a ca_dqn_v1 contract
    torch.manual_seed(0)
    meta = build_metadata(dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={}, seed=0, name="bad")
    p2, _ = save_policy(QNetwork(4), tmp_path / "bad.pt", meta)
    with pytest.raises(PolicyError, match="contradicts the module"):
        load_policy(p2)
    (tmp_path / "junk.pt").write_bytes(b"not torch")
    (tmp_path / "junk.json").write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="TorchScript"):
        load_policy(tmp_path / "junk.pt")


def test_history_features_order_and_padding():
    from chronos_py.policy.env import HistoryFeatures

    h = HistoryFeatures(history_length=3, history_stride=2)
    h.reset(1)
    feats = [h.push(np.full((1, 3), k, np.float32)) for k in range(6)]
    # before enough history the oldest available state is repeated
    assert feats[0][0].tolist() == [0.0] * 9
    assert feats[2][0, ::3].tolist() == [2.0, 0.0, 0.0]
    assert feats[3][0, ::3].tolist() == [3.0, 1.0, 0.0]
    assert feats[5][0, ::3].tolist() == [5.0, 3.0, 1.0]  # xi(k), xi(k - s), xi(k - 2s)


def test_input_mask_is_scripted_and_ignores_omega(tmp_path):
    torch.manual_seed(0)
    net = QNetwork(3, input_mask=[1.0, 1.0, 0.0])
    meta = build_metadata(dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={}, seed=0, name="m")
    path, _ = save_policy(net, tmp_path / "m.pt", meta)
    pol = load_policy(path)
    xi = np.array([[0.3, 0.1, 0.0], [0.3, 0.1, 9.0]], np.float32)
    q = pol.q_values(xi)
    np.testing.assert_array_equal(q[0], q[1])
    with torch.no_grad():
        np.testing.assert_allclose(q, net(torch.from_numpy(xi)).numpy(), rtol=1e-6, atol=1e-6)
