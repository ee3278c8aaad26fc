"""The coordinator: a 40 Hz tick over Zenoh, Algorithm 1 per participant, the avatar, the views.

    from chronos_py.server import Coordinator, TrialSpec
    with Coordinator(session="default", zenoh_config=cfg, sink=recorder) as coord:
        coord.apply_trial(TrialSpec(participants=(1, 2, 3, 4, 5), graph="ring"))
        coord.set_state("trial", trial_index=0, until_ns=coord.now_ns() + 30 * 10**9)
        ...

Threads: hand samples arrive in a Zenoh FIFO channel drained by an ingest thread (receipt time
stamped when it takes the sample; validated, gated and written into per-row staging arrays);
other Zenoh callbacks only enqueue (never block); the tick thread (paced on the monotonic clock
with absolute deadlines) does the maths and publishes; a sink thread hands every record to
``sink(topic, message, log_time_ns)`` so a slow recorder never holds the tick. The API methods
(``apply_trial``, ``set_state``, ``ask``, ...) are called from any thread (the protocol runner's)
and take effect at the next tick.

With ``realtime=True`` the tick thread runs SCHED_FIFO priority 10 and the ingest thread
SCHED_FIFO 5 (so that it is never preempted by ordinary processes while it holds the GIL the
tick is waiting for). Right after its last view the tick thread pauses ``post_view_pause_ms``
(1 ms; skipped when the tick is past the first quarter of its period) before Algorithm 1, the
avatar and the records: Zenoh's own threads, which are ordinary and which a running real-time
thread keeps from a core, send the views meanwhile.

Quiet window (``quiet_window=True``, the default): while the tick prepares its views, and from
the tick's start until its last view is handed to Zenoh, the ingest and sink threads hold still
(a real-time ingest thread waits on the window lock before its next sample; ordinary-priority
threads, which must never hold a lock the tick needs, poll a flag instead: ingest every 0.2 ms,
sink every 0.5 ms), so the tick thread does not compete for the GIL while it computes and
publishes - every Zenoh ``put`` releases the GIL, and a hand-sample validation grabbing it there
cost the tick tens of microseconds per view at 200 participants. Samples arriving meanwhile are
stamped on receipt, then validated right after the window (those arriving after a preparation
are patched into the views at the deadline).

Per tick k, in this order: ``prepare_lead_ms`` (1 ms) before its deadline, the tick thread
*prepares* it: installs a pending trial, handles presence / answers / pongs, and writes the
balls of every present participant's :class:`View` (its graph neighbours and the avatar, when
attached, in the trial's anonymous slot order; balls only in ``countdown`` and ``trial``) from
the samples accepted so far and the avatar as it will be shown (``chronos_py.wire.viewbuf``: the
views with the same number of balls are rows of one buffer, filled by one numpy gather). At the
deadline: take the samples accepted since the last tick, re-write only the views showing a participant whose
sample arrived after the preparation (or whose liveness changed), put every view — this is all
a sample waits for on the server — and then, after the views: Algorithm 1 with each
participant's own Δt (from its client timestamps), the order parameters, the records, and the
avatar's substeps to tick k+1 on tick k's estimates. The avatar's ball at tick k is therefore
its state at t_k, integrated (forward Euler) from the estimates of tick k-1 — the timing of the
simulator, where the avatar's step uses the phases at the start of the step.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import queue
import sys
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from chronos_py.core.phase_estimation import (PhaseEstimatorParams, PhaseEstimatorState,
                                              estimator_step, init_state)
from chronos_py.wire import keys
from chronos_py.wire.codec import WireError, decode, encode
from chronos_py.wire.messages import (TRIAL_STATES, Admission, AnswerAck,
                                      ClockPing, ClockPong, ControlEvent, Presence, QuestionnaireAnswer,
                                      QuestionnairePrompt, QuestionOption, View)
from chronos_py.wire.records import (AvatarState, LatencySample, PhaseEstimates, RejectedInput,
                                     SlotAssignment, StateChange, TickStats, TrialConfig)
from chronos_py.wire.viewbuf import ViewBlock, ball_texts, fixed_x, view_head, view_prefix, view_suffix

from .avatar import AvatarHost, load_policy_controller
from .clock import ClockStats, ServerClock, TickPacer
from .ingest import InputGate
from .trial import AVATAR, Routing, build_routing, from_setup

log = logging.getLogger("chronos.server")

Sink = Callable[[str, object, int], None]
BALL_STATES = ("countdown", "trial")
REALTIME_SWITCH_INTERVAL_S = 0.00025  # the interpreter's GIL switch interval with realtime=True


@dataclass
class _Prepared:
    """The next tick's views as prepared before its deadline (see ``Coordinator._prepare``)."""

    state: str
    trial_index: int | None
    routing: Routing | None
    present: tuple[int, ...]
    live: np.ndarray  # (n,) bool: rows shown, as of the preparation
    xq: np.ndarray | None  # (n+1,) x of every row and the avatar last, as View text (fixed_x); None without balls
    live_ext: np.ndarray | None
    # per present viewer: [pid, publisher, prefix, suffix, block, row in block, balls] (see _view_payload)
    views: list
    shown: object  # the AvatarStep the views show, or None
    row_of_view: dict
    # the whole payloads for the planned tick (index k, head), built ahead; None at the tick
    k: int | None = None
    head: bytes | None = None
    payloads: list | None = None  # per view: bytes
    zpayloads: list | None = None  # the same as zenoh.ZBytes, ready to put


def _view_payload(view: list, head: bytes) -> bytes:
    """A prepared view's whole payload around one tick's ``head``: its block's row when it has
    one (every ball it shows is shown; the block's head already written), else
    prefix + head + balls + suffix."""
    _pid, _pub, pre, post, block, j, balls = view
    return block.payload(j) if block is not None else pre + head + balls + post


def freeze_long_lived_objects() -> None:
    """Collect, then move every object alive now out of the garbage collector's scans
    (``gc.freeze``). A full (generation 2) collection scans every tracked object: with torch
    loaded that takes 20-90 ms (measured at start-up), several ticks if one falls in a trial;
    after this only the objects created later are scanned."""
    gc.collect()
    gc.freeze()


class _SinkPump:
    """Hands records to the sink from one thread; items may be callables building the message."""

    def __init__(self, sink: Sink | None, quiet: Callable[[], bool] | None = None):
        self.sink = sink
        # quiet(): True while the tick is in its quiet window; the pump then polls (it never
        # takes a lock the tick needs: an ordinary thread preempted while holding it would stall
        # the real-time tick)
        self.quiet = quiet
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        self.errors = 0
        self.defer_ident: int | None = None  # records put from this thread wait for flush()
        self.deferred: list = []
        self._t = None
        if sink is not None:
            self._t = threading.Thread(target=self._run, name="chronos-sink", daemon=True)
            self._t.start()

    def put(self, topic: str, msg, t_ns: int) -> None:
        if self.sink is not None:
            if self.defer_ident == threading.get_ident():
                self.deferred.append((topic, msg, t_ns))
            else:
                self.q.put((topic, msg, t_ns))

    def flush(self) -> None:
        """Queue the deferred records (call from the deferring thread) as one item."""
        if self.deferred:
            items, self.deferred = self.deferred, []
            self.q.put(items)

    def _run(self) -> None:
        quiet = self.quiet
        while True:
            item = self.q.get()
            if item is None:
                return
            for topic, msg, t in (item if isinstance(item, list) else (item,)):
                if quiet is not None:
                    while quiet():
                        time.sleep(0.0005)
                try:
                    if callable(msg) and not hasattr(msg, "model_dump"):
                        msg = msg()
                    self.sink(topic, msg, t)
                except Exception:  # noqa: BLE001 - a recorder fault must not stop the session
                    self.errors += 1
                    if self.errors == 1:
                        log.exception("recording sink failed on %s (further failures counted)", topic)

    def close(self, timeout: float = 10.0) -> None:
        if self._t is not None:
            self.q.put(None)
            self._t.join(timeout)


