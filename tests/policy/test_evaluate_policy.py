"""chronos-sim evaluate-policy on a real TorchScript file (tiny simulated time)."""

import json
import subprocess
import sys

import numpy as np
import torch

from chronos_py.cli.sim import main as sim_main
from chronos_py.policy.export import build_metadata, save_policy
from chronos_py.policy.network import QNetwork
from chronos_py.policy.runtime import load_policy
from chronos_py.studies.evaluate_policy import LITERATURE_GROUPS, evaluate_policy_file


def _policy(tmp_path):
    torch.manual_seed(0)
    net = QNetwork()
    meta = build_metadata(dt=0.01, omega_bounds=(-15.0, 15.0), normalization="none",
                          training_config={}, seed=0, name="p")
    path, _ = save_policy(net, tmp_path / "p.pt", meta)
    ref = {f"l{i}.{k}": getattr(getattr(net, f"l{i}"), k).detach().numpy().tolist()
           for i in (1, 2, 3) for k in ("weight", "bias")}
    (tmp_path / "ref.json").write_text(json.dumps(ref))
    return path, tmp_path / "ref.json"


def test_policy_and_same_weights_as_reference_agree(tmp_path):
    path, ref = _policy(tmp_path)
    rep = evaluate_policy_file(path, seconds=1.0, reps=2, reference_json=ref, sweep=[3.0, 4.0, 5.0])
    assert set(rep["groups"]) == {g.key for g in LITERATURE_GROUPS}
    for key, grp in rep["groups"].items():
        # the TorchScript policy and the numpy MLP on the same weights act identically
        assert abs(grp["policy"]["r_net"] - grp["reference"]["r_net"]) < 1e-6
        for cond in ("none", "policy", "naive", "best_fixed"):
            assert 0.0 <= grp[cond]["r_net"] <= 1.0 and 0.0 <= grp[cond]["r_tot"] <= 1.0
        assert grp["best_fixed"]["omega"] in (3.0, 4.0, 5.0)
        base = grp["none"]["r_net"]
        assert np.isclose(grp["naive"]["increase_r_net_pct"], 100 * (grp["naive"]["r_net"] - base) / base)
    s = rep["summary"]["groups"]["alderisio_g1"]
    assert set(s) >= {"r_net", "meets_paper_ca", "meets_best_fixed", "best_fixed_omega"}


def test_cli_json_and_update_metadata(tmp_path, capsys):
    path, _ = _policy(tmp_path)
    rc = sim_main(["evaluate-policy", str(path), "--json", "--seconds", "0.5", "--reps", "1",
                   "--update-metadata", "--delay", "0.05", "--jitter-std", "0.0"])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["settings"]["delay_s"] == 0.05 and rep["settings"]["jitter_std"] == 0.0
    assert load_policy(path).metadata["evaluation"]["groups"]["calabrese"]["r_net"] == \
        round(rep["groups"]["calabrese"]["policy"]["r_net"], 4)
    assert sim_main(["evaluate-policy", str(path), "--seconds", "-1"]) == 2


def test_random_phases_start_every_condition_from_the_same_draw(tmp_path, capsys):
    path, _ = _policy(tmp_path)
    rc = sim_main(["evaluate-policy", str(path), "--json", "--seconds", "0.02", "--reps", "3",
                   "--random-phases", "--jitter-std", "0.0"])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["settings"]["theta0"] == "uniform, per repetition"
    g = rep["groups"]["alderisio_g1"]
    # from pi/2 every start is synchronized (r = 1); from random phases it is not
    assert g["none"]["r_net"] < 0.9
    # two steps barely move anyone: the policy's and the naive avatar's humans start from the same draw
    assert abs(g["policy"]["r_net"] - g["naive"]["r_net"]) < 0.02
    same = evaluate_policy_file(path, seconds=0.02, reps=3, jitter_std=0.0, random_phases=True)
    assert same["groups"]["alderisio_g1"]["none"]["r_net"] == g["none"]["r_net"]  # seeded
