"""`chronos-sim all --quick` end to end (real CLI, real TorchScript policy), plus determinism."""

import csv
import json
import math
import subprocess
import sys

import pytest

from chronos_py.studies import common, literature_table


@pytest.mark.integration
@pytest.mark.slow
def test_all_quick_writes_every_study(tmp_path, standin_policy):
    out = tmp_path / "results"
    proc = subprocess.run([sys.executable, "-m", "chronos_py.cli.sim", "all", "--quick", "--out", str(out),
                           "--policy", str(standin_policy), "--compare-policy", "none", "--no-progress"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for study, files in {"theorem": ["theorem.png", "theorem.json"],
                         "robustness": ["robustness.png", "robustness.csv", "robustness.json"],
                         "literature-table": ["table1.png", "table1.csv", "table1.json"],
                         "frequency-sweep": ["frequency_sweep.png", "sweep.csv", "ca_run1.csv"],
                         "degree": ["degree.png", "degree.csv", "degree_runs.csv"],
                         "delay": ["delay.png", "delay.csv", "delay.json"]}.items():
        for f in files + ["summary.md"]:
            assert (out / study / f).stat().st_size > 0, (study, f)
        assert "paper" in (out / study / "summary.md").read_text() or study == "delay"
    th = json.loads((out / "theorem" / "theorem.json").read_text())
    assert th["max_abs_error_rad"] < 1e-6 and abs(th["nu"] - 1.760173) < 1e-6
    rob = json.loads((out / "robustness" / "robustness.json").read_text())
    assert set(rob["area_fraction_ge_0.9"]) == {"none", "standin"}
    assert all(0 <= v <= 1 for v in rob["area_fraction_ge_0.9"].values())
    rows = list(csv.DictReader(open(out / "robustness" / "robustness.csv")))
    assert len(rows) == 16  # 4 x 4 quick grid
    tab = list(csv.DictReader(open(out / "literature-table" / "table1.csv")))
    assert {r["condition"] for r in tab} == {"none", "standin", "naive", "best fixed"}
    for r in tab:
        assert 0 < float(r["r_net"]) <= 1 and math.isfinite(float(r["rho_net"]))
    deg = list(csv.DictReader(open(out / "degree" / "degree_runs.csv")))
    assert len(deg) == (7 + 7 + 1) * 2 * 2  # quick: d_a in {1, 6, 7}, 2 runs, CA + naive
    idx = (out / "index.md").read_text()
    assert all(s in idx for s in ("robustness", "delay", "degree"))


def test_literature_table_is_deterministic(tmp_path, standin_policy):
    av = [common.policy_avatar(standin_policy)]
    a = literature_table.run_study(tmp_path / "a", av, quick=True, seed=3, progress=False,
                                   groups=("calabrese2022",))
    b = literature_table.run_study(tmp_path / "b", av, quick=True, seed=3, progress=False,
                                   groups=("calabrese2022",))
    ja = json.loads((a.out / "table1.json").read_text())["groups"]
    jb = json.loads((b.out / "table1.json").read_text())["groups"]
    assert ja == jb
    c = literature_table.run_study(tmp_path / "c", av, quick=True, seed=4, progress=False,
                                   groups=("calabrese2022",))
    assert json.loads((c.out / "table1.json").read_text())["groups"] != ja


def test_bad_policy_is_a_clear_cli_error(tmp_path, capsys):
    from chronos_py.cli import sim  # the CLI's entry point, in this process

    code = sim.main(["degree", "--quick", "--out", str(tmp_path), "--policy", str(tmp_path / "nope.pt")])
    assert code == 2 and "nope.pt" in capsys.readouterr().err


@pytest.mark.integration
def test_theorem_cli_writes_the_figure(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "chronos_py.cli.sim", "theorem", "--json", "--omega1", "4.6",
                           "--omega2", "3.4", "--c", "0.5", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["locks"] is True
    assert (tmp_path / "theorem.png").stat().st_size > 0
    rows = list(csv.DictReader(open(tmp_path / "theorem_lock.csv")))
    assert len(rows) == 25
    for r in rows:
        assert abs(float(r["theta12_theory"]) - float(r["theta12_simulated"])) < 1e-6
