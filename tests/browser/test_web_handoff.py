"""The pages' WebSockets are served by chronos-server's child process (chronos_py.console.pages),
handed each connection by the console's web server: on a fresh connection and on one that has
already carried a page request (HTTP keep-alive). Real chronos-server --web, real sockets."""

from __future__ import annotations

import base64
import json
import os
import socket
import time
from pathlib import Path
from urllib.parse import urlsplit

import pytest
from web_helpers import start_server, stop
from websockets.sync.client import connect

from chronos_py.console.handoff import is_page_ws

pytestmark = pytest.mark.integration


def test_is_page_ws():
    assert is_page_ws(b"GET /p/3/ws?token=abc&device=browser-touch HTTP/1.1\r\nHost: x")
    assert is_page_ws(b"GET /p/3/ws HTTP/1.1")
    assert not is_page_ws(b"GET /p/3?token=abc HTTP/1.1")         # the page itself
    assert not is_page_ws(b"GET /p/static/participant.js HTTP/1.1")
    assert not is_page_ws(b"GET /p/3/ws/more HTTP/1.1")
    assert not is_page_ws(b"POST /p/3/ws HTTP/1.1")
    assert not is_page_ws(b"GET /ws HTTP/1.1")                    # the console's own WebSocket


def _children(pid: int) -> dict[int, str]:
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError):
            continue
    return out


def _read_head(sock: socket.socket) -> tuple[bytes, bytes]:
    buf = b""
    while b"\r\n\r\n" not in buf:
        chunk = sock.recv(65536)
        assert chunk, f"connection closed after {buf!r}"
        buf += chunk
    head, _, rest = buf.partition(b"\r\n\r\n")
    return head, rest


def _read_text_frame(sock: socket.socket, buf: bytes) -> str:
    while len(buf) < 2 or len(buf) < 2 + (buf[1] & 0x7F):
        buf += sock.recv(65536)
    assert buf[0] == 0x81, buf[:2]  # FIN + text
    n = buf[1] & 0x7F
    if n == 126:
        while len(buf) < 4:
            buf += sock.recv(65536)
        n = int.from_bytes(buf[2:4], "big")
        while len(buf) < 4 + n:
            buf += sock.recv(65536)
        return buf[4:4 + n].decode()
    return buf[2:2 + n].decode()


def test_pages_process_serves_the_websockets_on_the_console_address():
    proc, console, links = start_server(["--participants", "3", "--synthetic", "3-3", "--duration", "30",
                                         "--countdown", "0", "--wait-timeout", "30"], 3)
    try:
        kids = _children(proc.pid)
        pages = [p for p, cmd in kids.items() if "chronos_py.console.pages" in cmd]
        assert len(pages) == 1, kids
        link = urlsplit(links[2])
        # a fresh connection: the WebSocket client sees an ordinary server
        with connect(links[1].replace("http://", "ws://").replace("?token=", "/ws?token="), proxy=None) as ws:
            assert json.loads(ws.recv(timeout=5)) == {"t": "hello", "participant": 1}
        # one keep-alive connection: the page, then its WebSocket on the same socket
        with socket.create_connection((link.hostname, link.port), timeout=10) as s:
            s.sendall(f"GET {link.path}?{link.query} HTTP/1.1\r\nHost: {link.netloc}\r\n\r\n".encode())
            head, rest = _read_head(s)
            assert head.startswith(b"HTTP/1.1 200"), head
            length = int(next(h.split(b":")[1] for h in head.split(b"\r\n") if h.lower().startswith(b"content-length")))
            while len(rest) < length:
                rest += s.recv(65536)
            assert b"<canvas" in rest[:length]
            key = base64.b64encode(os.urandom(16)).decode()
            s.sendall((f"GET /p/2/ws?{link.query} HTTP/1.1\r\nHost: {link.netloc}\r\nUpgrade: websocket\r\n"
                       f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
            head, rest = _read_head(s)
            assert head.startswith(b"HTTP/1.1 101"), head
            assert json.loads(_read_text_frame(s, rest)) == {"t": "hello", "participant": 2}
    finally:
        stop(proc)
    t_end = time.monotonic() + 10
    while pages[0] in _children(proc.pid) or Path(f"/proc/{pages[0]}").exists():
        assert time.monotonic() < t_end, "the pages' process outlived the server"
        time.sleep(0.1)
