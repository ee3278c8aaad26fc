"""chronos-server's start-up and shutdown paths as real processes and files: a listen address in
use, failed starts leave no recording, --resume writes beside the resumed file, and the synthetic
humans of --synthetic end with a server killed by SIGKILL."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from chronos_py.cli.lifecycle import address_in_use_error, listen_in_use

pytestmark = pytest.mark.integration

SERVER = [sys.executable, "-m", "chronos_py.cli.server"]

TINY = textwrap.dedent("""\
    version: 1
    name: tiny
    participants: 2
    seed: 1
    timing: {trial_s: 1, countdown_s: 0.2, rest_s: 0, wait_timeout_s: 30}
    graphs:
      all: {kind: complete}
    conditions:
      P: {graph: all, questionnaire: false}
    blocks:
      - {conditions: [P], repeats: 1, order: fixed}
    """)


@pytest.fixture
def taken_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        yield s.getsockname()[1]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


@pytest.mark.parametrize("mode", ["free", "protocol"])
def test_listen_address_in_use_is_one_line_exit_2_and_no_recording(tmp_path, taken_port, mode):
    rec = tmp_path / "rec"
    args = ["--listen", f"tcp/127.0.0.1:{taken_port}", "--no-multicast-scouting", "--record", str(rec)]
    if mode == "protocol":
        (tmp_path / "tiny.yaml").write_text(TINY)
        args += ["--protocol", str(tmp_path / "tiny.yaml")]
    out = subprocess.run(SERVER + args, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert f"tcp/127.0.0.1:{taken_port}" in lines[0] and "in use" in lines[0]
    assert list(tmp_path.rglob("*.mcap")) == []


def test_zenohs_own_in_use_error_is_recognised(taken_port):
    """The port taken between the check and Zenoh's open: Zenoh's error is mapped too."""
    import zenoh
    from chronos_py.wire.zconfig import make_config
    ep = f"tcp/127.0.0.1:{taken_port}"
    assert listen_in_use([ep]) == ep
    assert listen_in_use(["tcp/127.0.0.1:0", "udp/127.0.0.1:0"]) is None
    with pytest.raises(Exception) as exc_info:
        zenoh.open(make_config("router", [ep], [], multicast_scouting=False))
    assert address_in_use_error(exc_info.value), str(exc_info.value)
    assert not address_in_use_error(ValueError("bad policy"))


def test_a_failed_start_leaves_no_recording(tmp_path):
    # the recorder opens before the policy is loaded; a missing policy fails the start
    out = subprocess.run(SERVER + ["--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting",
                                   "--avatar", "ca", "--policy", str(tmp_path / "missing.pt"),
                                   "--record", str(tmp_path / "rec")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert "missing.pt" in out.stderr
    assert list(tmp_path.rglob("*.mcap")) == []
    assert "recording:" not in out.stdout


def test_resume_writes_beside_the_resumed_recording(tmp_path):
    data, elsewhere = tmp_path / "data", tmp_path / "cwd"
    elsewhere.mkdir()
    (tmp_path / "tiny.yaml").write_text(TINY)
    common = ["--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting", "--synthetic", "2"]
    first = subprocess.run(SERVER + common + ["--protocol", str(tmp_path / "tiny.yaml"), "--record", str(data)],
                           capture_output=True, text=True, timeout=120, cwd=elsewhere)
    assert first.returncode == 0, first.stdout[-2000:] + first.stderr[-2000:]
    (orig,) = data.glob("*.mcap")
    second = subprocess.run(SERVER + common + ["--resume", str(orig)], capture_output=True, text=True,
                            timeout=120, cwd=elsewhere)
    assert second.returncode == 0, second.stdout[-2000:] + second.stderr[-2000:]
    assert (data / f"{orig.stem}.resume1.mcap").is_file()
    assert not (elsewhere / "recordings").exists()
    assert re.search(rf"^recording: .*{re.escape(orig.stem)}\.resume1\.mcap$", second.stdout, re.M)


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_synthetic_humans_end_when_the_server_is_killed_9(tmp_path):
    proc = subprocess.Popen(SERVER + ["--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting",
                                      "--participants", "2", "--synthetic", "2", "--countdown", "0.2"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True)
    synth: list[int] = []
    try:
        for line in proc.stdout:
            if "p2 joined" in line or "p1 joined" in line:
                break
        else:
            pytest.fail("the synthetic humans never joined")
        synth = _children(proc.pid)
        assert len(synth) == 1 and _alive(synth[0])
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        t_end = time.monotonic() + 20
        while _alive(synth[0]) and time.monotonic() < t_end:
            time.sleep(0.1)
        assert not _alive(synth[0]), "the synthetic humans outlived the killed server"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(10)


@pytest.mark.skipif(os.name != "posix", reason="fork-style parent/child test")
def test_parent_watch_ends_an_orphan_without_pdeathsig(tmp_path):
    """The fallback: with PR_SET_PDEATHSIG unavailable the watch thread still ends the child."""
    flag, ready = tmp_path / "stopped", tmp_path / "ready"
    child = textwrap.dedent(f"""\
        import os, time
        import chronos_py.cli.lifecycle as lc
        lc._set_pdeathsig = lambda sig: False
        lc.die_with_parent(os.getppid(), lambda: open({str(flag)!r}, "w").close(), grace_s=0.5)
        open({str(ready)!r}, "w").close()
        time.sleep(600)
        """)
    middle = textwrap.dedent(f"""\
        import subprocess, sys, time
        subprocess.Popen([sys.executable, "-c", {child!r}])
        time.sleep(600)
        """)
    mid = subprocess.Popen([sys.executable, "-c", middle], start_new_session=True)
    try:
        t_end = time.monotonic() + 30
        while not ready.exists() and time.monotonic() < t_end:
            time.sleep(0.05)
        kids = _children(mid.pid)
        assert ready.exists() and len(kids) == 1
        os.kill(mid.pid, signal.SIGKILL)
        mid.wait(10)
        t_end = time.monotonic() + 15
        while _alive(kids[0]) and time.monotonic() < t_end:
            time.sleep(0.1)
        assert not _alive(kids[0]) and flag.exists()
    finally:
        try:
            os.killpg(mid.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_the_policy_step_note_is_printed_once_per_session(tmp_path):
    """Two CA trials: one information line before the session, no warning per trial."""
    proto = TINY.replace("name: tiny", "name: tiny_ca").replace(
        "conditions:\n", "policies:\n  ca: {file: ca_dqn.pt}\navatars:\n  ca: {kind: ca, policy: ca}\n"
        "conditions:\n").replace("P: {graph: all, questionnaire: false}",
                                  "CA: {graph: all, avatar: ca, attach: all, questionnaire: false}").replace(
        "{conditions: [P], repeats: 1", "{conditions: [CA], repeats: 2")
    (tmp_path / "tiny_ca.yaml").write_text(proto)
    out = subprocess.run(SERVER + ["--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting", "--synthetic", "2",
                                   "--protocol", str(tmp_path / "tiny_ca.yaml"), "--record", str(tmp_path / "rec")],
                         capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert len(re.findall(r"\[\d/2\] CA: trial", out.stdout)) == 2, out.stdout
    notes = [ln for ln in (out.stdout + out.stderr).splitlines() if "note:" in ln]
    assert len(notes) == 1, notes
    assert "ca_dqn.pt was trained with 10 ms steps" in notes[0] and "as in its training" in notes[0]
    assert "chronos-server WARNING" not in out.stderr, out.stderr  # no logged warning at all
