"""Browser participants on the console's web server: links, the page and its WebSocket (docs/online.md).

Routes (added to the console's Starlette app, same host and port):

- ``GET /p/<pid>?token=T``: the participant page (canvas + plain JavaScript, files shipped in
  the package under ``static/p/``); it needs no console token. Whether the link is good is told
  over the WebSocket, so a bad link shows the page's red screen with the reason.
- ``GET /p/static/<name>``: the page's script and style sheet.
- ``WS /p/<pid>/ws?token=T``: the page's one WebSocket, bridged to Zenoh by
  :class:`~chronos_py.console.bridge.Bridge`.

Links: one token per participant (:class:`Links`), random per run, or derived from the
participant's account in the secrets file (HMAC of its password, so the same file gives the same
links on every run and on ``--resume``). A link is refused (red screen, counted per kind) when
its participant is not in the session (``unknown_participant``), its token is wrong
(``wrong_token``), another page or client is playing that participant (``taken``) or the session
is over (``expired``).

From the page (JSON text frames): ``{"t":"hand","participant","seq","client_time_ns","x","device"}``
at 40 Hz, ``{"t":"answer","participant","question_id","choice","client_time_ns"}`` and
``{"t":"pong","seq","rx","tx"}``. Each is validated with the wire's own models, with the wire codec's
fault kinds (the server then validates it again as from any client). Rejected, counted per kind and logged once per kind:
``oversized`` (> :data:`MAX_FRAME` bytes), ``binary_frame``, ``malformed_json``, ``flood``
(beyond the rate buckets), ``wrong_participant`` (not the link's), ``unknown_type``,
``unknown_ping``, ``bad_device``, ``fragmented`` (pages' process only) and the wire decode kinds.
None of it reaches the tick: the checks run where the WebSockets are served (the pages' process,
:mod:`chronos_py.console.pages`; the console's thread over uvicorn's TLS) and the server's ingest
sees only valid messages.
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import json
import logging
import secrets as _secrets
from collections import Counter
from importlib import resources
from typing import Callable

from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from chronos_py.console.app import RateLimiter
from chronos_py.console.bridge import Bridge, PageLink
from pydantic import ValidationError

from chronos_py.wire.codec import _classify, _describe
from chronos_py.wire.messages import HandSample, QuestionnaireAnswer

log = logging.getLogger("chronos.web")

MAX_FRAME = 4096
DEVICES = ("browser-mouse", "browser-touch")
#: per page: all frames, and hand samples (40 Hz plus a catch-up burst after a stalled tab)
MSG_RATE_HZ, MSG_BURST = 120.0, 120.0
HAND_RATE_HZ, HAND_BURST = 48.0, 40.0
REFUSALS = ("unknown_participant", "wrong_token", "taken", "expired")
_FILES = {"participant.js": "text/javascript; charset=utf-8", "participant.css": "text/css; charset=utf-8"}
_HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer",
            "X-Frame-Options": "DENY"}
_CSP = "default-src 'self'; connect-src 'self'; frame-ancestors 'none'"
_MESSAGES = {
    "unknown_participant": "This link's participant number is not part of this session.",
    "wrong_token": "This link is not valid (a wrong or mistyped address).",
    "taken": "This link is already open in another tab or on another computer.",
    "expired": "This link has expired: the session is over.",
}


REFUSED_CODE = 4403  # the WebSocket close code of a refused link


def refusal_frame(kind: str) -> str:
    return json.dumps({"t": "refused", "kind": kind, "message": _MESSAGES[kind]})


def hello_frame(pid: int) -> str:
    return json.dumps({"t": "hello", "participant": pid})


def link_token(password: str, pid: int) -> str:
    """The link token of ``pid`` derived from its account's password: the same on every run with
    the same secrets file, whatever the session id (unique per run by default)."""
    mac = hmac.new(password.encode(), f"chronos-web-link/{pid}".encode(), hashlib.sha256)
    return mac.hexdigest()[:32]


class Links:
    """One token per participant of ``roster``; ``secrets`` (a loaded Secrets): derive them from
    the participants' accounts, else fresh random ones. ``base_url``: the address participants
    use (e.g. ``https://study.example.org`` behind a reverse proxy)."""

    def __init__(self, roster, session: str, secrets=None, base_url: str = ""):
        self.roster, self.session = sorted(int(p) for p in roster), session
        self.base_url = base_url.rstrip("/")
        self.tokens: dict[int, str] = {}
        for pid in self.roster:
            if secrets is not None:
                self.tokens[pid] = link_token(secrets.for_participant(pid).password, pid)
            else:
                self.tokens[pid] = _secrets.token_urlsafe(18)

    @classmethod
    def with_tokens(cls, tokens: dict[int, str], session: str, base_url: str = "") -> "Links":
        """Links with these tokens (the pages' process gets the server's)."""
        links = cls([], session, base_url=base_url)
        links.roster, links.tokens = sorted(tokens), dict(tokens)
        return links

    def check(self, raw_pid: str, token: str | None) -> tuple[int | None, str | None]:
        """(pid, None) for a good link, else (pid or None, refusal kind)."""
        if not raw_pid.isdigit() or int(raw_pid) not in self.tokens:
            return None, "unknown_participant"
        pid = int(raw_pid)
        if token is None or not hmac.compare_digest(token.encode(), self.tokens[pid].encode()):
            return pid, "wrong_token"
        return pid, None

    def path(self, pid: int) -> str:
        return f"/p/{pid}?token={self.tokens[pid]}"

    def url(self, pid: int, base: str | None = None) -> str:
        return (self.base_url or (base or "").rstrip("/")) + self.path(pid)


class WebCounts:
    """Rejected frames and refused links, per kind; each kind logged once."""

    def __init__(self):
        self.rejected: Counter[str] = Counter()
        self.refused: Counter[str] = Counter()
        self.pages = 0

    def reject(self, kind: str, pid: int, detail: str) -> None:
        self.rejected[kind] += 1
        if self.rejected[kind] == 1:
            log.warning("web: rejected input from participant %s's page (%s; logged once per kind): %s",
                        pid, kind, detail)

    def refuse(self, kind: str, pid) -> None:
        self.refused[kind] += 1
        if self.refused[kind] == 1:
            log.warning("web: refused a participant link (%s, participant %s; logged once per kind)", kind, pid)


class ParticipantWeb:
    """The participant side of the console: links, bridge and routes (see the module docstring).

    ``expired()``: True once the session is over (links then get the red screen).
    """

    def __init__(self, links: Links, bridge: Bridge, *, expired: Callable[[], bool] = lambda: False):
        self.links, self.bridge, self.expired = links, bridge, expired
        self.counts = WebCounts()
        self.page_limiter = RateLimiter(5.0, 30.0)
        self.files = _read_files()

    def routes(self) -> list:
        return [Route("/p/static/{name}", self._static, methods=["GET"]),
                Route("/p/{pid}", self._page, methods=["GET"]),
                WebSocketRoute("/p/{pid}/ws", self._ws)]

    def info(self) -> dict:
        """Counters for the console's state (the pages' process's when the bridge runs there)."""
        remote = getattr(self.bridge, "remote_info", None)
        if remote is not None:
            return remote()
        return {"pages": len(self.bridge.pages), "rejected": dict(self.counts.rejected),
                "refused": dict(self.counts.refused)}

    # ------------------------------------------------------------------ http
    def _limited(self, request) -> Response | None:
        if not self.page_limiter.allow(request.client.host if request.client else "?"):
            return Response("too many requests: slow down", status_code=429, headers={"Retry-After": "1"})
        return None

    async def _page(self, request: Request) -> Response:
        if (r := self._limited(request)) is not None:
            return r
        return Response(self.files["index.html"], media_type="text/html; charset=utf-8",
                        headers={**_HEADERS, "Content-Security-Policy": _CSP})

    async def _static(self, request: Request) -> Response:
        if (r := self._limited(request)) is not None:
            return r
        name = request.path_params["name"]
        if name not in _FILES:
            return Response(f"no such file {name!r}", status_code=404, headers=_HEADERS)
        return Response(self.files[name], media_type=_FILES[name], headers=_HEADERS)

    # ------------------------------------------------------------------ websocket
    async def admit(self, raw_pid: str, token: str | None, device: str | None):
        """(link, pid, refusal kind): a page's link checked and, when good, attached to the bridge
        (link None and the kind when refused, counted once here)."""
        pid, kind = self.links.check(raw_pid, token)
        if kind is None and self.expired():
            kind = "expired"
        if kind is None and await asyncio.to_thread(self.bridge.held_elsewhere, pid):
            kind = "taken"
        device = device if device in DEVICES else "browser-mouse"
        link = None
        if kind is None:
            link = await asyncio.to_thread(self.bridge.attach, pid, device, asyncio.get_running_loop())
            if link is None:
                kind = "taken"
        if kind is not None:
            self.counts.refuse(kind, pid)
            return None, pid, kind
        self.counts.pages += 1
        return link, pid, None

    async def _ws(self, ws: WebSocket) -> None:
        await ws.accept()
        link, pid, kind = await self.admit(ws.path_params["pid"], ws.query_params.get("token"),
                                           ws.query_params.get("device"))
        if link is None:
            await ws.send_text(refusal_frame(kind))
            await ws.close(code=REFUSED_CODE)
            return
        await ws.send_text(hello_frame(pid))
        tasks = [asyncio.ensure_future(self._send_loop(ws, link)),
                 asyncio.ensure_future(self._recv_loop(ws, link))]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                t.cancel()
            self.bridge.detach(link)  # the presence token goes at once: the server sees the drop

    async def _send_loop(self, ws: WebSocket, link: PageLink) -> None:
        while True:
            await link.wake.wait()
            link.wake.clear()
            # no timeout per send (a task per frame): a page that stops reading misses the
            # server's keepalive pings and is dropped by them; its outbox is bounded meanwhile
            while link.outbox:
                f = link.outbox.popleft()
                try:
                    await ws.send_text(f if isinstance(f, str) else f.decode())
                except Exception:  # noqa: BLE001 - gone
                    return

    async def _recv_loop(self, ws: WebSocket, link: PageLink) -> None:
        msgs, hands = RateLimiter(MSG_RATE_HZ, MSG_BURST), RateLimiter(HAND_RATE_HZ, HAND_BURST)
        try:
            while True:
                m = await ws.receive()
                if m["type"] == "websocket.disconnect":
                    return
                self.handle(link, m.get("text"), m.get("bytes"), msgs, hands)
        except (WebSocketDisconnect, RuntimeError):
            return

    def handle(self, link: PageLink, text: str | None, data: bytes | None, msgs: RateLimiter,
               hands: RateLimiter) -> str | None:
        """Validate and forward one frame from the page; the rejection kind, or None if forwarded."""
        pid = link.pid
        kind, detail = None, ""
        if text is None:
            kind, detail = ("binary_frame", f"{len(data or b'')} bytes: the page sends JSON text")
        elif len(text) > MAX_FRAME:
            kind, detail = "oversized", f"a frame of {len(text)} characters (at most {MAX_FRAME})"
        elif not msgs.allow("m"):
            kind, detail = "flood", f"more than {MSG_RATE_HZ:g} frames/s"
        if kind is None:
            try:
                d = json.loads(text)
                if not isinstance(d, dict):
                    raise ValueError(f"expected an object, got {type(d).__name__}")
            except ValueError as e:
                kind, detail = "malformed_json", str(e)[:200]
        if kind is None:
            kind, detail = self._forward(link, d, hands)
        if kind is not None:
            self.counts.reject(kind, pid, detail)
        return kind

    def _forward(self, link: PageLink, d: dict, hands: RateLimiter) -> tuple[str | None, str]:
        t = d.pop("t", None)
        pid, where = link.pid, f"participant {link.pid}'s page"
        try:
            if t == "pong":
                seq, rx, tx = d.get("seq"), d.get("rx"), d.get("tx")
                if not all(isinstance(v, int) and not isinstance(v, bool) for v in (seq, rx, tx)):
                    return "invalid", "pong: seq, rx and tx must be integers"
                try:
                    pong = link.pong(seq, rx, tx)
                except ValueError as e:
                    return "invalid", f"pong: {str(e)[:200]}"
                if pong is None:
                    return "unknown_ping", f"pong for ping {seq}, which is not pending"
                link.send_pong(pong)
                return None, ""
            if t not in ("hand", "answer"):
                return "unknown_type", f"frame type {t!r} (hand, answer or pong)"
            if d.get("participant") != pid:
                return "wrong_participant", f"{t} for participant {d.get('participant')!r} on participant {pid}'s link"
            if t == "hand":
                if not hands.allow("h"):
                    return "flood", f"more than {HAND_RATE_HZ:g} hand samples/s"
                if d.get("device", link.device) not in DEVICES:
                    return "bad_device", f"device {d.get('device')!r} (one of {', '.join(DEVICES)})"
                d.setdefault("device", link.device)
                d["instance"], d["v"] = link.instance, 1
                link.send_hand(HandSample.model_validate(d))
            else:
                d["v"] = 1
                link.send_answer(QuestionnaireAnswer.model_validate(d))
        except ValidationError as e:  # the wire codec's kinds and wording
            return _classify(e), f"{where}: {_describe(e)}"
        except (TypeError, ValueError) as e:  # e.g. a number JSON cannot hold
            return "invalid", str(e)[:200]
        return None, ""


def _read_files() -> dict[str, str]:
    base = resources.files("chronos_py.console") / "static" / "p"
    return {name: (base / name).read_text(encoding="utf-8") for name in ("index.html", *_FILES)}
