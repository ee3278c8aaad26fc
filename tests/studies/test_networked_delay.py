"""chronos-sim netdelay: the networked delay proof's pipeline (real server + synthetic humans over
loopback Zenoh, real MCAP read back), its statistics and its derived inputs."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from math import comb
from pathlib import Path

import numpy as np
import pytest
import yaml

from chronos_py.profiles import load_profile
from chronos_py.protocol.schedule import make_schedule
from chronos_py.protocol.spec import load_protocol
from chronos_py.resources import data_dir
from chronos_py.studies import networked_delay as nd

BIN = Path(sys.executable).parent


def test_mann_whitney_exact_one_sided():
    # every x above every y: P(U = n m) = 1 / C(n + m, n) under H0
    r = nd.compare([3.0, 4.0, 5.0], [0.0, 1.0, 2.0])
    assert r["mannwhitney_method"] == "exact"
    assert r["mannwhitney_u"] == 9.0
    assert r["mannwhitney_p"] == pytest.approx(1 / comb(6, 3))
    # the other direction: U = 0, p = 1
    assert nd.compare([0.0, 1.0, 2.0], [3.0, 4.0, 5.0])["mannwhitney_p"] == pytest.approx(1.0)
    # Welch t against a hand computation
    x, y = np.array([0.5, 0.7, 0.6, 0.9]), np.array([0.4, 0.5, 0.45])
    va, vb = x.var(ddof=1) / 4, y.var(ddof=1) / 3
    r = nd.compare(x, y)
    assert r["welch_t"] == pytest.approx((x.mean() - y.mean()) / math.sqrt(va + vb))
    assert 0 < r["welch_p"] < 0.05
    # too few values: n/a, not a made-up p
    assert math.isnan(nd.compare([0.5], [0.1, 0.2])["mannwhitney_p"])


def test_derived_inputs(tmp_path):
    prof = nd.derived_profile("synthetic_delayed", 0.3, tmp_path / "p.yaml")
    p = load_profile(prof)
    assert [h.reaction_delay_s for h in p.humans] == [0.3] * 5
    base = load_profile("synthetic_delayed")
    assert [h.amplitude_pos for h in p.humans] == [h.amplitude_pos for h in base.humans]
    policy = data_dir("policies") / "ca_dqn_paper.pt"
    proto = nd.derived_protocol("delay_proof.yaml", policy, tmp_path / "proto.yaml", trials=2, trial_s=4)
    spec = load_protocol(proto)
    sched = make_schedule(spec, None)
    assert sorted(t.condition for t in sched.trials) == ["CA", "CA", "NA", "NA", "P", "P"]
    assert Path(yaml.safe_load(proto.read_text())["policies"]["ca"]["file"]) == policy.resolve()
    # the bundled protocol itself: 10 trials per condition
    full = make_schedule(load_protocol("delay_proof.yaml"), None)
    assert {c: sum(t.condition == c for t in full.trials) for c in nd.CONDITIONS} == {"P": 10, "CA": 10, "NA": 10}


@pytest.mark.integration
@pytest.mark.slow
def test_netdelay_quick_end_to_end(tmp_path):
    """`chronos-sim netdelay --quick`: one 3 s trial per condition in a real headless session."""
    out = tmp_path / "nd"
    proc = subprocess.run([str(BIN / "chronos-sim"), "netdelay", "--quick", "--out", str(out),
                           "--policy", "ca_dqn_paper.pt", "--delays", "0.2", "--no-progress"],
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    res = json.loads((out / "summary.json").read_text())
    assert res["failures"] == []
    assert res["policy"]["kind"] == "ca_dqn_v1" and len(res["policy"]["sha256"]) == 64
    r = res["delays"]["0.2"]
    rec = out / r["recording"]
    assert rec.exists() and rec.suffix == ".mcap"
    for c in nd.CONDITIONS:
        assert r["conditions"][c]["n"] == 1, c
        v = r["conditions"][c]["recorded_mean"]
        assert 0.0 < v <= 1.0, (c, v)
    # the humans really perceived 0.2 s late: the derived profile the session used
    assert {h.reaction_delay_s for h in load_profile(out / "tau_0.2" / "profile.yaml").humans} == {0.2}
    # each trial ran its own avatar: only CA trials carry the policy
    kinds = {t["condition"]: t["avatar"] for t in r["trials"]}
    assert kinds == {"P": "none", "CA": "ca", "NA": "naive"}
    # re-analysing the recording gives the same numbers (nothing hard-coded in the summary)
    again = nd.reanalyse(out)["delays"]["0.2"]
    for c in nd.CONDITIONS:
        assert again["conditions"][c]["recorded_mean"] == pytest.approx(r["conditions"][c]["recorded_mean"])
    assert set(again["tests"]) == {"CA>P", "CA>NA", "NA>CA", "NA>P"}
    assert "| 0.2 |" in (out / "summary.md").read_text()


def test_auto_picks_the_default_ca():
    path, why = nd.pick_policy("auto")
    assert path.name == nd.DEFAULT_CA_POLICY and why.startswith("auto")
    assert nd.pick_policy("ca_dqn.pt")[0].name == "ca_dqn.pt"
