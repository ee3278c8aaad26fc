"""The experimenter's web console, served by chronos-server (docs/console.md).

:class:`ConsoleServer` runs a Starlette app under uvicorn in its own thread: a page with the
session, the participants, live order parameters, the event log, the operator's controls and the
participant-information form, pushed over a WebSocket at 5 Hz, plus a JSON API. It only reads the
coordinator's latest snapshot and the session's latest status, so nothing it does waits the tick.
"""

from chronos_py.console.server import ConsoleServer, is_loopback, new_token, parse_hostport
from chronos_py.console.view import MOVING_THRESHOLD, build_state

__all__ = ["ConsoleServer", "MOVING_THRESHOLD", "build_state", "is_loopback", "new_token", "parse_hostport"]
