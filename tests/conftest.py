"""Fixtures shared by the whole suite.

``demo_recording``: the README's demo session (``./run.sh demo``), recorded once per test run and
read by the protocol, recording, analysis and replay tests. Under pytest-xdist every worker has
its own base temp dir inside one shared folder; the first worker that needs the recording makes
it there under a file lock, the others wait for it and read the same file.

The real-time suites (40 Hz deadlines asserted over real Zenoh) share the xdist group "realtime":
they run one after another on one worker, never two at once.

``simulated_recording`` / ``short_recording``: simulated sessions written as recordings (no
network), also once per run.

``tracking_policy``: the hand-written phase-tracking TorchScript policy (benchmarks/standin_policy.py,
the one the capacity benchmark falls back on), written where a test asks.
"""

from __future__ import annotations

import fcntl
import importlib.util
import json
import os
import re
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

# The demo's command line: run.sh's flags (`./run.sh demo`) with multicast scouting off, so that
# concurrent test runs on one machine cannot find each other.
DEMO_ARGS = ("--protocol", "demo.yaml", "--synthetic", "5", "--listen", "tcp/127.0.0.1:0",
             "--no-multicast-scouting")
DEMO_TIMEOUT_S = 100.0


def pytest_collection_modifyitems(items):
    # The tests that read the demo session run on one worker (pytest-xdist --dist loadgroup), so
    # that one worker, not several, waits while it is recorded.
    for item in items:
        if {"demo_recording", "demo_session"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.xdist_group("demo"))


def shared_tmp(tmp_path_factory) -> Path:
    """A folder shared by all workers of this test run (the run's own base temp dir when serial)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@contextmanager
def file_lock(path: Path):
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _record_demo(folder: Path) -> dict:
    """Run the demo session into ``folder``; returns what the tests read (or the failure)."""
    folder.mkdir(parents=True, exist_ok=True)
    cmd = [str(BIN / "chronos-server"), *DEMO_ARGS, "--record", str(folder / "rec")]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=folder, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)  # own process group: the synthetic humans go with it
    try:
        out, _ = proc.communicate(timeout=DEMO_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return {"error": f"the demo session did not finish in {DEMO_TIMEOUT_S:g} s", "output": out}
    wall_s = time.monotonic() - t0
    (folder / "demo_session.log").write_text(out)
    found = re.findall(r"^recording: (.+\.mcap)$", out, re.M)
    if proc.returncode != 0 or not found:
        return {"error": f"the demo session exited {proc.returncode} (recording line: {bool(found)})",
                "output": out}
    path = Path(found[-1])
    if not path.is_absolute():
        path = folder / path
    return {"recording": str(path), "log": str(folder / "demo_session.log"), "wall_s": wall_s}


def once_per_run(tmp_path_factory, name: str, make) -> dict:
    """``make(folder) -> dict`` (JSON-able) run once per test run, whatever the number of workers:
    the first caller runs it under a file lock, the others wait and read its result."""
    shared = shared_tmp(tmp_path_factory)
    result_file = shared / f"{name}.json"
    with file_lock(shared / f"{name}.lock"):
        if not result_file.exists():
            result_file.write_text(json.dumps(make(shared / name)))
    return json.loads(result_file.read_text())


@pytest.fixture(scope="session")
def demo_session(tmp_path_factory) -> dict:
    """The demo session's run: ``recording`` (path of the .mcap), ``log`` (the server's console
    output), ``wall_s``. Fails every test that needs it, with the server's output, when the
    session did not finish (recorded once: later tests get the same failure at once)."""
    result = once_per_run(tmp_path_factory, "demo_session", _record_demo)
    if "error" in result:
        pytest.fail(f"{result['error']}:\n{result['output'][-3000:]}")
    return result


@pytest.fixture(scope="session")
def demo_recording(demo_session) -> Path:
    """The .mcap of the README's demo session (demo.yaml, 5 synthetic humans, the bundled CA
    policy, real Zenoh on loopback), recorded once per test run. Read it, never write it."""
    return Path(demo_session["recording"])


def _simulated(name: str, **kw):
    def make(folder: Path) -> dict:
        from chronos_py.analysis.simulated_session import write_simulated_session

        folder.mkdir(parents=True, exist_ok=True)
        return {"recording": str(write_simulated_session(folder / f"{name}.mcap", **kw))}
    return make


@pytest.fixture(scope="session")
def simulated_recording(tmp_path_factory) -> Path:
    """A simulated 12-trial session written as a recording (no network), once per test run."""
    return Path(once_per_run(tmp_path_factory, "simulated_session", _simulated("simulated_session", seed=11))["recording"])


@pytest.fixture(scope="session")
def short_recording(tmp_path_factory) -> Path:
    """3 short simulated trials (Solo, P, CA): for tests that rewrite or replay a whole file."""
    make = _simulated("short_session", seed=2, conditions=("Solo", "P", "CA"), trial_s=1.5, rest_s=0.25)
    return Path(once_per_run(tmp_path_factory, "short_session", make)["recording"])


def _standin_module():
    spec = importlib.util.spec_from_file_location("standin_policy", ROOT / "benchmarks" / "standin_policy.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def tracking_policy():
    """``make(path, dt=0.025) -> path``: writes the hand-written phase-tracking TorchScript policy
    (real file, real metadata) to ``path``."""
    return _standin_module().write_tracking_policy
