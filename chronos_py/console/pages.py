"""The participant pages' WebSockets and their bridge in a process of their own (docs/online.md).

``chronos-server --web`` starts this module as a child process
(:class:`~chronos_py.console.handoff.PagesProcess`), so that
the WebSocket framing, the validation of the pages' frames and the bridge's Zenoh session never
share the interpreter with the server's 40 Hz tick. The console's server keeps the address: when a
request for ``/p/<pid>/ws`` arrives there, its socket is handed over (the connected socket itself,
passed over a Unix socket with the bytes already read) before any reply, and this process does the
WebSocket handshake on it with picows, then serves it: the same links, refusals, checks and
counters as in the console's own process (:class:`~chronos_py.console.participant.ParticipantWeb`,
:class:`~chronos_py.console.bridge.Bridge`). The bridge is a Zenoh client of the server's router
with the same account and access rules as in the server's process.

The control socket (``SOCK_SEQPACKET``, one message each) carries, from the server: ``H`` + the
bytes read + the socket (a page to serve), ``C`` + JSON (``{"expired": true}``: refuse the links
from now on); to the server: ``R`` (ready: the bridge's session is open), ``E`` + text (failed to
start) and ``I`` + JSON (the counters the console shows), whenever they change. The process ends
when the control socket closes.
"""

from __future__ import annotations

import asyncio
import json
import logging
import signal
import socket
import sys
import time
from types import SimpleNamespace
from urllib.parse import parse_qs, urlsplit

from picows import WSAutoPingStrategy, WSListener, WSMsgType
from picows.picows import WSProtocol

from chronos_py.console.app import RateLimiter
from chronos_py.console.bridge import Bridge
from chronos_py.console.participant import (HAND_BURST, HAND_RATE_HZ, MSG_BURST, MSG_RATE_HZ, REFUSED_CODE,
                                            Links, ParticipantWeb, hello_frame, refusal_frame)

log = logging.getLogger("chronos.web")

MAX_WS_FRAME = 65536          # larger frames close the connection (smaller ones beyond MAX_FRAME are counted)
MAX_BUFFERED = 1 << 20        # bytes waiting for a page that does not read: it is dropped
EARLY_FRAMES = 64             # frames kept while the link is being checked
INFO_EVERY_S = 0.2


class _Page(WSListener):
    """One page's WebSocket: admitted through ParticipantWeb, then frames in and out."""

    def __init__(self, srv: "_Server", raw_pid: str, token: str | None, device: str | None):
        super().__init__()
        self.srv, self.raw_pid, self.token, self.device = srv, raw_pid, token, device
        self.t = None
        self.link = None
        self.early: list | None = []
        self.gone = False
        self.msgs, self.hands = RateLimiter(MSG_RATE_HZ, MSG_BURST), RateLimiter(HAND_RATE_HZ, HAND_BURST)

    def on_ws_connected(self, transport) -> None:
        self.t = transport
        self.srv.pages.add(self)
        asyncio.ensure_future(self._admit())

    async def _admit(self) -> None:
        web = self.srv.web
        try:
            link, pid, kind = await web.admit(self.raw_pid, self.token, self.device)
        except Exception as e:  # noqa: BLE001 - e.g. the bridge's session closing
            log.warning("web: could not attach participant %s's page: %s", self.raw_pid, e)
            self.t.disconnect(graceful=False)
            return
        self.srv.changed()
        if self.gone:
            if link is not None:
                web.bridge.detach(link)
            return
        if link is None:
            self.t.send(WSMsgType.TEXT, refusal_frame(kind))
            self.t.send_close(REFUSED_CODE)
            self.t.disconnect()
            return
        self.link = link
        link.on_wake = self._drain
        self.t.send(WSMsgType.TEXT, hello_frame(pid))
        early, self.early = self.early, None
        for text, data in early:
            self._handle(text, data)
        self._drain()

    def on_ws_frame(self, transport, frame) -> None:
        mt = frame.msg_type
        if mt == WSMsgType.CLOSE:
            transport.send_close(frame.get_close_code())
            transport.disconnect()
            return
        if mt in (WSMsgType.PING, WSMsgType.PONG):
            return
        if mt == WSMsgType.TEXT and frame.fin:
            try:
                item = (frame.get_payload_as_utf8_text(), None)
            except UnicodeDecodeError:
                item = ("\x00", None)  # not UTF-8: counted as malformed JSON
        elif mt == WSMsgType.BINARY and frame.fin:
            item = (None, frame.get_payload_as_bytes())
        else:  # a fragmented message: the page sends each frame whole
            self.srv.web.counts.reject("fragmented", self.raw_pid, f"a {mt.name} frame with fin={frame.fin}")
            self.srv.changed()
            return
        if self.early is not None:
            if len(self.early) < EARLY_FRAMES:
                self.early.append(item)
            else:
                self.srv.web.counts.reject("flood", self.raw_pid, "frames before the link was checked")
            return
        self._handle(*item)

    def _handle(self, text, data) -> None:
        if self.link is not None and self.srv.web.handle(self.link, text, data, self.msgs, self.hands) is not None:
            self.srv.changed()

    def _drain(self) -> None:
        link, t = self.link, self.t
        if link is None or t is None or t.is_disconnected:
            return
        ob = link.outbox
        while ob:
            t.send(WSMsgType.TEXT, ob.popleft())
        if t.underlying_transport.get_write_buffer_size() > MAX_BUFFERED:
            log.warning("web: participant %s's page does not read its frames: dropped", link.pid)
            t.disconnect(graceful=False)

    def on_ws_disconnected(self, transport) -> None:
        self.gone = True
        self.srv.pages.discard(self)
        link, self.link = self.link, None
        if link is not None:
            self.srv.web.bridge.detach(link)  # the presence token goes at once
            self.srv.changed()


