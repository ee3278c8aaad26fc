"""The lead DQN's decision margin: the exported module (real TorchScript, saved and loaded back)
chooses a lead only when it beats the naive regime by the margin, a switch only when it beats
the current regime by the switch margin; a file whose metadata names another margin is refused;
a file without margins is the greedy choice."""

import json

import numpy as np
import pytest
import torch

from chronos_py.policy.export import build_metadata, save_policy
from chronos_py.policy.lead_dqn import N_ACTIONS, N_FEATURES, LeadDQNParams
from chronos_py.policy.lead_dqn_trainer import (FoldedQ, MarginQ, export_with_margins,
                                                folded_from_module, with_margins)
from chronos_py.policy.runtime import PolicyError, load_policy, module_margins


class _Table(torch.nn.Module):
    """Q-values = the first N_ACTIONS inputs (a Q function the test writes directly)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, :N_ACTIONS].clone()


def _x(q, regime=0):
    x = np.zeros((1, N_FEATURES), np.float32)
    x[0, :N_ACTIONS] = q
    x[0, N_FEATURES - N_ACTIONS + regime] = 1.0
    return torch.from_numpy(x)


def _save(tmp_path, module, name="m", **params):
    meta = build_metadata(kind="ca_dqn_lead_v1", dt=0.01, omega_bounds=(-15.0, 15.0),
                          normalization="none", training_config={"algorithm": "dqn_lead", "params": {}},
                          seed=3, name=name, lead_dqn_params=LeadDQNParams(**params).to_dict())
    return save_policy(module, tmp_path / f"{name}.pt", meta)[0]


def test_a_lead_is_chosen_only_beyond_the_margin():
    m = MarginQ(_Table(), decision_margin=0.2)
    assert int(m(_x([0.0, 0.1, 0.15, 0, 0, 0, 0])).argmax()) == 0      # best lead +0.15 < 0.2
    assert int(m(_x([0.0, 0.1, 0.25, 0, 0, 0, 0])).argmax()) == 2      # +0.25 > 0.2
    assert int(MarginQ(_Table())(_x([0.0, 0.1, 0.15, 0, 0, 0, 0])).argmax()) == 2  # greedy


def test_the_switch_margin_holds_the_current_regime():
    m = MarginQ(_Table(), decision_margin=0.0, switch_margin=0.1)
    q = [0.0, 0.0, 0.3, 0.35, 0, 0, 0]
    assert int(m(_x(q, regime=2)).argmax()) == 2   # lead 0.6 better by 0.05 < 0.1: stay
    assert int(m(_x(q, regime=0)).argmax()) == 3
    assert int(m(_x([0.05, 0, 0.0, 0, 0, 0, 0], regime=2)).argmax()) == 2  # naive must beat it by 0.1


def test_round_trip_margins_and_refusal(tmp_path):
    torch.manual_seed(0)
    net = FoldedQ().eval()
    p = _save(tmp_path, with_margins(net, LeadDQNParams(decision_margin=0.1, switch_margin=0.05)),
              decision_margin=0.1, switch_margin=0.05)
    pol = load_policy(p)
    assert module_margins(pol.module) == pytest.approx((0.1, 0.05))
    x = torch.randn(64, N_FEATURES)
    back = folded_from_module(pol.module)
    torch.testing.assert_close(back(x), net(x), atol=0, rtol=0)   # the same network underneath
    # metadata that names another margin than the module applies is refused, one line
    meta = json.loads(p.with_suffix(".json").read_text())
    meta["lead_dqn_params"]["decision_margin"] = 0.3
    p.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(PolicyError, match=r"m\.pt.*decision_margin is 0\.3, the module applies 0\.1"):
        load_policy(p)


def test_re_export_without_margins_is_the_plain_network(tmp_path):
    torch.manual_seed(0)
    net = FoldedQ().eval()
    p = _save(tmp_path, with_margins(net, LeadDQNParams(decision_margin=0.1)), decision_margin=0.1)
    plain = export_with_margins(p, tmp_path / "plain.pt", 0.0)
    pol0 = load_policy(plain)
    assert module_margins(pol0.module) == (0.0, 0.0)
    meta = json.loads(plain.with_suffix(".json").read_text())
    assert meta["lead_dqn_params"]["decision_margin"] == 0.0 and meta["evaluation"] is None
    assert meta["training_config"]["params"]["decision_margin"] == 0.0
    x = torch.randn(64, N_FEATURES)
    np.testing.assert_allclose(pol0.forward(x.numpy()), net(x).detach().numpy(), atol=1e-6)


def test_a_file_without_margins_loads_as_the_greedy_choice(tmp_path):
    p = _save(tmp_path, FoldedQ())
    meta = json.loads(p.with_suffix(".json").read_text())
    for k in ("decision_margin", "switch_margin"):
        del meta["lead_dqn_params"][k]    # the metadata of a file written before the margins
    p.with_suffix(".json").write_text(json.dumps(meta))
    pol = load_policy(p)
    assert module_margins(pol.module) == (0.0, 0.0)
    assert LeadDQNParams.from_dict(pol.metadata["lead_dqn_params"]).decision_margin == 0.0


def test_a_negative_margin_is_refused(tmp_path):
    with pytest.raises(ValueError, match="decision_margin must be >= 0"):
        LeadDQNParams(decision_margin=-0.1).validate()
