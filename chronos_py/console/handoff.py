"""The server's side of the pages' process (:mod:`chronos_py.console.pages`, docs/online.md).

:class:`PagesProcess` starts the child, hands it the pages' WebSocket connections and keeps its
counters for the console. :func:`handoff_protocol` is uvicorn's HTTP protocol with one change: a
request for ``/p/<pid>/ws``, read whole, is not answered here; its connected socket goes to the
child with the bytes read, and this process forgets it. Everything else on the console's address
(the console, its WebSocket, the participant pages and their files) is served here as before. A
connection that has already carried other requests is handed over too, as long as it is idle
between two requests. Over uvicorn's own TLS nothing can be handed over (the TLS session lives in
this process): there the pages' WebSockets are served in the server's process.
"""

from __future__ import annotations

import json
import logging
import os
import re
import socket
import subprocess
import sys
import threading
import time
from typing import Callable

log = logging.getLogger("chronos.web")

_PREFIX = b"GET /p/"
_TARGET = re.compile(rb"^GET /p/[^/?# ]+/ws(\?[^ ]*)? HTTP/1\.1$")
MAX_HEAD = 16 * 1024


def is_page_ws(head: bytes) -> bool:
    """True when the request head (up to the blank line) asks for a page's WebSocket."""
    return bool(_TARGET.match(head.split(b"\r\n", 1)[0]))


def handoff_protocol(handoff: Callable[[int, bytes], bool]):
    """uvicorn's h11 protocol class handing ``/p/<pid>/ws`` connections to ``handoff(fd, head)``
    (True: taken; the function must not keep ``fd``, only a copy it passed on)."""
    import h11
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class HandoffProtocol(H11Protocol):
        _held = b""

        def data_received(self, data: bytes) -> None:
            c = self.conn
            if self._held or (c.their_state is h11.IDLE and c.our_state is h11.IDLE and not c.trailing_data[0]):
                buf = self._held + data
                self._held = b""
                n = min(len(buf), len(_PREFIX))
                if buf[:n] == _PREFIX[:n]:
                    end = buf.find(b"\r\n\r\n")
                    if end < 0 and len(buf) < MAX_HEAD:
                        self._unset_keepalive_if_required()
                        self._held = buf  # wait for the whole head
                        return
                    if end >= 0 and is_page_ws(buf[:end]):
                        self._hand_over(buf)
                        return
                data = buf
            super().data_received(data)

        def _hand_over(self, buf: bytes) -> None:
            self._unset_keepalive_if_required()
            self.transport.pause_reading()
            sock = self.transport.get_extra_info("socket")
            ok = False
            if sock is not None:
                fd = os.dup(sock.fileno())
                try:
                    ok = handoff(fd, buf)
                finally:
                    os.close(fd)
            if ok:
                self.transport.abort()  # closes this process's descriptor only: the child has the connection
            else:
                self.transport.write(b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\n"
                                     b"Connection: close\r\n\r\n")
                self.transport.close()

    return HandoffProtocol


class PagesProcess:
    """The pages' WebSockets and their bridge in a child process (see the module docstring).

    ``endpoint``: the server's router (the bridge connects as a Zenoh client); ``account``: the
    Zenoh login acting for the roster (None: unauthenticated); ``tokens``: the links' tokens;
    ``now_ns``: the server's clock; ``expired()``: True once the session is over (polled here and
    told to the child). A context manager.
    """

    def __init__(self, *, session: str, endpoint: str, tokens: dict[int, str], now_ns: Callable[[], int],
                 account=None, expired: Callable[[], bool] = lambda: False, ping_s: float = 5.0,
                 max_pages: int | None = None):
        self.session, self.endpoint, self.tokens = session, endpoint, dict(tokens)
        self.now_ns, self.account, self.expired, self.ping_s = now_ns, account, expired, float(ping_s)
        self.max_pages = int(max_pages if max_pages is not None else 16 + 2 * len(self.tokens))
        self.proc: subprocess.Popen | None = None
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self._info: dict = {"pages": 0, "rejected": {}, "refused": {}}
        self._thread: threading.Thread | None = None
        self._told_expired = False
        self.handed = self.handoff_errors = 0

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def open(self, timeout: float = 30.0) -> "PagesProcess":
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        cfg = {"session": self.session, "endpoint": self.endpoint, "fd": theirs.fileno(),
               "tokens": {str(k): v for k, v in self.tokens.items()}, "ping_s": self.ping_s,
               "max_pages": self.max_pages, "clock_offset_ns": self.now_ns() - time.monotonic_ns(),
               "log_level": logging.getLogger("chronos").getEffectiveLevel(),
               "account": ({"user": self.account.user, "password": self.account.password}
                           if self.account is not None else None)}
        try:
            self.proc = subprocess.Popen([sys.executable, "-m", "chronos_py.console.pages"], stdin=subprocess.PIPE,
                                         stdout=subprocess.DEVNULL, pass_fds=[theirs.fileno()])
            self.proc.stdin.write(json.dumps(cfg).encode())  # on a pipe: the password stays off argv
            self.proc.stdin.close()
        finally:
            theirs.close()
        self._sock = mine
        mine.settimeout(timeout)
        try:
            first = mine.recv(65536)
        except OSError:
            first = b""
        if first[:1] != b"R":
            why = first[1:].decode(errors="replace") if first[:1] == b"E" else "it exited"
            self.close()
            raise RuntimeError(f"--web: the participant pages' process did not start: {why}")
        mine.settimeout(0.2)
        self._thread = threading.Thread(target=self._read, name="chronos-web-pages", daemon=True)
        self._thread.start()
        return self

    def __enter__(self) -> "PagesProcess":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _send(self, msg: bytes, fds=()) -> bool:
        with self._lock:
            if self._sock is None:
                return False
            try:
                if fds:
                    socket.send_fds(self._sock, [msg], list(fds))
                else:
                    self._sock.send(msg)
                return True
            except OSError:
                return False

    def handoff(self, fd: int, head: bytes) -> bool:
        """Give the child a page's connection (``fd`` is copied, not kept) with the bytes read."""
        ok = self._send(b"H" + head, [fd])
        if ok:
            self.handed += 1
        else:
            self.handoff_errors += 1
            if self.handoff_errors == 1:
                log.warning("web: could not hand a page's connection to the pages' process (logged once)")
        return ok

    def _read(self) -> None:
        sock = self._sock
        while sock is not None and self._sock is sock:
            try:
                msg = sock.recv(65536)
            except TimeoutError:
                msg = None
            except OSError:
                return
            if msg == b"":
                if self._sock is sock:
                    log.warning("web: the participant pages' process stopped")
                return
            if msg and msg[:1] == b"I":
                try:
                    self._info = json.loads(msg[1:])
                except ValueError:
                    pass
            if not self._told_expired:
                try:
                    expired = bool(self.expired())
                except Exception:  # noqa: BLE001 - the session machine closing
                    expired = False
                if expired and self._send(b"C" + json.dumps({"expired": True}).encode()):
                    self._told_expired = True

    def remote_info(self) -> dict:
        """The child's counters: pages attached, rejected frames and refused links per kind."""
        return json.loads(json.dumps(self._info))

    def close(self) -> None:
        with self._lock:
            sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()  # the child sees the end of its control socket and stops
        if self.proc is not None:
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                try:
                    self.proc.wait(5.0)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
            self.proc = None
        if self._thread is not None:
            self._thread.join(1.0)
            self._thread = None
