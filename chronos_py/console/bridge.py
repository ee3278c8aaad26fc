"""The Zenoh side of browser participants: one client session for every page (docs/online.md).

:class:`Bridge` opens one Zenoh client session to the server's router and, per connected page
(:class:`PageLink`), declares exactly what a native client declares: the liveliness token
``presence/<pid>``, subscribers on ``view/<pid>``, ``prompt/<pid>``, ``ack/<pid>``, ``status/<pid>``
and ``clock/ping/<pid>``, publishers on ``hand/<pid>``, ``answer/<pid>`` and ``clock/pong/<pid>``
(``control`` is subscribed once and fanned out). The server therefore sees a browser participant
as any other client; only the samples' ``device`` differs.

What arrives from Zenoh is turned into the page's small JSON frames and put into the page's
outbox, right in Zenoh's own receiving thread (the callbacks are direct: a Python thread per
subscriber, zenoh-python's default, would be five threads per page waking for every sample); the
page's sender in the event loop (``PageLink.on_wake``) sends them. Views are forwarded as the
server wrote them, inside ``{"t":"v","m":...}`` (as bytes, checked to be UTF-8, not decoded). Server
times are turned into durations here (``rem_ms``), because a JavaScript number cannot hold
Unix-epoch nanoseconds exactly; the clock pings are forwarded by ``seq`` only and their
``server_time_ns`` echoed from here into the pong, so the server's round-trip and offset
measurement spans the WebSocket and the browser's own clock. What the pages send is published
from one sender thread when the bridge shares its process with the tick (``put_thread=True``), so
that a put waiting for the interpreter does not hold the event loop; in its own process
(:mod:`chronos_py.console.pages`) it puts directly.
"""

from __future__ import annotations

import asyncio
import json
import logging
import queue
import secrets
import threading
from collections import Counter, OrderedDict, deque
from typing import Callable

import zenoh

from chronos_py.wire import keys
from chronos_py.wire.codec import WireError, decode, encode
from chronos_py.wire.messages import (Admission, AnswerAck, ClockPong, ControlEvent, HandSample,
                                      QuestionnaireAnswer, QuestionnairePrompt)

log = logging.getLogger("chronos.web")

OUTBOX = 256            # frames waiting for a page (the oldest go first when a page stops reading)
PINGS_KEPT = 32         # pings awaiting the page's pong


def _direct(fn):
    """A Zenoh callback run in Zenoh's receiving thread (no Python thread of its own)."""
    return zenoh.handlers.Callback(fn, indirect=False)


def _rem_ms(t_ns: int | None, now_ns: int) -> float | None:
    return None if t_ns is None else round((t_ns - now_ns) / 1e6, 1)


