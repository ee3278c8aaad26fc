"""The bridge's links and input checks over a real WebSocket, against a real chronos-server --web
(free session, synthetic humans, real Zenoh on loopback)."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time

import pytest
import yaml
from console_helpers import http
from web_helpers import start_server, stop
from websockets.asyncio.client import connect as ws_connect
from websockets.sync.client import connect

from chronos_py.console.participant import MAX_FRAME, link_token
from chronos_py.security import load_secrets

pytestmark = pytest.mark.integration


def _ws_url(link: str, pid: int | None = None, token: str | None = None) -> str:
    base, tok = link.split("?token=")
    if pid is not None:
        base = base.rsplit("/", 1)[0] + f"/{pid}"
    return base.replace("http://", "ws://") + "/ws?token=" + (tok if token is None else token)


def _first(ws) -> dict:
    return json.loads(ws.recv(timeout=5))


async def _first_over_tls(url: str, ctx) -> dict:
    # websockets' asyncio client: its sync client reads in a background thread while the caller
    # writes, and concurrent reads and writes on one ssl.SSLSocket are not thread-safe
    # ("[SSL] internal error" in the handshake, now and then)
    async with ws_connect(url, ssl=ctx, proxy=None, open_timeout=10) as ws:
        return json.loads(await asyncio.wait_for(ws.recv(), 5))


def _state(console: str) -> dict:
    base, token = console.split("/?token=")
    status, st = http(base + "/api/state", token=token)
    assert status == 200
    return st


def _refusal(url: str) -> tuple[str, int]:
    with connect(url, proxy=None) as ws:
        msg = _first(ws)
        try:
            ws.recv(timeout=5)
        except Exception:  # noqa: BLE001 - closed by the server
            pass
        return msg.get("kind"), ws.close_code


def test_links_refusals_and_bad_input(tmp_path):
    proc, console, links = start_server(["--participants", "3", "--synthetic", "2-3", "--duration", "20",
                                         "--countdown", "0", "--wait-timeout", "30", "-v"], 3)
    try:
        assert _refusal(_ws_url(links[1], token="not-the-token")) == ("wrong_token", 4403)
        assert _refusal(_ws_url(links[1], pid=9)) == ("unknown_participant", 4403)
        t_end = time.monotonic() + 20
        while not any(p["id"] == 2 and p["present"] for p in _state(console)["participants"]):
            assert time.monotonic() < t_end, "the synthetic humans did not join"
            time.sleep(0.1)
        assert _refusal(_ws_url(links[2])) == ("taken", 4403)  # a synthetic human holds 2
        with connect(_ws_url(links[1]), proxy=None) as ws:
            assert _first(ws) == {"t": "hello", "participant": 1}
            assert _refusal(_ws_url(links[1])) == ("taken", 4403)  # the same link in a second tab
            bad = [b"\x00\x01binary", "x" * (MAX_FRAME + 1), "{not json", "[1, 2]",
                   json.dumps({"t": "hand", "participant": 2, "seq": 0, "client_time_ns": 1, "x": 0.0}),
                   json.dumps({"t": "warp"}),
                   json.dumps({"t": "hand", "participant": 1, "seq": 0, "client_time_ns": 1, "x": 99.0}),
                   json.dumps({"t": "hand", "participant": 1, "seq": 0, "client_time_ns": 1, "x": 0.0,
                               "device": "leap"}),
                   json.dumps({"t": "pong", "seq": 123456, "rx": 1, "tx": 2})]
            for frame in bad:
                ws.send(frame)
            # a flood: 400 samples at once, then the page's own 40 Hz for 3 s
            t0 = time.monotonic_ns()
            for k in range(400):
                ws.send(json.dumps({"t": "hand", "participant": 1, "seq": k, "client_time_ns": t0 + k,
                                    "x": 0.0}))
            time.sleep(1.5)  # the buckets refill
            seq, t_next = 1000, time.monotonic()
            end = t_next + 3.0
            pongs = 0
            while time.monotonic() < end:
                ws.send(json.dumps({"t": "hand", "participant": 1, "seq": seq, "client_time_ns": time.monotonic_ns(),
                                    "x": 2.0 * ((seq % 40) / 20 - 1)}))
                seq += 1
                t_next += 0.025
                while True:
                    try:
                        msg = json.loads(ws.recv(timeout=max(0.0, t_next - time.monotonic())))
                    except TimeoutError:
                        break
                    if msg["t"] == "ping":
                        ws.send(json.dumps({"t": "pong", "seq": msg["seq"], "rx": time.monotonic_ns(),
                                            "tx": time.monotonic_ns()}))
                        pongs += 1
            st = _state(console)
        row = next(p for p in st["participants"] if p["id"] == 1)
        web = st["web"]
    finally:
        out, err = stop(proc)
    assert pongs >= 3
    rejected = web["rejected"]
    for kind in ("binary_frame", "oversized", "malformed_json", "wrong_participant", "unknown_type",
                 "out_of_range", "bad_device", "unknown_ping", "flood"):
        assert rejected.get(kind, 0) >= 1, (kind, rejected)
    assert rejected["malformed_json"] == 2 and rejected["flood"] >= 400 - 40 - 1
    assert web["refused"] == {"wrong_token": 1, "unknown_participant": 1, "taken": 2}
    # nothing bad reached the server: its own ingest rejected nothing from participant 1
    assert row["rejected"] == 0 and row["device"] == "browser-mouse" and row["rtt_ms"] is not None
    assert row["link"] == "/p/1?token=" + links[1].split("?token=")[1]
    # logged once per kind
    assert err.count("(flood; logged once per kind)") == 1, err[-3000:]
    assert err.count("(malformed_json; logged once per kind)") == 1


def test_secrets_file_gives_the_links(tmp_path):
    secrets = tmp_path / "secrets.yaml"
    subprocess.run([sys.executable, "-m", "chronos_py.security", "generate", "--participants", "1-2", "--with-synth",
                    "--out", str(secrets)], check=True, capture_output=True)
    sec = load_secrets(secrets)
    expected = {p: link_token(sec.for_participant(p).password, p) for p in (1, 2)}
    assert expected[1] != expected[2]
    tokens = []
    for _ in range(2):  # the same file, the same links on every run
        proc, console, links = start_server(["--participants", "2", "--synthetic", "2-2", "--duration", "2",
                                             "--countdown", "0", "--secrets", str(secrets)], 2)
        try:
            tokens.append({p: u.split("?token=")[1] for p, u in links.items()})
            with connect(_ws_url(links[1]), proxy=None) as ws:  # the bridge logged in with the multi account
                assert _first(ws)["t"] == "hello"
        finally:
            stop(proc)
    assert tokens[0] == tokens[1] == expected
    assert yaml.safe_load(secrets.read_text())["console"]["token"] not in tokens[0].values()


def test_tls_serves_https_and_wss(tmp_path):
    import shutil
    import ssl

    openssl = shutil.which("openssl")
    assert openssl, "this test makes a self-signed certificate with openssl (apt-get install -y openssl)"
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run([openssl, "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out",
                    str(cert), "-days", "1", "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1"],
                   check=True, capture_output=True)
    proc, console, links = start_server(["--participants", "2", "--synthetic", "2-2", "--duration", "3",
                                         "--countdown", "0", "--web-tls-cert", str(cert), "--web-tls-key", str(key)], 2)
    try:
        assert console.startswith("https://127.0.0.1:") and links[1].startswith("https://127.0.0.1:")
        ctx = ssl.create_default_context(cafile=str(cert))
        url = links[1].replace("https://", "wss://").replace("?token=", "/ws?token=")
        assert asyncio.run(_first_over_tls(url, ctx)) == {"t": "hello", "participant": 1}
        with pytest.raises(Exception):  # noqa: B017 - plain ws:// to a TLS port is refused
            with connect(url.replace("wss://", "ws://"), proxy=None, open_timeout=3) as ws:
                ws.recv(timeout=3)
    finally:
        stop(proc)
