"""The coordinator: a 40 Hz tick over Zenoh, Algorithm 1 per participant, the avatar, the views.

    from chronos_py.server import Coordinator, TrialSpec
    with Coordinator(session="default", zenoh_config=cfg, sink=recorder) as coord:
        coord.apply_trial(TrialSpec(participants=(1, 2, 3, 4, 5), graph="ring"))
        coord.set_state("trial", trial_index=0, until_ns=coord.now_ns() + 30 * 10**9)

It composes parts that own their state (``staging``, ``participants``, ``views``, ``avatar``,
``control``, ``sink``, ``pacing``, ``realtime``) and runs the tick; its API is called from any
thread (the protocol runner's) and takes effect at the next tick.

Per tick k: ``prepare_lead_ms`` before its deadline the tick thread installs a pending trial,
handles the events, takes the samples staged so far into the participant table and prepares the
views from it and the avatar as it will be shown. At the deadline it takes the samples staged
since, re-writes the views they change, puts every view (all a sample waits for on the server),
pauses ``post_view_pause_ms`` while Zenoh's threads send them, then runs Algorithm 1, the order
parameters, the avatar's step to tick k+1 on tick k's estimates (so its ball at tick k is its
state at t_k, integrated by forward Euler from the estimates of tick k-1, as in the simulator),
the records and the periodic traffic.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections import Counter, deque
from typing import Callable

import numpy as np

from chronos_py.core.phase_estimation import PhaseEstimatorParams
from chronos_py.wire import keys
from chronos_py.wire.messages import ControlEvent
from chronos_py.wire.viewbuf import view_head

from . import realtime as rt
from . import records
from .avatar import ActiveTrial, PolicyCache, make_avatar
from .clock import ServerClock, TickPacer
from .control import ControlPlane
from .ingest import InputGate
from .pacing import NO_TRACE, Handoff, SectionTrace, TickThread, timing_stats
from .participants import ParticipantTable, TrialOrder
from .rejections import RejectionBook
from .sink import Sink, SinkPump
from .snapshot import SnapshotBuilder
from .staging import IngestStaging
from .trial import Routing, build_routing, from_setup
from .views import BALL_STATES, PreparedViews, ViewWriter

log = logging.getLogger("chronos.server")

SNAPSHOT_EVERY = 4  # ticks between two observer snapshots
STATS_EVERY_NS = 1_000_000_000  # TickStats records


class Coordinator:
    """The session coordinator (see the module docstring), a context manager.

    ``zenoh_config`` (a ``zenoh.Config``; a router is embedded when its mode is ``router``) or an
    open ``zenoh_session``; ``sink(topic, message, log_time_ns)`` for every record; ``roster``:
    allowed participant ids (None: any); ``avatar_integration``: ``policy`` (substeps at the
    policy's Δt) or ``tick``; ``estimator``: Algorithm 1 parameters; ``stale_after_s``: a
    participant silent that long is left out of the views, the avatar's input and the order
    parameters until it sends again; ``quiet_window``: see ``realtime``; ``hand_queue``: capacity
    of the hand-sample FIFO (when full, Zenoh holds the sending link until there is room);
    ``prepare_lead_ms``: how long (at least) before each deadline the views are prepared, 0 to
    build them at the deadline; ``tick_thread=False``: drive the ticks with :meth:`manual_prepare`
    / :meth:`manual_tick`; ``realtime``: SCHED_FIFO threads and a lowered GIL switch interval.
    ``post_view_pause_ms``: the sleep after the last view (0: none)."""

    def __init__(self, session: str = keys.DEFAULT_SESSION, zenoh_config=None, *, zenoh_session=None,
                 sink: Sink | None = None, roster: set[int] | None = None, tick_hz: float = 40.0,
                 avatar_integration: str = "policy", estimator: PhaseEstimatorParams = PhaseEstimatorParams(),
                 stale_after_s: float = 0.5, ping_interval_s: float = 0.5, rate_limit_hz: float | None = None,
                 record_views: bool = True, realtime: bool = False, quiet_window: bool = True, hand_queue: int = 65536,
                 prepare_lead_ms: float = 1.0, tick_thread: bool = True, post_view_pause_ms: float = 1.0):
        self.session_id = keys.check_session(session)
        self._zenoh_config, self._z, self._own_z = zenoh_config, zenoh_session, zenoh_session is None
        self.tick_hz, self.dt = float(tick_hz), 1.0 / float(tick_hz)
        self.avatar_integration, self.record_views, self.realtime = avatar_integration, record_views, realtime
        self.post_view_pause_s = max(0.0, float(post_view_pause_ms)) / 1e3
        self.pause_within_ns = int(0.25e9 / self.tick_hz)  # pause only in the first quarter of the period
        self.prepare_lead_ns, self.tick_thread = int(prepare_lead_ms * 1e6), bool(tick_thread)
        self.clock = ServerClock()
        self.window = rt.QuietWindow(quiet_window)
        self._switch = rt.SwitchInterval()
        self._sink = SinkPump(sink, self.window.is_held if self.window.enabled else None)
        gate = InputGate(roster=set(roster) if roster else None, rate_limit_hz=rate_limit_hz or 2.0 * self.tick_hz)
        book = RejectionBook()  # one bound on what rejected hand samples and answers cost the recording
        self.control = ControlPlane(self.session_id, self._sink, self.clock.now_ns, self.tick_hz,
                                    int(ping_interval_s * 1e9), gate.roster, instance_of=gate.instance_of,
                                    rejection_book=book)
        self.staging = IngestStaging(gate, self._sink, self.window, self.clock.now_ns, self.control.taken, hand_queue,
                                     book)
        self.table = ParticipantTable(estimator, self.dt, int(stale_after_s * 1e9))
        self.views = ViewWriter(self.window, self._sink if record_views and self._sink.enabled else None)
        self.policies = PolicyCache()
        self.order = TrialOrder()
        self._snapshots = SnapshotBuilder(self.session_id)
        self.latest_snapshot = None  # a snapshot.CoordinatorSnapshot, replaced every few ticks
        self._thread: TickThread | None = None
        self._trial: ActiveTrial | None = None
        self._next_trial = Handoff()  # (routing, avatar host, TrialConfig) from apply_trial
        self.last_r = (math.nan, math.nan)
        self._prep: PreparedViews | None = None  # the next tick's views, prepared before its deadline
        self._tick_counts: Counter = Counter()
        self._last_stats_ns, self.tick = 0, 0
        self.pacer: TickPacer | None = None
        self.proc_ns: deque = deque(maxlen=4096)  # whole tick (views, records, periodic traffic)
        self.views_ns: deque = deque(maxlen=4096)  # "server processing": tick start -> last view put
        self.puts_ns: deque = deque(maxlen=4096)  # of which the put loop alone (first put -> last)
        self.wait_ns: deque = deque(maxlen=16384)
        self.prep_ns: deque = deque(maxlen=40)  # time each of the last preparations took
        self.snapshot_ns: deque = deque(maxlen=4096)  # time each snapshot took to build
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
            if self._zenoh_config is None:
                raise ValueError("Coordinator needs zenoh_config or zenoh_session")
            self._z = zenoh.open(self._zenoh_config)
        try:
            self.staging.subscribe(self._z, self.session_id)
            self.control.open(self._z)
            self.views.attach(self._z, self.session_id)
        except Exception:
            self.close()
            raise
        if self.realtime:
            self._switch.lower()
        self.staging.start(self.realtime)
        rt.freeze_long_lived_objects()
        self.pacer = TickPacer(self.tick_hz)
        if self.tick_thread:
            self._thread = TickThread(self.pacer, self.window, self.prepare_lead_ns, self.prep_ns,
                                      prepare=self._prepare, tick=self._tick, done=self._tick_done,
                                      failed=self._tick_failed, flush=self._sink.flush,
                                      on_start=self._sink.defer_from_this_thread, realtime=self.realtime)
            self._thread.start()

    def close(self) -> None:
        if self._thread is not None:
            self._thread.stop()
            self._thread = None
        self.staging.close()
        self.staging.record_rejection_counts(self.clock.now_ns(), final=True)
        self.control.close()
        if self._z is not None and self._own_z:
            with contextlib.suppress(Exception):
                self._z.close()
        self._z = None
        self._sink.close()
        self._switch.restore()

    def manual_prepare(self) -> None:
        """Without a tick thread: prepare the next tick's views now (as ``prepare_lead_ms`` before it)."""
        self._prepare(self.pacer.deadline(self.pacer.k))

    def manual_tick(self) -> int:
        """Without a tick thread: run the next tick now (its views carry its nominal deadline); its index."""
        k = self.pacer.k
        self.pacer.k += 1
        self._tick(k, self.pacer.deadline(k))
        self.proc_ns.append(time.monotonic_ns() - self.tick_wake_mono_ns)
        return k

    def now_ns(self) -> int:
        """Server clock (Unix-epoch ns, monotonic); deadlines in set_state/ask use it."""
        return self.clock.now_ns()

    # ------------------------------------------------------------------ runner API
    def present(self) -> set[int]:
        """Participant ids whose liveliness token is up."""
        return self.control.present()

    def apply_trial(self, setup) -> Routing:
        """Set the graph, avatar and slots (a :class:`TrialSpec`, dict, or the runner's TrialSetup);
        returns the routing. The policy loads in the caller's thread; the next tick installs the
        trial (a new avatar, the trial's ⟨r⟩ started over)."""
        spec = from_setup(setup)
        routing = build_routing(spec)
        avatar = make_avatar(spec, routing, self.dt, self.avatar_integration, self.policies)
        cfg = records.trial_config(spec, routing, avatar, self.now_ns())
        self._next_trial.put((routing, avatar.host, cfg))
        if self._thread is not None:  # wait until the tick has taken it (slot_identities() holds at return)
            self._next_trial.wait_taken(2.0)
        else:
            self._install_trial()
        return routing

    def preload_policy(self, policy: str):
        """Load (and warm up) a TorchScript policy now, before the session starts, so that
        ``apply_trial`` does not stall the tick (torch's first calls hold the GIL for seconds)."""
        return self.policies.load(policy)

    def set_state(self, state: str, trial_index: int | None = None, until_ns: int | None = None,
                  message: str = "", *, n_trials: int | None = None, condition: str | None = None,
                  trial_id: str | None = None, starts_at_ns: int | None = None,
                  expected: int | None = None) -> ControlEvent:
        """Change the session state (broadcast on ``control`` now and every second)."""
        ev, trial_starts = self.control.set_state(
            state, self.now_ns(), trial_index=trial_index, n_trials=n_trials, trial_id=trial_id, condition=condition,
            starts_at_ns=starts_at_ns, until_ns=until_ns, expected=expected, message=message)
        if trial_starts:
            self.order.reset()
            self._snapshots.new_trial()
        return ev

    @property
    def state(self) -> str:
        return self.control.state()[0]

    @property
    def gate(self) -> InputGate:
        return self.staging.gate

    @property
    def rejection_book(self):
        """What the rejected inputs cost the recording (:class:`~.rejections.RejectionBook`)."""
        return self.staging.rejection_book

    @property
    def counts(self) -> Counter:
        """Event counts of every part (views sent and patched, bad inputs, tick errors, ...)."""
        return self._tick_counts + self.staging.counts + self.views.counts + self.control.counts

    def ask(self, pid: int, trial_index: int | None, options: list[int], text: str | None = None,
            timeout_s: float = 30.0, labels: dict[int, str] | None = None) -> str:
        """Prompt ``pid`` to choose among slot numbers ``options`` (0 = none); the question id."""
        return self.control.ask(pid, trial_index, options, text, timeout_s, labels)

    def take_answers(self) -> list[tuple[int, int | None, int, int]]:
        """Drain the accepted answers: [(pid, trial_index, choice, received server ns)]."""
        return self.control.take_answers()

    def slot_identities(self, pid: int) -> list[str]:
        """The current trial's slots of ``pid``'s view: index = slot - 1, "p<id>" or "avatar"."""
        trial = self._trial
        return trial.routing.identity_strings(pid) if trial else []

    def live_order(self) -> tuple[float, float]:
        """(⟨r_net⟩, ⟨r_tot⟩) over the ticks of the current trial in state "trial" so far."""
        return self.order.mean()

    def latency(self) -> dict[int, dict]:
        """Per participant: last RTT and best clock offset (ns)."""
        return self.control.latency()

    def estimates(self) -> dict[int, tuple[float, float, float, float]]:
        """pid -> (x, theta, amp_pos, amp_neg) of the last tick."""
        return self.table.estimates()

    def stats(self) -> dict:
        """Tick pacing, processing and input statistics (ns)."""
        return {"ticks": self.tick, **timing_stats(self.pacer, self.proc_ns, self.views_ns, self.wait_ns),
                "accepted": self.gate.accepted, "rejected": dict(self.gate.counts),
                "sink_errors": self._sink.errors, "sink_backlog": self._sink.backlog(), **self.counts}

    # ------------------------------------------------------------------ the tick
    def _tick_done(self, k: int, t0: int) -> None:
        self.proc_ns.append(time.monotonic_ns() - t0)
        if self.on_tick is not None:
            self.on_tick(k)

    def _tick_failed(self, what: str, k: int) -> None:
        self._prep = None
        self._tick_counts["tick_errors"] += 1
        if self._tick_counts["tick_errors"] == 1:
            log.exception(what, k)

    def _add_row(self, pid: int) -> int:
        row, created = self.table.add(pid)
        if created:
            self.staging.add_row(pid, row)
        return row

    def _install_trial(self) -> None:
        pending = self._next_trial.take()
        if pending is None:
            return
        routing, host, cfg = pending
        for p in routing.spec.participants:
            self._add_row(p)
        self.views.install(routing, self.table.rows)
        now = self.now_ns()
        self._sink.put(keys.TOPIC_TRIAL, cfg, now)
        self._sink.put(keys.TOPIC_SLOTS, records.slot_assignment(routing, now), now)
        self._trial = ActiveTrial(routing, host, self.table.trial_rows(routing), frozenset(routing.spec.participants))
        self.order.reset()
        self._snapshots.new_trial()

    def _prepare(self, deadline_mono: int | None = None) -> None:
        """The next tick's views from what is known before its deadline (or at the tick, when
        something changed meanwhile): the pending trial, the events, the samples taken so far, the
        avatar as it will be shown. The tick re-writes only the views that changed since."""
        t_start = time.monotonic_ns()
        now = self.clock.now_ns()
        if self._next_trial.pending:
            self._install_trial()
        trial, table = self._trial, self.table
        changes = self.control.handle_events(now, self.control.state()[0] in BALL_STATES,
                                             trial.member_ids if trial else frozenset())
        for pid in changes.joined:
            self._add_row(pid)
            table.restart(pid)
        for pid in changes.left:
            self.staging.forget(pid)
        state, trial_index = self.control.state()
        for pid in self.staging.new_participants():
            self._add_row(pid)
        table.take(self.staging.drain(), now)
        at = now if deadline_mono is None else self.clock.to_server(deadline_mono)
        live = table.shown_rows(table.pending(), at)
        shown = trial.shown(table.est, live) if state in BALL_STATES and trial is not None else None
        prep = self.views.prepare(state=state, trial_index=trial_index, routing=trial.routing if trial else None,
                                  present=self.control.present_sorted(), x=table.x, live=live, shown=shown,
                                  has_avatar=trial is not None and trial.host is not None)
        if deadline_mono is not None and self.pacer is not None:  # the whole payloads, ready to put
            k = self.pacer.index_of(deadline_mono)
            self.views.build_ahead(prep, k, view_head(k, at, state, trial_index))
        self._prep = prep
        self.prep_ns.append(time.monotonic_ns() - t_start)

    def _tick(self, k: int, deadline_mono: int | None = None) -> None:
        """Tick ``k``, due at ``deadline_mono`` (monotonic ns; the views carry it, else the wake-up time)."""
        wake_mono = time.monotonic_ns()
        self.tick_wake_mono_ns = wake_mono
        now = self.clock.to_server(wake_mono)
        view_ns = now if deadline_mono is None else self.clock.to_server(deadline_mono)
        self.tick = k
        prep, trial = self._prep, self._trial
        if (prep is None or self._next_trial.pending
                or not prep.holds(trial.routing if trial else None, self.control.present_sorted(),
                                  self.control.state(), len(self.table))):
            self._prepare()  # nothing prepared, or something changed since: prepare now
        prep, self._prep = self._prep, None
        state, trial_index, table = prep.state, prep.trial_index, self.table
        late = self.staging.drain()  # the samples staged since the preparation
        table.take(late, now)
        live = table.shown_rows(table.pending(), now)
        trace = SectionTrace(self.trace, wake_mono) if self.trace is not None else NO_TRACE
        trace.mark("ingest")
        # ---- views: re-format those whose balls changed since they were prepared, put them all
        patched = ()
        if prep.has_balls():
            changed = np.flatnonzero(live != prep.live)
            if late.rows.size or changed.size:
                patched = self.views.patch(prep, late.rows, changed, table.x, live)
        trace.mark("patch")
        t_puts, t_end = self.views.publish(prep, k, view_ns, patched, now)  # ends the quiet window
        self.views_ns.append(t_end - wake_mono)
        self.puts_ns.append(t_end - t_puts)
        trace.mark("views")
        if (self.post_view_pause_s and self.tick_thread
                and time.monotonic_ns() - wake_mono < self.pause_within_ns):
            # the views are out and what follows has the rest of the period: a short sleep gives
            # Zenoh's threads the cores to send them (not when the tick is already late in its period)
            time.sleep(self.post_view_pause_s)
        # ---- Algorithm 1 on this tick's samples
        step = table.estimate()
        if step.rows.size:
            self.wait_ns.extend((now - table.last_recv_ns[step.rows]).tolist())
        est = table.est
        trace.mark("estimator")
        # ---- order parameters, with the avatar as shown at this tick
        trial, shown = self._trial, prep.shown
        self.last_r = r_net, r_tot = self.order.update(table, trial.members if trial else None, live,
                                                       shown.theta if shown is not None else None, state == "trial")
        trace.mark("order")
        if trial is not None:  # the avatar's step to the next tick, on this tick's estimates
            trial.step_avatar(est, live, shown)
        trace.mark("avatar")
        # ---- records
        if len(table):
            self._sink.put(keys.TOPIC_PHASES, records.phase_estimates(k, now, state, trial_index, table.pids, table.x,
                                                                      est, step.active, r_net, r_tot), now)
        if shown is not None:
            self._sink.put(keys.TOPIC_AVATAR, records.avatar_state(k, now, trial.host.kind, shown), now)
        trace.mark("records")
        # ---- periodic: control, admission, pings, prompts, stats, the observers' snapshot
        self.control.periodic(now, k)
        if now - self._last_stats_ns >= STATS_EVERY_NS:
            self._last_stats_ns = now
            stats = records.tick_stats(now, k, self.pacer, self.proc_ns, int(self.tick_hz), self.gate.rejected_total)
            self._sink.put(keys.TOPIC_TICK, stats, now)
            self.staging.record_rejection_counts(now)
        trace.mark("periodic")
        if k % SNAPSHOT_EVERY == 0:  # the observers' snapshot, published by reference swap
            t_snap = time.monotonic_ns()
            self.latest_snapshot = self._snapshots.build(now, state, trial_index, k, self.pacer.missed,
                                                         self.last_r, table, self.control, self.staging)
            self.snapshot_ns.append(time.monotonic_ns() - t_snap)
        trace.mark("snapshot")
        trace.done(self.prep_ns[-1] if self.prep_ns else 0)
