"""ca_dqn_lead_v1 with an ensemble of Q heads: the exported module is the pessimistic decision rule
computed from the heads, loads through load_policy, re-exports with another pessimism; one head
trains and exports as before."""

import json

import numpy as np
import pytest
import torch

from chronos_py.policy import load_policy
from chronos_py.policy.lead_dqn import N_ACTIONS, N_FEATURES
from chronos_py.policy.lead_dqn_trainer import (DuelingQ, LeadDQNConfig, config_from_dict, export,
                                                train)
from chronos_py.policy.lead_ensemble import (EnsembleQ, MeanQ, decision_scores, heads_path,
                                             load_heads, reexport)

TINY = dict(iterations=2, groups=4, episode_seconds=3.0, learning_starts=8,
            grad_steps_per_iteration=3, batch_size=8, seed=5, target_update=2)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny 3-head training exported with pessimism 1.5: (result, config, policy path)."""
    cfg = LeadDQNConfig(ensemble_heads=3, pessimism=1.5, **TINY)
    res = train(cfg, progress=False)
    out = export(res, cfg, tmp_path_factory.mktemp("ens") / "ens3.pt")
    return res, cfg, out


def _head_q(heads, x):
    with torch.no_grad():
        return np.stack([h(torch.from_numpy(x)).numpy() for h in heads])


def test_the_exported_module_is_the_decision_rule_on_the_heads(trained):
    res, _, out = trained
    heads = list(res.module.heads)
    assert len(heads) == 3 and isinstance(res.module, MeanQ)
    pol = load_policy(out)
    assert pol.kind == "ca_dqn_lead_v1" and pol.output_dim == N_ACTIONS
    x = np.random.default_rng(0).normal(0, 1, (64, N_FEATURES)).astype(np.float32)
    want = decision_scores(_head_q(heads, x), 1.5)
    np.testing.assert_allclose(pol.forward(x), want, atol=1e-5, rtol=0)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["training_config"]["ensemble_heads"] == 3 and meta["training_config"]["pessimism"] == 1.5
    # the heads differ (each its own initialisation and minibatches)
    assert not torch.equal(heads[0].l1.weight, heads[1].l1.weight)


def test_reexport_with_pessimism_zero_is_the_heads_mean(trained, tmp_path):
    res, _, out = trained
    heads, meta = load_heads(heads_path(out))
    assert len(heads) == 3 and meta["training_config"]["pessimism"] == 1.5
    zero = reexport(heads_path(out), tmp_path / "ens3_p0.pt", 0.0)
    pol = load_policy(zero)
    x = np.random.default_rng(1).normal(0, 2, (32, N_FEATURES)).astype(np.float32)
    np.testing.assert_allclose(pol.forward(x), _head_q(list(res.module.heads), x).mean(axis=0),
                               atol=1e-5, rtol=0)
    assert pol.metadata["training_config"]["pessimism"] == 0.0 and pol.name == "ens3_p0"
    # pessimism lowers every lead's score, never the naive one
    p3 = load_policy(reexport(heads_path(out), tmp_path / "ens3_p3.pt", 3.0)).forward(x)
    np.testing.assert_allclose(p3[:, 0], pol.forward(x)[:, 0], atol=1e-6)
    assert np.all(p3[:, 1:] <= pol.forward(x)[:, 1:] + 1e-6)


def test_ensemble_module_of_random_heads_matches_the_formula():
    torch.manual_seed(2)
    heads = [DuelingQ().eval() for _ in range(5)]
    from chronos_py.policy.lead_dqn_trainer import fold_dueling

    mod = torch.jit.script(EnsembleQ([fold_dueling(h) for h in heads], 0.7))
    x = np.random.default_rng(3).normal(0, 1, (16, N_FEATURES)).astype(np.float32)
    with torch.no_grad():
        got = mod(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(got, decision_scores(_head_q(heads, x), 0.7), atol=1e-5, rtol=0)


def test_one_head_records_and_trains_as_before(tmp_path):
    cfg = LeadDQNConfig(**TINY)
    assert "ensemble_heads" not in cfg.to_dict() and "pessimism" not in cfg.to_dict()
    out = export(train(cfg, progress=False), cfg, tmp_path / "one.pt")
    assert not heads_path(out).exists()
    assert "ensemble_heads" not in load_policy(out).metadata["training_config"]


@pytest.mark.parametrize("raw,msg", [({"ensemble_heads": 0}, "ensemble_heads"),
                                     ({"pessimism": 1.0}, "single head"),
                                     ({"ensemble_heads": 3, "pessimism": -1.0}, "pessimism")])
def test_bad_ensemble_fields_are_refused(raw, msg):
    with pytest.raises(ValueError, match=msg):
        config_from_dict({"algorithm": "dqn_lead", **raw})


def test_a_file_that_is_not_a_heads_file_is_refused(tmp_path):
    bad = tmp_path / "x.heads.pt"
    bad.write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a heads file"):
        load_heads(bad)
