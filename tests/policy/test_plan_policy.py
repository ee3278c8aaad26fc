"""ca_plan_v1: a real TorchScript file saved, loaded back and run as the planner; its metadata
checked; chronos-train on a plan YAML (tiny budget) as a subprocess."""

import numpy as np
import pytest

from chronos_py.core import graphs
from chronos_py.core.avatars import NaiveController
from chronos_py.core.planner import PlanningController, PlanParams
from chronos_py.core.simulation import simulate_group
from chronos_py.policy.export import LeadLaw, build_metadata, lead_law_module, save_policy
from chronos_py.policy.kinds import KIND_PLAN
from chronos_py.policy.runtime import PolicyError, load_policy

PARAMS = PlanParams(warmup_s=2.0, plan_every_s=2.0, window_s=6.0, horizon_s=3.0, chunk_steps=50)


def _save(tmp_path, params=PARAMS, module=None, plan_params=None):
    meta = build_metadata(kind=KIND_PLAN, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={"algorithm": "plan"}, seed=1, name="plan",
                          plan_params=params.to_dict() if plan_params is None else plan_params)
    path, _ = save_policy(module or lead_law_module(KIND_PLAN, params.gain), tmp_path / "plan.pt", meta)
    return path


class _Freq:
    def __init__(self, means, seed):
        self.means, self.rng = means, np.random.default_rng(seed)

    def __call__(self, k):
        return self.means + 0.3 * self.rng.standard_normal(self.means.shape)


def _run(ctrl, n=5, steps=1000):
    K = 0.2 * graphs.with_avatar(graphs.make_graph("ring", n))
    means = np.random.default_rng(0).uniform(3.5, 4.5, (2, n))
    return simulate_group(K, np.full((2, n + 1), np.pi / 2), _Freq(means, 1), steps, 0.01, ctrl,
                          delay_steps=np.full(n, 20), store=True, store_every=5)


def test_plan_policy_round_trips_and_runs_as_the_numpy_planner(tmp_path):
    pol = load_policy(_save(tmp_path))
    assert pol.kind == KIND_PLAN and pol.input_dim == 5 and pol.output_dim == 1
    ctrl = pol.make_controller()
    assert isinstance(ctrl, PlanningController) and ctrl.params == PARAMS
    a, b = _run(ctrl), _run(PlanningController(PARAMS))
    assert ctrl.plans >= 3 and np.any(ctrl.gate == 1)  # it planned and chose a lead somewhere
    # the float32 module and the float64 law agree to float32 precision
    np.testing.assert_allclose(a.omega_a, b.omega_a, atol=1e-3)


def test_a_planner_that_never_leads_is_exactly_the_naive_avatar_through_the_module(tmp_path):
    from dataclasses import replace

    pol = load_policy(_save(tmp_path, replace(PARAMS, margin=1e9)))
    a, b = _run(pol.make_controller()), _run(NaiveController())
    np.testing.assert_array_equal(a.omega_a, b.omega_a)


def test_plan_metadata_and_module_are_checked(tmp_path):
    with pytest.raises(PolicyError, match="gain"):
        load_policy(_save(tmp_path, module=LeadLaw(1.0, gated=True)))
    with pytest.raises(PolicyError, match="plan_params invalid.*margin"):
        load_policy(_save(tmp_path, plan_params={**PARAMS.to_dict(), "margin": -1}))
    with pytest.raises(PolicyError, match="disagrees"):  # a module that ignores the gate
        load_policy(_save(tmp_path, module=LeadLaw(PARAMS.gain, gated=False)))
    with pytest.raises(ValueError, match="plan_params"):
        build_metadata(kind=KIND_PLAN, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                       training_config={}, seed=1, name="x")


TINY = {"name": "tiny_plan", "seed": 3, "groups": 2, "episode_seconds": 12.0, "n_humans": [5],
        "params": {"warmup_s": 4.0, "plan_every_s": 4.0, "window_s": 8.0, "horizon_s": 4.0},
        "candidates": [{"margin": 0.003}, {"margin": 0.5}], "eval_seconds": 0}


@pytest.mark.slow  # the planner is an opt-in kind; its module and loader are tested fast above
def test_chronos_train_plan_writes_a_loadable_policy_with_its_validation(tmp_path, chronos_train):
    proc, out = chronos_train({"algorithm": "plan", **TINY})
    assert proc.returncode == 0, proc.stderr
    pol = load_policy(out)
    table = pol.metadata["training_summary"]["candidates"]
    assert pol.kind == KIND_PLAN and len(table) == 2 and all(t["groups"] == 2 for t in table)
    best = max(table, key=lambda t: t["fitness"])
    assert pol.metadata["plan_params"]["margin"] == best["candidate"]["margin"]
    assert (tmp_path / "trained.curves.csv").read_text().count("\n") == 3
    # the same config gives the same table (seeded)
    proc, out2 = chronos_train({"algorithm": "plan", **TINY}, out_name="again.pt")
    assert proc.returncode == 0, proc.stderr
    assert load_policy(out2).metadata["training_summary"]["candidates"] == table


def test_a_broken_plan_config_names_the_field(chronos_train):
    proc, _ = chronos_train({"algorithm": "plan", **TINY, "candidates": [{"horizon": 3}]}, out_name="x.pt",
                            progress=True, timeout=120)
    assert proc.returncode == 2 and "horizon" in proc.stderr
