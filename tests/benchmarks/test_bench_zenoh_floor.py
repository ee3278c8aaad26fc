"""benchmarks/bench_zenoh_floor.py with a tiny budget: a real router and a real client session on
loopback, both child processes; checks that the client published on its grid, drained the views
and counted its own CPU; no timing is asserted."""

import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from bench_zenoh_floor import TICK_S, measure_zenoh_floor  # noqa: E402


def test_the_zenoh_floor_carries_every_participants_views_and_counts_its_cpu():
    r = measure_zenoh_floor(3, seconds=1.0)
    assert r["n"] == 3
    assert r["ticks"] >= 0.5 * r["seconds"] / TICK_S  # it ran its 40 Hz puts, not one burst
    assert r["views"] >= 3 * 0.5 * r["ticks"]  # the router's views reached the channels
    assert r["cpu_pct"] > 0 and r["cpu_ms_per_participant_s"] == pytest.approx(10.0 * r["cpu_pct"] / 3)