class _Server:
    def __init__(self, web: ParticipantWeb, ctl: socket.socket, ping_s: float, max_pages: int):
        self.web, self.ctl, self.ping_s, self.max_pages = web, ctl, float(ping_s), int(max_pages)
        self.loop = asyncio.get_running_loop()
        self.pages: set[_Page] = set()
        self.done = self.loop.create_future()
        self.expired = False
        self._dirty = True
        self._last: dict | None = None

    def changed(self) -> None:
        self._dirty = True

    def send(self, tag: bytes, body: bytes = b"") -> None:
        try:
            self.ctl.send(tag + body)
        except (BlockingIOError, OSError):
            pass  # the server is busy or gone; the next change is sent again

    async def report(self) -> None:
        while True:
            if self._dirty:
                self._dirty = False
                info = self.web.info()
                if info != self._last:
                    self._last = info
                    self.send(b"I", json.dumps(info).encode())
            await asyncio.sleep(INFO_EVERY_S)

    def on_ctl(self) -> None:
        try:
            msg, fds, _flags, _addr = socket.recv_fds(self.ctl, 65536, 1)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            msg, fds = b"", []
        if not msg and not fds:  # the server closed the control socket
            if not self.done.done():
                self.done.set_result(None)
            return
        if fds:
            self.adopt(fds[0], msg[1:])
        elif msg[:1] == b"C":
            d = json.loads(msg[1:])
            if d.get("expired"):
                self.expired = True

    def adopt(self, fd: int, head: bytes) -> None:
        sock = socket.socket(fileno=fd)
        if len(self.pages) >= self.max_pages:
            sock.close()
            return
        sock.setblocking(False)
        asyncio.ensure_future(self._adopt(sock, head))

    def _listener(self, request):
        u = urlsplit(request.path.decode("latin-1"))
        parts = u.path.split("/")
        if len(parts) != 4 or parts[1] != "p" or parts[3] != "ws":
            return None  # 404
        q = parse_qs(u.query)
        return _Page(self, parts[2], q.get("token", [None])[0], q.get("device", [None])[0])

    def _protocol(self) -> WSProtocol:
        return WSProtocol(None, None, False, self._listener, logging.getLogger("chronos.web.ws"),
                          True, 5.0, True, self.ping_s, self.ping_s, WSAutoPingStrategy.PING_PERIODICALLY,
                          True, MAX_WS_FRAME, None, 16 * 1024)

    async def _adopt(self, sock: socket.socket, head: bytes) -> None:
        try:
            _tr, proto = await self.loop.connect_accepted_socket(self._protocol, sock)
        except OSError:
            sock.close()
            return
        while head:  # the request the server read before handing the socket over
            buf = proto.get_buffer(-1)
            k = min(len(buf), len(head))
            buf[:k] = head[:k]
            head = head[k:]
            proto.buffer_updated(k)


async def _serve(cfg: dict, ctl: socket.socket) -> None:
    from chronos_py.security import apply_client_auth
    from chronos_py.wire.zconfig import make_config

    offset = int(cfg["clock_offset_ns"])
    account = SimpleNamespace(**cfg["account"]) if cfg.get("account") else None

    def now_ns() -> int:
        return time.monotonic_ns() + offset

    def config():
        return apply_client_auth(make_config("client", connect=[cfg["endpoint"]], multicast_scouting=False),
                                 account)

    links = Links.with_tokens({int(k): v for k, v in cfg["tokens"].items()}, cfg["session"])
    try:
        bridge = Bridge(cfg["session"], config, now_ns, put_thread=False).open()
    except Exception as e:  # noqa: BLE001 - told to the server, which stops with it
        ctl.send(b"E" + f"{type(e).__name__}: {e}".encode()[:4000])
        return
    ctl.setblocking(False)
    srv = None
    try:
        srv = _Server(ParticipantWeb(links, bridge, expired=lambda: srv.expired), ctl,
                      cfg.get("ping_s", 5.0), cfg.get("max_pages", 64))
        srv.loop.add_reader(ctl.fileno(), srv.on_ctl)
        reporter = asyncio.ensure_future(srv.report())
        srv.send(b"R")
        await srv.done
        reporter.cancel()
    finally:
        if srv is not None:
            for p in list(srv.pages):
                p.t.disconnect(graceful=False)
        bridge.close()


def _loop_factory():
    """uvloop's event loop when installed (cheaper socket callbacks than asyncio's own loop)."""
    try:
        import uvloop
    except ImportError:
        return None
    return uvloop.new_event_loop


def main() -> int:
    # Ctrl-C reaches the whole process group: the server decides when to stop, and this process
    # ends when the server closes the control socket
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cfg = json.loads(sys.stdin.read())
    logging.basicConfig(level=int(cfg.get("log_level", logging.WARNING)),
                        format="%(asctime)s chronos-server %(levelname)s %(message)s")
    ctl = socket.socket(fileno=int(cfg["fd"]))
    try:
        with asyncio.Runner(loop_factory=_loop_factory()) as runner:
            runner.run(_serve(cfg, ctl))
    finally:
        ctl.close()
    return 0


if __name__ == "__main__":
    from chronos_py.cli.lifecycle import end_process
    end_process(main())  # without finalizing the interpreter under Zenoh's native threads
