"""The participant table: one row per participant ever seen, Algorithm 1's state, liveness, the
order parameters of a trial, and the short-window figures observers read.

Rows are assigned in the order participants first appear and never reused. The tick hands the
table the staged samples (:meth:`ParticipantTable.take`, possibly twice per tick: when it
prepares its views and at the deadline); :meth:`ParticipantTable.estimate` then runs one step of
Algorithm 1 (``core.phase_estimation``) on every row, each row that had a sample with its own
Δt from its client timestamps.
"""

from __future__ import annotations

import math
import threading
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from chronos_py.core.phase_estimation import (PhaseEstimatorParams, PhaseEstimatorState,
                                              estimator_step, init_state)

from .staging import SampleBatch
from .trial import Routing

WINDOW_NS = 2_000_000_000  # the span of the figures observers read (samples/s, amplitude)
BUCKET_NS = 250_000_000  # their time resolution
N_BUCKETS = WINDOW_NS // BUCKET_NS + 1  # the window's buckets and the current, partial one
DT_CLIP = (0.25, 4.0)  # a sample's Δt from its client timestamps, clipped to these ticks


class TrialRows(NamedTuple):
    """The rows of a trial's participants (in the trial's order) and who counts for what."""

    rows: np.ndarray  # (n,) int64
    observed: np.ndarray  # (n,) bool: the avatar observes them
    amplitude: np.ndarray  # (n,) bool: the avatar's amplitude averages theirs
    network: np.ndarray  # (n,) bool: in the network order parameter (all but the replaced one)


class Tick(NamedTuple):
    """What :meth:`ParticipantTable.estimate` did: the rows that had a sample since the last tick."""

    active: np.ndarray  # (n,) bool
    rows: np.ndarray  # the same as indices


