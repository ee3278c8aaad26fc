"""What a rejected input costs the recording: a bound per participant and kind.

:class:`RejectionBook` decides, for each rejected input, whether it is recorded in full on
``/rejected`` (:class:`~chronos_py.wire.records.RejectedInput`: the first :data:`FULL_PER_KIND` per
participant and kind) or only counted; the counted ones are summed up on ``/rejected_counts``
(:class:`~chronos_py.wire.records.RejectedCounts`), at most once per :data:`SUMMARY_EVERY_NS` per
participant and kind. Participants are told apart up to :data:`MAX_TRACKED` of them (an
unauthenticated sender can name any participant id in a key); beyond that they share one entry
(participant None). A flood of any rate thus costs the recording at most
``MAX_TRACKED x kinds x FULL_PER_KIND`` full records once, then one summary per participant and
kind per second. Pure logic: time is passed in, the caller records what it returns.
"""

from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass

from chronos_py.wire.records import RejectedCounts

__all__ = ["RejectionBook", "FULL_PER_KIND", "SUMMARY_EVERY_NS", "MAX_TRACKED"]

FULL_PER_KIND = 10
SUMMARY_EVERY_NS = 1_000_000_000
MAX_TRACKED = 256


@dataclass
class _Pending:
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    key: str = ""
    detail: str = ""


class RejectionBook:
    """Counts rejections per (participant, kind); thread-safe."""

    def __init__(self, full_per_kind: int = FULL_PER_KIND, summary_every_ns: int = SUMMARY_EVERY_NS,
                 max_tracked: int = MAX_TRACKED):
        self.full_per_kind = int(full_per_kind)
        self.every_ns = int(summary_every_ns)
        self.max_tracked = int(max_tracked)
        self.totals: Counter = Counter()  # (participant | None, kind) -> rejections since the start
        self.recorded_in_full = 0
        self.summarized = 0  # rejections counted on /rejected_counts
        self._pids: set[int] = set()
        self._pending: dict[tuple[int | None, str], _Pending] = {}
        self._last_summary_ns: dict[tuple[int | None, str], int] = {}
        self._lock = threading.Lock()

    def _who(self, pid: int | None) -> int | None:
        if pid is None or pid in self._pids:
            return pid
        if len(self._pids) < self.max_tracked:
            self._pids.add(pid)
            return pid
        return None

    def add(self, pid: int | None, kind: str, key: str, detail: str, now_ns: int) -> tuple[bool, list[RejectedCounts]]:
        """Count one rejection at server time ``now_ns``: (record it in full?, summaries now due)."""
        with self._lock:
            who = self._who(pid)
            k = (who, kind)
            self.totals[k] += 1
            if self.totals[k] <= self.full_per_kind:
                self.recorded_in_full += 1
                return True, self._due(now_ns)
            p = self._pending.get(k)
            if p is None:
                p = self._pending[k] = _Pending(first_ns=now_ns)
            p.count += 1
            p.last_ns, p.key, p.detail = now_ns, key, detail
            self._last_summary_ns.setdefault(k, now_ns)
            return False, self._due(now_ns)

    def due(self, now_ns: int) -> list[RejectedCounts]:
        """The summaries due at ``now_ns`` (call it periodically so a flood's last second is recorded)."""
        with self._lock:
            return self._due(now_ns)

    def flush(self, now_ns: int) -> list[RejectedCounts]:
        """Every pending summary, due or not (at the end of the session)."""
        with self._lock:
            return self._due(now_ns, force=True)

    def _due(self, now_ns: int, force: bool = False) -> list[RejectedCounts]:
        out = []
        for k, p in list(self._pending.items()):
            if force or now_ns - self._last_summary_ns.get(k, now_ns) >= self.every_ns:
                out.append(RejectedCounts(server_time_ns=now_ns, participant=k[0], kind=k[1], key=p.key,
                                          count=p.count, total=self.totals[k], first_ns=p.first_ns,
                                          last_ns=p.last_ns, detail=p.detail[:200]))
                self.summarized += p.count
                del self._pending[k]
                self._last_summary_ns[k] = now_ns
        return out

    def by_participant(self) -> dict[int | None, int]:
        """Rejections since the start per participant (None: not told apart)."""
        with self._lock:
            out: Counter = Counter()
            for (pid, _), n in self.totals.items():
                out[pid] += n
            return dict(out)

