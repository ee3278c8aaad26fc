"""ca_lead_v1 / ca_lead_sync_v1 (the retired kinds, registered by research/retired_kinds.py): a
real TorchScript lead law saved, loaded back and run as the avatar controller (run from the
repository root: python -m pytest research/tests -q)."""

import json

import numpy as np
import torch
import pytest

from chronos_py.core.angles import wrap
from chronos_py.core.lead import LeadParams, LeadSeekingController
from chronos_py.policy.export import LeadLaw, build_metadata, save_policy
from chronos_py.policy.runtime import PolicyError, load_policy

from retired_kinds import KIND_LEAD

PARAMS = LeadParams(gain=1.5, dither=0.2, dither_period_s=1.0, response_time_s=2.0, warmup_s=1.0, lead0=0.3)


def _save(tmp_path, params=PARAMS, module_gain=None, drop=None):
    meta = build_metadata(kind=KIND_LEAD, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={"algorithm": "cem_lead"}, seed=1, name="lead",
                          kind_fields={"lead_params": params.to_dict()})
    if drop:
        meta.pop(drop)
    path, mp = save_policy(LeadLaw(params.gain if module_gain is None else module_gain),
                           tmp_path / "lead.pt", meta)
    return path, mp


def test_scripted_law_matches_the_numpy_controller(tmp_path):
    path, _ = _save(tmp_path)
    pol = load_policy(path)
    assert pol.kind == KIND_LEAD and pol.input_dim == 4 and pol.output_dim == 1
    x = np.array([[np.pi - 0.1, 0.2, 4.0, -np.pi + 0.1]], np.float32)
    want = 4.0 + 1.5 * wrap(x[0, 3] - x[0, 0])  # wraps across the branch cut: +0.2 rad
    assert pol.forward(x)[0, 0] == pytest.approx(want, abs=1e-4)

    rng = np.random.default_rng(0)
    ctrl_pt = pol.make_controller()
    ctrl_np = LeadSeekingController(PARAMS)
    assert isinstance(ctrl_pt, LeadSeekingController)
    ctrl_pt.reset(4)
    ctrl_np.reset(4)
    theta = rng.uniform(-np.pi, np.pi, (4, 6))
    obs = np.r_[np.ones(5, bool), False]
    for _ in range(500):  # past the warm-up: the lag estimate and the lead run identically on both
        theta = wrap(theta + 0.01 * rng.uniform(3, 5, theta.shape))
        np.testing.assert_allclose(ctrl_pt.step(theta, obs, 0.01), ctrl_np.step(theta, obs, 0.01), atol=1e-4)
    np.testing.assert_allclose(ctrl_pt.lead, ctrl_np.lead, atol=1e-5)


def test_module_gain_must_match_metadata(tmp_path):
    path, _ = _save(tmp_path, module_gain=3.0)
    with pytest.raises(PolicyError, match="gain"):
        load_policy(path)


def test_missing_or_bad_lead_params_are_refused(tmp_path):
    path, mp = _save(tmp_path, drop="lead_params")
    with pytest.raises(PolicyError, match="lead_params"):
        load_policy(path)
    meta = json.loads(mp.read_text())
    meta["lead_params"] = {"gain": -1.0}
    mp.write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match="lead_params invalid"):
        load_policy(path)


SYNC_PARAMS = LeadParams(gain=2.0, dither=0.2, dither_period_s=1.0, response_time_s=2.0, warmup_s=1.0,
                         lead0=0.3, sync_gate=1.0, sync_low=0.3, sync_width=0.4, sync_time_s=0.5)


def _save_sync(tmp_path, params=SYNC_PARAMS, kind="ca_lead_sync_v1", module=None):
    meta = build_metadata(kind=kind, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={"algorithm": "cem_lead"}, seed=1, name="sync",
                          kind_fields={"lead_params": params.to_dict()})
    return save_policy(module if module is not None else LeadLaw(params.gain, gated=True), tmp_path / "sync.pt", meta)


