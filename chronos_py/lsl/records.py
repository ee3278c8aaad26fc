"""The recording message of the LSL outlet (MCAP topic ``/lsl_clock``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from chronos_py.wire.messages import PROTOCOL_VERSION
from chronos_py.wire.records import RecordModel


class LslClockSync(RecordModel):
    """One measurement of the server clock -> LSL clock mapping (at start, then periodically)."""

    v: Literal[1] = PROTOCOL_VERSION
    server_time_ns: int = Field(description="server time of the measurement, ns")
    lsl_time_s: float = Field(description="pylsl.local_clock() at that server time, s")
    uncertainty_ns: int = Field(description="half the width of the bracketing server-clock reads, ns")
    drift_ns: int = Field(description="this measurement minus the start's prediction of it, ns "
                                      "(0: the offset has not changed since the start)")
    session_id: str = Field(description="the session the LSL streams carry")
    source_ids: list[str] = Field(description="source_id of every stream published")
