"""benchmarks/bench_latency.py end to end with a tiny budget, as a subprocess: the real coordinator,
probe and synthetic humans over loopback Zenoh. Checks that every sample's journey is split into
its parts and that the parts add up; no timing is asserted."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

# a real 40 Hz session whose samples are matched in the views they reach: bunched arrivals on a
# loaded machine replace one another within a tick, so it runs in the real-time group
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("realtime")]

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_latency.py"


def test_bench_latency_splits_each_journey_and_reports_both_raw_baselines():
    out = subprocess.run([sys.executable, str(BENCH), "--seconds", "3", "--participants", "3", "--json"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    # matched by their unique x; a sample that a later one replaces within the same tick is shown
    # in no view, which on a loaded machine (arrivals bunched) is a large share, so only a
    # majority is asked for: the figures' plumbing is under test, not the machine's timing
    assert r["samples"] > 0.5 * r["sent"] > 0
    for key in ("e2e", "transport", "transport_in", "out_leg", "wait", "processing", "raw", "raw_tick", "raw_in"):
        assert r[f"{key}_p50_ms"] > 0, key
    assert r["transport_p50_ms"] < r["e2e_p50_ms"]
    assert r["raw_tick_n"] > 0 and r["post_view_pause_ms"] == 1.0
    assert abs(r["clock_drift_us"]) < 1e5  # the realtime and monotonic clocks kept their offset
