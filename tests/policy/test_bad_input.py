"""Bad policy files are refused at load with one line naming the file and the problem: corrupt
files (whatever their metadata), unknown kinds, metadata that contradicts its module. Every file
here is written by the test (real TorchScript, then damaged)."""

import json

import numpy as np
import pytest
import torch

from chronos_py.policy import PolicyError, load_policy
from chronos_py.policy.export import LeadLaw, build_metadata, lead_law_module, save_policy
from chronos_py.policy.kinds import KIND_DQN_LEAD, KIND_PAPER, KIND_PLAN
from chronos_py.policy.network import QNetwork


def _meta(kind=KIND_PAPER, **kw):
    extra = {}
    if kind == KIND_DQN_LEAD:
        from chronos_py.policy.lead_dqn import LeadDQNParams

        extra["lead_dqn_params"] = LeadDQNParams().to_dict()
    if kind == KIND_PLAN:
        from chronos_py.core.planner import PlanParams

        extra["plan_params"] = PlanParams().to_dict()
    return build_metadata(kind=kind, dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={}, seed=0, name="bad", commit="test", **{**extra, **kw})


def _good(tmp_path, name="good"):
    torch.manual_seed(0)
    path, mp = save_policy(QNetwork(3), tmp_path / f"{name}.pt", _meta())
    return path, mp


def _refused(path, *needles):
    """The PolicyError of loading ``path``: one line, naming the file, containing ``needles``."""
    with pytest.raises(PolicyError) as info:
        load_policy(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg, msg
    for n in needles:
        assert n in msg, msg
    return msg


@pytest.mark.parametrize("damage", ["truncated", "flipped", "empty", "text", "state_dict"])
@pytest.mark.parametrize("with_metadata", [True, False])
def test_a_corrupt_file_says_it_is_corrupt_not_that_its_metadata_is_missing(tmp_path, damage,
                                                                             with_metadata):
    path, mp = _good(tmp_path)
    raw = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "flipped":  # the zip's central directory overwritten
        path.write_bytes(raw[:-200] + bytes(200))
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "text":
        path.write_text("not a policy\n")
    else:  # a torch.save'd state dict: a valid zip, not a TorchScript module
        torch.save(QNetwork(3).state_dict(), path)
    if not with_metadata:
        mp.unlink()
    msg = _refused(path, "corrupt")
    assert "metadata" not in msg


def test_corrupt_metadata_says_the_metadata_is_corrupt(tmp_path):
    path, mp = _good(tmp_path)
    mp.write_text(mp.read_text()[:40])
    _refused(path, "metadata good.json is corrupt")
    mp.write_bytes(b"\xff\xfe\x00garbage")
    _refused(path, "metadata good.json is corrupt")


def test_missing_metadata_beside_a_good_file(tmp_path):
    path, mp = _good(tmp_path)
    mp.unlink()
    _refused(path, "metadata file good.json is missing")


def test_unknown_kind(tmp_path):
    path, mp = _good(tmp_path)
    meta = json.loads(mp.read_text())
    meta["kind"] = "ca_dqn_v9"
    mp.write_text(json.dumps(meta))
    _refused(path, "unknown kind 'ca_dqn_v9'", KIND_PAPER)


@pytest.mark.parametrize("case", ["dqn_meta_law_module", "law_meta_dqn_module", "wrong_input_width",
                                  "lead_dqn_width", "ungated_module_gated_kind", "gain"])
def test_metadata_that_contradicts_its_module(tmp_path, case):
    from chronos_py.core.planner import PlanParams

    torch.manual_seed(0)
    if case == "dqn_meta_law_module":  # a ca_dqn_v1 file whose module outputs one frequency
        module, meta = torch.nn.Sequential(torch.nn.Linear(3, 1)), _meta(KIND_PAPER)
        needles = ("contradicts the module", "(1,)", "(11,)")
    elif case == "law_meta_dqn_module":  # a planner file holding a Q network (11 outputs)
        module, meta = QNetwork(5), _meta(KIND_PLAN)
        needles = ("contradicts the module", "(11,)", "(1,)")
    elif case == "wrong_input_width":
        module, meta = QNetwork(4), _meta(KIND_PAPER)
        needles = ("contradicts the module", "(B, 3)")
    elif case == "lead_dqn_width":  # the lead kind's 18 features into a 5-input network
        module, meta = QNetwork(5), _meta(KIND_DQN_LEAD)
        needles = ("contradicts the module", "(B, 18)")
    elif case == "ungated_module_gated_kind":  # the planner's law without its gate g
        module, meta = LeadLaw(PlanParams().gain, gated=False), _meta(KIND_PLAN)
        needles = ("contradicts the module", "g * gain")
    else:  # the law's gain differs from plan_params.gain
        module, meta = lead_law_module(KIND_PLAN, PlanParams().gain + 1.0), _meta(KIND_PLAN)
        needles = ("contradicts the module", f"gain = {PlanParams().gain:.4g}")
    path, _ = save_policy(module, tmp_path / f"{case}.pt", meta)
    _refused(path, *needles)


def test_a_good_file_loads_and_a_missing_one_is_named(tmp_path):
    path, _ = _good(tmp_path)
    assert load_policy(path).forward(np.zeros((1, 3), np.float32)).shape == (1, 11)
    with pytest.raises(PolicyError, match="nowhere.pt.*not found"):
        load_policy(tmp_path / "nowhere.pt")
