"""The Zenoh side of browser participants: one client session for every page (docs/online.md).

:class:`Bridge` opens one Zenoh client session to the server's router and, per connected page
(:class:`PageLink`), declares exactly what a native client declares: the liveliness token
``presence/<pid>``, subscribers on ``view/<pid>``, ``prompt/<pid>``, ``ack/<pid>``, ``status/<pid>``
and ``clock/ping/<pid>``, publishers on ``hand/<pid>``, ``answer/<pid>`` and ``clock/pong/<pid>``
(``control`` is subscribed once and fanned out). The server therefore sees a browser participant
as any other client; only the samples' ``device`` differs.

What arrives from Zenoh is turned into the page's small JSON frames and put into the page's
outbox; the page's sender in the event loop (``PageLink.on_wake``) sends them. The views (one per
page per tick) wait in a Zenoh channel each and are collected by one pump in the event loop, which
polls every millisecond while a tick's views arrive and then sleeps until just before the next
tick's (:meth:`Bridge._pump`): taking the interpreter from Zenoh's thread for every view costs
several times what the view itself does. The rare messages (prompts, acks, admissions, pings,
control) run their callbacks directly in Zenoh's receiving thread (not in a Python thread per
subscriber, zenoh-python's default). Views are forwarded as the server wrote them, inside
``{"t":"v","m":...}`` (as bytes, checked to be UTF-8, not decoded). Server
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
import time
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
PUT_COALESCE_S = 0.001  # the pages' puts wait at most this long to go out together
VIEWS_KEPT = 64         # views waiting in a page's channel for the pump
PUMP_S = 0.001          # the view pump's period while views arrive
PUMP_QUIET_S = 0.003    # no view for this long: a tick's views are all in
PUMP_EARLY_S = 0.003    # then asleep until this long before the next tick's are due
PUMP_MAX_PERIOD_S = 0.1  # longer gaps between ticks' views are pauses, not the tick's period
PUMP_IDLE_S = 0.2       # no view for this long (no trial): poll every PUMP_IDLE_POLL_S
PUMP_IDLE_POLL_S = 0.005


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
        self._hand = self._answer = self._pong = self._views = None
        self.sent_hand = self.sent_answers = self.sent_pongs = 0

    # ------------------------------------------------------------------ zenoh (bridge thread)
    def declare(self) -> None:
        z, s, pid = self.bridge.z, self.bridge.session, self.pid
        d = self._decls
        self._views = z.declare_subscriber(keys.view(s, pid), zenoh.handlers.FifoChannel(VIEWS_KEPT))
        d.append(self._views)
        for key, fn in ((keys.prompt(s, pid), self._on_prompt), (keys.ack(s, pid), self._on_ack),
                        (keys.status(s, pid), self._on_status), (keys.clock_ping(s, pid), self._on_ping)):
            d.append(z.declare_subscriber(key, _direct(fn)))
        # not express, unlike a native client's: this one session carries every page's samples,
        # and Zenoh batches the ones that come together instead of a network write each
        self._hand = z.declare_publisher(keys.hand(s, pid), express=False,
                                         congestion_control=zenoh.CongestionControl.BLOCK,
                                         priority=zenoh.Priority.INTERACTIVE_HIGH)
        self._answer = z.declare_publisher(keys.answer(s, pid), congestion_control=zenoh.CongestionControl.BLOCK)
        self._pong = z.declare_publisher(keys.clock_pong(s, pid), express=False)
        d += [self._hand, self._answer, self._pong]
        d.append(z.liveliness().declare_token(keys.presence(s, pid)))  # last: the server admits on it

    def undeclare(self) -> None:
        decls, self._decls = self._decls, []
        self._hand = self._answer = self._pong = self._views = None
        for x in reversed(decls):  # the presence token first
            try:
                x.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closing
                pass

    # ------------------------------------------------------------------ to the page (any thread)
    def push(self, frame: str | bytes) -> None:
        self.outbox.append(frame)
        self.bridge.wake(self)

    def drain_views(self) -> int:
        """Move the views waiting in the channel to the outbox (event loop); how many."""
        sub, n = self._views, 0
        if sub is None:
            return 0
        try:
            while (sample := sub.try_recv()) is not None:
                m = sample.payload.to_bytes()
                try:
                    m.decode("utf-8")
                except UnicodeDecodeError:
                    self.bridge.count_server_error(WireError("malformed_json", str(sample.key_expr), "ViewMessage"))
                    continue
                self.outbox.append(b'{"t":"v","m":' + m + b"}")
                n += 1
        except Exception:  # noqa: BLE001 - undeclared meanwhile (the page left)
            return n
        if n:
            self.on_wake()
        return n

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
            self.bridge.put(self._hand, encode(msg), self.loop)
            self.sent_hand += 1

    def send_answer(self, msg: QuestionnaireAnswer) -> None:
        if self._answer is not None:
            self.bridge.put(self._answer, encode(msg), self.loop)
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
            self.bridge.put(self._pong, encode(msg), self.loop)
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
        self._round: list = []  # puts waiting for the end of the event loop's round
        self._pump_loop: asyncio.AbstractEventLoop | None = None
        self._last_view = self._burst_at = self._period = 0.0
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

    def put(self, publisher, payload: bytes, loop: asyncio.AbstractEventLoop | None = None) -> None:
        """Publish from the bridge's sender thread: a put can wait for the interpreter behind the
        tick and Zenoh's threads, and the event loop must go on turning the pages' frames over.
        Without the sender thread, within :data:`PUT_COALESCE_S` in the event loop (``loop``, the
        caller's): the samples the pages sent about together are then published back to back, and
        Zenoh's sender wakes about once for them instead of once per sample."""
        if self._tx_thread is not None:
            self._tx.put((publisher, payload))
        elif loop is None:
            self._put_now(publisher, payload)
        else:
            if not self._round:
                loop.call_later(PUT_COALESCE_S, self._flush_round)
            self._round.append((publisher, payload))

    def _put_now(self, publisher, payload: bytes) -> None:
        try:
            publisher.put(payload)
        except Exception:  # noqa: BLE001 - undeclared meanwhile (the page left)
            self.tx_errors += 1

    def _flush_round(self) -> None:
        batch, self._round = self._round, []
        for publisher, payload in batch:
            self._put_now(publisher, payload)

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
        if loop is not None:
            loop.call_soon_threadsafe(self._pump_start, loop)
        return link

    def _pump_start(self, loop) -> None:
        if self._pump_loop is None:
            self._pump_loop = loop
            self._pump()

    def _pump(self) -> None:
        """Collect the pages' views (event loop): every PUMP_S while a tick's views arrive, then
        asleep until PUMP_EARLY_S before the next tick's are due (the tick's period is measured
        between the first views of successive ticks, so any --tick-hz works; a wrong estimate
        errs towards polling more, since a split burst makes the period look shorter)."""
        with self._lock:
            links = list(self.pages.values())
        if not links or self.z is None:
            self._pump_loop = None
            return
        now = time.monotonic()
        if sum(link.drain_views() for link in links):
            if now - self._last_view > PUMP_QUIET_S:  # the first views of a tick
                iv = now - self._burst_at
                if iv < PUMP_MAX_PERIOD_S:
                    self._period = iv if self._period == 0.0 else 0.8 * self._period + 0.2 * iv
                self._burst_at = now
            self._last_view = now
        gap = now - self._last_view
        due = self._burst_at + self._period - PUMP_EARLY_S  # the next tick's views
        if gap < PUMP_QUIET_S or (gap < PUMP_IDLE_S and now >= due):
            delay = PUMP_S
        elif gap < PUMP_IDLE_S:
            delay = max(PUMP_S, due - now)
        else:
            delay = PUMP_IDLE_POLL_S
        self._pump_loop.call_later(delay, self._pump)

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
