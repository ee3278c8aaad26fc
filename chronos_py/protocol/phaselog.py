"""The coordinator's per-tick estimates of one trial, collected for the Solo frequencies and for
naming the participants whose hand did not move.

Fed with the coordinator's ``/phases`` records (:class:`chronos_py.wire.records.PhaseEstimates`)
from the sink thread, read by the session machine when the trial stops; thread-safe.
"""

from __future__ import annotations

import threading
from typing import NamedTuple

import numpy as np

#: a hand whose received positions span less than this (screen units; positions are in [-5, 5])
#: over a whole trial did not move: a played oscillation spans several units (the default
#: synthetic amplitude is 3 each way), a hand left on the mouse spans nothing.
STILL_RANGE = 0.1


class PhaseRow(NamedTuple):
    t_ns: int
    participants: list[int]
    theta: list[float]
    x: list[float]
    fresh: list[bool] | None


class TrialSeries(NamedTuple):
    """One participant's fresh samples in a trial: times (ns), phases (rad), positions."""

    t_ns: np.ndarray
    theta: np.ndarray
    x: np.ndarray

    @property
    def position_range(self) -> float:
        return float(np.ptp(self.x)) if len(self.x) else 0.0


class PhaseLog:
    """Rows of ``/phases`` between :meth:`start` and :meth:`take`."""

    def __init__(self):
        self._lock = threading.Lock()
        self._on = False
        self._rows: list[PhaseRow] = []

    def start(self) -> None:
        with self._lock:
            self._on, self._rows = True, []

    def add(self, msg) -> None:
        """Add one ``PhaseEstimates`` record (ignored while not collecting)."""
        if not self._on:
            return
        row = PhaseRow(int(msg.server_time_ns), list(msg.participants), list(msg.theta),
                       list(msg.x), list(msg.fresh) or None)
        with self._lock:
            if self._on:
                self._rows.append(row)

    def take(self, t0_ns: int, t1_ns: int) -> dict[int, TrialSeries]:
        """Stop collecting; per participant the fresh samples in [t0, t1]."""
        with self._lock:
            self._on, rows = False, self._rows
            self._rows = []
        columns: dict[int, tuple[list[int], list[float], list[float]]] = {}
        for row in rows:
            if not t0_ns <= row.t_ns <= t1_ns:
                continue
            for k, p in enumerate(row.participants):
                if row.fresh is not None and k < len(row.fresh) and not row.fresh[k]:
                    continue
                if k < len(row.theta) and k < len(row.x):
                    ts, th, xs = columns.setdefault(int(p), ([], [], []))
                    ts.append(row.t_ns)
                    th.append(row.theta[k])
                    xs.append(row.x[k])
        return {p: TrialSeries(np.asarray(ts, dtype=np.int64), np.asarray(th, dtype=float),
                               np.asarray(xs, dtype=float))
                for p, (ts, th, xs) in columns.items()}