class ParticipantTable:
    """Rows by participant id: position, receipt and client times, Algorithm 1 state."""

    def __init__(self, estimator: PhaseEstimatorParams, tick_dt: float, stale_ns: int):
        self.params = estimator
        self.dt = float(tick_dt)
        self.stale_ns = int(stale_ns)
        self.rows: dict[int, int] = {}
        self.pids: list[int] = []
        self.est: PhaseEstimatorState = init_state(0, estimator)
        self.x = np.zeros(0)
        self.last_recv_ns = np.zeros(0, dtype=np.int64)
        self._last_client_ns = np.zeros(0, dtype=np.int64)  # of the last sample Algorithm 1 used
        self._pending = np.zeros(0, dtype=bool)  # rows with a sample since the last estimate
        self._pending_client_ns = np.zeros(0, dtype=np.int64)
        # per time bucket and row: accepted samples and the lowest / highest position
        self._bucket = -1
        self._b_count = np.zeros((N_BUCKETS, 0), dtype=np.int64)
        self._b_low = np.zeros((N_BUCKETS, 0))
        self._b_high = np.zeros((N_BUCKETS, 0))

    def __len__(self) -> int:
        return len(self.pids)

    def add(self, pid: int) -> tuple[int, bool]:
        """(row of ``pid``, whether it was created now)."""
        r = self.rows.get(pid)
        if r is not None:
            return r, False
        r = len(self.pids)
        self.rows[pid] = r
        self.pids.append(pid)
        one = init_state(1, self.params)
        self.est = PhaseEstimatorState(*(np.concatenate([getattr(self.est, f), getattr(one, f)])
                                         for f in PhaseEstimatorState.__dataclass_fields__))
        self.x = np.append(self.x, 0.0)
        self.last_recv_ns = np.append(self.last_recv_ns, 0)
        self._last_client_ns = np.append(self._last_client_ns, 0)
        self._pending = np.append(self._pending, False)
        self._pending_client_ns = np.append(self._pending_client_ns, 0)
        self._b_count = np.append(self._b_count, np.zeros((N_BUCKETS, 1), np.int64), axis=1)
        self._b_low = np.append(self._b_low, np.full((N_BUCKETS, 1), np.inf), axis=1)
        self._b_high = np.append(self._b_high, np.full((N_BUCKETS, 1), -np.inf), axis=1)
        return r, True

    def restart(self, pid: int) -> None:
        """``pid`` (re)joined: Algorithm 1 starts over from its next sample."""
        r = self.rows[pid]
        n = self.est.n_samples.copy()
        n[r] = 0
        self.est = replace(self.est, n_samples=n)
        self._last_client_ns[r] = 0

    def take(self, batch: SampleBatch, now_ns: int) -> None:
        """The staged samples: positions and receipt times now, the client times for the next
        :meth:`estimate`."""
        rows = batch.rows
        if not rows.size:
            return
        self.x[rows] = batch.x
        self.last_recv_ns[rows] = batch.recv_ns
        self._pending[rows] = True
        self._pending_client_ns[rows] = batch.client_ns
        b = self._bucket_at(now_ns)
        self._b_count[b, rows] += batch.n_samples
        self._b_low[b, rows] = np.minimum(self._b_low[b, rows], batch.x)
        self._b_high[b, rows] = np.maximum(self._b_high[b, rows], batch.x)

    def pending(self) -> np.ndarray:
        """(n,) bool: rows with a sample since the last :meth:`estimate`."""
        return self._pending

    def shown_rows(self, fresh: np.ndarray, t_ns: int) -> np.ndarray:
        """(n,) bool: rows that show a ball at server time ``t_ns`` - seen at least once (before,
        or ``fresh`` now) and last heard from less than ``stale_after_s`` before ``t_ns``."""
        return ((self.est.n_samples > 0) | fresh) & ((t_ns - self.last_recv_ns) < self.stale_ns)

    def estimate(self) -> Tick:
        """One step of Algorithm 1 on every row; the rows with a sample since the last step use
        its Δt from their client timestamps, the others the tick period."""
        n = len(self.pids)
        active = self._pending.copy()
        rows = np.flatnonzero(active)
        self._pending[:] = False
        dts = np.full(n, self.dt)
        if rows.size:
            prev = self._last_client_ns[rows]
            client = self._pending_client_ns[rows]
            ok = (prev > 0) & (client > prev)
            gap = np.clip((client - prev) * 1e-9, DT_CLIP[0] * self.dt, DT_CLIP[1] * self.dt)
            dts[rows] = np.where(ok, gap, self.dt)
            self._last_client_ns[rows] = client
        if n:
            dt_arg = dts if self.params.centre_time_constant_s is None else self.dt
            self.est = estimator_step(self.est, self.x, dt_arg, self.params, active=active)
        return Tick(active, rows)

    def estimates(self) -> dict[int, tuple[float, float, float, float]]:
        """pid -> (x, theta, amp_pos, amp_neg) of the last tick (read from any thread)."""
        e, x = self.est, self.x  # before the rows: a row added meanwhile is left out, not half read
        n = min(len(x), len(e.theta))
        return {p: (float(x[r]), float(e.theta[r]), float(e.amp_p_pos[r]), float(e.amp_p_neg[r]))
                for p, r in list(self.rows.items()) if r < n}

    def trial_rows(self, routing: Routing) -> TrialRows:
        """The rows of ``routing``'s participants (every one must have a row)."""
        members = list(routing.spec.participants)
        observes, attach = set(routing.avatar_observes), set(routing.avatar_attach)
        return TrialRows(rows=np.array([self.rows[p] for p in members], dtype=np.int64),
                         observed=np.array([p in observes for p in members], dtype=bool),
                         amplitude=np.array([p in (observes or attach) for p in members], dtype=bool),
                         network=np.array([p != routing.replaced for p in members], dtype=bool))

    def order(self, members: TrialRows, live: np.ndarray, avatar_theta: float | None) -> tuple[float, float] | None:
        """(r_net, r_tot): the Kuramoto order parameter of the trial's live network humans (the
        replaced one excluded), and of them with the avatar (``avatar_theta``; r_net without
        one). None when no network human is live."""
        sel = members.rows[members.network & live[members.rows]]
        if not sel.size:
            return None
        z = np.exp(1j * self.est.theta[sel])
        r_net = float(abs(z.mean()))
        if avatar_theta is None:
            return r_net, r_net
        return r_net, float(abs((z.sum() + np.exp(1j * avatar_theta)) / (sel.size + 1)))

    # ------------------------------------------------------------------ observers' figures
    def _bucket_at(self, t_ns: int) -> int:
        """The bucket of time ``t_ns``; the buckets it moved past are emptied."""
        k = t_ns // BUCKET_NS
        if k != self._bucket:
            first = k if self._bucket < 0 else max(self._bucket + 1, k - N_BUCKETS + 1)
            for j in range(first, k + 1):
                b = j % N_BUCKETS
                self._b_count[b] = 0
                self._b_low[b] = np.inf
                self._b_high[b] = -np.inf
            self._bucket = k
        return int(k % N_BUCKETS)

    @staticmethod
    def window_index(now_ns: int) -> int:
        """Which bucket of the observers' window ``now_ns`` falls in (the figures change with it)."""
        return now_ns // BUCKET_NS

    def window_figures(self, now_ns: int) -> tuple[list[float], list[float]]:
        """Per row, over the ``WINDOW_NS`` of whole buckets before the current one (so the figures
        change only when a bucket completes): accepted samples per second, and half the
        peak-to-peak range of the positions taken (the latest of each row at each take, which at
        one sample per tick is every sample; NaN before any)."""
        current = self._bucket_at(now_ns)
        done = [b for b in range(N_BUCKETS) if b != current]
        rate = self._b_count[done].sum(axis=0) / (WINDOW_NS * 1e-9)
        low, high = self._b_low[done].min(axis=0), self._b_high[done].max(axis=0)
        with np.errstate(invalid="ignore"):
            amp = np.where(high >= low, 0.5 * (high - low), math.nan)
        return rate.tolist(), amp.tolist()


class TrialOrder:
    """The mean order parameters over the ticks of the current trial in state "trial"
    (read from any thread)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._sum = np.zeros(2)
        self._n = 0

    def update(self, table: ParticipantTable, members: TrialRows | None, live: np.ndarray,
               avatar_theta: float | None, counted: bool) -> tuple[float, float]:
        """This tick's (r_net, r_tot) (NaN when undefined), added to the mean when ``counted``."""
        r = table.order(members, live, avatar_theta) if members is not None and len(members.rows) else None
        if r is None:
            return math.nan, math.nan
        if counted:
            self.add(*r)
        return r

    def reset(self) -> None:
        with self._lock:
            self._sum[:] = 0.0
            self._n = 0

    def add(self, r_net: float, r_tot: float) -> None:
        with self._lock:
            self._sum += (r_net, r_tot)
            self._n += 1

    def mean(self) -> tuple[float, float]:
        with self._lock:
            if self._n == 0:
                return math.nan, math.nan
            m = self._sum / self._n
            return float(m[0]), float(m[1])
