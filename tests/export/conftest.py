"""A real session killed and resumed: the bundled demo protocol with short timings, run by
chronos-server with 5 synthetic humans over Zenoh on loopback, SIGKILLed in its third trial and
resumed (``S.mcap`` truncated, ``S.resume1.mcap`` finished). Recorded once per test run."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from chronos_py.resources import data_dir

BIN = Path(sys.executable).parent


def _server(*args, cwd: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "chronos_py.cli.server", *args, "--synthetic", "5", "--listen",
           "tcp/127.0.0.1:0", "--no-multicast-scouting"]
    return subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def _short_demo(folder: Path) -> Path:
    text = (data_dir("protocols") / "demo.yaml").read_text()
    for k, v in {"trial_s": 2, "countdown_s": 0.5, "rest_s": 0.2, "timeout_s": 3}.items():
        text, n = re.subn(rf"(\n\s*{k}:) [0-9.]+", rf"\1 {v}", text)
        assert n == 1, k
    p = folder / "demo_short.yaml"
    p.write_text(text)
    return p


@pytest.fixture(scope="session")
def resumed_session(tmp_path_factory) -> tuple[Path, Path]:
    """(S.mcap killed mid-trial, S.resume1.mcap finished) of one real session."""
    tmp = tmp_path_factory.mktemp("resumed_session")
    rec = tmp / "rec"
    proto = _short_demo(tmp)
    proc = _server("--protocol", str(proto), "--record", str(rec), cwd=tmp)
    killed, lines = False, []
    try:
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if re.match(r"\[3/6\] \S+: trial", line):
                time.sleep(1.0)
                os.killpg(proc.pid, signal.SIGKILL)
                killed = True
                break
    finally:
        if proc.poll() is None and not killed:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
        proc.stdout.close()
    assert killed, "".join(lines)[-3000:]
    (first,) = rec.glob("*.mcap")
    proc2 = _server("--resume", str(first), "--record", str(rec), cwd=tmp)
    try:
        out, _ = proc2.communicate(timeout=150)
    except subprocess.TimeoutExpired:
        os.killpg(proc2.pid, signal.SIGKILL)
        out, _ = proc2.communicate()
        pytest.fail(f"resumed server did not finish:\n{out[-3000:]}")
    assert proc2.returncode == 0, out[-3000:]
    second = rec / f"{first.stem}.resume1.mcap"
    assert second.exists(), out[-3000:]
    return first, second
