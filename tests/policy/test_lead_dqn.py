"""ca_dqn_lead_v1: the learned lead-choosing CA - a real scripted dueling network saved, loaded back
and run; its naive regime is the naive avatar exactly; bad files are refused with one line; the
trainer runs (tiny budget) through the real chronos-train CLI and is deterministic for a seed."""

import json

import numpy as np
import pytest
import torch

from chronos_py.core import graphs
from chronos_py.core.avatars import NaiveController
from chronos_py.core.simulation import simulate_group
from chronos_py.policy.export import build_metadata, save_policy
from chronos_py.policy.lead_dqn import (LEADS, N_ACTIONS, N_FEATURES, LeadDQNController,
                                        LeadDQNParams)
from chronos_py.policy.lead_dqn_trainer import (DuelingQ, FoldedQ, LeadDQNConfig, fold_dueling,
                                                sample_groups, train)
from chronos_py.policy.runtime import PolicyError, load_policy


class _Const(torch.nn.Module):
    """Q-values that always prefer regime ``a``."""

    def __init__(self, a: int):
        super().__init__()
        self.a = a

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q = torch.zeros(x.shape[0], 7)
        q[:, self.a] = 1.0
        return q


def _save(tmp_path, module=None, name="lead_dqn", **meta_over):
    meta = build_metadata(kind="ca_dqn_lead_v1", dt=0.01, omega_bounds=(-15.0, 15.0),
                          normalization="none", training_config={"algorithm": "dqn_lead"}, seed=3,
                          name=name, lead_dqn_params=LeadDQNParams().to_dict())
    meta.update(meta_over)
    torch.manual_seed(0)
    path, _ = save_policy(module if module is not None else DuelingQ(), tmp_path / f"{name}.pt", meta)
    return path


class _Freq:
    def __init__(self, means, seed):
        self.means, self.rng = means, np.random.default_rng(seed)

    def __call__(self, k):
        return self.means + 0.3 * self.rng.standard_normal(self.means.shape)


def _run(ctrl, n=5, steps=800, delay=20):
    K = 0.2 * graphs.with_avatar(graphs.make_graph("ring", n))
    means = np.random.default_rng(0).uniform(3.5, 4.5, (2, n))
    return simulate_group(K, np.full((2, n + 1), np.pi / 2), _Freq(means, 1), steps, 0.01, ctrl,
                          delay_steps=np.full(n, delay), store=True, store_every=1)


def test_round_trip_shapes_and_greedy_decision(tmp_path):
    pol = load_policy(_save(tmp_path))
    assert pol.kind == "ca_dqn_lead_v1" and pol.input_dim == N_FEATURES and pol.output_dim == N_ACTIONS
    q = pol.q_values(np.zeros((3, N_FEATURES), np.float32))
    assert q.shape == (3, N_ACTIONS) and q.dtype == np.float32
    ctrl = pol.make_controller()
    assert isinstance(ctrl, LeadDQNController)
    _run(ctrl)
    # the regime chosen is the module's first maximum on the last observation it saw
    assert ctrl.last_q is not None
    np.testing.assert_array_equal(ctrl.action, np.argmax(pol.q_values(ctrl.last_features), axis=1))


def test_naive_regime_is_the_naive_avatar_exactly(tmp_path):
    pol = load_policy(_save(tmp_path, _Const(0), name="naive_regime"))
    a = _run(pol.make_controller())
    b = _run(NaiveController())
    np.testing.assert_array_equal(a.omega_a, b.omega_a)
    np.testing.assert_array_equal(a.mean_r_net, b.mean_r_net)


def test_lead_regime_leads_and_measures_the_loop_lag(tmp_path):
    pol = load_policy(_save(tmp_path, _Const(5), name="lead_regime"))  # LEADS[4] = 1.2 rad
    ctrl = pol.make_controller()
    res = _run(ctrl, steps=3000, delay=20)
    x = np.angle(np.exp(1j * (res.theta[-500:, :, -1:] - res.theta[-500:, :, :-1])).mean(axis=2))
    assert abs(np.mean(x) - LEADS[4]) < 0.3  # it sits about the chosen lead ahead of the humans
    assert np.all(ctrl.lag_s > 0.05)  # and has measured a loop lag from its dither


