"""The console's Starlette app: the page, the JSON API and the WebSocket push.

Everything here runs in the console's own event loop (:mod:`chronos_py.console.server` runs it in
its own thread). It reads the coordinator's latest snapshot and the session's latest status by
reference and passes the operator's requests to the :class:`~chronos_py.protocol.operator.OperatorDesk`,
whose calls are thread-safe and do not wait for the tick; nothing the tick needs is ever awaited.

Pushes: one task builds the state once per period and hands the same text to every WebSocket
client through a one-slot mailbox: a client still busy with the previous frame skips to the
newest one, and a client whose send has not completed within ``send_timeout_s`` (or that misses
uvicorn's keepalive pings) is dropped.

Access: every request (page, static files, API, WebSocket) needs the token, as
``Authorization: Bearer TOKEN`` or ``?token=TOKEN``; without it, 401. Every client address has a
token bucket for all its requests and a smaller one for POSTs; beyond them, 429.
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Callable

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from chronos_py.console.view import MOVING_THRESHOLD, build_state

log = logging.getLogger("chronos.console")

MAX_REASON = 500
MAX_BODY = 16384
MAX_FIELD_VALUE = 200
ACTIONS = ("start", "pause", "resume", "repeat", "skip", "end")
_STATIC = {"console.js": "text/javascript; charset=utf-8", "console.css": "text/css; charset=utf-8"}
_HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff",
            "Referrer-Policy": "no-referrer", "X-Frame-Options": "DENY"}
_CSP = "default-src 'self'; img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'"


_CHUNK = 25


def _dumps(obj) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def _yield_interpreter() -> None:
    """Release the GIL for a moment (a thread waiting for it, such as the tick, takes it)."""
    time.sleep(0)


class RateLimiter:
    """Token buckets per key (client address): ``rate_hz`` refill, ``burst`` capacity. Keeps the
    ``max_keys`` most recent keys."""

    def __init__(self, rate_hz: float, burst: float, *, clock: Callable[[], float] = time.monotonic,
                 max_keys: int = 1024):
        self.rate, self.burst, self.clock, self.max_keys = float(rate_hz), float(burst), clock, max_keys
        self._b: OrderedDict[str, tuple[float, float]] = OrderedDict()
        self.refused = 0

    def allow(self, key: str) -> bool:
        now = self.clock()
        tokens, t = self._b.pop(key, (self.burst, now))
        tokens = min(self.burst, tokens + (now - t) * self.rate)
        ok = tokens >= 1.0
        self._b[key] = (tokens - 1.0 if ok else tokens, now)
        while len(self._b) > self.max_keys:
            self._b.popitem(last=False)
        if not ok:
            self.refused += 1
        return ok


@dataclass
class Sources:
    """Where the console reads from: ``snapshot()`` -> the latest CoordinatorSnapshot (or None),
    ``status()`` -> the latest SessionStatus (or None), ``now_ns()`` server time, ``desk`` the
    OperatorDesk (None: no controls)."""

    snapshot: Callable[[], Any]
    status: Callable[[], Any]
    now_ns: Callable[[], int]
    desk: Any = None


@dataclass(eq=False)
class _Client:
    ws: WebSocket
    pending: str | None = None
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sent: int = 0
    skipped: int = 0


class ApiError(Exception):
    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status, self.message = status, message


class Hub:
    """The console's state in its event loop: token, sources, WebSocket clients, counters."""

    def __init__(self, sources: Sources, token: str, *, push_hz: float = 5.0, max_clients: int = 16,
                 send_timeout_s: float = 5.0, threshold: float = MOVING_THRESHOLD,
                 rate_hz: float = 20.0, burst: float = 60.0, post_rate_hz: float = 2.0,
                 post_burst: float = 10.0):
        if push_hz < 4.0:
            raise ValueError(f"push_hz must be at least 4, got {push_hz}")
        self.sources, self.token = sources, token
        self.period = 1.0 / float(push_hz)
        self.max_clients, self.send_timeout_s, self.threshold = max_clients, send_timeout_s, threshold
        self.limiter = RateLimiter(rate_hz, burst)
        self.post_limiter = RateLimiter(post_rate_hz, post_burst)
        self.clients: set[_Client] = set()
        self.counts = {"pushes": 0, "sent": 0, "skipped": 0, "dropped": 0, "unauthorized": 0,
                       "bad_requests": 0, "refused": 0, "build_errors": 0}
        self.stopping = False
        self.build_cpu_ns: deque = deque(maxlen=4096)  # CPU time of each push's state (console thread)
        #: browser participants (chronos_py.console.participant): pid -> link path, and counters
        self.links: dict[int, str] = {}
        self.web_info: Callable[[], dict] | None = None

    # ------------------------------------------------------------------ state
    def console_info(self) -> dict:
        return {"clients": len(self.clients), "push_hz": round(1.0 / self.period, 2),
                "controls": self.sources.desk is not None,
                **{k: v for k, v in self.counts.items()},
                "rate_limited": self.limiter.refused + self.post_limiter.refused}

    def state(self) -> dict:
        s = self.sources
        st = build_state(s.snapshot(), s.status(), s.now_ns(), threshold=self.threshold,
                         console=self.console_info(), pause=_yield_interpreter, chunk=_CHUNK)
        if self.links:
            for p in st.get("participants", ()):
                p["link"] = self.links.get(p.get("id"))
            st["web"] = self.web_info() if self.web_info is not None else {}
        return st

    def state_text(self) -> str:
        """The state as JSON text, serialized in pieces of ``_CHUNK`` participants with the
        interpreter yielded between them, so that the tick thread never waits long for it."""
        st = self.state()
        parts = st.pop("participants")
        pieces = []
        for i in range(0, len(parts), _CHUNK):
            pieces.append(_dumps(parts[i:i + _CHUNK])[1:-1])
            _yield_interpreter()
        head = _dumps(st)
        return head[:-1] + ',"participants":[' + ",".join(pieces) + "]}"

    async def broadcast_loop(self) -> None:
        """Build the state once per period and offer it to every client (newest frame wins)."""
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while not self.stopping:
            next_t += self.period
            if self.clients:
                try:
                    c0 = time.thread_time_ns()
                    text = self.state_text()
                    self.build_cpu_ns.append(time.thread_time_ns() - c0)
                except Exception:  # noqa: BLE001 - a bad snapshot must not end the pushes
                    self.counts["build_errors"] += 1
                    log.exception("console: cannot build the state")
                    text = None
                if text is not None:
                    self.counts["pushes"] += 1
                    for c in list(self.clients):
                        if c.pending is not None:
                            c.skipped += 1
                            self.counts["skipped"] += 1
                        c.pending = text
                        c.wake.set()
            delay = next_t - loop.time()
            if delay < -self.period:  # fell behind (a stalled loop): do not burst to catch up
                next_t = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))

    # ------------------------------------------------------------------ access
    def authorized(self, conn) -> bool:
        got = conn.query_params.get("token")
        if got is None:
            auth = conn.headers.get("authorization", "")
            if auth[:7].lower() == "bearer ":
                got = auth[7:].strip()
        return got is not None and secrets.compare_digest(got.encode(), self.token.encode())


