"""Experiment protocols: YAML spec, seeded schedule, the session runner and its records.

See docs/protocols.md. Entry points for the server::

    from chronos_py.protocol.session import prepare_session
    from chronos_py.protocol.runner import run_protocol
    from chronos_py.protocol.signals import stop_on_signals
"""

from .spec import ProtocolError, ProtocolSpec, load_protocol, parse_protocol

__all__ = ["ProtocolError", "ProtocolSpec", "load_protocol", "parse_protocol"]
