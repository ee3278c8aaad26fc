"""The shipped policies load through the runtime, and their metadata is complete and coherent."""

import numpy as np
import pytest
import yaml

from chronos_py import resources
from chronos_py.policy.runtime import load_policy
from chronos_py.policy.trainer import TrainConfig


@pytest.mark.parametrize("name,kind", [("ca_dqn_paper.pt", "ca_dqn_v1"), ("ca_dqn.pt", "ca_dqn_v1"),
                                       ("ca_dqn_delay.pt", "ca_dqn_hist_v1")])
def test_shipped_policy_loads_and_matches_its_config(name, kind):
    pol = load_policy(name)
    assert pol.kind == kind and pol.dt == 0.01 and pol.omega_bounds == (-15.0, 15.0)
    cfg_file = resources.find("policies", name.replace(".pt", ".yaml"))
    cfg = TrainConfig.from_dict(yaml.safe_load(cfg_file.read_text()))
    # the metadata's training config is the shipped YAML (name and post-training evaluation length aside)
    meta_cfg = dict(pol.metadata["training_config"], name=cfg.name, eval_seconds=cfg.eval_seconds)
    assert TrainConfig.from_dict(meta_cfg) == cfg
    assert pol.metadata["seed"] == cfg.seed
    assert set(pol.metadata["evaluation"]["groups"]) == {"alderisio_g1", "alderisio_g2", "calabrese"}
    ctrl = pol.make_controller()
    ctrl.reset(2)
    theta = np.tile(np.linspace(0, 1, 6), (2, 1))
    omega = ctrl.step(theta, np.array([True] * 5 + [False]), 0.01)
    assert omega.shape == (2,) and np.all(np.abs(omega) <= 0.5 + 1e-12)  # one step from 0


@pytest.mark.parametrize("name,kind", [("ca_lead", "ca_lead_v1"), ("ca_lead_obs", "ca_lead_v1"),
                                       ("ca_lead_sync", "ca_lead_sync_v1"), ("ca_lead_sync_obs", "ca_lead_sync_v1")])
def test_shipped_lead_policy_matches_its_config_and_runs(name, kind):
    from chronos_py.core.lead import LeadParams, LeadSeekingController
    from chronos_py.policy.lead_trainer import LeadTrainConfig

    pol = load_policy(f"{name}.pt")
    assert pol.kind == kind and pol.dt == 0.01 and pol.output_dim == 1
    cfg = LeadTrainConfig.from_dict(yaml.safe_load(resources.find("policies", f"{name}.yaml").read_text()))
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
    base, net = load_policy("ca_lead.pt"), load_policy("ca_lead_net.pt")
    assert net.kind == base.kind == "ca_lead_v1"
    changed = net.metadata["derived_from"]["changed"]
    assert set(changed) == {"dither_min", "min_snr"} and changed["min_snr"] > 0
    assert net.metadata["lead_params"] == dict(base.metadata["lead_params"], **changed)
    assert net.metadata["training_config"] == base.metadata["training_config"]
    x = np.random.default_rng(0).uniform(-1, 1, (8, 4)).astype(np.float32)
    np.testing.assert_array_equal(net.forward(x), base.forward(x))  # the same scripted law


@pytest.mark.parametrize("name", ["ca_plan", "ca_plan_obs"])
def test_shipped_plan_policy_matches_its_config_and_runs(name):
    from chronos_py.core.planner import PlanningController, PlanParams
    from chronos_py.policy.plan_trainer import PlanTrainConfig

    pol = load_policy(f"{name}.pt")
    assert pol.kind == "ca_plan_v1" and pol.dt == 0.01 and pol.input_dim == 5 and pol.output_dim == 1
    raw = yaml.safe_load(resources.find("policies", f"{name}.yaml").read_text())
    cfg = PlanTrainConfig.from_dict(raw)
    assert PlanTrainConfig.from_dict(pol.metadata["training_config"]) == cfg
    assert pol.metadata["seed"] == cfg.seed
    assert set(pol.metadata["evaluation"]["groups"]) == {"alderisio_g1", "alderisio_g2", "calabrese"}
    # the shipped setting is the validation's best candidate, on the YAML's shared parameters
    table = pol.metadata["training_summary"]["candidates"]
    best = max(table, key=lambda t: t["fitness"])
    assert PlanParams.from_dict(pol.metadata["plan_params"]) == PlanParams.from_dict({**raw["params"], **best["candidate"]})
    assert all(t["groups"] == cfg.groups * len(cfg.lead.n_humans) for t in table)
    ctrl = pol.make_controller()
    assert isinstance(ctrl, PlanningController)
    ctrl.reset(2)
    omega = ctrl.step(np.tile(np.linspace(0, 1, 6), (2, 1)), np.array([True] * 5 + [False]), 0.01)
    assert omega.shape == (2,) and np.all(np.isfinite(omega))