def _client_key(conn) -> str:
    return conn.client.host if conn.client else "?"


def _error(status: int, message: str, **headers) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers={**_HEADERS, **headers})


async def _json_body(request: Request) -> dict:
    length = request.headers.get("content-length")
    if length is not None and (not length.isdigit() or int(length) > MAX_BODY):
        raise ApiError(413, f"request body over {MAX_BODY} bytes")
    body = b""
    async for chunk in request.stream():
        body += chunk
        if len(body) > MAX_BODY:
            raise ApiError(413, f"request body over {MAX_BODY} bytes")
    try:
        data = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ApiError(400, f"malformed JSON: {e}") from None
    if not isinstance(data, dict):
        raise ApiError(400, f"expected a JSON object, got {type(data).__name__}")
    return data


def _desk(hub: Hub, what_fails: str):
    """The session's operator desk; ApiError 409 ("... : ``what_fails``") when it has none."""
    desk = hub.sources.desk
    if desk is None:
        raise ApiError(409, f"this session has no operator desk: {what_fails}")
    return desk


def _on_desk(what: str, call):
    """``call()``'s result; the desk's refusal as ApiError 409, its ValueError (a bad value) as
    422, each prefixed with ``what``."""
    from chronos_py.protocol.operator import ControlRefused

    try:
        return call()
    except ControlRefused as e:
        raise ApiError(409, f"{what}: {e}") from None
    except ValueError as e:
        raise ApiError(422, f"{what}: {e}") from None


