"""benchmarks/bench_train.py's paced step timing with a tiny budget: the real default policy file
stepped at 40 Hz with pauses between steps; checks what was timed (every step, the decisions at
their share), not how fast."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from bench_train import bench_paced


def test_paced_steps_time_the_default_ca_its_decisions_and_both_baselines(capsys):
    r = bench_paced("ca_dqn_lead.pt", seconds=1.0)
    assert r["steps"] == 40
    assert r["decision_share"] == pytest.approx(1 / 40)  # one decision per second at 40 Hz
    for key in ("ca", "naive", "torch_op", "decision", "other"):
        p50, p99 = r[key]
        assert 0 < p50 <= p99
    out = capsys.readouterr().out
    assert "paced at 40 Hz, 40 steps" in out and "decision steps (2.5%)" in out
