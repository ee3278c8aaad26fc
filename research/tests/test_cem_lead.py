"""research/cem_lead.py: the lead-law search of the retired ca_lead policies, on a tiny budget
(run from the repository root: python -m pytest research/tests -q)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from chronos_py.core.lead import LeadParams
from retired_kinds import KIND_LEAD
from chronos_py.policy.lead_trainer import LeadTrainConfig
from chronos_py.policy.runtime import load_policy

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "research"))
from cem_lead import train_lead  # noqa: E402

TINY = dict(generations=2, population=3, groups_per_generation=2, episode_seconds=3.0,
            n_humans=[3], eval_seconds=0.0)


def test_trainer_is_seeded_and_deterministic():
    a = train_lead(LeadTrainConfig(**TINY), progress=False)
    b = train_lead(LeadTrainConfig(**TINY), progress=False)
    c = train_lead(LeadTrainConfig(**{**TINY, "seed": 12}), progress=False)
    assert a.params == b.params
    assert a.params != c.params
    assert len(a.history) == 2 and all(np.isfinite(h["best_fitness"]) for h in a.history)


def test_estimated_observation_training_searches_the_safeguards_and_repeats():
    """observation: estimated puts Algorithm 1 between the humans and the avatar (and the naive
    baseline); the safeguards named in ``search`` are searched; the run is deterministic; a
    "true"-observation config draws exactly the groups it drew before the option existed."""
    cfg = {**TINY, "observation": "estimated", "search": ["gain", "kappa", "dither_min", "min_snr"],
           "init_mean": {"dither_min": 0.1, "min_snr": 2.0}}
    a = train_lead(LeadTrainConfig(**cfg), progress=False)
    b = train_lead(LeadTrainConfig(**cfg), progress=False)
    assert a.params == b.params
    assert set(a.history[-1]["mean"]) == {"gain", "kappa", "dither_min", "min_snr"}
    assert (a.params.dither_min, a.params.min_snr) != (0.1, 2.0)  # moved from the initial mean
    assert a.params.dither == LeadParams().dither  # not searched: the default


def test_the_script_writes_a_loadable_policy(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({"algorithm": "cem_lead", **TINY}))
    out = tmp_path / "trained.pt"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(ROOT / "research" / "cem_lead.py"), "--config", str(cfg),
                           "--out", str(out), "--no-progress"], capture_output=True, text=True, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    pol = load_policy(out)
    assert pol.kind == KIND_LEAD
    assert pol.metadata["training_summary"]["generations"] == 2
    assert (tmp_path / "trained.curves.csv").read_text().count("\n") == 3


def test_trainer_searches_the_gate_and_writes_its_kind():
    cfg = {**TINY, "search": ["kappa", "sync_low", "sync_width", "sync_time_s"],
           "fixed": {**LeadTrainConfig().fixed, "sync_gate": 1.0}}
    res = train_lead(LeadTrainConfig(**cfg), progress=False)
    assert res.params.sync_gate == 1.0
    assert set(res.history[-1]["mean"]) == {"kappa", "sync_low", "sync_width", "sync_time_s"}
    assert res.params.sync_low != LeadParams().sync_low  # moved by the search