def _refused(hub: Hub, e: ApiError) -> JSONResponse:
    """The error response for ``e``, counted as a refusal (409) or a bad request."""
    hub.counts["refused" if e.status == 409 else "bad_requests"] += 1
    return _error(e.status, e.message)


def parse_control(data: dict) -> tuple[str, str]:
    """Validate a control request body; (action, reason) or :class:`ApiError`."""
    extra = sorted(set(data) - {"action", "reason"})
    if extra:
        raise ApiError(422, f"unknown field(s) {extra}: a control takes 'action' and 'reason'")
    action = data.get("action")
    if not isinstance(action, str) or action not in ACTIONS:
        raise ApiError(422, f"unknown action {action!r}: one of {', '.join(ACTIONS)}")
    reason = data.get("reason", "")
    if reason is None:
        reason = ""
    if not isinstance(reason, str):
        raise ApiError(422, f"reason must be a string, got {type(reason).__name__}")
    if len(reason) > MAX_REASON:
        raise ApiError(422, f"reason is {len(reason)} characters; at most {MAX_REASON}")
    return action, reason


def parse_info(data: dict, declared: tuple[str, ...] | list[str] | None) -> tuple[str, dict[str, str]]:
    """Validate a participant-information body ``{"subject_code": str, "fields": {name: value}}``;
    (subject_code, fields) or :class:`ApiError`. ``declared``: the protocol's fields (None: not known)."""
    extra = sorted(set(data) - {"subject_code", "fields"})
    if extra:
        raise ApiError(422, f"unknown field(s) {extra}: participant information takes "
                            "'subject_code' and 'fields'")
    code = data.get("subject_code", "")
    if not isinstance(code, str) or len(code) > MAX_FIELD_VALUE:
        raise ApiError(422, f"subject_code must be a string of at most {MAX_FIELD_VALUE} characters")
    fields = data.get("fields", {}) or {}
    if not isinstance(fields, dict):
        raise ApiError(422, f"fields must be an object, got {type(fields).__name__}")
    out: dict[str, str] = {}
    for k, v in fields.items():
        if declared is not None and k not in declared:
            raise ApiError(422, f"unknown field {k!r}: the protocol declares {list(declared) or 'none'}")
        if isinstance(v, bool) or not isinstance(v, (str, int, float)):
            raise ApiError(422, f"field {k!r}: expected a string or a number, got {type(v).__name__}")
        v = str(v)
        if len(v) > MAX_FIELD_VALUE:
            raise ApiError(422, f"field {k!r}: at most {MAX_FIELD_VALUE} characters")
        out[k] = v
    return code, out


def _read_static() -> dict[str, str]:
    base = resources.files("chronos_py.console") / "static"
    return {name: (base / name).read_text(encoding="utf-8") for name in ("index.html", *_STATIC)}