def test_sync_gated_law_round_trips_and_matches_the_numpy_controller(tmp_path):
    """ca_lead_sync_v1: a real TorchScript file, the gate as its fifth input; the controller built
    from it runs like the numpy law, gate included (rows that synchronize close it)."""
    path, _ = _save_sync(tmp_path)
    pol = load_policy(path)
    assert pol.kind == "ca_lead_sync_v1" and pol.input_dim == 5 and pol.output_dim == 1
    x = np.array([[0.5, 0.1, 4.0, 1.5, 0.25], [0.5, 0.1, 4.0, 1.5, 0.0]], np.float32)
    np.testing.assert_allclose(pol.forward(x)[:, 0], [4.0 + 0.25 * 2.0 * 1.0, 4.0], atol=1e-5)

    rng = np.random.default_rng(1)
    ctrl_pt, ctrl_np = pol.make_controller(), LeadSeekingController(SYNC_PARAMS)
    ctrl_pt.reset(4)
    ctrl_np.reset(4)
    theta = rng.uniform(-np.pi, np.pi, (4, 6))
    theta[:2, :5] = 0.2  # two rows in phase: their gate closes
    obs = np.r_[np.ones(5, bool), False]
    for _ in range(400):
        speeds = np.where(np.arange(4)[:, None] < 2, 4.0, rng.uniform(3, 5, theta.shape))
        theta = wrap(theta + 0.01 * speeds)
        np.testing.assert_allclose(ctrl_pt.step(theta, obs, 0.01), ctrl_np.step(theta, obs, 0.01), atol=1e-4)
    assert ctrl_pt.last_xi.shape == (4, 5)
    np.testing.assert_allclose(ctrl_pt.gate, ctrl_np.gate)
    assert ctrl_pt.gate[:2].tolist() == [0.0, 0.0] and np.all(ctrl_pt.gate[2:] > 0)


def test_sync_gate_must_fit_the_kind_and_the_module_must_use_the_gate(tmp_path):
    from dataclasses import replace

    path, _ = _save_sync(tmp_path, params=replace(SYNC_PARAMS, sync_gate=0.0))
    with pytest.raises(PolicyError, match="sync_gate"):
        load_policy(path)
    path, _ = _save(tmp_path, params=replace(PARAMS, sync_gate=1.0))
    with pytest.raises(PolicyError, match="sync_gate"):
        load_policy(path)

    class IgnoresGate(torch.nn.Module):  # the ungated law on a 5-wide input
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            e = x[:, 3] - x[:, 0]
            e = -(torch.remainder(-e + torch.pi, 2.0 * torch.pi) - torch.pi)
            return (x[:, 2] + 2.0 * e).unsqueeze(1)

    path, _ = _save_sync(tmp_path, module=IgnoresGate())
    with pytest.raises(PolicyError, match="g \\* gain"):
        load_policy(path)


def test_a_closed_gate_through_the_scripted_module_is_exactly_the_naive_avatar(tmp_path):
    """The TorchScript law runs in float32; with g = 0 the avatar must still be the naive avatar
    to the last bit (the bar compares it with the naive avatar)."""
    from dataclasses import replace

    from chronos_py.core.avatars import NaiveController

    path, _ = _save_sync(tmp_path, params=replace(SYNC_PARAMS, sync_low=-0.5, sync_width=0.1))
    ctrl, naive = load_policy(path).make_controller(), NaiveController()
    ctrl.reset(3)
    naive.reset(3)
    rng = np.random.default_rng(2)
    theta = rng.uniform(-np.pi, np.pi, (3, 6))
    obs = np.r_[np.ones(5, bool), False]
    for _ in range(200):
        theta = wrap(theta + 0.01 * rng.uniform(3, 5, theta.shape))
        np.testing.assert_array_equal(ctrl.step(theta, obs, 0.01), naive.step(theta, obs, 0.01))


def test_history_kind_loads_and_its_width_must_fit_the_module(tmp_path):
    from chronos_py.policy.network import QNetwork

    from retired_kinds import HistoryCAController

    torch.manual_seed(0)
    for name, H, in_dim in (("hist", 4, 12), ("hist_bad", 2, 12)):
        meta = build_metadata(kind="ca_dqn_hist_v1", dt=0.01, omega_bounds=(-15.0, 15.0),
                              normalization="degree", training_config={}, seed=0, name=name,
                              input_contract={"history_length": H, "history_stride": 5})
        path, _ = save_policy(QNetwork(in_dim), tmp_path / f"{name}.pt", meta)
        if H * 3 != in_dim:
            with pytest.raises(PolicyError, match="contradicts the module.*\\(B, 6\\)"):
                load_policy(path)
            continue
        ctrl = load_policy(path).make_controller()
        assert isinstance(ctrl, HistoryCAController)
        ctrl.reset(2)
        for _ in range(30):
            om = ctrl.step(np.zeros((2, 4)), np.array([True, True, True, False]), 0.01)
        assert om.shape == (2,) and ctrl.last_xi.shape == (2, 12)