class Coordinator:
    """The session coordinator (see the module docstring). A context manager.

    Parameters: ``session`` id; ``zenoh_config`` (a ``zenoh.Config``; the session it opens embeds
    a router when its mode is ``router``) or an already open ``zenoh_session``; ``sink`` for every
    record; ``roster``: allowed participant ids (None: any); ``tick_hz``; ``avatar_integration``:
    ``policy`` (substeps at the policy's Δt) or ``tick``; ``estimator``: Algorithm 1 parameters;
    ``stale_after_s``: a participant with no sample for that long is left out of the avatar's
    input and the order parameters until it sends again. ``quiet_window``: see the module
    docstring. ``hand_queue``: capacity of the hand-sample FIFO channel (samples waiting for the
    ingest thread; when full, Zenoh holds the sending link's receive task until there is room).
    ``prepare_lead_ms``: how long before each deadline the tick's views are prepared (at least;
    more when preparing takes longer), 0 to build them at the deadline. ``tick_thread=False``:
    no tick thread; drive it with :meth:`manual_prepare` / :meth:`manual_tick`. ``realtime``: the
    tick thread runs SCHED_FIFO, and the interpreter's GIL switch interval is lowered to 0.25 ms
    while the coordinator runs (restored on close). ``post_view_pause_ms``: how long the tick
    thread sleeps after its last view (0: not at all; see the module docstring).
    """

    def __init__(self, session: str = keys.DEFAULT_SESSION, zenoh_config=None, *, zenoh_session=None,
                 sink: Sink | None = None, roster: set[int] | None = None, tick_hz: float = 40.0,
                 avatar_integration: str = "policy",
                 estimator: PhaseEstimatorParams = PhaseEstimatorParams(),
                 stale_after_s: float = 0.5, ping_interval_s: float = 0.5,
                 rate_limit_hz: float | None = None, record_views: bool = True,
                 realtime: bool = False, quiet_window: bool = True, hand_queue: int = 65536,
                 prepare_lead_ms: float = 1.0, tick_thread: bool = True, post_view_pause_ms: float = 1.0):
        self.session_id = keys.check_session(session)
        self._zcfg = zenoh_config
        self._z = zenoh_session
        self._own_z = zenoh_session is None
        self.tick_hz = float(tick_hz)
        self.dt = 1.0 / self.tick_hz
        self.avatar_integration = avatar_integration
        self.est_params = estimator
        self.stale_ns = int(stale_after_s * 1e9)
        self.ping_ns = int(ping_interval_s * 1e9)
        self.record_views = record_views
        self.realtime = realtime
        self.post_view_pause_s = max(0.0, float(post_view_pause_ms)) / 1e3
        self.pause_within_ns = int(0.25e9 / self.tick_hz)  # pause only in the first quarter of the period
        self.clock = ServerClock()
        self.gate = InputGate(roster=set(roster) if roster else None,
                              rate_limit_hz=rate_limit_hz or 2.0 * self.tick_hz)
        self.quiet_window = bool(quiet_window)
        self.prepare_lead_ns = int(prepare_lead_ms * 1e6)
        self.tick_thread = bool(tick_thread)
        self._old_switch: float | None = None
        self.hand_queue = int(hand_queue)
        self._window = threading.Lock()  # held by the tick thread from its start to its last view
        self._window_held = False
        self._sink = _SinkPump(sink, (lambda: self._window_held) if self.quiet_window else None)
        self._lock = threading.RLock()
        self._gate_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ingest_thread: threading.Thread | None = None
        self._hand_sub = None
        # accepted hand samples, from the ingest thread: per-row staging arrays (under _in_lock),
        # and pid -> (x, client_time_ns, recv_ns) for participants that have no row yet
        self._in_lock = threading.Lock()
        self._in_x = np.zeros(0)
        self._in_cl = np.zeros(0, dtype=np.int64)
        self._in_rv = np.zeros(0, dtype=np.int64)
        self._in_fresh = np.zeros(0, dtype=bool)
        self._in_late = np.zeros(0, dtype=bool)  # staged after the last preparation of the views
        self._fresh: dict[int, tuple] = {}
        self._events: deque = deque()
        # participants
        self._rows: dict[int, int] = {}
        self._pids: list[int] = []
        self._present: set[int] = set()
        self._est: PhaseEstimatorState = init_state(0, estimator)
        self._x = np.zeros(0)
        self._last_client_ns = np.zeros(0, dtype=np.int64)
        self._last_recv_ns = np.zeros(0, dtype=np.int64)
        self._clock_stats: dict[int, ClockStats] = {}
        self._ping_seq = 0
        self._pending_pings: dict[tuple[int, int], int] = {}
        # trial
        self._routing: Routing | None = None
        self._pending_routing: tuple[Routing, AvatarHost | None, TrialConfig] | None = None
        self._avatar: AvatarHost | None = None
        # (host, AvatarStep): the avatar's state for the next tick, stepped after this tick's views
        self._avatar_next: tuple[AvatarHost, object] | None = None
        self._trial_members: set[int] = set()
        self._state = "waiting"
        self._trial_index: int | None = None
        self._control = ControlEvent(state="waiting", server_time_ns=self.clock.now_ns())
        self._control_dirty = True
        self._last_control_ns = 0
        self._order_sum = np.zeros(2)
        self._order_n = 0
        self.last_r = (math.nan, math.nan)
        # questionnaire
        self._questions: dict[str, dict] = {}
        self._answers: list[tuple[int, int | None, int, int]] = []
        self._q_seq = 0
        # stats
        self.tick = 0
        self.pacer: TickPacer | None = None
        self.proc_ns: deque = deque(maxlen=4096)  # whole tick (views, records, periodic traffic)
        self.views_ns: deque = deque(maxlen=4096)  # "server processing": tick start -> last view put
        self.puts_ns: deque = deque(maxlen=4096)  # of which the put loop alone (first put -> last)
        self.wait_ns: deque = deque(maxlen=16384)
        self.counts: Counter = Counter()
        self._last_stats_ns = 0
        self._policy_cache: dict[str, object] = {}
        # the last controller of each delay-compensating (lead kind) policy, whose adapted lead the
        # next trial with that policy starts from: the people's reaction delays do not change
        # between the trials of a session
        self._lead_memory: dict[str, object] = {}
        self._view_pubs: dict[int, object] = {}
        self._present_sorted: tuple[int, ...] | None = None  # cache, reset on presence changes
        self._v_idx: dict[int, np.ndarray] = {}  # viewer -> rows in slot order (-1 = the avatar)
        self._v_block: dict[int, tuple[ViewBlock, int]] = {}  # viewer -> (its block, its row there)
        self._v_ends: dict[int, tuple[bytes, bytes]] = {}  # viewer -> (payload prefix, suffix)
        self._blocks: list[ViewBlock] = []
        self._v_viewers_of: dict[int, list[int]] = {}
        self._prep: _Prepared | None = None  # the next tick's views, prepared before its deadline
        self.prep_ns: deque = deque(maxlen=40)  # time each of the last preparations took
        self._admission: dict[int, Admission] = {}
        self._subs: list = []
        self._token = None
        self.on_tick: Callable[[int], None] | None = None  # test/benchmark hook, runs in the tick thread
        self.tick_wake_mono_ns = 0  # monotonic ns at which the current tick started
        self.trace: deque | None = None  # benchmark hook: set to a deque to get per-tick section times

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "Coordinator":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        import zenoh

        if self._z is None:
            if self._zcfg is None:
                raise ValueError("Coordinator needs zenoh_config or zenoh_session")
            self._z = zenoh.open(self._zcfg)
        z, s = self._z, self.session_id
        try:
            self._hand_sub = z.declare_subscriber(keys.hand_all(s), zenoh.handlers.FifoChannel(self.hand_queue))
            self._subs.append(self._hand_sub)
            self._subs.append(z.declare_subscriber(keys.answer_all(s), self._on_answer))
            self._subs.append(z.declare_subscriber(keys.clock_pong_all(s), self._on_pong))
            self._subs.append(z.liveliness().declare_subscriber(keys.presence_all(s), self._on_presence,
                                                                history=True))
            self._token = z.liveliness().declare_token(keys.server_presence(s))
            self._control_pub = z.declare_publisher(keys.control(s))
        except Exception:
            self.close()
            raise
        if self.realtime and self._old_switch is None:
            # a thread waiting for the GIL gets it after at most the switch interval (5 ms by
            # default): the real-time tick thread must not wait that long behind the ingest
            self._old_switch = sys.getswitchinterval()
            sys.setswitchinterval(min(self._old_switch, REALTIME_SWITCH_INTERVAL_S))
        self._ingest_thread = threading.Thread(target=self._ingest_loop, name="chronos-ingest", daemon=True)
        self._ingest_thread.start()
        freeze_long_lived_objects()
        if self.tick_thread:
            self._thread = threading.Thread(target=self._run, name="chronos-tick", daemon=True)
            self._thread.start()
        else:
            self.pacer = TickPacer(self.tick_hz)

    def manual_prepare(self) -> None:
        """Without a tick thread (``tick_thread=False``: tests, offline drivers): prepare the next
        tick's views now, as the tick thread does ``prepare_lead_ms`` before each deadline."""
        self._prepare(self.pacer.deadline(self.pacer.k))

    def manual_tick(self) -> int:
        """Without a tick thread: run the next tick now (its views go out, carrying its nominal
        deadline t0 + k * period as their time); returns its index."""
        k = self.pacer.k
        self.pacer.k += 1
        self._tick(k, self.pacer.deadline(k))
        self.proc_ns.append(time.monotonic_ns() - self.tick_wake_mono_ns)
        return k

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self._subs.clear()
        self._hand_sub = None
        if self._ingest_thread is not None:  # its recv() fails once the subscriber is undeclared
            self._ingest_thread.join(5.0)
            self._ingest_thread = None
        if self._token is not None:
            try:
                self._token.undeclare()
            except Exception:  # noqa: BLE001
                pass
            self._token = None
        if self._z is not None and self._own_z:
            try:
                self._z.close()
            except Exception:  # noqa: BLE001
                pass
        self._z = None
        self._sink.close()
        if self._old_switch is not None:
            sys.setswitchinterval(self._old_switch)
            self._old_switch = None

    def now_ns(self) -> int:
        """Server clock (Unix-epoch ns, monotonic); deadlines in set_state/ask use it."""
        return self.clock.now_ns()

    # ------------------------------------------------------------------ runner API
    def present(self) -> set[int]:
        """Participant ids whose liveliness token is up."""
        with self._lock:
            return set(self._present)

    present_participants = present

    def apply_trial(self, setup) -> Routing:
        """Set the graph, avatar and slots (a :class:`TrialSpec`, dict, or the runner's TrialSetup).

        Loads the policy (may take a moment) in the caller's thread; the tick swaps it in.
        Resets the avatar and the trial's ⟨r⟩ accumulators. Returns the routing (slot maps).
        """
        spec = from_setup(setup)
        routing = build_routing(spec)
        A = spec.matrix()
        host = None
        policy_dt = None
        policy_name = None
        substeps = 1
        if spec.avatar is not None:
            av = spec.avatar
            ctrl = None
            if av.kind == "ca":
                if not av.policy:
                    raise ValueError("a CA avatar needs a policy (path or bundled name)")
                pol = self.preload_policy(av.policy)
                ctrl = pol.make_controller(initial_omega=av.initial_omega)
                if hasattr(ctrl, "continue_from"):
                    prev = self._lead_memory.get(av.policy)
                    if prev is not None:
                        ctrl.continue_from(prev)
                    self._lead_memory[av.policy] = ctrl
                policy_dt = float(pol.dt)
                policy_name = str(getattr(pol, "path", av.policy))
            host = AvatarHost(av, self.dt, len(spec.participants), controller=ctrl,
                              policy_dt=policy_dt, integration=self.avatar_integration)
            if ctrl is not None and hasattr(ctrl, "bind_coupling"):
                # a model-based avatar is told the graph and its own gains (it fits the rest)
                observes = set(routing.avatar_observes)
                ctrl.bind_coupling(host.coupling_matrix(A, [p in observes for p in spec.participants]))
            substeps = max(1, round(self.dt / host.step_dt))
        now = self.now_ns()
        cfg = TrialConfig(trial_index=spec.trial_index, server_time_ns=now, condition=spec.condition,
                          graph=spec.graph, directed=spec.directed, participants=list(spec.participants),
                          adjacency=[[int(v) for v in row] for row in A],
                          avatar=spec.avatar.kind if spec.avatar else "none",
                          avatar_attach=list(routing.avatar_attach),
                          avatar_observes=list(routing.avatar_observes), replaced=routing.replaced,
                          policy=policy_name, policy_dt=policy_dt, substeps=substeps,
                          coupling=spec.avatar.coupling if spec.avatar else None,
                          coupling_normalization=spec.avatar.coupling_normalization if spec.avatar else None,
                          naive_coefficient=spec.avatar.naive_coefficient if spec.avatar else None,
                          fixed_omega=spec.avatar.fixed_omega if spec.avatar else None,
                          slot_seed=spec.slot_seed)
        with self._lock:
            self._pending_routing = (routing, host, cfg)
        # wait until the tick thread has taken it (so slot_identities() is consistent at return)
        t_end = time.monotonic() + 2.0
        while self._thread is not None and time.monotonic() < t_end:
            with self._lock:
                if self._pending_routing is None:
                    break
            time.sleep(0.002)
        if self._thread is None:
            self._install_routing()
        return routing

    def preload_policy(self, policy: str):
        """Load (and warm up) a TorchScript policy now, so that ``apply_trial`` does not stall.

        Call it before the session starts for every policy the session will use: importing torch
        and the first TorchScript calls take seconds and hold the GIL (the tick would starve).
        """
        pol = self._policy_cache.get(policy)
        if pol is None:
            _, pol = load_policy_controller(policy)
            xi = np.zeros((1, pol.input_dim), np.float32)
            for _ in range(5):  # TorchScript's profiling executor optimizes on the first calls
                pol.q_values(xi)
            self._policy_cache[policy] = pol
            freeze_long_lived_objects()  # torch's objects: out of the collector's full scans
        return pol

    def set_state(self, state: str, trial_index: int | None = None, until_ns: int | None = None,
                  message: str = "", *, n_trials: int | None = None, condition: str | None = None,
                  trial_id: str | None = None, starts_at_ns: int | None = None,
                  expected: int | None = None) -> ControlEvent:
        """Change the session state (broadcast on ``control`` now and every second)."""
        if state not in TRIAL_STATES:
            raise ValueError(f"unknown state {state!r} (one of {', '.join(TRIAL_STATES)})")
        now = self.now_ns()
        with self._lock:
            ev = ControlEvent(state=state, server_time_ns=now, trial_index=trial_index,
                              n_trials=n_trials, trial_id=trial_id, condition=condition,
                              starts_at_ns=starts_at_ns if starts_at_ns is not None else now,
                              ends_at_ns=until_ns, present=sorted(self._present),
                              expected=expected if expected is not None else self._control.expected,
                              message=message or None)
            if state == "trial" and (self._state != "trial" or trial_index != self._trial_index):
                self._order_sum[:] = 0.0
                self._order_n = 0
            self._state, self._trial_index, self._control = state, trial_index, ev
            self._control_dirty = True
        self._sink.put(keys.TOPIC_CONTROL, ev, now)
        self._sink.put("/state", StateChange(state=state, server_time_ns=now, trial_index=trial_index,
                                             ends_at_ns=until_ns), now)
        return ev

    @property
    def state(self) -> str:
        return self._state

    def ask(self, pid: int, trial_index: int | None, options: list[int], text: str | None = None,
            timeout_s: float = 30.0, labels: dict[int, str] | None = None) -> str:
        """Send a questionnaire prompt to ``pid``; returns its question id. ``options``: slot
        numbers (0 = none). Answers are acknowledged and collected by :meth:`take_answers`."""
        now = self.now_ns()
        with self._lock:
            self._q_seq += 1
            qid = f"t{trial_index if trial_index is not None else 'x'}-p{pid}-{self._q_seq}"
            opts = [QuestionOption(value=int(o), label=(labels or {}).get(int(o), "none" if int(o) == 0
                                                                          else f"ball {int(o)}"))
                    for o in options]
            prompt = QuestionnairePrompt(
                participant=pid, question_id=qid, trial_index=trial_index,
                text=text or "Do you think a virtual player played with you? Click the ball, or none.",
                options=opts, server_time_ns=now, deadline_ns=now + int(timeout_s * 1e9))
            self._questions[qid] = {"prompt": prompt, "answered": None, "last_sent": 0}
        self._send_prompt(qid, now)
        return qid

    def take_answers(self) -> list[tuple[int, int | None, int, int]]:
        """Drain the accepted answers: [(pid, trial_index, choice, received server ns)]."""
        with self._lock:
            out, self._answers = self._answers, []
        return out

    def open_questions(self) -> list[str]:
        now = self.now_ns()
        with self._lock:
            return [q for q, d in self._questions.items()
                    if d["answered"] is None and d["prompt"].deadline_ns > now]

    def slot_identities(self, pid: int) -> list[str]:
        """The current trial's slots of ``pid``'s view: index = slot - 1, "p<id>" or "avatar"."""
        with self._lock:
            return self._routing.identity_strings(pid) if self._routing else []

    def live_order(self) -> tuple[float, float]:
        """(⟨r_net⟩, ⟨r_tot⟩) over the ticks of the current trial in state "trial" so far."""
        with self._lock:
            if self._order_n == 0:
                return math.nan, math.nan
            m = self._order_sum / self._order_n
            return float(m[0]), float(m[1])

    def latency(self) -> dict[int, dict]:
        """Per participant: last RTT and best clock offset (ns)."""
        with self._lock:
            return {p: {"rtt_ns": c.last_rtt_ns, "offset_ns": c.best_offset_ns}
                    for p, c in self._clock_stats.items()}

    def estimates(self) -> dict[int, tuple[float, float, float, float]]:
        """pid -> (x, theta, amp_pos, amp_neg) of the last tick."""
        with self._lock:
            e = self._est
            return {p: (float(self._x[r]), float(e.theta[r]), float(e.amp_p_pos[r]),
                        float(e.amp_p_neg[r])) for p, r in self._rows.items()}

    def stats(self) -> dict:
        """Tick pacing, processing and input statistics (ns)."""
        lat = np.asarray(self.pacer.lateness if self.pacer else [], float)
        proc = np.asarray(self.proc_ns, float)
        views = np.asarray(self.views_ns, float)
        wait = np.asarray(self.wait_ns, float)

        def pct(a, q):
            return float(np.percentile(a, q)) if a.size else math.nan

        return {
            "ticks": self.tick, "missed_deadlines": self.pacer.missed if self.pacer else 0,
            "late_p50_ns": pct(lat, 50), "late_p99_ns": pct(lat, 99), "late_max_ns": pct(lat, 100),
            "proc_p50_ns": pct(proc, 50), "proc_p99_ns": pct(proc, 99),
            "views_p50_ns": pct(views, 50), "views_p99_ns": pct(views, 99),
            "wait_p50_ns": pct(wait, 50), "wait_p99_ns": pct(wait, 99),
            "accepted": self.gate.accepted, "rejected": dict(self.gate.counts),
            "sink_errors": self._sink.errors, "sink_backlog": self._sink.q.qsize(),
            **{k: v for k, v in self.counts.items()},
        }

    # ------------------------------------------------------------------ hand samples (ingest thread)
    def _ingest_loop(self) -> None:
        sub, window, now_ns = self._hand_sub, self._window, self.clock.now_ns
        quiet = self.quiet_window
        rt = False
        if self.realtime:  # below the tick (10): it must not be preempted while it holds the GIL
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(5))
                rt = True
            except (AttributeError, PermissionError, OSError):
                pass  # the tick thread logs the failure
        while not self._stop.is_set():
            try:
                sample = sub.recv()
            except Exception:  # noqa: BLE001 - the subscriber was undeclared: closing
                return
            recv = now_ns()
            if quiet:  # hold still while the tick computes and publishes its views
                if rt:  # real-time: nothing ordinary preempts us while we hold the lock an instant
                    with window:
                        pass
                else:  # an ordinary thread must not hold a lock the tick needs: poll instead
                    while self._window_held:
                        time.sleep(0.0002)
            try:
                self._on_hand_payload(str(sample.key_expr), sample.payload.to_bytes(), recv)
            except Exception:  # noqa: BLE001 - one bad sample must not end the ingest
                self.counts["ingest_errors"] += 1
                if self.counts["ingest_errors"] == 1:
                    log.exception("hand sample ingest failed (further failures counted)")

    def _on_hand(self, sample) -> None:
        """A Zenoh sample on ``hand/*`` (the ingest loop does this for each sample it takes)."""
        self._on_hand_payload(str(sample.key_expr), sample.payload.to_bytes(), self.clock.now_ns())

    def _on_hand_payload(self, key: str, payload: bytes, recv: int) -> None:
        err = None
        with self._gate_lock:
            try:
                s = self.gate.check(key, payload, recv)
            except WireError as e:
                err, count = e, self.gate.counts[e.kind]
        if err is not None:
            rec = RejectedInput(server_time_ns=recv, key=key, kind=err.kind, detail=err.detail,
                                payload=payload[:512].decode("utf-8", "replace"), count=count)
            self._sink.put(keys.TOPIC_REJECTED, rec, recv)
            if err.kind == "duplicate_participant":
                self._events.append(("taken", key, payload, recv))
            return
        pid = s.participant
        with self._in_lock:
            r = self._rows.get(pid)
            if r is not None and r < self._in_fresh.shape[0]:
                self._in_x[r] = s.x
                self._in_cl[r] = s.client_time_ns
                self._in_rv[r] = recv
                self._in_fresh[r] = True
                self._in_late[r] = True
            else:
                self._fresh[pid] = (s.x, s.client_time_ns, recv)
        self._sink.put(keys.TOPIC_HAND, s, recv)

    # ------------------------------------------------------------------ zenoh callbacks (never block)

    def _on_answer(self, sample) -> None:
        self._events.append(("answer", str(sample.key_expr), sample.payload.to_bytes(), self.clock.now_ns()))

    def _on_pong(self, sample) -> None:
        self._events.append(("pong", str(sample.key_expr), sample.payload.to_bytes(), self.clock.now_ns()))

    def _on_presence(self, sample) -> None:
        import zenoh

        present = sample.kind == zenoh.SampleKind.PUT
        self._events.append(("presence", str(sample.key_expr), present, self.clock.now_ns()))

    # ------------------------------------------------------------------ tick thread
    def _run(self) -> None:
        if self.realtime:  # SCHED_FIFO for the tick thread (Linux; needs CAP_SYS_NICE)
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
                log.info("tick thread runs SCHED_FIFO priority 10")
            except (AttributeError, PermissionError, OSError) as e:
                log.warning("cannot use real-time scheduling for the tick (%s); running normally", e)
        self.pacer = pacer = TickPacer(self.tick_hz)
        self._sink.defer_ident = threading.get_ident()  # the tick's records: one sink item per tick
        try:
            while not self._stop.is_set():
                deadline = pacer.upcoming()
                lead = self._lead_ns()
                if lead and time.monotonic_ns() < deadline - lead:
                    if pacer.sleep_until(deadline - lead, self._stop):
                        break
                    if self.quiet_window:  # the ingest holds still here too; what it stages after is patched in
                        self._window.acquire()
                        self._window_held = True
                    try:
                        self._prepare(deadline)
                    except Exception:  # noqa: BLE001 - the tick prepares again
                        self._prep = None
                        self.counts["tick_errors"] += 1
                        if self.counts["tick_errors"] == 1:
                            log.exception("preparing tick %d failed (further failures counted)", pacer.k)
                    finally:
                        self._end_window()
                k, deadline, late = pacer.wait(self._stop)
                if self._stop.is_set():
                    break
                t0 = time.monotonic_ns()
                if self.quiet_window:
                    self._window.acquire()
                    self._window_held = True
                try:
                    self._tick(k, deadline)
                except Exception:  # noqa: BLE001 - one bad tick must not end the session
                    self._prep = None
                    self.counts["tick_errors"] += 1
                    if self.counts["tick_errors"] == 1:
                        log.exception("tick %d failed (further failures counted)", k)
                finally:
                    self._end_window()
                    self._sink.flush()
                self.proc_ns.append(time.monotonic_ns() - t0)
                if self.on_tick is not None:
                    self.on_tick(k)
        finally:
            self._sink.flush()  # records the tick thread put after its last tick (e.g. in on_tick)

    def _lead_ns(self) -> int:
        """How long before a deadline the views are prepared: ``prepare_lead_ms``, or more when the
        recent preparations took longer (1.5 x the slowest of the last 40 + 0.2 ms; at most a
        third of the period). 0 disables the preparation (everything at the deadline)."""
        if self.prepare_lead_ns <= 0:
            return 0
        recent = max(self.prep_ns, default=0)
        return int(min(max(self.prepare_lead_ns, 1.5 * recent + 200_000), 1e9 / self.tick_hz / 3))

    def _end_window(self) -> None:
        if self._window_held:
            self._window_held = False
            self._window.release()

    def _row(self, pid: int) -> int:
        r = self._rows.get(pid)
        if r is None:
            r = len(self._pids)
            self._rows[pid] = r
            self._pids.append(pid)
            one = init_state(1, self.est_params)
            self._est = PhaseEstimatorState(*(np.concatenate([getattr(self._est, f), getattr(one, f)])
                                              for f in PhaseEstimatorState.__dataclass_fields__))
            self._x = np.append(self._x, 0.0)
            self._last_client_ns = np.append(self._last_client_ns, 0)
            self._last_recv_ns = np.append(self._last_recv_ns, 0)
            with self._in_lock:
                self._in_x = np.append(self._in_x, 0.0)
                self._in_cl = np.append(self._in_cl, np.int64(0))
                self._in_rv = np.append(self._in_rv, np.int64(0))
                self._in_fresh = np.append(self._in_fresh, False)
                self._in_late = np.append(self._in_late, False)
        return r

    def _reset_row(self, r: int) -> None:
        n = self._est.n_samples.copy()
        n[r] = 0
        self._est = replace(self._est, n_samples=n)
        self._last_client_ns[r] = 0

    def _install_routing(self) -> None:
        with self._lock:
            pending, self._pending_routing = self._pending_routing, None
        if pending is None:
            return
        routing, host, cfg = pending
        self._routing, self._avatar = routing, host
        self._trial_members = set(routing.spec.participants)
        for p in routing.spec.participants:
            self._row(p)
        members = list(routing.spec.participants)
        obs, att = set(routing.avatar_observes), set(routing.avatar_attach)
        self._m_rows = np.array([self._rows[p] for p in members], dtype=np.int64)
        self._m_obs = np.array([p in obs for p in members], dtype=bool)
        self._m_amp = np.array([p in (obs or att) for p in members], dtype=bool)
        self._m_net = np.array([p != routing.replaced for p in members], dtype=bool)
        # per viewer: identity rows in slot order (-1 = the avatar) and the ends of its View payload
        # (the instruction is fixed within a trial); the viewers who see the same number of balls
        # share one ViewBlock, whose x values one numpy gather fills each tick
        self._v_idx, self._v_block, self._v_ends = {}, {}, {}
        self._v_viewers_of = viewers_of = {}  # row -> the viewers whose balls show it
        beh = routing.spec.avatar.replaced_behaviour if routing.spec.avatar else "move"
        by_size: dict[int, list[int]] = {}
        for v, idents in routing.slots.items():
            idx = [-1 if i == AVATAR else self._rows[i] for i in idents]
            instr = "rest" if (v == routing.replaced and beh == "rest") else "move"
            self._v_idx[v] = np.asarray(idx, dtype=np.int64)
            self._v_ends[v] = (view_prefix(v), view_suffix(instr))
            by_size.setdefault(len(idx), []).append(v)
            for i in set(idx) - {-1}:
                viewers_of.setdefault(i, []).append(v)
        self._blocks = []
        for m, vs in by_size.items():
            block = ViewBlock(vs, np.array([self._v_idx[v] for v in vs], dtype=np.int64).reshape(len(vs), m),
                              [self._v_ends[v][1] for v in vs])
            self._blocks.append(block)
            for j, v in enumerate(vs):
                self._v_block[v] = (block, j)
        now = self.now_ns()
        slots = {str(v): {str(i + 1): ident for i, ident in enumerate(routing.identity_strings(v))}
                 for v in routing.slots}
        self._sink.put(keys.TOPIC_TRIAL, cfg, now)
        self._sink.put(keys.TOPIC_SLOTS, SlotAssignment(trial_index=routing.spec.trial_index,
                                                        server_time_ns=now,
                                                        slot_seed=routing.spec.slot_seed, slots=slots), now)
        with self._lock:
            self._order_sum[:] = 0.0
            self._order_n = 0

    def _prepare(self, deadline_mono: int | None = None) -> None:
        """Everything of the next tick's views that does not need the samples still to come: the
        pending trial, the events, each present viewer's balls from the samples staged so far
        and the avatar as it will be shown. Runs ``prepare_lead`` before the deadline (or at the
        tick, when something changed meanwhile); the tick then re-writes only the viewers whose
        balls changed since (late samples, liveness)."""
        t_start = time.monotonic_ns()
        now = self.clock.now_ns()
        if self._pending_routing is not None:
            self._install_routing()
        while self._events:  # presence, answers, pongs
            self._handle_event(self._events.popleft(), now)
        with self._lock:
            state, trial_index = self._state, self._trial_index
        if self._fresh:  # participants without a row yet: give them one, stage their sample
            with self._in_lock:
                new, self._fresh = self._fresh, {}
            for pid in new:
                self._row(pid)
            with self._in_lock:
                for pid, (x, c, r_ns) in new.items():
                    r = self._rows[pid]
                    if not self._in_fresh[r]:  # else the staged sample is the newer one
                        self._in_x[r], self._in_cl[r], self._in_rv[r] = x, c, r_ns
                        self._in_fresh[r] = True
        # the staged arrays hold every row's latest accepted sample (taken or not)
        with self._in_lock:
            x_now, rv_now, fresh_now = self._in_x.copy(), self._in_rv.copy(), self._in_fresh.copy()
            self._in_late[:] = False
        at = now if deadline_mono is None else self.clock.to_server(deadline_mono)
        est = self._est
        live = self._shown_rows(fresh_now, rv_now, at)
        # the avatar as shown at the tick: its state there, integrated during the previous tick from
        # that tick's estimates (forward Euler needs nothing newer)
        routing, host = self._routing, self._avatar
        show = state in BALL_STATES and routing is not None
        shown = None
        if show and host is not None and len(self._m_rows):
            nxt = self._avatar_next
            if nxt is None or nxt[0] is not host:  # the trial's first ball tick: its initial state
                m = self._m_amp & live[self._m_rows]
                nxt = (host, host.shown(est.amp_p_pos[self._m_rows], est.amp_p_neg[self._m_rows], m))
            shown = nxt[1]
        present = self._present_sorted
        if present is None:
            with self._lock:
                present = self._present_sorted = tuple(sorted(self._present))
        pubs = self._view_pubs
        views = []  # per present viewer: [pid, publisher, block, row in block, prefix, balls, suffix]
        xq = live_ext = None
        if show:
            # index -1: the avatar (if any)
            xq = fixed_x(np.append(x_now, shown.x if shown is not None else 0.0))
            live_ext = np.append(live, host is not None)
            all_live = bool(live_ext.all())
        blocks = self._v_block
        for pid in present:
            pub = pubs.get(pid)
            if pub is None:
                pub = pubs[pid] = self._declare_view_pub(pid)
            if show and pid in blocks:
                views.append([pid, pub, *self._v_ends[pid], *self._view_balls(pid, xq, live_ext, all_live)])
            else:
                views.append([pid, pub, view_prefix(pid), view_suffix(), None, 0, b""])
        prep = _Prepared(state=state, trial_index=trial_index, routing=routing, present=present,
                         live=live, xq=xq, live_ext=live_ext, views=views, shown=shown,
                         row_of_view={v[0]: i for i, v in enumerate(views)})
        if deadline_mono is not None and self.pacer is not None:  # the whole payloads, ready to put
            import zenoh

            prep.k = self.pacer.index_of(deadline_mono)
            prep.head = head = view_head(prep.k, at, state, trial_index)
            prep.payloads = self._payloads(prep, head)
            prep.zpayloads = [zenoh.ZBytes(b) for b in prep.payloads]
        self._prep = prep
        self.prep_ns.append(time.monotonic_ns() - t_start)

    def _shown_rows(self, fresh: np.ndarray, recv_ns: np.ndarray, t_ns: int) -> np.ndarray:
        """(n,) bool: rows that show a ball at server time ``t_ns`` - seen at least once (before,
        or ``fresh`` now) and last heard from (``recv_ns``) less than ``stale_after_s`` ago."""
        return ((self._est.n_samples > 0) | fresh) & ((t_ns - recv_ns) < self.stale_ns)

    def _view_balls(self, pid: int, xq: np.ndarray, live_ext: np.ndarray, all_live: bool) -> tuple:
        """(block, row, balls) of ``pid``'s view: its block's row when every ball it shows is
        shown (the common case), else no block and the balls unpadded, the unshown left out."""
        if all_live or live_ext[self._v_idx[pid]].all():
            return (*self._v_block[pid], b"")
        return None, 0, ball_texts(self._v_idx[pid], xq, live_ext)

    def _payloads(self, prep: "_Prepared", head: bytes) -> list[bytes]:
        """Every prepared view's whole payload around one tick's ``head``: the blocks' heads and x
        values written (one gather per block), then each view's row copied out."""
        views = prep.views
        if prep.xq is not None and self._blocks:
            if all([b.set_head(head) for b in self._blocks]):
                for b in self._blocks:
                    b.fill(prep.xq)
            else:  # a head longer than the room kept for it (a tick beyond 10^13): unpadded views
                for v in views:
                    if v[4] is not None:
                        v[4:7] = None, 0, ball_texts(self._v_idx[v[0]], prep.xq)
        return [_view_payload(v, head) for v in views]

    def _tick(self, k: int, deadline_mono: int | None = None) -> None:
        """Tick ``k``; ``deadline_mono``: its scheduled time (monotonic ns), which the views carry as
        their ``server_time_ns`` (the wake-up time when None)."""
        wake_mono = time.monotonic_ns()
        self.tick_wake_mono_ns = wake_mono
        now = self.clock.to_server(wake_mono)
        view_ns = now if deadline_mono is None else self.clock.to_server(deadline_mono)
        self.tick = k
        prep = self._prep
        if (prep is None or self._pending_routing is not None or prep.routing is not self._routing
                or prep.present is not self._present_sorted or self._state != prep.state
                or self._trial_index != prep.trial_index or len(prep.live) != len(self._pids)):
            self._prepare()  # nothing prepared, or something changed since: prepare now
            prep = self._prep
        self._prep = None
        state, trial_index = prep.state, prep.trial_index
        # ---- the samples accepted since the last tick (staged per row by the ingest thread)
        n = len(self._pids)
        with self._in_lock:
            rows = np.flatnonzero(self._in_fresh)
            late = np.flatnonzero(self._in_late) if prep.xq is not None else None
            if rows.size:
                x_in, cl, rv = self._in_x[rows], self._in_cl[rows], self._in_rv[rows]
                self._in_fresh[rows] = False
                self._in_late[rows] = False
        active = np.zeros(n, bool)
        if rows.size:
            active[rows] = True
            self._x[rows] = x_in
            self._last_recv_ns[rows] = rv
        live = self._shown_rows(active, self._last_recv_ns, now)
        tr = self.trace
        if tr is not None:
            marks = [("ingest", time.monotonic_ns())]
        # ---- views: re-format those whose balls changed since they were prepared, put them all
        patched = ()
        if prep.xq is not None:
            changed = np.flatnonzero(live != prep.live)
            if late.size or changed.size:
                patched = self._patch_views(prep, late, changed, live)
        if tr is not None:
            marks.append(("patch", time.monotonic_ns()))
        self._publish_views(prep, k, view_ns, patched, now)
        if tr is not None:
            marks.append(("views", time.monotonic_ns()))
        if (self.post_view_pause_s and self.tick_thread
                and time.monotonic_ns() - wake_mono < self.pause_within_ns):
            # the views are out and what follows has the rest of the period: a short sleep first
            # gives Zenoh's threads (ordinary ones, which a running real-time thread keeps from a
            # core) the cores to send them. The view's leg to a participant: 0.26-0.58 ms p50 /
            # 0.83-1.05 ms p99 without it, 0.23-0.27 / 0.44-0.61 ms with 1 ms (docs/performance.md).
            # Not when the tick is already late in its period (the rest must fit before the next)
            time.sleep(self.post_view_pause_s)
        # ---- Algorithm 1 on this tick's samples, each with its own Δt from its client timestamps
        dts = np.full(n, self.dt)
        if rows.size:
            prev = self._last_client_ns[rows]
            ok = (prev > 0) & (cl > prev)
            gap = np.clip((cl - prev) * 1e-9, 0.25 * self.dt, 4 * self.dt)
            dts[rows] = np.where(ok, gap, self.dt)
            self._last_client_ns[rows] = cl
            self.wait_ns.extend((now - rv).tolist())
        if n:
            dt_arg = dts if self.est_params.centre_time_constant_s is None else self.dt
            self._est = estimator_step(self._est, self._x, dt_arg, self.est_params, active=active)
        est = self._est
        if tr is not None:
            marks.append(("estimator", time.monotonic_ns()))
        # ---- order parameters over the trial's live network humans (the replaced one excluded),
        # with the avatar as shown at this tick
        routing, host, shown = self._routing, self._avatar, prep.shown
        r_net = r_tot = math.nan
        if routing is not None and len(self._m_rows):
            sel = self._m_rows[self._m_net & live[self._m_rows]]
            if sel.size:
                z = np.exp(1j * est.theta[sel])
                r_net = float(abs(z.mean()))
                if shown is not None:
                    r_tot = float(abs((z.sum() + np.exp(1j * shown.theta)) / (sel.size + 1)))
                else:
                    r_tot = r_net
                if state == "trial":
                    with self._lock:
                        self._order_sum += (r_net, r_tot)
                        self._order_n += 1
        self.last_r = (r_net, r_tot)
        if tr is not None:
            marks.append(("order", time.monotonic_ns()))
        # ---- the avatar's step to the next tick, on this tick's estimates
        self._avatar_next = None
        if shown is not None:
            rows_m = self._m_rows
            lv = live[rows_m]
            self._avatar_next = (host, host.step(est.theta[rows_m], self._m_obs & lv, est.amp_p_pos[rows_m],
                                                 est.amp_p_neg[rows_m], self._m_amp & lv))
        if tr is not None:
            marks.append(("avatar", time.monotonic_ns()))
        # ---- records
        if n:
            pids = list(self._pids)
            self._sink.put(keys.TOPIC_PHASES, PhaseEstimates.model_construct(
                v=1, tick=k, server_time_ns=now, trial_index=trial_index, state=state, participants=pids,
                x=self._x.tolist(), theta=est.theta.tolist(), amp_pos=est.amp_p_pos.tolist(),
                amp_neg=est.amp_p_neg.tolist(), fresh=active.tolist(),
                r_net=None if math.isnan(r_net) else r_net, r_tot=None if math.isnan(r_tot) else r_tot), now)
        if shown is not None:  # the avatar as this tick's views showed it
            self._sink.put(keys.TOPIC_AVATAR, AvatarState(
                tick=k, server_time_ns=now, kind=host.kind, theta=shown.theta,
                omega=shown.omega, x=shown.x, amp_pos=shown.amp_pos, amp_neg=shown.amp_neg,
                substeps=shown.substeps, action=shown.action, delta_omega=shown.delta_omega,
                q_values=shown.q_values, xi=shown.xi), now)
        if tr is not None:
            marks.append(("records", time.monotonic_ns()))
        # ---- periodic: control, admission, pings, prompts, stats
        self._periodic(now)
        if tr is not None:
            marks.append(("periodic", time.monotonic_ns()))
            out, t = {"prepare": self.prep_ns[-1] if self.prep_ns else 0}, wake_mono
            for name, m in marks:
                out[name], t = m - t, m
            tr.append(out)

    def _patch_views(self, prep: "_Prepared", late: np.ndarray, changed: np.ndarray, live: np.ndarray) -> set:
        """Re-write the prepared views that show a row with a sample staged after the preparation
        (``late``) or whose liveness changed since (``changed``); returns their indices."""
        xq = prep.xq
        if late.size:
            xq[late] = fixed_x(self._x[late])
        rows = np.union1d(late, changed)
        live_ext = np.append(live, prep.live_ext[-1])
        viewers_of, pos = self._v_viewers_of, prep.row_of_view
        todo = set()
        for r in rows.tolist():
            todo.update(viewers_of.get(r, ()))
        self.counts["views_patched"] += len(todo)
        all_live = bool(live_ext.all())
        views, done, refill = prep.views, set(), {}
        for pid in todo:
            i = pos.get(pid)
            if i is not None and pid in self._v_block:
                v = views[i]
                v[4:7] = self._view_balls(pid, xq, live_ext, all_live)
                if v[4] is not None:
                    refill.setdefault(v[4], []).append(v[5])
                done.add(i)
        for block, js in refill.items():  # one gather per block
            block.fill(xq, np.asarray(js))
        return done

    def _publish_views(self, prep: "_Prepared", k: int, view_ns: int, patched, now: int) -> None:
        """Put every present participant's View: the payloads built ahead for this tick where
        nothing changed since, else the prepared parts around this tick's head. Ends the quiet
        window; queues the View records (log time ``now``) after it."""
        views = prep.views
        if prep.payloads is not None and prep.k == k:
            head, payloads, zps = prep.head, prep.payloads, prep.zpayloads
            for i in patched:
                payloads[i] = _view_payload(views[i], head)
            t_puts = time.monotonic_ns()
            for i, v in enumerate(views):
                v[1].put(payloads[i] if i in patched else zps[i])
        else:  # built at the tick (nothing prepared for it, or the planned tick was missed)
            payloads = self._payloads(prep, view_head(k, view_ns, prep.state, prep.trial_index))
            t_puts = time.monotonic_ns()
            for v, payload in zip(views, payloads):
                v[1].put(payload)
        t_end = time.monotonic_ns()
        self.views_ns.append(t_end - self.tick_wake_mono_ns)
        self.puts_ns.append(t_end - t_puts)
        self._end_window()
        self.counts["views_sent"] += len(payloads)
        if self.record_views and self._sink.sink is not None:
            for payload in payloads:
                self._sink.put(keys.TOPIC_VIEW, _lazy_view_bytes(payload), now)

    def _declare_view_pub(self, pid: int):
        import zenoh
        return self._z.declare_publisher(keys.view(self.session_id, pid), express=False,
                                         congestion_control=zenoh.CongestionControl.DROP)

    def _periodic(self, now: int) -> None:
        # Per-participant traffic (clock pings every ping interval, admission re-sends every
        # second) is spread over the ticks by participant id, so no tick carries all of it.
        k = self.tick
        ping_ticks = max(1, int(round(self.ping_ns / 1e9 * self.tick_hz)))
        adm_ticks = max(1, int(round(self.tick_hz)))
        if self._control_dirty or now - self._last_control_ns >= 1_000_000_000:
            with self._lock:
                ev = self._control.model_copy(update={"server_time_ns": now, "present": sorted(self._present)})
                self._control_dirty = False
            self._control_pub.put(encode(ev))
            self._last_control_ns = now
        for pid in self._present:
            if pid % adm_ticks == k % adm_ticks:
                adm = self._admission.get(pid)
                if adm is not None:
                    self._z.put(keys.status(self.session_id, pid),
                                encode(adm.model_copy(update={"server_time_ns": now})))
            if pid % ping_ticks == k % ping_ticks:
                self._ping_seq += 1
                t0 = self.now_ns()
                self._pending_pings[(pid, self._ping_seq)] = t0
                self._z.put(keys.clock_ping(self.session_id, pid),
                            encode(ClockPing(participant=pid, seq=self._ping_seq, server_time_ns=t0)))
        if k % adm_ticks == 0 and self._pending_pings:
            old = now - 10_000_000_000
            for kk in [kk for kk, t0 in self._pending_pings.items() if t0 < old]:
                del self._pending_pings[kk]
        for qid in self.open_questions():
            d = self._questions[qid]
            if now - d["last_sent"] >= 1_000_000_000:
                self._send_prompt(qid, now)
        if now - self._last_stats_ns >= 1_000_000_000:
            self._last_stats_ns = now
            lat = list(self.pacer.lateness)[-int(self.tick_hz):] if self.pacer else []
            proc = list(self.proc_ns)[-int(self.tick_hz):]
            self._sink.put(keys.TOPIC_TICK, TickStats(
                server_time_ns=now, tick=self.tick, missed_deadlines=self.pacer.missed if self.pacer else 0,
                late_p99_ns=int(np.percentile(lat, 99)) if lat else 0,
                processing_p99_ns=int(np.percentile(proc, 99)) if proc else 0,
                rejected_total=self.gate.rejected_total), now)

    def _send_prompt(self, qid: str, now: int) -> None:
        d = self._questions[qid]
        d["last_sent"] = now
        p: QuestionnairePrompt = d["prompt"]
        if self._z is not None:
            self._z.put(keys.prompt(self.session_id, p.participant), encode(p))
        if d.get("recorded") is None:
            d["recorded"] = True
            self._sink.put(keys.TOPIC_PROMPT, p, now)

    def _handle_event(self, ev, now: int) -> None:
        kind, key, payload, recv = ev
        if kind == "presence":
            try:
                pid = keys.participant_of(key)
            except ValueError:
                self.counts["bad_presence_key"] += 1
                return
            with self._lock:
                was = pid in self._present
                if payload:
                    self._present.add(pid)
                else:
                    self._present.discard(pid)
                self._present_sorted = None
                self._control_dirty = True
            if payload == was:
                return
            self._sink.put(keys.TOPIC_PRESENCE, Presence(participant=pid, present=payload,
                                                         server_time_ns=recv), recv)
            if payload:
                r = self._row(pid)
                self._reset_row(r)
                self._admit(pid, now)
                log.info("participant %d present", pid)
            else:
                with self._gate_lock:
                    self.gate.forget(pid)
                self._admission.pop(pid, None)
                log.info("participant %d left", pid)
        elif kind == "taken":
            try:
                pid = keys.participant_of(key)
                from chronos_py.wire.messages import HandSample
                inst = decode(payload, HandSample).instance
            except (ValueError, WireError):
                return
            self._z.put(keys.status(self.session_id, pid), encode(Admission(
                participant=pid, status="taken", instance=inst, server_time_ns=now,
                message=f"participant {pid} is already being played by another client")))
        elif kind == "pong":
            try:
                pid = keys.participant_of(key)
                pong = decode(payload, ClockPong, where=key)
            except (ValueError, WireError) as e:
                self.counts["bad_pong"] += 1
                if self.counts["bad_pong"] == 1:
                    log.warning("bad clock pong on %s: %s", key, e)
                return
            t0 = self._pending_pings.pop((pid, pong.seq), None)
            if t0 is None or t0 != pong.server_time_ns or pong.participant != pid:
                self.counts["unmatched_pong"] += 1
                return
            cs = self._clock_stats.setdefault(pid, ClockStats())
            rtt, off, rmin, obest = cs.add(t0, pong.client_receive_ns, pong.client_send_ns, recv)
            self._sink.put(keys.TOPIC_LATENCY, LatencySample(
                participant=pid, seq=pong.seq, server_time_ns=recv, rtt_ns=rtt, offset_ns=off,
                rtt_min_ns=rmin, offset_best_ns=obest), recv)
        elif kind == "answer":
            self._handle_answer(key, payload, recv)

    def _admit(self, pid: int, now: int) -> None:
        roster = self.gate.roster
        if roster is not None and pid not in roster:
            adm = Admission(participant=pid, status="unknown_participant", server_time_ns=now,
                            message=f"participant {pid} is not in this session (expected {sorted(roster)})")
        elif self._state in BALL_STATES and pid not in self._trial_members:
            adm = Admission(participant=pid, status="late_join", server_time_ns=now,
                            message="a trial is running: you will play from the next one")
        else:
            adm = Admission(participant=pid, status="accepted", server_time_ns=now)
        self._admission[pid] = adm
        self._z.put(keys.status(self.session_id, pid), encode(adm))
        self._sink.put(keys.TOPIC_ADMISSION, adm, now)

    def _handle_answer(self, key: str, payload: bytes, recv: int) -> None:
        try:
            pid = keys.participant_of(key)
            a = decode(payload, QuestionnaireAnswer, where=key)
        except (ValueError, WireError) as e:
            self.counts["bad_answer"] += 1
            if self.counts["bad_answer"] == 1:
                log.warning("bad questionnaire answer: %s", e)
            return
        self._sink.put(keys.TOPIC_ANSWER, a, recv)
        reason = None
        with self._lock:
            d = self._questions.get(a.question_id)
            if a.participant != pid:
                reason = f"payload participant {a.participant} does not match the key's {pid}"
            elif d is None or d["prompt"].participant != pid:
                reason = f"unknown question {a.question_id!r}"
            elif d["answered"] is not None:
                if d["answered"] != a.choice:
                    reason = f"already answered ({d['answered']})"
            elif recv > d["prompt"].deadline_ns:
                reason = "the question timed out"
            elif a.choice not in {o.value for o in d["prompt"].options}:
                reason = f"choice {a.choice} is not one of the options"
            else:
                d["answered"] = a.choice
                self._answers.append((pid, d["prompt"].trial_index, a.choice, recv))
        ack = AnswerAck(participant=pid, question_id=a.question_id, accepted=reason is None,
                        reason=reason, server_time_ns=recv)
        self._z.put(keys.ack(self.session_id, pid), encode(ack))
        self._sink.put(keys.TOPIC_ACK, ack, recv)


def _lazy_view_bytes(payload: bytes):
    """The View record, parsed from the bytes sent, in the sink thread (not the tick's)."""
    def build():
        return View.model_validate_json(payload)
    return build
