"""The participant client's Zenoh link to the server (keys and messages from :mod:`chronos_py.wire`).

:class:`ParticipantLink` (a context manager) opens a client-mode Zenoh session to the server's
router, retrying every second until the router is there (a Zenoh client session cannot be opened
without one; once open, Zenoh reconnects by itself when the router comes back). Without a session
id it joins the one session live on the router (waiting while there is none; refusing, with the
live ids listed, when there are several). On the session it:

* checks that no other client holds this participant's presence token, then declares it
  (liveliness ``presence/<pid>``);
* watches the server's liveliness token (``server``);
* subscribes to ``view/<pid>``, ``control``, ``prompt/<pid>``, ``ack/<pid>``, ``status/<pid>`` and
  ``clock/ping/<pid>`` (answered at once with a ``ClockPong``), decoding with the wire codec:
  a bad message is counted per kind, logged once per kind, and dropped;
* publishes :class:`~chronos_py.wire.messages.HandSample` on ``hand/<pid>`` (``send_hand``, called
  by the 40 Hz publisher thread) and answers on ``answer/<pid>``, resent every 0.5 s until
  acknowledged.

The client's clock is ``time.monotonic_ns`` (the server measures its offset via the pings).
Everything that arrives goes into a :class:`~chronos_py.clients.gui.state.ClientModel`.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from collections.abc import Callable

import zenoh

from chronos_py.wire import keys
from chronos_py.wire.codec import WireError, decode, encode
from chronos_py.wire.discovery import NoSession, SeveralSessions, find_session, has_account, no_session_message
from chronos_py.wire.messages import (Admission, AnswerAck, ClockPing, ClockPong, ControlEvent,
                                      HandSample, QuestionnaireAnswer, QuestionnairePrompt, View)

from .state import ClientModel

__all__ = ["ParticipantLink", "RESEND_S", "RETRY_S"]

RESEND_S = 0.5
RETRY_S = 1.0


class ParticipantLink:
    """Zenoh side of one participant client (see the module docstring).

    ``config_factory()`` returns a fresh ``zenoh.Config`` for each connection attempt (a config
    is consumed by ``zenoh.open``). ``log(str)`` receives console messages.
    """

    def __init__(self, model: ClientModel, participant: int, session: str | None,
                 config_factory: Callable[[], zenoh.Config], instance: int, device: str = "other",
                 clock_ns: Callable[[], int] = time.monotonic_ns, log: Callable[[str], None] = print,
                 retry_s: float = RETRY_S):
        self.model, self.pid = model, int(participant)
        #: whether this client logs in (the router then applies its ACL; words the no-session line)
        self._secured = False
        #: None until found: the one session live on the router (chronos_py.wire.discovery)
        self.session_id = None if session is None else keys.check_session(session)
        self._config_factory, self.instance, self.device = config_factory, int(instance), device
        self._clock, self._log, self.retry_s = clock_ns, log, retry_s
        self._z: zenoh.Session | None = None
        self._hand_pub = None
        self._answer_pub = None
        self._pong_pub = None
        self._decls: list = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.bad_messages: Counter[str] = Counter()
        self.hand_sent = 0
        self.hand_dropped = 0
        self.answers_sent = 0
        self.connect_attempts = 0
        self.connected_event = threading.Event()
        #: local monotonic time of the last view's arrival (0: none yet)
        self.last_view_ns = 0
        self._offsets: deque[tuple[int, int]] = deque(maxlen=80)  # (arrival, server_time - arrival)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> ParticipantLink:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="chronos-client-link", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        with self._lock:
            z, self._z = self._z, None
            self._hand_pub = self._answer_pub = self._pong_pub = None
            decls, self._decls = self._decls, []
        for d in reversed(decls):
            try:
                d.undeclare()
            except Exception:
                pass
        if z is not None:
            z.close()
            # Zenoh drops the Python callbacks on its own threads shortly after the close; a
            # process that begins finalizing meanwhile can abort ("exception not rethrown").
            time.sleep(0.25)
        self.model.set_link(False, self.connect_attempts)

    def __enter__(self) -> ParticipantLink:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def _run(self) -> None:
        """Connect (retrying), then resend pending answers until closed."""
        while not self._stop.is_set() and self._z is None:
            self.connect_attempts += 1
            try:
                cfg = self._config_factory()
                self._secured = has_account(cfg)
                z = zenoh.open(cfg)
            except Exception as err:
                msg = str(err).split(" at ")[0].strip().rstrip("!")
                self.model.set_link(False, self.connect_attempts, msg)
                if self.connect_attempts in (1, 5) or self.connect_attempts % 30 == 0:
                    self._log(f"chronos-client: cannot connect yet ({msg}); retrying every {self.retry_s:g} s")
                self._stop.wait(self.retry_s)
                continue
            if self.session_id is None and not self._discover(z):
                continue
            try:
                self._setup(z)
            except Exception as err:
                self._log(f"chronos-client: setting up the session failed: {err}")
                z.close()
                self._stop.wait(self.retry_s)
                continue
        while not self._stop.wait(RESEND_S):
            pending = self.model.pending_answer()
            if pending is not None and self._clock() - pending.sent_ns >= int(RESEND_S * 1e9) - 1_000_000:
                self._put_answer(pending.question_id, pending.choice)

    def _discover(self, z: zenoh.Session) -> bool:
        """Find the one session live on the router (waiting while there is none); False, with
        the session closed, when stopped or when several are live (listed, the client refuses)."""
        waited = 0
        while not self._stop.is_set():
            try:
                self.session_id = find_session(z, timeout_s=1.0)
                self._log(f"chronos-client: joining session {self.session_id} (the one live on the router)")
                return True
            except SeveralSessions as err:
                self._log(f"chronos-client: {err}")
                self.model.reject_locally("several_sessions", f"{err}.")
                self._stop.set()
            except NoSession:
                if waited in (0, 5) or waited % 30 == 0:
                    if self._secured:
                        self._log(f"chronos-client: {no_session_message(True)}; waiting")
                    else:
                        self._log("chronos-client: connected to the router, no session live on it yet; waiting")
                waited += 1
                self.model.set_link(False, self.connect_attempts, "no session live on the server yet")
                self._stop.wait(self.retry_s)
        z.close()
        return False

    def _setup(self, z: zenoh.Session) -> None:
        s, pid = self.session_id, self.pid
        # Is this participant number already held by another client?
        holders = [r for r in z.liveliness().get(keys.presence(s, pid), timeout=1.0) if r.ok is not None]
        if holders:
            msg = (f"participant number {pid} is already in use on another computer "
                   f"(its presence token {keys.presence(s, pid)} exists)")
            self._log(f"chronos-client: {msg}")
            self.model.reject_locally("taken", msg.capitalize() + ". Check the number on this computer.")
        decls = []
        decls.append(z.liveliness().declare_subscriber(keys.server_presence(s), self._on_server_token, history=True))
        decls.append(z.declare_subscriber(keys.view(s, pid), self._cb(View, self._on_view)))
        decls.append(z.declare_subscriber(keys.control(s), self._cb(ControlEvent, self.model.on_control)))
        decls.append(z.declare_subscriber(keys.prompt(s, pid), self._cb(QuestionnairePrompt, self.model.on_prompt)))
        decls.append(z.declare_subscriber(keys.ack(s, pid), self._cb(AnswerAck, self._on_ack)))
        decls.append(z.declare_subscriber(keys.status(s, pid), self._cb(Admission, self._on_admission)))
        decls.append(z.declare_subscriber(keys.clock_ping(s, pid), self._cb(ClockPing, self._on_ping)))
        # BLOCK, not DROP: with DROP a busy machine loses samples in the local transmission
        # queue; 40 small messages a second never block for long, and the publisher catches up on
        # a late deadline.
        hand_pub = z.declare_publisher(keys.hand(s, pid), express=True,
                                       congestion_control=zenoh.CongestionControl.BLOCK,
                                       priority=zenoh.Priority.INTERACTIVE_HIGH)
        answer_pub = z.declare_publisher(keys.answer(s, pid), congestion_control=zenoh.CongestionControl.BLOCK)
        pong_pub = z.declare_publisher(keys.clock_pong(s, pid), express=True)
        if not holders:
            decls.append(z.liveliness().declare_token(keys.presence(s, pid)))
        with self._lock:
            self._z, self._decls = z, decls
            self._hand_pub, self._answer_pub, self._pong_pub = hand_pub, answer_pub, pong_pub
        self.model.set_link(True, self.connect_attempts)
        self.connected_event.set()
        self._log(f"chronos-client: connected as participant {pid} (session {s!r})")

    # ------------------------------------------------------------------ incoming
    def _cb(self, model_cls, handler):
        def callback(sample: zenoh.Sample) -> None:
            now = self._clock()
            where = str(sample.key_expr)
            try:
                msg = decode(sample.payload.to_bytes(), model_cls, where=where)
                if getattr(msg, "participant", self.pid) != self.pid:
                    raise WireError("wrong_participant", where,
                                    f"{model_cls.__name__} for participant {msg.participant}")
            except WireError as err:
                self.bad_messages[err.kind] += 1
                if self.bad_messages[err.kind] == 1:
                    self._log(f"chronos-client: dropped a bad message (counted, logged once per kind): {err}")
                return
            handler(msg, now)
        return callback

    def _on_view(self, view: View, now: int) -> None:
        self.last_view_ns = now
        self._offsets.append((now, view.server_time_ns - now))
        self.model.on_view(view, now)

    def tick_phase_ns(self) -> int:
        """Local monotonic time of a recent server tick (0: no recent view), for tick alignment.

        Views stamp the tick's time on the server clock; server − local offsets measured on the
        last ~2 s of views are max-filtered (the least-delayed view gives the offset, so late or
        batched arrivals do not move the estimate)."""
        offs = list(self._offsets)
        if not offs or self._clock() - offs[-1][0] > 500_000_000:
            return 0
        best = max(o for _, o in offs)
        return offs[-1][0] + offs[-1][1] - best

    def _on_ack(self, ack: AnswerAck, now: int) -> None:
        self.model.on_ack(ack, now)
        if not ack.accepted:
            self._log(f"chronos-client: answer to {ack.question_id} not accepted: {ack.reason}")

    def _on_admission(self, adm: Admission, now: int) -> None:
        before = self.model.snapshot(now).admission
        self.model.on_admission(adm, now, instance=self.instance)
        after = self.model.snapshot(now).admission
        if after != before and after is not None:
            text = {"accepted": "the server accepted this participant",
                    "late_join": "joined during a trial: taking part from the next trial",
                    "unknown_participant": "REJECTED: this participant number is not in the session",
                    "taken": "REJECTED: this participant number is already in use"}[after]
            self._log(f"chronos-client: {text}" + (f" ({adm.message})" if adm.message else ""))

    def _on_server_token(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        self.model.set_server_alive(alive, self._clock())
        self._log("chronos-client: server " + ("present" if alive else "gone; waiting for it to come back"))

    def _on_ping(self, ping: ClockPing, now: int) -> None:
        pub = self._pong_pub
        if pub is None:
            return
        pong = ClockPong(participant=self.pid, seq=ping.seq, server_time_ns=ping.server_time_ns,
                         client_receive_ns=now, client_send_ns=self._clock())
        try:
            pub.put(encode(pong))
        except Exception:
            pass

    # ------------------------------------------------------------------ outgoing
    def send_hand(self, seq: int, t_ns: int, x: float) -> None:
        """Publish one hand sample (publisher thread); dropped (counted) while not connected or
        after the participant number was refused (the samples would be rejected anyway)."""
        pub = self._hand_pub
        if pub is None or self.model.rejected:
            self.hand_dropped += 1
            return
        msg = HandSample(participant=self.pid, seq=seq, client_time_ns=t_ns, x=float(x),
                         device=self.device, instance=self.instance)
        pub.put(encode(msg))
        self.hand_sent += 1

    def send_answer(self, question_id: str, choice: int) -> None:
        """Send an answer now (it is resent every 0.5 s by the link until acknowledged)."""
        self._put_answer(question_id, choice)

    def _put_answer(self, question_id: str, choice: int) -> None:
        pub = self._answer_pub
        if pub is None:
            return
        msg = QuestionnaireAnswer(participant=self.pid, question_id=question_id, choice=int(choice),
                                  client_time_ns=self._clock())
        pub.put(encode(msg))
        self.answers_sent += 1
