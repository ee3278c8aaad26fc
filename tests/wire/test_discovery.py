"""Finding the live session on a router (chronos_py.wire.discovery), over real Zenoh on loopback."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh

from chronos_py.clients.gui.link import ParticipantLink
from chronos_py.clients.gui.state import ClientModel
from chronos_py.wire import keys
from chronos_py.wire.discovery import NoSession, SeveralSessions, find_session, live_sessions
from chronos_py.wire.zconfig import free_tcp_port, make_config

pytestmark = pytest.mark.integration


@pytest.fixture
def router():
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with zenoh.open(make_config("router", [ep])) as z:
        yield z, ep


def _client(ep):
    return zenoh.open(make_config("client", connect=[ep]))


def test_none_one_several(router):
    r, ep = router
    with _client(ep) as c:
        assert live_sessions(c) == []
        with pytest.raises(NoSession):
            find_session(c)
        t1 = r.liveliness().declare_token(keys.server_presence("room-a"))
        time.sleep(0.2)
        assert find_session(c) == "room-a"
        # a token under the pattern whose id is not a session id is not a session
        bad = r.liveliness().declare_token("chronos/@x/server")
        with c.liveliness().declare_token(keys.server_presence("room-b")):
            time.sleep(0.2)
            with pytest.raises(SeveralSessions) as e:
                find_session(c)
            assert e.value.sessions == ["room-a", "room-b"] and "--session" in str(e.value)
        bad.undeclare()
        t1.undeclare()


def test_find_session_waits_for_the_server(router):
    r, ep = router
    with _client(ep) as c:
        held = []   # the token lives as long as its object
        threading.Timer(0.6, lambda: held.append(r.liveliness().declare_token(keys.server_presence("late")))).start()
        t0 = time.monotonic()
        assert find_session(c, wait_s=10, poll_s=0.1) == "late"
        assert time.monotonic() - t0 >= 0.5


def test_the_client_link_refuses_when_several_sessions_are_live(router):
    r, ep = router
    tokens = [r.liveliness().declare_token(keys.server_presence(s)) for s in ("s1", "s2")]
    logs = []
    model = ClientModel(3)
    link = ParticipantLink(model, 3, None, lambda: make_config("client", connect=[ep]), instance=7,
                           log=logs.append, retry_s=0.1)
    with link:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not model.rejected:
            time.sleep(0.05)
    assert model.rejected and link.session_id is None
    snap = model.snapshot(time.monotonic_ns())
    assert snap.screen == "rejected" and "s1" in snap.admission_message and "s2" in snap.admission_message
    assert any("2 sessions are live" in m for m in logs), logs
    for t in tokens:
        t.undeclare()


def test_the_client_link_joins_the_one_live_session(router):
    r, ep = router
    token = r.liveliness().declare_token(keys.server_presence("only"))
    got = []
    sub = r.liveliness().declare_subscriber(keys.presence_all("only"), lambda s: got.append(str(s.key_expr)))
    model = ClientModel(4)
    with ParticipantLink(model, 4, None, lambda: make_config("client", connect=[ep]), instance=8,
                         log=lambda m: None, retry_s=0.1) as link:
        assert link.connected_event.wait(10)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not got:
            time.sleep(0.05)
        assert link.session_id == "only"
    assert got and set(got) == {keys.presence("only", 4)}   # declared (and undeclared on close)
    sub.undeclare()
    token.undeclare()