def test_continue_from_carries_the_estimate_and_the_regime(tmp_path):
    pol = load_policy(_save(tmp_path, _Const(4), name="carry"))
    first = pol.make_controller()
    _run(first, steps=1500)
    nxt = pol.make_controller()
    nxt.continue_from(first)
    np.testing.assert_array_equal(nxt.lag_s, first.lag_s)
    np.testing.assert_array_equal(nxt.action, first.action)
    nxt.reset(2)  # a reset of the same batch size restores the carried state
    np.testing.assert_array_equal(nxt.lag_s, first.lag_s)


def test_needs_the_coupling_before_stepping(tmp_path):
    ctrl = load_policy(_save(tmp_path)).make_controller()
    ctrl.reset(1)
    with pytest.raises(RuntimeError, match="bind_coupling"):
        ctrl.step(np.zeros((1, 6)), np.r_[np.ones(5, bool), False], 0.01)


@pytest.mark.parametrize("field,value,message", [
    ("regimes", ["naive", 0.0], "regimes must be"),
    ("lead_dqn_params", {"gain": -1.0}, "lead_dqn_params invalid"),
    ("lead_dqn_params", {"nonsense": 1.0}, "lead_dqn_params invalid"),
])
def test_inconsistent_metadata_is_refused_with_one_line(tmp_path, field, value, message):
    path = _save(tmp_path, **{field: value})
    with pytest.raises(PolicyError, match=message) as exc:
        load_policy(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_module_of_the_wrong_width_is_refused(tmp_path):
    path = _save(tmp_path, DuelingQ(n_actions=5), name="narrow")
    with pytest.raises(PolicyError, match="returns shape"):
        load_policy(path)


def test_corrupt_file_says_it_is_corrupt(tmp_path):
    path = _save(tmp_path, name="corrupt")
    path.write_bytes(b"not a zip file at all")
    with pytest.raises(PolicyError, match="corrupt"):
        load_policy(path)


def test_training_groups_are_seeded():
    cfg = LeadDQNConfig(groups=4)
    a = sample_groups(cfg, 5, np.random.default_rng(1))
    b = sample_groups(cfg, 5, np.random.default_rng(1))
    np.testing.assert_array_equal(a.K, b.K)
    np.testing.assert_array_equal(a.delay_steps, b.delay_steps)
    assert a.K.shape == (4, 6, 6) and np.all(a.K[:, -1, :5] > 0)


def test_the_strong_family_is_strongly_coupled_and_off_by_default():
    """strong_probability: that share of the groups has the strong per-edge gain and wide spread;
    at 0 (the default) the sampler draws exactly what it drew without the family."""
    base = sample_groups(LeadDQNConfig(groups=64), 5, np.random.default_rng(4))
    again = sample_groups(LeadDQNConfig(groups=64, strong_coupling=(5.0, 6.0)), 5, np.random.default_rng(4))
    np.testing.assert_array_equal(base.K, again.K)
    np.testing.assert_array_equal(base.omega, again.omega)
    g = sample_groups(LeadDQNConfig(groups=64, strong_probability=0.5, strong_coupling=(3.0, 4.0)), 5,
                      np.random.default_rng(4))
    gain = g.K[:, -1, 0]
    strong = (gain >= 3.0) & (gain <= 4.0)
    assert 16 < strong.sum() < 48 and np.all(gain[~strong] <= 2.0)


def test_the_exported_network_is_the_trained_one_with_its_head_folded(tmp_path):
    torch.manual_seed(3)
    net = DuelingQ().eval()
    folded = fold_dueling(net)
    assert isinstance(folded, FoldedQ) and not hasattr(folded, "advantage")
    x = torch.randn(256, N_FEATURES)
    with torch.no_grad():
        torch.testing.assert_close(folded(x), net(x), atol=1e-5, rtol=0)
    pol = load_policy(_save(tmp_path, folded, name="folded"))
    np.testing.assert_allclose(pol.forward(x.numpy()), net(x).detach().numpy(), atol=1e-5)


def test_tiny_training_is_deterministic():
    cfg = LeadDQNConfig(iterations=2, groups=4, episode_seconds=4.0, learning_starts=8,
                        grad_steps_per_iteration=3, batch_size=8, seed=5)
    a, b = train(cfg, progress=False), train(cfg, progress=False)
    for (ka, va), (kb, vb) in zip(a.module.state_dict().items(), b.module.state_dict().items()):
        assert ka == kb and torch.equal(va, vb)
    assert a.gradient_steps == 6 and a.transitions > 0


def test_chronos_train_cli_writes_a_loadable_policy(chronos_train, tmp_path):
    cfg = {"algorithm": "dqn_lead", "name": "tiny", "seed": 2, "iterations": 2, "groups": 4,
           "episode_seconds": 3.0, "learning_starts": 4, "grad_steps_per_iteration": 2,
           "batch_size": 4}
    curves = tmp_path / "curves" / "tiny.csv"
    proc, out = chronos_train(cfg, "tiny.pt")
    assert proc.returncode == 0, proc.stderr
    pol = load_policy(out)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert pol.kind == "ca_dqn_lead_v1" and meta["training_summary"]["iterations"] == 2
    assert not out.with_suffix(".curves.csv").exists()  # curves only where --curves says
    del curves


def test_unknown_config_field_is_refused(chronos_train):
    proc, _ = chronos_train({"algorithm": "dqn_lead", "iterationz": 3}, "bad.pt")
    assert proc.returncode == 2 and "iterationz" in proc.stderr


def test_one_group_plain_float_path_equals_the_batched_path(tmp_path):
    pol = load_policy(_save(tmp_path, name="paths"))
    params = LeadDQNParams.from_dict(pol.metadata["lead_dqn_params"])
    K = 0.25 * graphs.with_avatar(graphs.ring(5))
    runs = []
    for scalar in (True, False):
        ctrl = LeadDQNController(params, pol.q_values, scalar_path=scalar)
        means = np.random.default_rng(0).uniform(3.5, 4.6, (1, 5))
        res = simulate_group(K, np.random.default_rng(3).uniform(-3, 3, (1, 6)), _Freq(means, 1),
                             3000, 0.01, ctrl, delay_steps=np.full(5, 20), store=True)
        runs.append((res.omega_a[:, 0], ctrl.lag_s.copy(), ctrl.action.copy()))
    (wa, la, aa), (wb, lb, ab) = runs
    np.testing.assert_allclose(wa, wb, atol=1e-9)
    np.testing.assert_allclose(la, lb, atol=1e-9)
    np.testing.assert_array_equal(aa, ab)
    assert np.ptp(wa) > 0  # it moved


def test_one_group_carries_over_on_the_plain_float_path(tmp_path):
    pol = load_policy(_save(tmp_path, _Const(4), name="carry1"))
    first = pol.make_controller()
    K = 0.25 * graphs.with_avatar(graphs.ring(5))
    means = np.random.default_rng(0).uniform(3.5, 4.6, (1, 5))
    simulate_group(K, np.zeros((1, 6)), _Freq(means, 1), 1500, 0.01, first, delay_steps=np.full(5, 20))
    nxt = pol.make_controller()
    nxt.continue_from(first)
    assert nxt.lag_s[0] == first.lag_s[0] > 0 and nxt.action[0] == 4


def test_shipped_ca_dqn_lead_matches_its_config_and_runs():
    from chronos_py import resources
    from chronos_py.cli.train import load_config

    pol = load_policy("ca_dqn_lead.pt")
    cfg = load_config(resources.find("policies", "ca_dqn_lead.yaml"))
    assert pol.kind == "ca_dqn_lead_v1" and pol.metadata["seed"] == cfg.seed
    assert pol.metadata["training_config"] == cfg.to_dict()
    assert set(pol.metadata["evaluation"]["groups"]) == {"alderisio_g1", "alderisio_g2", "calabrese"}
    res = _run(pol.make_controller(), steps=300)
    assert np.all(np.isfinite(res.omega_a))