class PageLink:
    """One connected page's Zenoh declarations and outbox (see the module docstring)."""

    def __init__(self, bridge: "Bridge", pid: int, device: str, loop: asyncio.AbstractEventLoop):
        self.bridge, self.pid, self.device, self.loop = bridge, int(pid), device, loop
        self.instance = secrets.randbelow(2**53 - 2) + 1
        self.outbox: deque[str | bytes] = deque(maxlen=OUTBOX)
        self.wake = asyncio.Event()
        self.on_wake: Callable[[], None] = self.wake.set  # in the event loop, when frames are due
        self.pings: OrderedDict[int, int] = OrderedDict()
        self.accepted_once = False
        self._decls: list = []
        self._hand = self._answer = self._pong = None
        self.sent_hand = self.sent_answers = self.sent_pongs = 0

    # ------------------------------------------------------------------ zenoh (bridge thread)
    def declare(self) -> None:
        z, s, pid = self.bridge.z, self.bridge.session, self.pid
        d = self._decls
        for key, fn in ((keys.view(s, pid), self._on_view), (keys.prompt(s, pid), self._on_prompt),
                        (keys.ack(s, pid), self._on_ack), (keys.status(s, pid), self._on_status),
                        (keys.clock_ping(s, pid), self._on_ping)):
            d.append(z.declare_subscriber(key, _direct(fn)))
        self._hand = z.declare_publisher(keys.hand(s, pid), express=True,
                                         congestion_control=zenoh.CongestionControl.BLOCK,
                                         priority=zenoh.Priority.INTERACTIVE_HIGH)
        self._answer = z.declare_publisher(keys.answer(s, pid), congestion_control=zenoh.CongestionControl.BLOCK)
        self._pong = z.declare_publisher(keys.clock_pong(s, pid), express=True)
        d += [self._hand, self._answer, self._pong]
        d.append(z.liveliness().declare_token(keys.presence(s, pid)))  # last: the server admits on it

    def undeclare(self) -> None:
        decls, self._decls = self._decls, []
        self._hand = self._answer = self._pong = None
        for x in reversed(decls):  # the presence token first
            try:
                x.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closing
                pass

    # ------------------------------------------------------------------ to the page (any thread)
    def push(self, frame: str | bytes) -> None:
        self.outbox.append(frame)
        self.bridge.wake(self)

    def _on_view(self, sample) -> None:
        m = sample.payload.to_bytes()
        try:
            m.decode("utf-8")
        except UnicodeDecodeError:
            self.bridge.count_server_error(WireError("malformed_json", str(sample.key_expr), "ViewMessage"))
            return
        self.push(b'{"t":"v","m":' + m + b"}")

    def _decoded(self, sample, model):
        try:
            return decode(sample.payload.to_bytes(), model, where=str(sample.key_expr))
        except WireError as e:
            self.bridge.count_server_error(e)
            return None

    def _on_prompt(self, sample) -> None:
        p = self._decoded(sample, QuestionnairePrompt)
        if p is not None:
            self.push(json.dumps({"t": "q", "qid": p.question_id, "ti": p.trial_index, "text": p.text,
                                  "options": [[o.value, o.label] for o in p.options],
                                  "rem_ms": _rem_ms(p.deadline_ns, self.bridge.now_ns())}))

    def _on_ack(self, sample) -> None:
        a = self._decoded(sample, AnswerAck)
        if a is not None:
            self.push(json.dumps({"t": "a", "qid": a.question_id, "choice": a.choice,
                                  "accepted": a.accepted, "reason": a.reason}))

    def _on_status(self, sample) -> None:
        a = self._decoded(sample, Admission)
        if a is None or (a.instance is not None and a.instance != self.instance):
            return  # about another client holding (or asking for) this number
        if a.status == "taken" and a.instance is None and self.accepted_once:
            return  # this page holds the number; the newcomer is the one refused
        if a.status in ("accepted", "late_join"):
            self.accepted_once = True
        self.push(json.dumps({"t": "adm", "status": a.status, "message": a.message}))

    def _on_ping(self, sample) -> None:
        try:
            d = json.loads(sample.payload.to_bytes())
            seq, t = int(d["seq"]), int(d["server_time_ns"])
        except (ValueError, KeyError, TypeError):
            self.bridge.count_server_error(WireError("malformed_json", str(sample.key_expr), "ClockPing"))
            return
        self.pings[seq] = t
        while len(self.pings) > PINGS_KEPT:
            self.pings.popitem(last=False)
        self.push('{"t":"ping","seq":%d}' % seq)

    # ------------------------------------------------------------------ from the page (event loop)
    def send_hand(self, msg: HandSample) -> None:
        if self._hand is not None:
            self.bridge.put(self._hand, encode(msg))
            self.sent_hand += 1

    def send_answer(self, msg: QuestionnaireAnswer) -> None:
        if self._answer is not None:
            self.bridge.put(self._answer, encode(msg))
            self.sent_answers += 1

    def pong(self, seq: int, rx_ns: int, tx_ns: int) -> ClockPong | None:
        """The ClockPong for the page's answer to ping ``seq`` (None: no such ping pending)."""
        t = self.pings.pop(seq, None)
        if t is None:
            return None
        return ClockPong(participant=self.pid, seq=seq, server_time_ns=t, client_receive_ns=rx_ns,
                         client_send_ns=tx_ns)

    def send_pong(self, msg: ClockPong) -> None:
        if self._pong is not None:
            self.bridge.put(self._pong, encode(msg))
            self.sent_pongs += 1