def build_app(hub: Hub) -> Starlette:
    """The Starlette app over ``hub``."""
    files = _read_static()

    def gate(request: Request, post: bool = False) -> Response | None:
        key = _client_key(request)
        if not hub.limiter.allow(key) or (post and not hub.post_limiter.allow(key)):
            return _error(429, "too many requests: slow down", **{"Retry-After": "1"})
        if not hub.authorized(request):
            hub.counts["unauthorized"] += 1
            return _error(401, "missing or wrong token: add ?token=TOKEN or "
                               "'Authorization: Bearer TOKEN' (printed on the CONSOLE line)",
                          **{"WWW-Authenticate": "Bearer"})
        return None

    async def index(request: Request) -> Response:
        if (r := gate(request)) is not None:
            return r
        html = files["index.html"].replace("{{token}}", hub.token)
        return Response(html, media_type="text/html; charset=utf-8",
                        headers={**_HEADERS, "Content-Security-Policy": _CSP})

    async def static(request: Request) -> Response:
        if (r := gate(request)) is not None:
            return r
        name = request.path_params["name"]
        if name not in _STATIC:
            return _error(404, f"no such file {name!r}")
        return Response(files[name], media_type=_STATIC[name], headers=_HEADERS)

    async def api_state(request: Request) -> Response:
        if (r := gate(request)) is not None:
            return r
        return Response(hub.state_text(), media_type="application/json", headers=_HEADERS)

    async def api_control(request: Request) -> Response:
        if (r := gate(request, post=True)) is not None:
            return r
        try:
            action, reason = parse_control(await _json_body(request))
            desk = _desk(hub, "controls do not apply")
            from chronos_py.protocol.operator import OperatorAction

            msg = _on_desk(action, lambda: desk.request(OperatorAction(action), reason, source="console"))
        except ApiError as e:
            return _refused(hub, e)
        return JSONResponse({"ok": True, "action": action, "message": msg}, headers=_HEADERS)

    async def api_participant(request: Request) -> Response:
        if (r := gate(request, post=True)) is not None:
            return r
        try:
            raw = request.path_params["pid"]
            if not raw.isdigit() or not 1 <= int(raw) <= 9999:
                raise ApiError(404, f"no participant {raw!r}: ids are 1-9999")
            pid = int(raw)
            data = await _json_body(request)
            status = hub.sources.status()
            declared = tuple(status.participant_fields) if status is not None else None
            code, fields = parse_info(data, declared)
            desk = _desk(hub, "participant information cannot be recorded")
            _on_desk(f"participant {pid}", lambda: desk.set_participant_info(pid, code, fields))
        except ApiError as e:
            return _refused(hub, e)
        return JSONResponse({"ok": True, "id": pid, "subject_code": code, "fields": fields},
                            headers=_HEADERS)

    async def ws_endpoint(ws: WebSocket) -> None:
        key = _client_key(ws)
        if not hub.limiter.allow(key):
            await ws.send_denial_response(_error(429, "too many requests: slow down"))
            return
        if not hub.authorized(ws):
            hub.counts["unauthorized"] += 1
            await ws.send_denial_response(_error(401, "missing or wrong token"))
            return
        if len(hub.clients) >= hub.max_clients:
            await ws.send_denial_response(_error(503, f"at most {hub.max_clients} consoles at once"))
            return
        await ws.accept()
        client = _Client(ws)
        hub.clients.add(client)
        # the first frame at once, then the broadcast's
        try:
            client.pending = hub.state_text()
            client.wake.set()
        except Exception:  # noqa: BLE001
            hub.counts["build_errors"] += 1
        tasks = [asyncio.ensure_future(_send_loop(hub, client)), asyncio.ensure_future(_recv_loop(ws))]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                t.cancel()
            hub.clients.discard(client)

    return Starlette(routes=[
        Route("/", index, methods=["GET"]),
        Route("/static/{name}", static, methods=["GET"]),
        Route("/api/state", api_state, methods=["GET"]),
        Route("/api/control", api_control, methods=["POST"]),
        Route("/api/participants/{pid}", api_participant, methods=["POST"]),
        WebSocketRoute("/ws", ws_endpoint),
    ])


async def _send_loop(hub: Hub, c: _Client) -> None:
    while True:
        await c.wake.wait()
        c.wake.clear()
        text, c.pending = c.pending, None
        if text is None:
            continue
        try:
            await asyncio.wait_for(c.ws.send_text(text), timeout=hub.send_timeout_s)
        except (asyncio.TimeoutError, TimeoutError):
            hub.counts["dropped"] += 1
            log.warning("console: dropped a WebSocket client that did not read for %.1f s",
                        hub.send_timeout_s)
            return
        except Exception:  # noqa: BLE001 - gone
            return
        c.sent += 1
        hub.counts["sent"] += 1


async def _recv_loop(ws: WebSocket) -> None:
    """Read (and ignore) what the page sends, so that its close frames and pongs are handled."""
    try:
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
    except (WebSocketDisconnect, RuntimeError):
        return
