"""Experiment protocols: YAML spec, seeded schedule, the session machine, its driver and records.

See docs/protocols.md. Entry points for the server::

    from chronos_py.protocol.session import prepare_session     # or protocol.free.free_session_plan
    from chronos_py.protocol.feed import CoordinatorFeed         # the coordinator's sink
    from chronos_py.protocol.runner import SessionRun            # SessionRun(...).desk, .run()
    from chronos_py.protocol.signals import stop_on_signals
"""

from .spec import ProtocolError, ProtocolSpec, load_protocol, parse_protocol

__all__ = ["ProtocolError", "ProtocolSpec", "load_protocol", "parse_protocol"]
