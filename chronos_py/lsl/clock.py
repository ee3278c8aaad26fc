"""The mapping between the server's clock and LSL's clock.

The server's clock (``Coordinator.now_ns``) is Unix-epoch integer ns advanced by the monotonic
clock; LSL's clock (``pylsl.local_clock()``) is seconds of the host's monotonic clock. Both
advance at the same rate on one host, so the mapping is an offset: it is measured by reading LSL's
clock between two reads of the server's, the narrowest bracket of a few tries kept (its half width
is the measurement's uncertainty). Re-measured periodically, a changing offset shows up as
``drift_ns`` in the ``/lsl_clock`` records.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class ClockMapping:
    """One measurement: at server time ``server_ns`` LSL's clock read ``lsl_s``."""

    server_ns: int
    lsl_s: float
    uncertainty_ns: int

    def to_lsl(self, server_ns: int) -> float:
        """LSL time (s) of server time ``server_ns`` (differences first: no precision lost)."""
        return self.lsl_s + (int(server_ns) - self.server_ns) / 1e9

    def to_server(self, lsl_s: float) -> int:
        """Server time (ns) of LSL time ``lsl_s``."""
        return self.server_ns + int(round((float(lsl_s) - self.lsl_s) * 1e9))

    @property
    def offset_s(self) -> float:
        """LSL time minus server time, s (``lsl = server_ns / 1e9 + offset_s``)."""
        return self.lsl_s - self.server_ns / 1e9


def measure_mapping(server_now: Callable[[], int], lsl_now: Callable[[], float],
                    tries: int = 9) -> ClockMapping:
    """Measure the mapping: ``tries`` brackets ``server_now(), lsl_now(), server_now()``; the
    narrowest is kept (a bracket widened by a thread switch is not)."""
    best: ClockMapping | None = None
    for _ in range(max(1, int(tries))):
        a = server_now()
        t = lsl_now()
        b = server_now()
        m = ClockMapping(server_ns=(a + b) // 2, lsl_s=float(t), uncertainty_ns=max(0, (b - a + 1) // 2))
        if best is None or m.uncertainty_ns < best.uncertainty_ns:
            best = m
    assert best is not None
    return best
