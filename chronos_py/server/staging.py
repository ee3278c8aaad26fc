"""Ingest staging: hand samples from Zenoh, validated, gated and staged per participant row.

Hand samples arrive in a Zenoh FIFO channel drained by the ingest thread, which stamps each with
its receipt time when it takes it, validates and gates it (:class:`~.ingest.InputGate`), records
it, and writes it into the staging row of its participant (the latest accepted sample per row
wins). The tick takes what was staged with :meth:`IngestStaging.drain`; each staged sample is
taken exactly once. A sample of a participant without a row yet waits until the coordinator
gives it one (:meth:`IngestStaging.add_row`).

During the tick's quiet window (``realtime.QuietWindow``) the ingest thread holds still after
stamping a sample's receipt, and validates it once the window closes.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from typing import Callable, NamedTuple

import numpy as np

from chronos_py.wire import keys
from chronos_py.wire.codec import WireError
from chronos_py.wire.records import RejectedInput

from .ingest import InputGate
from .realtime import INGEST_POLL_S, INGEST_PRIORITY, QuietWindow, try_fifo
from .rejections import RejectionBook
from .sink import SinkPump

log = logging.getLogger("chronos.server")

REJECTED_PAYLOAD_CHARS = 512  # how much of a rejected payload its record keeps


class SampleBatch(NamedTuple):
    """The samples staged since the last drain: one entry per row that has any (its latest)."""

    rows: np.ndarray  # (m,) int64 participant rows, ascending
    x: np.ndarray  # (m,) the latest accepted position of each row
    client_ns: np.ndarray  # (m,) its client timestamp
    recv_ns: np.ndarray  # (m,) its server receipt time
    n_samples: np.ndarray  # (m,) how many samples each row had accepted since the last drain


class Rejections(NamedTuple):
    """The rejected inputs attributed to one participant (by the key they came on)."""

    count: int
    last_kind: str


class IngestStaging:
    """Owns the ingest thread, the hand-sample FIFO, the gate and the staging rows.

    ``on_taken(key, payload, recv_ns)``: called for a sample rejected because another client
    instance already plays its participant (the control plane tells that client).
    """

    def __init__(self, gate: InputGate, sink: SinkPump, window: QuietWindow, now_ns: Callable[[], int],
                 on_taken: Callable[[str, bytes, int], None], hand_queue: int = 65536,
                 rejection_book: RejectionBook | None = None):
        self.gate = gate
        self.counts: Counter = Counter()
        self._sink, self._window, self._now_ns, self._on_taken = sink, window, now_ns, on_taken
        self._hand_queue = int(hand_queue)
        self._gate_lock = threading.Lock()
        self._lock = threading.Lock()  # the staging rows
        self._stop = threading.Event()
        self._sub = None
        self._thread: threading.Thread | None = None
        self._rows: dict[int, int] = {}
        self._x = np.zeros(0)
        self._client_ns = np.zeros(0, dtype=np.int64)
        self._recv_ns = np.zeros(0, dtype=np.int64)
        self._n_new: list[int] = []  # per row: samples accepted since the last drain (0 unless staged)
        self._staged = np.zeros(0, dtype=bool)
        self._unrowed: dict[int, tuple[float, int, int]] = {}  # pid -> (x, client ns, receipt ns)
        self._rejections: dict[int, Rejections] = {}
        self.rejection_book = rejection_book or RejectionBook()  # what the rejections cost the recording
        self.rejection_version = 0  # counts the rejections attributed to a participant
        self._devices: dict[int, str] = {}

    # ------------------------------------------------------------------ lifecycle
    def subscribe(self, z, session_id: str) -> None:
        import zenoh

        self._sub = z.declare_subscriber(keys.hand_all(session_id), zenoh.handlers.FifoChannel(self._hand_queue))

    def start(self, realtime: bool) -> None:
        self._thread = threading.Thread(target=self._run, args=(realtime,), name="chronos-ingest", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._sub is not None:
            try:
                self._sub.undeclare()
            except Exception:  # noqa: BLE001
                log.exception("undeclaring the hand subscriber failed")
            self._sub = None
        if self._thread is not None:  # its recv() fails once the subscriber is undeclared
            self._thread.join(5.0)
            if self._thread.is_alive():
                log.warning("the ingest thread did not stop within 5 s")
            self._thread = None

    # ------------------------------------------------------------------ the tick's side
    def add_row(self, pid: int, row: int) -> None:
        """Give ``pid`` staging row ``row`` (the next one); a sample it sent before moves there."""
        with self._lock:
            if row != self._staged.shape[0]:
                raise ValueError(f"staging row {row} for participant {pid}, expected {self._staged.shape[0]}")
            self._rows[pid] = row
            self._x = np.append(self._x, 0.0)
            self._client_ns = np.append(self._client_ns, np.int64(0))
            self._recv_ns = np.append(self._recv_ns, np.int64(0))
            self._n_new.append(0)
            self._staged = np.append(self._staged, False)
            early = self._unrowed.pop(pid, None)
            if early is not None:
                x, client_ns, recv_ns = early
                self._x[row], self._client_ns[row], self._recv_ns[row] = x, client_ns, recv_ns
                self._n_new[row] = 1
                self._staged[row] = True

    def new_participants(self) -> list[int]:
        """Participants with an accepted sample and no row yet."""
        with self._lock:
            return list(self._unrowed)

    def drain(self) -> SampleBatch:
        """Take the samples staged since the last drain."""
        with self._lock:
            rows = np.flatnonzero(self._staged)
            if not rows.size:
                return _EMPTY
            n_new, self._n_new = self._n_new, [0] * len(self._n_new)
            batch = SampleBatch(rows, self._x[rows], self._client_ns[rows], self._recv_ns[rows],
                                np.asarray(n_new, dtype=np.int64)[rows])
            self._staged[rows] = False
        return batch

    def forget(self, pid: int) -> None:
        """The participant left: a returning client may start again at any seq / new instance."""
        with self._gate_lock:
            self.gate.forget(pid)

    def record_rejection_counts(self, now_ns: int, final: bool = False) -> None:
        """Record the /rejected_counts summaries due at ``now_ns`` (all pending ones when ``final``)."""
        book = self.rejection_book
        for rc in (book.flush(now_ns) if final else book.due(now_ns)):
            self._sink.put(keys.TOPIC_REJECTED_COUNTS, rc, now_ns)

    def rejections(self) -> dict[int, Rejections]:
        return dict(self._rejections)

    def rejected_by_kind(self) -> dict[str, int]:
        """Every rejected input by kind, attributed to a participant or not."""
        return dict(self.gate.counts)

    def identity(self, pid: int) -> tuple[int | None, str | None]:
        """(client instance, input device) of ``pid``'s accepted samples (None: not known)."""
        return self.gate.instance_of(pid), self._devices.get(pid)

    # ------------------------------------------------------------------ the ingest thread
    def _run(self, realtime: bool) -> None:
        # block on the handler, not the subscriber: a recv() on the subscriber itself holds it
        # borrowed, so that undeclare() from close() fails and the channel never closes
        sub, window, now_ns = self._sub.handler, self._window, self._now_ns
        quiet = window.enabled
        rt = realtime and try_fifo(INGEST_PRIORITY)  # if refused, the tick thread logs why
        while not self._stop.is_set():
            try:
                sample = sub.recv()
            except Exception:  # noqa: BLE001 - the subscriber was undeclared: closing
                return
            recv = now_ns()
            if quiet:  # hold still while the tick computes and publishes its views
                if rt:
                    window.wait_realtime()
                else:
                    window.wait_polling(INGEST_POLL_S)
            try:
                self.stage(str(sample.key_expr), sample.payload.to_bytes(), recv)
            except Exception:  # noqa: BLE001 - one bad sample must not end the ingest
                self.counts["ingest_errors"] += 1
                if self.counts["ingest_errors"] == 1:
                    log.exception("hand sample ingest failed (further failures counted)")

    def stage(self, key: str, payload: bytes, recv: int) -> None:
        """Validate one hand sample received at server time ``recv``; record it and stage it, or
        record its rejection."""
        err = None
        with self._gate_lock:
            try:
                s = self.gate.check(key, payload, recv)
            except WireError as e:
                err, count = e, self.gate.counts[e.kind]
        if err is not None:
            self._reject(key, payload, recv, err, count)
            return
        pid, x = s.participant, s.x
        with self._lock:
            r = self._rows.get(pid)
            if r is not None:
                self._x[r] = x
                self._client_ns[r] = s.client_time_ns
                self._recv_ns[r] = recv
                self._staged[r] = True
                self._n_new[r] += 1
            else:
                self._unrowed[pid] = (x, s.client_time_ns, recv)
        if self._devices.get(pid) != s.device:
            self._devices[pid] = s.device
        self._sink.put(keys.TOPIC_HAND, s, recv)

    def _reject(self, key: str, payload: bytes, recv: int, err: WireError, count: int) -> None:
        """Count a rejection; record it in full on /rejected or counted on /rejected_counts
        (:class:`~.rejections.RejectionBook`: a flood costs the recording a fixed amount)."""
        try:
            pid = keys.participant_of(key)
        except ValueError:
            pid = None
        full, summaries = self.rejection_book.add(pid, err.kind, key, err.detail, recv)
        if full:
            rec = RejectedInput(server_time_ns=recv, key=key, kind=err.kind, detail=err.detail,
                                payload=payload[:REJECTED_PAYLOAD_CHARS].decode("utf-8", "replace"), count=count)
            self._sink.put(keys.TOPIC_REJECTED, rec, recv)
        for rc in summaries:
            self._sink.put(keys.TOPIC_REJECTED_COUNTS, rc, recv)
        if pid is not None:
            before = self._rejections.get(pid)
            self._rejections[pid] = Rejections((before.count if before else 0) + 1, err.kind)
            self.rejection_version += 1
        if err.kind == "duplicate_participant":
            self._on_taken(key, payload, recv)


_EMPTY = SampleBatch(*(np.zeros(0, dtype=t) for t in (np.int64, float, np.int64, np.int64, np.int64)))
