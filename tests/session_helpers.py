"""Real chronos-server sessions as subprocesses for the kill-and-resume tests: start one with
synthetic humans on loopback, SIGKILL it part-way through a trial, wait for one to finish."""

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


def start_server(*args: str, cwd: Path, synthetic: int = 5) -> subprocess.Popen:
    """``chronos-server ARGS --synthetic N`` on a free loopback port, in its own process group (its
    synthetic humans go with it), stdout and stderr merged into ``proc.stdout``."""
    cmd = [str(BIN / "chronos-server"), *args, "--synthetic", str(synthetic), "--listen", "tcp/127.0.0.1:0",
           "--no-multicast-scouting"]
    return subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def demo_with_timing(folder: Path, policy_file: str | None = None, **timing: float) -> Path:
    """The bundled demo.yaml written to ``folder`` with its ``timing`` values replaced (each must
    occur once) and, given ``policy_file``, its CA policy replaced by that file."""
    from chronos_py.policy import DEFAULT_CA_POLICY

    text = (data_dir("protocols") / "demo.yaml").read_text()
    if policy_file is not None:
        text, n = re.subn(rf"file: {re.escape(DEFAULT_CA_POLICY)}", f"file: {policy_file}", text)
        assert n >= 1, "demo.yaml names no CA policy file"
    for k, v in timing.items():
        text, n = re.subn(rf"(\n\s*{k}:) [0-9.]+", rf"\1 {v}", text)
        assert n == 1, k
    p = folder / "demo_timed.yaml"
    p.write_text(text)
    return p


def kill_in_trial(proc: subprocess.Popen, trial: str = r"\[3/6\]", after_s: float = 1.0,
                  timeout_s: float = 120.0) -> tuple[int | None, list[str]]:
    """Read ``proc``'s output until the line that starts trial ``trial`` (a regex of its counter),
    then SIGKILL its process group ``after_s`` later. Returns (the kill's wall-clock time in ns, or
    None if the trial never started, and the lines read)."""
    lines: list[str] = []
    kill_ns = None
    try:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if re.match(trial + r" \S+: trial", line):
                time.sleep(after_s)
                kill_ns = time.time_ns()
                os.killpg(proc.pid, signal.SIGKILL)
                break
    finally:
        if proc.poll() is None and kill_ns is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
        proc.stdout.close()
    return kill_ns, lines


def finish(proc: subprocess.Popen, timeout_s: float) -> str:
    """Wait for ``proc`` to end and return its output; kill its group and fail the test after
    ``timeout_s``."""
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"server did not finish in {timeout_s} s:\n{out[-3000:]}")
    return out
