"""Closing the coordinator stops its ingest thread by closing the hand channel it blocks on, not
by waiting out the join's timeout (real Zenoh router on loopback)."""

from __future__ import annotations

import logging

import pytest

from chronos_py.server import Coordinator
from chronos_py.wire.zconfig import free_tcp_port, make_config

pytestmark = pytest.mark.integration


def test_close_undeclares_the_hand_subscriber_and_the_ingest_thread_ends(caplog):
    caplog.set_level(logging.WARNING, logger="chronos.server")
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with Coordinator(session="close", zenoh_config=make_config("router", [ep]), sink=lambda *a: None,
                     roster={1}) as coord:
        thread = coord.staging._thread
        assert thread is not None and thread.is_alive()
    assert not thread.is_alive()
    messages = [r.getMessage() for r in caplog.records]
    assert not any("undeclaring the hand subscriber failed" in m for m in messages), messages
    assert not any("did not stop" in m for m in messages), messages
