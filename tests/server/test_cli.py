"""chronos-server / chronos-synth as real subprocesses (tiny budgets)."""

import re
import subprocess
import sys

import pytest
import zenoh

from server_helpers import router_config
from chronos_py.wire.zconfig import free_tcp_port

pytestmark = pytest.mark.integration

SERVER = [sys.executable, "-m", "chronos_py.cli.server"]
SYNTH = [sys.executable, "-m", "chronos_py.cli.synth"]


def test_docstrings_open_with_a_command():
    import chronos_py.cli.server as s
    import chronos_py.cli.synth as y
    assert s.__doc__.startswith("chronos-server ") and y.__doc__.startswith("chronos-synth ")


@pytest.mark.parametrize("args,needle", [
    (["--participants", "0"], "participant count"),
    (["--session", "a/b"], "session id"),
    (["--synthetic", "x"], "bad participant id"),
    (["--cfg", "novalue"], "KEY:VALUE"),
    (["--graph", "custom", "--edges", "1-9"], "not in the roster"),
])
def test_bad_arguments_one_line_error(args, needle):
    out = subprocess.run(SERVER + ["--listen", "tcp/127.0.0.1:0"] + args, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2
    assert needle in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_synth_bad_profile_names_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nn_humans: 0\ncoupling: {c: 1}\nfrequencies: {kind: fixed, means: [1]}\n")
    out = subprocess.run(SYNTH + ["--profile", str(bad), "--connect", "tcp/127.0.0.1:9"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "bad.yaml" in out.stderr and "n_humans" in out.stderr


def test_free_session_with_synthetic_humans_records_mcap(tmp_path):
    from chronos_py.recording.reader import RecordingReader

    out = subprocess.run(SERVER + ["--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting", "--participants", "3",
                                   "--synthetic", "3", "--countdown", "0.5", "--duration", "2", "--avatar", "naive",
                                   "--questionnaire", "--record", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    port = int(re.match(r"LISTENING tcp/127\.0\.0\.1:(\d+)$", lines[0]).group(1))
    assert port > 0
    summary = [ln for ln in lines if ln.startswith("<r_net>=")][0]
    assert "answers=3" in summary and "rejected=0" in summary
    files = list(tmp_path.glob("*.mcap"))
    assert len(files) == 1
    rec = RecordingReader(files[0])
    topics = set(rec.topics)
    for t in ("/hand", "/view", "/phases", "/avatar", "/presence", "/control", "/slots", "/trial_config",
              "/prompt", "/answer", "/ack", "/latency", "/tick_stats"):
        assert t in topics, (t, topics)
    hands = [m for m in rec.messages(["/hand"])]
    assert len(hands) > 3 * 40  # > 1 s of samples from each of 3


def test_server_joins_an_existing_router_with_connect():
    port = free_tcp_port()
    with zenoh.open(router_config(port)):
        synth = subprocess.Popen(SYNTH + ["--participants", "2", "--connect", f"tcp/127.0.0.1:{port}",
                                          "--no-multicast-scouting", "--duration", "20"])
        try:
            out = subprocess.run(SERVER + ["--connect", f"tcp/127.0.0.1:{port}", "--no-multicast-scouting",
                                           "--participants", "2", "--countdown", "0.3", "--duration", "1.5",
                                           "--wait-timeout", "15"], capture_output=True, text=True, timeout=90)
        finally:
            synth.wait(30)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("CONNECTED tcp/127.0.0.1:")
    m = re.search(r"accepted=(\d+)", out.stdout)
    assert m and int(m.group(1)) > 2 * 40, out.stdout
    assert synth.returncode == 0  # it saw the session's end and left


def test_missing_policy_is_a_clear_error(tmp_path):
    out = subprocess.run(SERVER + ["--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting", "--avatar", "ca",
                                   "--policy", str(tmp_path / "nope.pt"), "--duration", "1"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "nope.pt" in out.stderr and "not found" in out.stderr
