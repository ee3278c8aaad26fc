"""The console's web server: uvicorn in its own thread with its own event loop.

:class:`ConsoleServer` binds its socket in the caller's thread (a taken port is a clear
``OSError`` at once), then serves the Starlette app of :mod:`chronos_py.console.app` from a
daemon thread. It reads the coordinator's ``latest_snapshot`` and the desk's ``status()`` by
reference; the tick never waits for it. A context manager; :meth:`close` stops it within a few
seconds even with clients that never read.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import secrets
import socket
import threading
from typing import Any, Callable

from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol

from chronos_py.console.app import Hub, Sources, build_app

log = logging.getLogger("chronos.console")

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8080


def new_token() -> str:
    """A fresh random console token (32 url-safe characters)."""
    return secrets.token_urlsafe(24)


def parse_hostport(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT``, ``:PORT`` = loopback, ``PORT``) -> (host, port); ValueError."""
    t = text.strip()
    if t.isdigit():
        host, port = DEFAULT_HOST, t
    elif t.startswith("["):
        host, sep, port = t[1:].partition("]:")
        if not sep:
            raise ValueError(f"--console {text!r}: expected [IPv6]:PORT")
    else:
        host, sep, port = t.rpartition(":")
        if not sep:
            raise ValueError(f"--console {text!r}: expected HOST:PORT, e.g. 127.0.0.1:8080")
        host = host or DEFAULT_HOST
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"--console {text!r}: port must be 0-65535")
    return host, int(port)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False



class ConsoleBindError(OSError):
    """The console's address cannot be bound (taken, or not this machine's): a usage error that
    names the console's address, not the session's Zenoh endpoint."""

class _WSProtocol(WebSocketsSansIOProtocol):
    """uvicorn's WebSocket protocol, but a dropped connection is aborted: ``close()`` on a
    transport whose peer never reads would wait forever for the buffer to drain."""

    def keepalive_timeout(self) -> None:
        super().keepalive_timeout()
        self.transport.abort()

    async def run_asgi(self) -> None:
        await super().run_asgi()
        if self.transport.get_write_buffer_size() > 0:
            self.transport.abort()


class ConsoleServer:
    """The experimenter's console (see docs/console.md).

    ``snapshot``: callable returning the latest CoordinatorSnapshot (or None); ``status``:
    callable returning the latest SessionStatus (or None); ``desk``: the OperatorDesk (None: no
    controls); ``now_ns``: server time. ``token``: None for a fresh random one. ``ping_s``:
    keepalive ping interval and timeout of the WebSockets (a client that does not answer within
    it is dropped). Other keywords go to :class:`~chronos_py.console.app.Hub`.
    """

    def __init__(self, *, snapshot: Callable[[], Any], status: Callable[[], Any] | None = None,
                 desk: Any = None, now_ns: Callable[[], int], host: str = DEFAULT_HOST,
                 port: int = DEFAULT_PORT, token: str | None = None, ping_s: float = 5.0,
                 routes: list | None = None, max_connections: int = 64, ws_deflate: bool = True,
                 tls: tuple[str, str] | None = None, ws_handoff: Callable[[int, bytes], bool] | None = None,
                 **hub_kw):
        self.host, self.port = host, int(port)
        self.routes = list(routes or [])  # more routes on the same server (the participant pages)
        self.max_connections = int(max_connections)
        self.ws_deflate = bool(ws_deflate)  # per-message deflate (off: small frames at 40 Hz)
        self.tls = tls  # (certificate file, key file): serve https / wss with uvicorn's TLS
        # the pages' WebSockets go to another process (chronos_py.console.handoff); not over TLS
        self.ws_handoff = ws_handoff if tls is None else None
        self.token = token or new_token()
        if status is None:
            status = (lambda: desk.status()) if desk is not None else (lambda: None)
        self.hub = Hub(Sources(snapshot=snapshot, status=status, now_ns=now_ns, desk=desk), self.token,
                       **hub_kw)
        self.ping_s = float(ping_s)
        self._thread: threading.Thread | None = None
        self._server = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._sock: socket.socket | None = None
        self.error: BaseException | None = None

    @classmethod
    def for_session(cls, coord, desk=None, **kw) -> "ConsoleServer":
        """A console over a running :class:`~chronos_py.server.Coordinator` (its
        ``latest_snapshot``) and the session's desk."""
        return cls(snapshot=lambda: getattr(coord, "latest_snapshot", None), desk=desk,
                   now_ns=coord.now_ns, **kw)

    # ------------------------------------------------------------------ properties
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{'https' if self.tls else 'http'}://{host}:{self.port}/?token={self.token}"

    @property
    def loopback(self) -> bool:
        return is_loopback(self.host)

    def banner(self) -> str:
        """The ``CONSOLE <url>`` line."""
        return f"CONSOLE {self.url}"

    def warning(self) -> str | None:
        """What to say when the address is not loopback (None when it is)."""
        if self.loopback:
            return None
        return (f"WARNING: the console listens on {self.host}, not loopback: anyone who can reach "
                "this address and has the token can steer the session"
                + ("" if self.tls else " (the token travels unencrypted over plain HTTP)"))

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "ConsoleServer":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        import uvicorn

        fam = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(fam, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((self.host, self.port))
            sock.listen(64)
        except OSError as e:
            sock.close()
            raise ConsoleBindError(e.errno, f"console: cannot listen on {self.host}:{self.port}: {e.strerror} "
                                   "(--console HOST:PORT picks another address, --no-console turns it off)") from None
        sock.setblocking(False)
        self._sock = sock
        self.port = sock.getsockname()[1]
        http = "h11"
        if self.ws_handoff is not None:
            from chronos_py.console.handoff import handoff_protocol
            http = handoff_protocol(self.ws_handoff)
        app = build_app(self.hub)
        app.router.routes.extend(self.routes)
        config = uvicorn.Config(app, log_level="warning", access_log=False,
                                lifespan="off", ws=_WSProtocol, http=http,
                                ws_ping_interval=self.ping_s, ws_ping_timeout=self.ping_s,
                                ws_max_size=65536, ws_per_message_deflate=self.ws_deflate, limit_concurrency=self.max_connections, timeout_keep_alive=5,
                                timeout_graceful_shutdown=1,
                                **({"ssl_certfile": self.tls[0], "ssl_keyfile": self.tls[1]} if self.tls else {}))
        self._server = uvicorn.Server(config)
        started = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(started,), name="chronos-console",
                                        daemon=True)
        self._thread.start()
        if not started.wait(10.0) or self.error is not None:
            err = self.error
            self.close()
            raise RuntimeError(f"console: the web server did not start: {err}")

    def _run(self, started: threading.Event) -> None:
        async def main():
            self._loop = asyncio.get_running_loop()
            pusher = asyncio.ensure_future(self.hub.broadcast_loop())
            watcher = asyncio.ensure_future(_signal_started(self._server, started))
            try:
                await self._server.serve(sockets=[self._sock])
            finally:
                self.hub.stopping = True
                pusher.cancel()
                watcher.cancel()

        try:
            asyncio.run(main())
        except BaseException as e:  # noqa: BLE001 - reported by start() / close()
            self.error = e
            started.set()
            log.error("console: the web server stopped: %s", e)

    def close(self) -> None:
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(5.0)
            if self._thread.is_alive() and self._server is not None:
                self._server.force_exit = True
                self._thread.join(2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None


async def _signal_started(server, started: threading.Event) -> None:
    while not server.started:
        await asyncio.sleep(0.01)
    started.set()
