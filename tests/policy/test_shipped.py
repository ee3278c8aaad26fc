"""The shipped policies load through the runtime, and their metadata is complete and coherent."""

import numpy as np
import pytest
import yaml

from chronos_py import resources
from chronos_py.policy.runtime import load_policy
from chronos_py.policy.trainer import TrainConfig


#: what the wheel ships: the default CA, the paper's CA and the two documented opt-ins
SHIPPED = {"ca_dqn_lead", "ca_dqn_paper", "ca_dqn", "ca_plan_obs"}


def test_the_bundled_policies_are_the_shipped_four_without_training_curves():
    folder = resources.find("policies", "ca_dqn_lead.pt").parent
    files = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
    assert {f.split(".")[0] for f in files} == SHIPPED
    assert {f.split(".", 1)[1] for f in files} == {"pt", "json", "yaml"}  # no curves, no figures


@pytest.mark.parametrize("name,kind", [("ca_dqn_paper.pt", "ca_dqn_v1"), ("ca_dqn.pt", "ca_dqn_v1")])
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


def test_shipped_plan_policy_matches_its_config_and_runs():
    name = "ca_plan_obs"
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
