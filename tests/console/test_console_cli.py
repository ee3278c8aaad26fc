"""chronos-server's console flags, run as the real CLI (free session, synthetic humans, real
Zenoh on loopback)."""

from __future__ import annotations

import re
import subprocess
import sys
import time

import pytest
from console_helpers import http

pytestmark = pytest.mark.integration

SERVER = [sys.executable, "-m", "chronos_py.cli.server", "--listen", "tcp/127.0.0.1:0", "--no-multicast-scouting"]


def _until_console(proc, timeout=60.0) -> tuple[list[str], str | None]:
    lines, t_end = [], time.monotonic() + timeout
    while time.monotonic() < t_end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.rstrip("\n"))
        if line.startswith("CONSOLE "):
            return lines, line.split()[1]
    return lines, None


def test_console_line_token_and_secrets_token(tmp_path):
    secrets = tmp_path / "secrets.yaml"
    subprocess.run([sys.executable, "-m", "chronos_py.security", "generate", "--participants", "1-2",
                    "--with-synth", "--out", str(secrets)], check=True, capture_output=True)
    import yaml
    token = yaml.safe_load(secrets.read_text())["console"]["token"]
    assert len(token) >= 32
    proc = subprocess.Popen(SERVER + ["--participants", "2", "--synthetic", "2", "--duration", "3",
                                      "--countdown", "0", "--secrets", str(secrets), "--console", "0.0.0.0:0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines, url = _until_console(proc)
        assert url is not None, lines
        assert lines[0].startswith("LISTENING ")
        m = re.match(r"http://0\.0\.0\.0:(\d+)/\?token=(.+)$", url)
        assert m and m.group(2) == token
        base = f"http://127.0.0.1:{m.group(1)}"
        assert http(base + "/api/state")[0] == 401
        status, state = http(base + "/api/state", token=token)
        assert status == 200 and "participants" in state and "state" in state
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "WARNING: the console listens on 0.0.0.0, not loopback" in err


def test_no_console_and_bad_addresses():
    out = subprocess.run(SERVER + ["--participants", "1", "--synthetic", "1", "--duration", "1", "--countdown", "0",
                                   "--no-console"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "CONSOLE" not in out.stdout
    for bad, words in ((["--console", "nonsense"], "expected HOST:PORT"),
                       (["--console", "127.0.0.1:99999"], "port must be 0-65535"),
                       (["--console", "127.0.0.1:8080", "--no-console"], "exclude each other")):
        out = subprocess.run(SERVER + ["--participants", "1"] + bad, capture_output=True, text=True, timeout=60)
        assert out.returncode == 2 and words in out.stderr, (bad, out.stderr)


def test_a_taken_console_address_is_an_error_and_a_fresh_token_each_run():
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = s.getsockname()[1]
    try:
        out = subprocess.run(SERVER + ["--participants", "1", "--duration", "1", "--wait-timeout", "0",
                                       "--countdown", "0", "--console", f"127.0.0.1:{port}"],
                             capture_output=True, text=True, timeout=60)
    finally:
        s.close()
    assert out.returncode != 0 and f"cannot listen on 127.0.0.1:{port}" in out.stderr, out.stderr
    tokens = []
    for _ in range(2):
        out = subprocess.run(SERVER + ["--participants", "1", "--duration", "0.5", "--wait-timeout", "0",
                                       "--countdown", "0", "--console", "127.0.0.1:0"],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        tokens += re.findall(r"^CONSOLE http://127\.0\.0\.1:\d+/\?token=(\S+)$", out.stdout, re.M)
    assert len(tokens) == 2 and tokens[0] != tokens[1]
