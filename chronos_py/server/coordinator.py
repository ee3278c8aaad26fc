"""The coordinator: a 40 Hz tick over Zenoh, Algorithm 1 per participant, the avatar, the views.

    from chronos_py.server import Coordinator, TrialSpec
    with Coordinator(session="default", zenoh_config=cfg, sink=recorder) as coord:
        coord.apply_trial(TrialSpec(participants=(1, 2, 3, 4, 5), graph="ring"))
        coord.set_state("trial", trial_index=0, until_ns=coord.now_ns() + 30 * 10**9)
        ...

The coordinator composes its parts and runs the tick; each part owns its state:
:class:`~.staging.IngestStaging` (the ingest thread and the staged samples),
:class:`~.participants.ParticipantTable` (rows, Algorithm 1, liveness), :class:`~.views.ViewWriter`
(the views), :class:`~.avatar.AvatarHost` made by :func:`~.avatar.make_avatar`,
:class:`~.control.ControlPlane` (presence, admission, pings, questionnaire), :class:`~.sink.SinkPump`
(the records' thread) and ``realtime`` (scheduling, the quiet window). The API methods
(``apply_trial``, ``set_state``, ``ask``, ...) are called from any thread (the protocol runner's)
and take effect at the next tick.

Per tick k, in this order: ``prepare_lead_ms`` before its deadline the tick thread *prepares* it:
installs a pending trial, handles presence / answers / pongs, takes the samples staged so far
into the table and writes every present participant's view from them and from the avatar as it
will be shown. At the deadline: take the samples staged since, re-write only the views showing
a participant whose sample arrived after the preparation (or whose liveness changed), put every
view - this is all a sample waits for on the server - and then: Algorithm 1, the order
parameters, the avatar's step to tick k+1 on tick k's estimates, the records, the periodic
traffic. The avatar's ball at tick k is therefore its state at t_k, integrated (forward Euler)
from the estimates of tick k-1, as in the simulator, where the avatar's step uses the phases at
the start of the step.

With ``realtime=True`` the tick thread runs SCHED_FIFO above the ingest thread. Right after its
last view the tick thread pauses ``post_view_pause_ms`` (skipped when the tick is past the first
quarter of its period): Zenoh's own threads, which are ordinary and which a running real-time
thread keeps from a core, send the views meanwhile.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter, deque
from typing import Callable

import numpy as np

from chronos_py.core.phase_estimation import PhaseEstimatorParams
from chronos_py.wire import keys
from chronos_py.wire.messages import TRIAL_STATES, ControlEvent
from chronos_py.wire.records import StateChange, TrialConfig
from chronos_py.wire.viewbuf import view_head

from . import realtime as rt
from . import records
from .avatar import AvatarHost, PolicyCache, make_avatar
from .clock import ServerClock, TickPacer
from .control import ControlPlane
from .ingest import InputGate
from .participants import ParticipantTable, TrialOrder, TrialRows
from .sink import Sink, SinkPump, lazy_view_record
from .snapshot import SnapshotBuilder
from .staging import IngestStaging
from .trial import Routing, build_routing, from_setup
from .views import BALL_STATES, PreparedViews, ViewWriter

log = logging.getLogger("chronos.server")

SNAPSHOT_EVERY = 4  # ticks between two observer snapshots
STATS_EVERY_NS = 1_000_000_000  # TickStats records


class Coordinator:
    """The session coordinator (see the module docstring). A context manager.

    Parameters: ``session`` id; ``zenoh_config`` (a ``zenoh.Config``; the session it opens embeds
    a router when its mode is ``router``) or an already open ``zenoh_session``; ``sink`` for every
    record; ``roster``: allowed participant ids (None: any); ``tick_hz``; ``avatar_integration``:
    ``policy`` (substeps at the policy's Δt) or ``tick``; ``estimator``: Algorithm 1 parameters;
    ``stale_after_s``: a participant with no sample for that long is left out of the avatar's
    input and the order parameters until it sends again. ``quiet_window``: see ``realtime``.
    ``hand_queue``: capacity of the hand-sample FIFO channel (samples waiting for the ingest
    thread; when full, Zenoh holds the sending link's receive task until there is room).
    ``prepare_lead_ms``: how long before each deadline the tick's views are prepared (at least;
    more when preparing takes longer), 0 to build them at the deadline. ``tick_thread=False``:
    no tick thread; drive it with :meth:`manual_prepare` / :meth:`manual_tick`. ``realtime``: the
    tick thread runs SCHED_FIFO, and the interpreter's GIL switch interval is lowered while the
    coordinator runs (restored on close). ``post_view_pause_ms``: how long the tick thread sleeps
    after its last view (0: not at all).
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
        self._zenoh_config = zenoh_config
        self._z = zenoh_session
        self._own_z = zenoh_session is None
        self.tick_hz = float(tick_hz)
        self.dt = 1.0 / self.tick_hz
        self.avatar_integration = avatar_integration
        self.record_views = record_views
        self.realtime = realtime
        self.post_view_pause_s = max(0.0, float(post_view_pause_ms)) / 1e3
        self.pause_within_ns = int(0.25e9 / self.tick_hz)  # pause only in the first quarter of the period
        self.prepare_lead_ns = int(prepare_lead_ms * 1e6)
        self.tick_thread = bool(tick_thread)
        self.clock = ServerClock()
        self.window = rt.QuietWindow(quiet_window)
        self._switch = rt.SwitchInterval()
        self._sink = SinkPump(sink, self.window.is_held if self.window.enabled else None)
        gate = InputGate(roster=set(roster) if roster else None, rate_limit_hz=rate_limit_hz or 2.0 * self.tick_hz)
        self.control = ControlPlane(self.session_id, self._sink, self.clock.now_ns, self.tick_hz,
                                    int(ping_interval_s * 1e9), gate.roster)
        self.staging = IngestStaging(gate, self._sink, self.window, self.clock.now_ns, self.control.taken,
                                     hand_queue)
        self.table = ParticipantTable(estimator, self.dt, int(stale_after_s * 1e9))
        self.views = ViewWriter()
        self.policies = PolicyCache()
        self.order = TrialOrder()
        self._snapshots = SnapshotBuilder(self.session_id)
        self.latest_snapshot = None  # a snapshot.CoordinatorSnapshot, replaced every few ticks
        self._lock = threading.Lock()  # the trial and the state, set from other threads
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._routing: Routing | None = None
        self._pending_trial: tuple[Routing, AvatarHost | None, TrialConfig] | None = None
        self._avatar: AvatarHost | None = None
        self._members: TrialRows | None = None
        self._trial_members: set[int] = set()
        self._state = "waiting"
        self._trial_index: int | None = None
        self.last_r = (math.nan, math.nan)
        self._prep: PreparedViews | None = None  # the next tick's views, prepared before its deadline
        self._tick_counts: Counter = Counter()
        self._last_stats_ns = 0
        self.tick = 0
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
        if self.tick_thread:
            self._thread = threading.Thread(target=self._run, name="chronos-tick", daemon=True)
            self._thread.start()
        else:
            self.pacer = TickPacer(self.tick_hz)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        self.staging.close()
        self.control.close()
        if self._z is not None and self._own_z:
            try:
                self._z.close()
            except Exception:  # noqa: BLE001
                pass
        self._z = None
        self._sink.close()
        self._switch.restore()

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

    def now_ns(self) -> int:
        """Server clock (Unix-epoch ns, monotonic); deadlines in set_state/ask use it."""
        return self.clock.now_ns()

    # ------------------------------------------------------------------ runner API
    def present(self) -> set[int]:
        """Participant ids whose liveliness token is up."""
        return self.control.present()

    def apply_trial(self, setup) -> Routing:
        """Set the graph, avatar and slots (a :class:`TrialSpec`, dict, or the runner's TrialSetup).

        Loads the policy (may take a moment) in the caller's thread; the tick swaps it in.
        Resets the avatar and the trial's ⟨r⟩ accumulators. Returns the routing (slot maps).
        """
        spec = from_setup(setup)
        routing = build_routing(spec)
        avatar = make_avatar(spec, routing, self.dt, self.avatar_integration, self.policies)
        cfg = records.trial_config(spec, routing, avatar, self.now_ns())
        with self._lock:
            self._pending_trial = (routing, avatar.host, cfg)
        # wait until the tick thread has taken it (so slot_identities() is consistent at return)
        t_end = time.monotonic() + 2.0
        while self._thread is not None and time.monotonic() < t_end:
            with self._lock:
                if self._pending_trial is None:
                    break
            time.sleep(0.002)
        if self._thread is None:
            self._install_trial()
        return routing

    def preload_policy(self, policy: str):
        """Load (and warm up) a TorchScript policy now, so that ``apply_trial`` does not stall.

        Call it before the session starts for every policy the session will use: importing torch
        and the first TorchScript calls take seconds and hold the GIL (the tick would starve).
        """
        return self.policies.load(policy)

    def set_state(self, state: str, trial_index: int | None = None, until_ns: int | None = None,
                  message: str = "", *, n_trials: int | None = None, condition: str | None = None,
                  trial_id: str | None = None, starts_at_ns: int | None = None,
                  expected: int | None = None) -> ControlEvent:
        """Change the session state (broadcast on ``control`` now and every second)."""
        if state not in TRIAL_STATES:
            raise ValueError(f"unknown state {state!r} (one of {', '.join(TRIAL_STATES)})")
        now = self.now_ns()
        ev = self.control.announce(state, now, trial_index=trial_index, n_trials=n_trials, trial_id=trial_id,
                                   condition=condition, starts_at_ns=starts_at_ns, until_ns=until_ns,
                                   expected=expected, message=message)
        with self._lock:
            if state == "trial" and (self._state != "trial" or trial_index != self._trial_index):
                self.order.reset()
                self._snapshots.new_trial()
            self._state, self._trial_index = state, trial_index
        self._sink.put(keys.TOPIC_CONTROL, ev, now)
        self._sink.put("/state", StateChange(state=state, server_time_ns=now, trial_index=trial_index,
                                             ends_at_ns=until_ns), now)
        return ev

    @property
    def state(self) -> str:
        return self._state

    @property
    def gate(self) -> InputGate:
        return self.staging.gate

    @property
    def counts(self) -> Counter:
        """Event counts of every part (views sent and patched, bad inputs, tick errors, ...)."""
        return self._tick_counts + self.staging.counts + self.views.counts + self.control.counts

    def ask(self, pid: int, trial_index: int | None, options: list[int], text: str | None = None,
            timeout_s: float = 30.0, labels: dict[int, str] | None = None) -> str:
        """Send a questionnaire prompt to ``pid``; returns its question id. ``options``: slot
        numbers (0 = none). Answers are acknowledged and collected by :meth:`take_answers`."""
        return self.control.ask(pid, trial_index, options, text, timeout_s, labels)

    def take_answers(self) -> list[tuple[int, int | None, int, int]]:
        """Drain the accepted answers: [(pid, trial_index, choice, received server ns)]."""
        return self.control.take_answers()

    def open_questions(self) -> list[str]:
        return self.control.open_questions()

    def slot_identities(self, pid: int) -> list[str]:
        """The current trial's slots of ``pid``'s view: index = slot - 1, "p<id>" or "avatar"."""
        with self._lock:
            return self._routing.identity_strings(pid) if self._routing else []

    def live_order(self) -> tuple[float, float]:
        """(⟨r_net⟩, ⟨r_tot⟩) over the ticks of the current trial in state "trial" so far."""
        return self.order.mean()

    def latency(self) -> dict[int, dict]:
        """Per participant: last RTT and best clock offset (ns)."""
        return self.control.latency()

    def estimates(self) -> dict[int, tuple[float, float, float, float]]:
        """pid -> (x, theta, amp_pos, amp_neg) of the last tick."""
        t = self.table
        e, x = t.est, t.x  # before the rows: a row added meanwhile is left out, not half read
        n = min(len(x), len(e.theta))
        return {p: (float(x[r]), float(e.theta[r]), float(e.amp_p_pos[r]), float(e.amp_p_neg[r]))
                for p, r in list(t.rows.items()) if r < n}

    def stats(self) -> dict:
        """Tick pacing, processing and input statistics (ns)."""
        lat = np.asarray(self.pacer.lateness if self.pacer else [], float)
        proc, views, wait = (np.asarray(d, float) for d in (self.proc_ns, self.views_ns, self.wait_ns))

        def pct(a, q):
            return float(np.percentile(a, q)) if a.size else math.nan

        return {
            "ticks": self.tick, "missed_deadlines": self.pacer.missed if self.pacer else 0,
            "late_p50_ns": pct(lat, 50), "late_p99_ns": pct(lat, 99), "late_max_ns": pct(lat, 100),
            "proc_p50_ns": pct(proc, 50), "proc_p99_ns": pct(proc, 99),
            "views_p50_ns": pct(views, 50), "views_p99_ns": pct(views, 99),
            "wait_p50_ns": pct(wait, 50), "wait_p99_ns": pct(wait, 99),
            "accepted": self.gate.accepted, "rejected": dict(self.gate.counts),
            "sink_errors": self._sink.errors, "sink_backlog": self._sink.backlog(),
            **self.counts,
        }

    # ------------------------------------------------------------------ tick thread
    def _run(self) -> None:
        if self.realtime:
            rt.use_fifo_for_tick()
        self.pacer = pacer = TickPacer(self.tick_hz)
        self._sink.defer_from_this_thread()  # the tick's records: one sink item per tick
        try:
            while not self._stop.is_set():
                deadline = pacer.upcoming()
                lead = self._lead_ns()
                if lead and time.monotonic_ns() < deadline - lead:
                    if pacer.sleep_until(deadline - lead, self._stop):
                        break
                    self.window.hold()  # the ingest holds still here too; what it stages after is patched in
                    try:
                        self._prepare(deadline)
                    except Exception:  # noqa: BLE001 - the tick prepares again
                        self._tick_failed("preparing tick %d failed (further failures counted)", pacer.k)
                    finally:
                        self.window.release()
                k, deadline, late = pacer.wait(self._stop)
                if self._stop.is_set():
                    break
                t0 = time.monotonic_ns()
                self.window.hold()
                try:
                    self._tick(k, deadline)
                except Exception:  # noqa: BLE001 - one bad tick must not end the session
                    self._tick_failed("tick %d failed (further failures counted)", k)
                finally:
                    self.window.release()
                    self._sink.flush()
                self.proc_ns.append(time.monotonic_ns() - t0)
                if self.on_tick is not None:
                    self.on_tick(k)
        finally:
            self._sink.flush()  # records the tick thread put after its last tick (e.g. in on_tick)

    def _tick_failed(self, what: str, k: int) -> None:
        self._prep = None
        self._tick_counts["tick_errors"] += 1
        if self._tick_counts["tick_errors"] == 1:
            log.exception(what, k)

    def _lead_ns(self) -> int:
        """How long before a deadline the views are prepared: ``prepare_lead_ms``, or more when the
        recent preparations took longer (1.5 x the slowest of the last 40 + 0.2 ms; at most a
        third of the period). 0 disables the preparation (everything at the deadline)."""
        if self.prepare_lead_ns <= 0:
            return 0
        recent = max(self.prep_ns, default=0)
        return int(min(max(self.prepare_lead_ns, 1.5 * recent + 200_000), 1e9 / self.tick_hz / 3))

    def _add_row(self, pid: int) -> int:
        row, created = self.table.add(pid)
        if created:
            self.staging.add_row(pid, row)
        return row

    def _install_trial(self) -> None:
        with self._lock:
            pending, self._pending_trial = self._pending_trial, None
        if pending is None:
            return
        routing, host, cfg = pending
        for p in routing.spec.participants:
            self._add_row(p)
        self._members = self.table.trial_rows(routing)
        self.views.install(routing, self.table.rows)
        self._trial_members = set(routing.spec.participants)
        now = self.now_ns()
        self._sink.put(keys.TOPIC_TRIAL, cfg, now)
        self._sink.put(keys.TOPIC_SLOTS, records.slot_assignment(routing, now), now)
        with self._lock:
            self._routing, self._avatar = routing, host
        self.order.reset()
        self._snapshots.new_trial()

    def _prepare(self, deadline_mono: int | None = None) -> None:
        """Everything of the next tick's views that does not need the samples still to come: the
        pending trial, the events, each present viewer's balls from the samples taken so far and
        the avatar as it will be shown. Runs ``prepare_lead`` before the deadline (or at the
        tick, when something changed meanwhile); the tick then re-writes only the viewers whose
        balls changed since (late samples, liveness)."""
        t_start = time.monotonic_ns()
        now = self.clock.now_ns()
        if self._pending_trial is not None:
            self._install_trial()
        changes = self.control.handle_events(now, self._state in BALL_STATES, self._trial_members)
        for pid in changes.joined:
            self._add_row(pid)
            self.table.restart(pid)
        for pid in changes.left:
            self.staging.forget(pid)
        with self._lock:
            state, trial_index = self._state, self._trial_index
        for pid in self.staging.new_participants():
            self._add_row(pid)
        table = self.table
        table.take(self.staging.drain(), now)
        at = now if deadline_mono is None else self.clock.to_server(deadline_mono)
        live = table.shown_rows(table.pending(), at)
        routing, host, members = self._routing, self._avatar, self._members
        shown = None
        if state in BALL_STATES and routing is not None and host is not None and len(members.rows):
            amp = members.amplitude & live[members.rows]
            shown = host.shown_next(table.est.amp_p_pos[members.rows], table.est.amp_p_neg[members.rows], amp)
        prep = self.views.prepare(state=state, trial_index=trial_index, routing=routing,
                                  present=self.control.present_sorted(), x=table.x, live=live, shown=shown,
                                  has_avatar=host is not None)
        if deadline_mono is not None and self.pacer is not None:  # the whole payloads, ready to put
            k = self.pacer.index_of(deadline_mono)
            self.views.build_ahead(prep, k, view_head(k, at, state, trial_index))
        self._prep = prep
        self.prep_ns.append(time.monotonic_ns() - t_start)

    def _prepared_still_holds(self, prep: PreparedViews | None) -> bool:
        return not (prep is None or self._pending_trial is not None or prep.routing is not self._routing
                    or prep.present is not self.control.present_sorted() or self._state != prep.state
                    or self._trial_index != prep.trial_index or len(prep.live) != len(self.table))

    def _tick(self, k: int, deadline_mono: int | None = None) -> None:
        """Tick ``k``; ``deadline_mono``: its scheduled time (monotonic ns), which the views carry as
        their ``server_time_ns`` (the wake-up time when None)."""
        wake_mono = time.monotonic_ns()
        self.tick_wake_mono_ns = wake_mono
        now = self.clock.to_server(wake_mono)
        view_ns = now if deadline_mono is None else self.clock.to_server(deadline_mono)
        self.tick = k
        if not self._prepared_still_holds(self._prep):
            self._prepare()  # nothing prepared, or something changed since: prepare now
        prep, self._prep = self._prep, None
        state, trial_index = prep.state, prep.trial_index
        table = self.table
        late = self.staging.drain()  # the samples staged since the preparation
        table.take(late, now)
        active = table.pending()
        live = table.shown_rows(active, now)
        trace = self.trace
        marks = [("ingest", time.monotonic_ns())] if trace is not None else None
        # ---- views: re-format those whose balls changed since they were prepared, put them all
        patched = ()
        if prep.has_balls():
            changed = np.flatnonzero(live != prep.live)
            if late.rows.size or changed.size:
                patched = self.views.patch(prep, late.rows, changed, table.x, live)
        self._mark(marks, "patch")
        payloads, t_puts, t_end = self.views.publish(prep, k, view_ns, patched)
        self.views_ns.append(t_end - wake_mono)
        self.puts_ns.append(t_end - t_puts)
        self.window.release()
        if self.record_views and self._sink.enabled:
            for payload in payloads:
                self._sink.put(keys.TOPIC_VIEW, lazy_view_record(payload), now)
        self._mark(marks, "views")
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
        self._mark(marks, "estimator")
        # ---- order parameters, with the avatar as shown at this tick
        routing, host, members, shown = self._routing, self._avatar, self._members, prep.shown
        r_net = r_tot = math.nan
        if routing is not None and len(members.rows):
            r = table.order(members, live, shown.theta if shown is not None else None)
            if r is not None:
                r_net, r_tot = r
                if state == "trial":
                    self.order.add(r_net, r_tot)
        self.last_r = (r_net, r_tot)
        self._mark(marks, "order")
        # ---- the avatar's step to the next tick, on this tick's estimates
        if shown is not None:
            rows, lv = members.rows, live[members.rows]
            host.step(est.theta[rows], members.observed & lv, est.amp_p_pos[rows], est.amp_p_neg[rows],
                      members.amplitude & lv)
        elif host is not None:
            host.rest()
        self._mark(marks, "avatar")
        # ---- records
        if len(table):
            self._sink.put(keys.TOPIC_PHASES, records.phase_estimates(k, now, state, trial_index, table.pids, table.x,
                                                                      est, step.active, r_net, r_tot), now)
        if shown is not None:
            self._sink.put(keys.TOPIC_AVATAR, records.avatar_state(k, now, host.kind, shown), now)
        self._mark(marks, "records")
        # ---- periodic: control, admission, pings, prompts, stats, the observers' snapshot
        self.control.periodic(now, k)
        self._record_stats(now)
        self._mark(marks, "periodic")
        if k % SNAPSHOT_EVERY == 0:
            t_snap = time.monotonic_ns()
            self._publish_snapshot(now, state, trial_index, k)
            self.snapshot_ns.append(time.monotonic_ns() - t_snap)
        self._mark(marks, "snapshot")
        if trace is not None:
            out, t = {"prepare": self.prep_ns[-1] if self.prep_ns else 0}, wake_mono
            for name, m in marks:
                out[name], t = m - t, m
            trace.append(out)

    @staticmethod
    def _mark(marks: list | None, name: str) -> None:
        if marks is not None:
            marks.append((name, time.monotonic_ns()))

    def _record_stats(self, now: int) -> None:
        if now - self._last_stats_ns < STATS_EVERY_NS:
            return
        self._last_stats_ns = now
        n = int(self.tick_hz)
        pacer = self.pacer
        self._sink.put(keys.TOPIC_TICK, records.tick_stats(
            now, self.tick, pacer.missed if pacer else 0, list(pacer.lateness)[-n:] if pacer else [],
            list(self.proc_ns)[-n:], self.gate.rejected_total), now)

    def _publish_snapshot(self, now: int, state: str, trial_index: int | None, k: int) -> None:
        """Build the observers' snapshot from the parts' figures; publish it by reference swap."""
        table, control, staging = self.table, self.control, self.staging
        samples_hz, amplitude = table.window_figures(now)
        self.latest_snapshot = self._snapshots.build(
            t_ns=now, state=state, trial_index=trial_index, tick=k,
            missed_deadlines=self.pacer.missed if self.pacer else 0, r=self.last_r,
            rows=table.rows, samples_hz=samples_hz, amplitude=amplitude,
            present=control.present_sorted(), present_since=control.present_since(),
            clock=control.clock_figures(), rejections=staging.rejections(), identity=staging.identity,
            rejected_by_kind=dict(self.gate.counts))
