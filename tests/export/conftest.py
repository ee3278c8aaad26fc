"""A real session killed and resumed: the bundled demo protocol with short timings, run by
chronos-server with 5 synthetic humans over Zenoh on loopback, SIGKILLed in its third trial and
resumed (``S.mcap`` truncated, ``S.resume1.mcap`` finished). Recorded once per test run."""

from __future__ import annotations

from pathlib import Path

import pytest
from session_helpers import demo_with_timing, finish, kill_in_trial, start_server


@pytest.fixture(scope="session")
def resumed_session(tmp_path_factory) -> tuple[Path, Path]:
    """(S.mcap killed mid-trial, S.resume1.mcap finished) of one real session."""
    tmp = tmp_path_factory.mktemp("resumed_session")
    rec = tmp / "rec"
    proto = demo_with_timing(tmp, trial_s=2, countdown_s=0.5, rest_s=0.2, timeout_s=3)
    kill_ns, lines = kill_in_trial(start_server("--protocol", str(proto), "--record", str(rec), cwd=tmp))
    assert kill_ns is not None, "".join(lines)[-3000:]
    (first,) = rec.glob("*.mcap")
    proc2 = start_server("--resume", str(first), "--record", str(rec), cwd=tmp)
    out = finish(proc2, 150)
    assert proc2.returncode == 0, out[-3000:]
    second = rec / f"{first.stem}.resume1.mcap"
    assert second.exists(), out[-3000:]
    return first, second
