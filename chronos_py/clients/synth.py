"""Synthetic humans on a session: :class:`SynthRunner` runs a group of them (the model,
:mod:`chronos_py.clients.synth_model`) as Zenoh clients of a chronos-server session, for headless
sessions and tests: one client session for the whole group, its hands published at 40 Hz on a
grid that can lock onto the server's tick (:func:`align_correction`), the questionnaire answered
with a seeded random option after ``answer_delay_s`` and re-sent until acknowledged, the clock
pings answered.
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections import deque

import numpy as np

from chronos_py.clients.synth_model import HumanParams, SynthGroup, view_arrays
from chronos_py.wire import keys
from chronos_py.wire.codec import WireError, decode, encode, hand_payload, json_floats
from chronos_py.wire.messages import (AnswerAck, ClockPing, ClockPong, ControlEvent, QuestionnaireAnswer,
                                      QuestionnairePrompt)

log = logging.getLogger("chronos.synth")


VIEW_DELAY_NS = 1_000_000  # assumed tick start -> view arrival (processing + transport)


def align_correction(t0: int, last_view_ns: int, period: int, lead_ns: int, gain: float = 0.2) -> int:
    """Shift (ns) of a client's 40 Hz grid ``t0 + k period`` towards publishing ``lead_ns`` before
    the server's tick, whose phase is inferred from the last view's arrival. A first-order
    phase-locked loop: each call removes ``gain`` of the phase error."""
    target = (last_view_ns - VIEW_DELAY_NS - lead_ns) % period
    err = ((target - t0 % period + period // 2) % period) - period // 2
    return int(gain * err)


class SynthRunner:
    """Runs synthetic humans on one Zenoh session (client mode), 40 Hz, until stopped or "end".

    A context manager; ``run()`` blocks. ``exit_on_end``: return when the control says "end".
    """

    def __init__(self, humans: dict[int, HumanParams], zenoh_config, session: str | None = keys.DEFAULT_SESSION,
                 seed: int = 0, rate_hz: float = 40.0, duration_s: float | None = None,
                 exit_on_end: bool = True, answer_delay_s: float = 0.5,
                 align_lead_ms: float | None = None, view_channel: bool = True,
                 discover_wait_s: float = 30.0):
        #: None: the one session live on the router, found on entry (chronos_py.wire.discovery)
        self.session_id = None if session is None else keys.check_session(session)
        self.discover_wait_s = float(discover_wait_s)
        self.cfg = zenoh_config
        self.rate_hz = rate_hz
        self.duration_s = duration_s
        self.exit_on_end = exit_on_end
        self.answer_delay_ns = int(answer_delay_s * 1e9)
        #: publish ``align_lead_ms`` before the server's tick (phase-locked to view arrivals), so a
        #: sample waits ~that long for the tick instead of 0-25 ms; None: free-running 40 Hz
        self.align_ns = int(align_lead_ms * 1e6) if align_lead_ms is not None else None
        self._last_view_ns = 0
        #: views through Zenoh FIFO channels drained by the 40 Hz loop (no Python callback per view:
        #: far less GIL contention with many humans in one process; arrival = drain time, i.e.
        #: quantized to the 25 ms step) instead of subscriber callbacks (exact arrival times)
        self.view_channel = view_channel
        self._view_subs: list = []
        self.humans = dict(humans)
        self.group = SynthGroup(humans, {pid: np.random.default_rng([seed, pid]) for pid in humans},
                                1.0 / rate_hz)
        self._rng = {pid: random.Random(seed * 1000003 + pid) for pid in humans}
        self.instance = {pid: random.Random(seed * 7919 + pid + 17).randrange(1, 2**53 - 1) for pid in humans}
        self._lock = threading.Lock()
        self._inbox: deque = deque()
        self._prompts: dict[str, dict] = {}
        self.stop_event = threading.Event()
        self.ended = threading.Event()
        self.sent = 0
        self.views_received = 0
        self._z = None
        self._subs: list = []
        self._tokens: list = []
        self._pubs: dict[int, object] = {}

    def __enter__(self) -> "SynthRunner":
        import zenoh

        self._z = zenoh.open(self.cfg)
        try:
            if self.session_id is None:
                from chronos_py.wire.discovery import find_session, has_account
                self.session_id = find_session(self._z, wait_s=self.discover_wait_s, stop=self.stop_event,
                                               secured=has_account(self.cfg))
                log.info("joining session %s (the one live on the router)", self.session_id)
            s = self.session_id
            for pid in self.humans:
                self._pubs[pid] = self._z.declare_publisher(keys.hand(s, pid))
                if self.view_channel:
                    self._view_subs.append(self._z.declare_subscriber(
                        keys.view(s, pid), zenoh.handlers.FifoChannel(256)))
                else:
                    self._subs.append(self._z.declare_subscriber(keys.view(s, pid), self._on_view))
                self._subs.append(self._z.declare_subscriber(keys.prompt(s, pid), self._on_prompt))
                self._subs.append(self._z.declare_subscriber(keys.ack(s, pid), self._on_ack))
                self._subs.append(self._z.declare_subscriber(keys.clock_ping(s, pid), self._on_ping))
            self._subs.append(self._z.declare_subscriber(keys.control(s), self._on_control))
            for pid in self.humans:
                self._tokens.append(self._z.liveliness().declare_token(keys.presence(s, pid)))
        except Exception:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        for t in self._tokens:
            try:
                t.undeclare()
            except Exception:  # noqa: BLE001
                pass
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # noqa: BLE001
                pass
        for sub in self._view_subs:
            try:
                sub.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self._view_subs.clear()
        self._tokens.clear()
        self._subs.clear()
        if self._z is not None:
            self._z.close()
            self._z = None

    def _drain_views(self) -> None:
        """Take every queued view from the FIFO channels (channel mode; called by the loop)."""
        t = time.monotonic_ns()
        for sub in self._view_subs:
            while True:
                sample = sub.try_recv()
                if sample is None:
                    break
                self._on_view(sample, t)

    # callbacks: decode and queue, never block
    def _on_view(self, sample, t: int | None = None) -> None:
        t = time.monotonic_ns() if t is None else t
        try:
            v = view_arrays(sample.payload.to_bytes(), where=str(sample.key_expr))
        except WireError as e:
            log.warning("%s", e)
            return
        self._last_view_ns = t
        if v.participant in self.humans:
            with self._lock:
                self.group.observe(v.participant, v, t)
                self.views_received += 1

    def _on_control(self, sample) -> None:
        try:
            ev = decode(sample.payload.to_bytes(), ControlEvent, where=str(sample.key_expr))
        except WireError as e:
            log.warning("%s", e)
            return
        if ev.state == "end":
            self.ended.set()

    def _on_prompt(self, sample) -> None:
        try:
            p = decode(sample.payload.to_bytes(), QuestionnairePrompt, where=str(sample.key_expr))
        except WireError as e:
            log.warning("%s", e)
            return
        with self._lock:
            if p.question_id not in self._prompts and p.participant in self.humans:
                choice = self._rng[p.participant].choice([o.value for o in p.options]) if p.options else 0
                self._prompts[p.question_id] = {"prompt": p, "choice": choice, "acked": False,
                                                "next_ns": time.monotonic_ns() + self.answer_delay_ns}

    def _on_ack(self, sample) -> None:
        try:
            a = decode(sample.payload.to_bytes(), AnswerAck, where=str(sample.key_expr))
        except WireError as e:
            log.warning("%s", e)
            return
        with self._lock:
            d = self._prompts.get(a.question_id)
            if d is not None:
                d["acked"] = True

    def _on_ping(self, sample) -> None:
        t1 = time.monotonic_ns()
        try:
            p = decode(sample.payload.to_bytes(), ClockPing, where=str(sample.key_expr))
        except WireError:
            return
        pong = ClockPong(participant=p.participant, seq=p.seq, server_time_ns=p.server_time_ns,
                         client_receive_ns=t1, client_send_ns=time.monotonic_ns())
        self._z.put(keys.clock_pong(self.session_id, p.participant), encode(pong))

    def run(self) -> int:
        """The 40 Hz loop (absolute deadlines). Returns the number of samples sent."""
        period = int(round(1e9 / self.rate_hz))
        t0 = time.monotonic_ns()
        end = t0 + int(self.duration_s * 1e9) if self.duration_s else None
        seq = {pid: 0 for pid in self.humans}
        k = 0
        while not self.stop_event.is_set():
            if self.align_ns is not None and self._last_view_ns:
                t0 += align_correction(t0, self._last_view_ns, period, self.align_ns)
            deadline = t0 + k * period
            now = time.monotonic_ns()
            if deadline > now:
                if self.stop_event.wait((deadline - now) / 1e9):
                    break
            now = time.monotonic_ns()
            if now - deadline > period:  # fell behind: skip, do not burst
                k += (now - deadline) // period
                continue
            k += 1
            if end is not None and now >= end:
                break
            if self.exit_on_end and self.ended.is_set():
                break
            if self._view_subs:
                self._drain_views()
            with self._lock:
                xs = self.group.step(now)
                due = [(q, d) for q, d in self._prompts.items() if not d["acked"] and d["next_ns"] <= now]
                for _, d in due:
                    d["next_ns"] = now + 1_000_000_000
            # encode(HandSample(...)) without a model per sample (byte-identical, tested)
            for (pid, x), xj in zip(xs.items(), json_floats(list(xs.values()))):
                self._pubs[pid].put(hand_payload(pid, seq[pid], now, xj, "synthetic", self.instance[pid]))
                seq[pid] += 1
                self.sent += 1
            for qid, d in due:
                p = d["prompt"]
                ans = QuestionnaireAnswer(participant=p.participant, question_id=qid, choice=d["choice"],
                                          client_time_ns=now)
                self._z.put(keys.answer(self.session_id, p.participant), encode(ans))
        return self.sent
