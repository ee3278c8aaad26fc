"""benchmarks/bench_browser.py end to end with a tiny budget, as a subprocess: the coordinator, the
pages' process, emulated browsers over real WebSockets and native clients over loopback Zenoh.
Checks that every mode ran with every participant present and that the pages' process's CPU is
counted for the browsers; no timing is asserted."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.integration, pytest.mark.slow]

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_browser.py"


def test_bench_browser_runs_every_mode_and_counts_the_pages_process():
    out = subprocess.run([sys.executable, str(BENCH), "--sizes", "4", "--seconds", "3", "--repeats", "1",
                          "--in-process", "--json"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    r, _ = json.JSONDecoder().raw_decode(out.stdout)
    rows = {row["mode"]: row for row in r["rows"]}
    assert set(rows) == {"native", "browser", "in-process"}
    for row in rows.values():
        assert row["present"] == 4 and row["ticks"] > 0, row
    assert rows["browser"]["pages_cpu_pct"] > 0  # the pages' process serves the browsers: counted
    assert rows["native"]["pages_cpu_pct"] == 0 == rows["in-process"]["pages_cpu_pct"]
    windows = {w["mode"]: w for w in r["results"][0]["windows"]}
    assert windows["browser"]["frames_per_s_min"] > 0 and windows["in-process"]["frames_per_s_min"] > 0
    assert "largest number of browser participants" in out.stdout
