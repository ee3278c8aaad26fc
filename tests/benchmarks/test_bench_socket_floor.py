"""benchmarks/bench_socket_floor.py with a tiny budget: real TCP connections on loopback between
two child processes; checks that the serving process ran its ticks for every connection and
counted its own CPU; no timing is asserted."""

import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from bench_socket_floor import TICK_S, measure_floor  # noqa: E402


def test_the_floor_serves_every_connection_and_counts_its_cpu():
    r = measure_floor(3, seconds=1.0)
    assert r["n"] == 3
    assert r["ticks"] >= 0.5 * r["seconds"] / TICK_S  # it ran its 40 Hz sends, not one burst
    assert r["cpu_pct"] > 0 and r["cpu_ms_per_participant_s"] == pytest.approx(10.0 * r["cpu_pct"] / 3)
