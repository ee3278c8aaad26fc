"""The lab's checks before a session: chronos-check PROTOCOL, chronos-client --check, and what a
missing or corrupt policy file says. Real files, real TorchScript, CLIs as subprocesses."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from chronos_py.resources import bundled_names, data_dir, find
from chronos_py.policy import DEFAULT_CA_POLICY

PY = [sys.executable, "-m"]


def run(*args, env=None, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([*PY, *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def test_chronos_check_bundled_demo_prints_schedule_and_timing():
    res = run("chronos_py.cli.check", "demo")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert f"policy ca: {DEFAULT_CA_POLICY} loaded (ca_dqn_lead_v1" in out
    assert "schedule: 6 trials" in out
    rows = [ln.split() for ln in out.splitlines() if ln[:4].strip().isdigit()]
    assert [r[0] for r in rows] == [str(i) for i in range(6)] and rows[0][2] == "Solo"
    assert {r[2] for r in rows} == {"Solo", "P", "CA", "NA", "CA-RC", "CA-RF"}
    # demo.yaml: countdown 1 + trial 4 + rest 0.5 per trial (6 trials), questionnaire up to 5 s in 5
    assert "whole session: 33 s if every questionnaire is answered at once, 58 s if every one " \
           "times out" in out
    assert "ready to run" in out and res.stderr == ""


def test_chronos_check_one_line_per_problem(tmp_path):
    text = (data_dir("protocols") / "demo.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("trial_s: 4", "trial_s: -4").replace("seed: 7", "seed: -1"))
    res = run("chronos_py.cli.check", str(bad))
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 2, res.stderr
    assert all(ln.startswith(f"chronos-check: {bad}:") for ln in lines)
    assert any("timing.trial_s" in ln for ln in lines) and any("seed" in ln for ln in lines)
    missing = tmp_path / "missing_policy.yaml"
    missing.write_text(text.replace(f"file: {DEFAULT_CA_POLICY}", "file: ca_nowhere.pt"))
    res = run("chronos_py.cli.check", str(missing))
    (line,) = res.stderr.strip().splitlines()
    assert res.returncode == 2 and "policies.ca" in line and "ca_nowhere.pt" in line
    assert "bundled policies: " + ", ".join(bundled_names("policies")) in line
    assert "ready to run" not in res.stdout
    res = run("chronos_py.cli.check", str(tmp_path / "nope.yaml"))
    assert res.returncode == 2 and "not found" in res.stderr


def test_missing_policy_lists_bundled_policies_only():
    with pytest.raises(FileNotFoundError) as e:
        find("policies", "no_such_policy.pt")
    msg = str(e.value)
    names = msg.split("bundled policies: ")[1].rstrip(")").split(", ")
    assert names == bundled_names("policies") and "ca_dqn" in names
    assert not any(n.endswith((".csv", ".png", ".yaml", ".json", ".pt")) for n in names)
    assert find("policies", "ca_dqn") == data_dir("policies") / "ca_dqn.pt"  # bare name


def test_corrupt_policy_file_says_corrupt(tmp_path):
    pytest.importorskip("torch")
    from chronos_py.policy.runtime import PolicyError, load_policy

    src = data_dir("policies") / "ca_dqn.pt"
    broken = tmp_path / "ca_dqn.pt"
    broken.write_bytes(src.read_bytes()[: src.stat().st_size // 2])  # a half-copied file
    (tmp_path / "ca_dqn.json").write_text((data_dir("policies") / "ca_dqn.json").read_text())
    with pytest.raises(PolicyError, match="corrupt") as e:
        load_policy(broken)
    assert str(broken) in str(e.value) and "\n" not in str(e.value)


def test_client_check_mouse_ok_on_a_display():
    res = run("chronos_py.cli.client", "--check", "--input", "mouse",
              env={"SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"})
    assert res.returncode == 0, res.stderr
    assert "input mouse: OK" in res.stdout and "pointer moves the ball" in res.stdout


def test_client_check_file_input(tmp_path):
    import numpy as np

    from chronos_py.clients.gui.input_devices import write_input_file

    p = write_input_file(tmp_path / "in.csv", np.arange(81) * 25_000_000, np.sin(np.arange(81) / 5))
    res = run("chronos_py.cli.client", "--check", "--input", f"file:{p}")
    assert res.returncode == 0 and "81 samples over 2 s" in res.stdout, res.stderr


def test_client_check_leap_without_bindings_or_service_says_so(tmp_path):
    res = run("chronos_py.cli.client", "--check", "--input", "leap")
    if "import failed" not in res.stderr:
        pytest.skip("Ultraleap bindings installed here")
    assert res.returncode == 2 and "NOT USABLE" in res.stderr and "tracking service" in res.stderr
    # bindings present but the service not running: the connection opens, no frame ever comes
    fake = tmp_path / "leap"
    fake.mkdir()
    (fake / "__init__.py").write_text(textwrap.dedent('''
        import contextlib
        class Listener:
            pass
        class TrackingMode:
            Desktop = 0
        class Connection:
            def add_listener(self, listener):
                self.listener = listener
            def open(self):
                return contextlib.nullcontext()
            def set_tracking_mode(self, mode):
                pass
    '''))
    pp = os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])
    res = run("chronos_py.cli.client", "--check", "--input", "leap", env={"PYTHONPATH": pp})
    (line,) = res.stderr.strip().splitlines()
    assert res.returncode == 2 and "no tracking frame" in line and "Ultraleap tracking service" in line


def test_client_without_participant_is_a_usage_error():
    res = run("chronos_py.cli.client")
    assert res.returncode == 2 and "--participant" in res.stderr
