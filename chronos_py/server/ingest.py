"""Input gate for hand samples: validation, identity, ordering, rate limit; counted and logged once.

Pure logic (time passed in, no I/O besides logging), used from the ingest thread under the
staging's gate lock. Each rejection has a *kind*:

- decode faults of :func:`chronos_py.wire.decode`: ``malformed_json``, ``invalid`` (wrong types,
  missing or unknown fields), ``non_finite`` (NaN/inf), ``out_of_range`` (|x| > 5, bad ids),
  ``wrong_version``;
- ``bad_key`` (the key does not end in a participant id), ``participant_mismatch`` (payload id ≠
  key id), ``unknown_participant`` (not in the roster), ``duplicate_participant`` (another live
  client instance holds this id), ``replayed_seq`` (seq not above the last accepted: replay or
  out of order), ``flood`` (above the per-participant rate limit, a token bucket of
  ``rate_limit_hz`` with ``burst`` samples).
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field

from chronos_py.wire import keys
from chronos_py.wire.codec import WireError, decode
from chronos_py.wire.messages import HandSample

log = logging.getLogger("chronos.server.ingest")

REJECT_KINDS = ("malformed_json", "invalid", "non_finite", "out_of_range", "wrong_version",
                "bad_key", "participant_mismatch", "unknown_participant", "duplicate_participant",
                "replayed_seq", "flood")


@dataclass
class _PState:
    last_seq: int = -1
    instance: int | None = None
    instance_seen_ns: int = 0
    tokens: float = 0.0
    tokens_ns: int = 0


@dataclass
class InputGate:
    """Accepts or rejects hand samples. ``roster``: allowed pids (None = any id 1..9999)."""

    roster: set[int] | None = None
    rate_limit_hz: float = 80.0
    burst: float = 40.0
    instance_timeout_ns: int = 1_000_000_000
    counts: Counter = field(default_factory=Counter)
    accepted: int = 0
    _p: dict[int, _PState] = field(default_factory=dict)
    _logged: set[str] = field(default_factory=set)

    def reject(self, kind: str, key: str, detail: str) -> WireError:
        self.counts[kind] += 1
        if kind not in self._logged:
            self._logged.add(kind)
            log.warning("rejected input (%s) on %s: %s  [logged once per kind; counted]", kind, key, detail)
        return WireError(kind, key, detail)

    def instance_of(self, pid: int) -> int | None:
        """The client instance whose samples are accepted for ``pid`` (None: unknown)."""
        st = self._p.get(pid)
        return None if st is None else st.instance

    def forget(self, pid: int) -> None:
        """The participant left: a returning client may start again at any seq / new instance."""
        self._p.pop(pid, None)

    def check(self, key: str, payload: bytes, now_ns: int) -> HandSample:
        """The validated sample, or raise :class:`WireError` (already counted and logged)."""
        try:
            pid = keys.participant_of(key)
        except ValueError as e:
            raise self.reject("bad_key", key, str(e)) from None
        try:
            s = decode(payload, HandSample, where=key)
        except WireError as e:
            raise self.reject(e.kind, key, e.detail) from None
        if s.participant != pid:
            raise self.reject("participant_mismatch", key, f"payload says participant {s.participant}")
        if self.roster is not None and pid not in self.roster:
            raise self.reject("unknown_participant", key,
                              f"participant {pid} is not in this session's roster {sorted(self.roster)}")
        st = self._p.get(pid)
        if st is None:
            st = self._p[pid] = _PState(tokens=self.burst, tokens_ns=now_ns)
        # rate limit first: a flood must not cost the legitimate stream its seq bookkeeping
        st.tokens = min(self.burst, st.tokens + (now_ns - st.tokens_ns) * 1e-9 * self.rate_limit_hz)
        st.tokens_ns = now_ns
        if st.tokens < 1.0:
            raise self.reject("flood", key, f"participant {pid} above {self.rate_limit_hz:g} samples/s")
        st.tokens -= 1.0
        if s.instance is not None:
            if (st.instance is not None and s.instance != st.instance
                    and now_ns - st.instance_seen_ns < self.instance_timeout_ns):
                raise self.reject("duplicate_participant", key,
                                  f"participant {pid} is already played by another client instance")
            if st.instance != s.instance:
                st.instance, st.last_seq = s.instance, -1  # a new client (after the old one went silent)
            st.instance_seen_ns = now_ns
        if s.seq <= st.last_seq:
            raise self.reject("replayed_seq", key, f"seq {s.seq} not above the last accepted {st.last_seq}")
        st.last_seq = s.seq
        self.accepted += 1
        return s

    @property
    def rejected_total(self) -> int:
        return int(sum(self.counts.values()))
