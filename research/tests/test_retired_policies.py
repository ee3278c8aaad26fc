"""The retired policies in research/policies/ still load through the package's runtime and match
their configs (run from the repository root: python -m pytest research/tests -q)."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from chronos_py.policy.runtime import load_policy
from chronos_py.policy.trainer import TrainConfig

POLICIES = Path(__file__).resolve().parents[1] / "policies"


def test_history_dqn_loads_and_matches_its_config():
    pol = load_policy(POLICIES / "ca_dqn_delay.pt")
    assert pol.kind == "ca_dqn_hist_v1" and pol.dt == 0.01
    cfg = TrainConfig.from_dict(yaml.safe_load((POLICIES / "ca_dqn_delay.yaml").read_text()))
    meta_cfg = dict(pol.metadata["training_config"], name=cfg.name, eval_seconds=cfg.eval_seconds)
    assert TrainConfig.from_dict(meta_cfg) == cfg
    ctrl = pol.make_controller()
    ctrl.reset(2)
    omega = ctrl.step(np.tile(np.linspace(0, 1, 6), (2, 1)), np.array([True] * 5 + [False]), 0.01)
    assert omega.shape == (2,) and np.all(np.abs(omega) <= 0.5 + 1e-12)


@pytest.mark.parametrize("name,kind", [("ca_lead", "ca_lead_v1"), ("ca_lead_obs", "ca_lead_v1"),
                                       ("ca_lead_sync", "ca_lead_sync_v1"), ("ca_lead_sync_obs", "ca_lead_sync_v1")])
def test_retired_lead_policy_matches_its_config_and_runs(name, kind):
    from chronos_py.core.lead import LeadParams, LeadSeekingController
    from chronos_py.policy.lead_trainer import LeadTrainConfig

    pol = load_policy(POLICIES / f"{name}.pt")
    assert pol.kind == kind and pol.dt == 0.01 and pol.output_dim == 1
    cfg = LeadTrainConfig.from_dict(yaml.safe_load((POLICIES / f"{name}.yaml").read_text()))
    assert LeadTrainConfig.from_dict(dict(pol.metadata["training_config"], name=cfg.name)) == cfg
    assert pol.metadata["seed"] == cfg.seed
    assert set(pol.metadata["evaluation"]["groups"]) == {"alderisio_g1", "alderisio_g2", "calabrese"}
    params = LeadParams.from_dict(pol.metadata["lead_params"]).validate()
    ctrl = pol.make_controller()
    assert isinstance(ctrl, LeadSeekingController) and ctrl.params == params
    ctrl.reset(2)
    omega = ctrl.step(np.tile(np.linspace(0, 1, 6), (2, 1)), np.array([True] * 5 + [False]), 0.01)
    assert omega.shape == (2,) and np.all(np.isfinite(omega))
    assert (params.sync_gate == 1.0) == (kind == "ca_lead_sync_v1")


def test_network_variant_of_the_lead_policy_differs_only_by_its_safeguards():
    base, net = load_policy(POLICIES / "ca_lead.pt"), load_policy(POLICIES / "ca_lead_net.pt")
    assert net.kind == base.kind == "ca_lead_v1"
    changed = net.metadata["derived_from"]["changed"]
    assert set(changed) == {"dither_min", "min_snr"} and changed["min_snr"] > 0
    assert net.metadata["lead_params"] == dict(base.metadata["lead_params"], **changed)
    assert net.metadata["training_config"] == base.metadata["training_config"]
    x = np.random.default_rng(0).uniform(-1, 1, (8, 4)).astype(np.float32)
    np.testing.assert_array_equal(net.forward(x), base.forward(x))  # the same scripted law


def test_plan_policy_on_true_phases_loads_and_runs():
    pol = load_policy(POLICIES / "ca_plan.pt")
    assert pol.kind == "ca_plan_v1" and pol.input_dim == 5 and pol.output_dim == 1
    ctrl = pol.make_controller()
    ctrl.reset(2)
    omega = ctrl.step(np.tile(np.linspace(0, 1, 6), (2, 1)), np.array([True] * 5 + [False]), 0.01)
    assert omega.shape == (2,) and np.all(np.isfinite(omega))
