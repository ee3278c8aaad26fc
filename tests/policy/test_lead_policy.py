"""ca_lead_v1 / ca_lead_sync_v1: a real TorchScript lead law saved, loaded back and run as the
avatar controller (the law the default CA's lead regimes run); the training groups and their config.
The lead-law search itself is tested in research/tests/."""

import json

import numpy as np
import torch
import pytest

from chronos_py.core.angles import wrap
from chronos_py.core.lead import LeadParams, LeadSeekingController
from chronos_py.policy.export import LeadLaw, build_metadata, save_policy
from chronos_py.policy.kinds import KIND_LEAD
from chronos_py.policy.lead_trainer import LeadTrainConfig
from chronos_py.policy.runtime import PolicyError, load_policy

PARAMS = LeadParams(gain=1.5, dither=0.2, dither_period_s=1.0, response_time_s=2.0, warmup_s=1.0, lead0=0.3)


def _save(tmp_path, params=PARAMS, module_gain=None, drop=None):
    meta = build_metadata(kind=KIND_LEAD, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={"algorithm": "cem_lead"}, seed=1, name="lead",
                          lead_params=params.to_dict())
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


def test_trainer_config_errors_name_the_field():
    with pytest.raises(ValueError, match="unknown LeadTrainConfig field"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "generatons": 3})
    with pytest.raises(ValueError, match="coupling"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "coupling": [2.0, 1.0]})
    with pytest.raises(ValueError, match="search must be distinct names"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "search": ["gain", "gian"]})
    with pytest.raises(ValueError, match="observation must be one of"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "observation": "noisy"})
    with pytest.raises(ValueError, match="fixed values must be numbers"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "fixed": {"coupling_scale": "1.0e9"}})
    with pytest.raises(ValueError, match="fixed has unknown"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "fixed": {"kapa": 1.0}})
    with pytest.raises(ValueError, match="motor_noise_std"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "motor_noise_std": [0.1]})


def test_estimated_observation_groups_draw_the_true_groups_first():
    """A "true"-observation config draws exactly the groups the estimated one draws before its
    observation model."""
    from chronos_py.policy.lead_trainer import draw_groups

    g_true = draw_groups(LeadTrainConfig(), 5, 4, np.random.default_rng(3))
    g_est = draw_groups(LeadTrainConfig(observation="estimated"), 5, 4, np.random.default_rng(3))
    assert g_true.amp_pos is None and g_est.amp_pos.shape == (4, 5) and g_est.motor_noise.shape == (4,)
    np.testing.assert_array_equal(g_true.K, g_est.K)
    np.testing.assert_array_equal(g_true.theta0, g_est.theta0)


def test_chronos_train_refuses_the_retired_cem_lead_algorithm(tmp_path):
    from chronos_py.cli.train import load_config

    cfg = tmp_path / "lead.yaml"
    cfg.write_text("algorithm: cem_lead\n")
    with pytest.raises(ValueError, match="research/cem_lead.py"):
        load_config(cfg)


def test_training_groups_share_a_delay_with_individual_spread():
    from chronos_py.policy.lead_trainer import draw_groups

    cfg = LeadTrainConfig(delay_seconds=[0.0, 0.3], delay_spread_s=0.05)
    g = draw_groups(cfg, 7, 50, np.random.default_rng(0))
    spread = g.delay_steps.max(axis=1) - g.delay_steps.min(axis=1)
    assert spread.max() <= 11 and g.delay_steps.max() <= 35 and g.delay_steps.min() >= 0
    assert np.ptp(g.delay_steps.mean(axis=1)) > 15  # the groups' delays cover the range
    indep = draw_groups(LeadTrainConfig(delay_spread_s=None), 7, 50, np.random.default_rng(0))
    assert (indep.delay_steps.max(axis=1) - indep.delay_steps.min(axis=1)).mean() > 15


SYNC_PARAMS = LeadParams(gain=2.0, dither=0.2, dither_period_s=1.0, response_time_s=2.0, warmup_s=1.0,
                         lead0=0.3, sync_gate=1.0, sync_low=0.3, sync_width=0.4, sync_time_s=0.5)


def _save_sync(tmp_path, params=SYNC_PARAMS, kind="ca_lead_sync_v1", module=None):
    meta = build_metadata(kind=kind, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={"algorithm": "cem_lead"}, seed=1, name="sync",
                          lead_params=params.to_dict())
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


def test_outlier_groups_replace_one_member_and_keep_the_other_draws():
    from chronos_py.policy.lead_trainer import draw_groups

    plain = draw_groups(LeadTrainConfig(), 7, 200, np.random.default_rng(5))
    out = draw_groups(LeadTrainConfig(outlier_probability=0.5, outlier_offset=[1.0, 3.0]), 7, 200,
                      np.random.default_rng(5))
    np.testing.assert_array_equal(plain.K, out.K)
    np.testing.assert_array_equal(plain.delay_steps, out.delay_steps)
    changed = (plain.means != out.means).sum(axis=1)
    assert set(changed.tolist()) <= {0, 1} and 70 < changed.sum() < 130  # one member in about half
    assert np.all(out.means[plain.means != out.means] >= 0.5)  # a slow person, never a reversed one
    with pytest.raises(ValueError, match="outlier_probability"):
        LeadTrainConfig.from_dict({"algorithm": "cem_lead", "outlier_probability": 1.5})


def test_outlier_groups_can_be_a_tight_cluster_and_one_who_differs():
    from chronos_py.policy.lead_trainer import draw_groups

    cfg = LeadTrainConfig(outlier_probability=1.0, outlier_offset=[2.0, 2.5], outlier_cluster_spread=[0.1, 0.2],
                          omega_spread=[2.0, 3.0])
    g = draw_groups(cfg, 7, 50, np.random.default_rng(8))
    srt = np.sort(g.means, axis=1)
    gaps = np.diff(srt, axis=1)
    cluster_width = np.where(gaps[:, 0] > gaps[:, -1], srt[:, -1] - srt[:, 1], srt[:, -2] - srt[:, 0])
    assert np.all(cluster_width <= 0.4 + 1e-9)  # six within 2 x 0.2 rad/s
    assert np.all(np.maximum(gaps[:, 0], gaps[:, -1]) >= 2.0 - 0.2 - 1e-9)  # and one 2-2.5 from the centre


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