class Bridge:
    """One Zenoh client session shared by all browser participants (see the module docstring).

    ``config_factory()``: a fresh ``zenoh.Config`` (client mode, connecting to the server's
    router, with the account allowed to act for the roster when the router authenticates);
    ``now_ns``: the server's clock (durations sent to the pages are measured on it);
    ``put_thread``: publish from a sender thread (see the module docstring). A context manager.
    """

    def __init__(self, session: str, config_factory: Callable[[], zenoh.Config], now_ns: Callable[[], int],
                 put_thread: bool = True):
        self.session = keys.check_session(session)
        self._config_factory, self.now_ns = config_factory, now_ns
        self.z: zenoh.Session | None = None
        self.pages: dict[int, PageLink] = {}
        self._lock = threading.Lock()
        self._ctrl_sub = None
        self.server_errors: Counter[str] = Counter()
        # pages with new frames; one call into the event loop wakes them all (a tick's views
        # for every page arrive together, so this is about one wake-up per tick, not per page)
        self._due: set[PageLink] = set()
        self._due_lock = threading.Lock()
        self._tx: queue.SimpleQueue = queue.SimpleQueue()
        self._tx_thread: threading.Thread | None = None
        self.put_thread = bool(put_thread)
        self.tx_errors = 0

    def wake(self, link: PageLink) -> None:
        """Wake ``link``'s sender in the event loop (any thread)."""
        with self._due_lock:
            first = not self._due
            self._due.add(link)
        if first:
            try:
                link.loop.call_soon_threadsafe(self._wake_due)
            except RuntimeError:  # the loop is closed: the pages are gone
                pass

    def _wake_due(self) -> None:
        with self._due_lock:
            due, self._due = self._due, set()
        for link in due:
            link.on_wake()

    def open(self) -> "Bridge":
        self.z = zenoh.open(self._config_factory())
        self._ctrl_sub = self.z.declare_subscriber(keys.control(self.session), _direct(self._on_control))
        if self.put_thread:
            self._tx_thread = threading.Thread(target=self._tx_run, name="chronos-web-tx", daemon=True)
            self._tx_thread.start()
        return self

    def put(self, publisher, payload: bytes) -> None:
        """Publish from the bridge's sender thread: a put can wait for the interpreter behind the
        tick and Zenoh's threads, and the event loop must go on turning the pages' frames over.
        Without the sender thread: at once."""
        if self._tx_thread is not None:
            self._tx.put((publisher, payload))
            return
        try:
            publisher.put(payload)
        except Exception:  # noqa: BLE001 - undeclared meanwhile (the page left)
            self.tx_errors += 1

    def _tx_run(self) -> None:
        while True:
            item = self._tx.get()
            if item is None:
                return
            try:
                item[0].put(item[1])
            except Exception:  # noqa: BLE001 - undeclared meanwhile (the page left)
                self.tx_errors += 1

    def close(self) -> None:
        if self._tx_thread is not None:
            self._tx.put(None)
            self._tx_thread.join(5.0)
            self._tx_thread = None
        with self._lock:
            pages, self.pages = list(self.pages.values()), {}
        for p in pages:
            p.undeclare()
        if self._ctrl_sub is not None:
            try:
                self._ctrl_sub.undeclare()
            except Exception:  # noqa: BLE001
                pass
            self._ctrl_sub = None
        if self.z is not None:
            self.z.close()
            self.z = None

    def __enter__(self) -> "Bridge":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def count_server_error(self, e: WireError) -> None:
        self.server_errors[e.kind] += 1
        if self.server_errors[e.kind] == 1:
            log.warning("web: dropped a bad message from the server (logged once per kind): %s", e)

    def held_elsewhere(self, pid: int) -> bool:
        """True when another client (not this bridge) holds ``presence/<pid>``."""
        if self.z is None:
            return False
        with self._lock:
            if pid in self.pages:
                return True
        replies = self.z.liveliness().get(keys.presence(self.session, pid), timeout=0.5)
        return any(r.ok is not None for r in replies)

    def attach(self, pid: int, device: str, loop) -> PageLink | None:
        """Declare a page for ``pid``; None when a page for it is already attached."""
        link = PageLink(self, pid, device, loop)
        with self._lock:
            if pid in self.pages or self.z is None:
                return None
            self.pages[pid] = link
        try:
            link.declare()
        except Exception:
            with self._lock:
                self.pages.pop(pid, None)
            link.undeclare()
            raise
        return link

    def detach(self, link: PageLink) -> None:
        with self._lock:
            if self.pages.get(link.pid) is link:
                del self.pages[link.pid]
        link.undeclare()

    def _on_control(self, sample) -> None:
        try:
            c = decode(sample.payload.to_bytes(), ControlEvent, where=str(sample.key_expr))
        except WireError as e:
            self.count_server_error(e)
            return
        now = self.now_ns()
        frame = json.dumps({"t": "c", "state": c.state, "ti": c.trial_index, "n": c.n_trials,
                            "rem_ms": _rem_ms(c.ends_at_ns, now), "present": len(c.present),
                            "expected": c.expected, "message": c.message})
        with self._lock:
            pages = list(self.pages.values())
        for p in pages:
            p.push(frame)
