"""Lab Streaming Layer outlet of a live session (``chronos-server --lsl``; docs/lsl.md).

:class:`LslOutlet` is a recording sink: in front of (teed with) the recorder it publishes the
hand positions, the avatar, the phase estimates and the session's markers as LSL streams, each
sample stamped with its record's server time mapped to LSL's clock (:mod:`chronos_py.lsl.clock`),
and writes each clock measurement to the recording (``/lsl_clock``).
"""

from .clock import ClockMapping, measure_mapping
from .outlet import LslOutlet, LslUnavailable, STREAM_KINDS, require_pylsl, source_id

__all__ = ["ClockMapping", "LslOutlet", "LslUnavailable", "STREAM_KINDS", "measure_mapping", "require_pylsl",
           "source_id"]
