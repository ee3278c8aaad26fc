"""Access control on the embedded router, with real Zenoh sessions on loopback.

The router applies :class:`chronos_py.security.RouterSecurity` (usrpwd dictionary + ACL built by
:func:`chronos_py.security.build_router_acl`); clients log in with
:func:`chronos_py.security.apply_client_auth`. Denials are checked by sending the denied message
first and an allowed sentinel after it on the same session: the router delivers in order, so once
the sentinel has arrived a denied message that got through would have arrived too.
"""

from __future__ import annotations

import time

import pytest
import zenoh

from chronos_py.security import (UNAUTHENTICATED_BANNER, RouterSecurity, apply_client_auth,
                                 generate_secrets)
from chronos_py.security.secrets import Account
from chronos_py.wire import keys
from deploy_helpers import Collector, client_config, router_config

pytestmark = pytest.mark.integration

S = keys.DEFAULT_SESSION


def _seeded_bytes(seed: int):
    import numpy as np

    rng = np.random.default_rng(seed)
    return lambda n: rng.bytes(n)


@pytest.fixture(scope="module")
def secured():
    """(router session, endpoint, secrets) for participants 1..3 + a multi account for 1..3."""
    secrets = generate_secrets([1, 2, 3], rng_bytes=_seeded_bytes(9), multi_user="synth")
    with RouterSecurity(secrets, S) as sec:
        cfg, ep = router_config()
        sec.apply(cfg)
        with zenoh.open(cfg) as router:
            yield router, ep, secrets


def _open(ep: str, account: Account | None) -> zenoh.Session:
    return zenoh.open(apply_client_auth(client_config(ep), account))


def test_wrong_password_and_anonymous_are_refused(secured):
    _, ep, secrets = secured
    wrong = Account(user=secrets.participants[1].user, password="not-the-password")
    with pytest.raises(zenoh.ZError):
        _open(ep, wrong)
    with pytest.raises(zenoh.ZError):
        _open(ep, None)
    with pytest.raises(zenoh.ZError):
        _open(ep, Account(user="intruder", password="whatever-123"))


def test_participant_publishes_only_its_own_hand_and_answer(secured):
    router, ep, secrets = secured
    got = Collector()
    with router.declare_subscriber(f"chronos/{S}/**", got), _open(ep, secrets.participants[1]) as c1:
        time.sleep(0.2)
        # denied first ...
        c1.put(keys.hand(S, 2), b"spoofed hand of p2")
        c1.put(keys.answer(S, 3), b"spoofed answer of p3")
        c1.put(keys.view(S, 1), b"forged view")
        c1.put(keys.view(S, 2), b"forged view")
        c1.put(keys.control(S), b"forged control")
        c1.put(keys.status(S, 1), b"forged status")
        # ... then allowed, in order
        c1.put(keys.hand(S, 1), b"own hand")
        c1.put(keys.answer(S, 1), b"own answer")
        c1.put(keys.clock_pong(S, 1), b"own pong")
        assert got.wait_for(lambda items: any(k == keys.clock_pong(S, 1) for k, _ in items))
        time.sleep(0.2)
    assert got.keys() == [keys.hand(S, 1), keys.answer(S, 1), keys.clock_pong(S, 1)]


def test_declared_publisher_reaches_the_server(secured):
    """A zenoh Publisher (matching-aware) on the own hand key delivers: the router tells the
    client about the server's wildcard subscription."""
    router, ep, secrets = secured
    got = Collector()
    with _open(ep, secrets.participants[2]) as c2:
        pub = c2.declare_publisher(keys.hand(S, 2))
        with router.declare_subscriber(keys.hand_all(S), got):
            time.sleep(0.3)
            for i in range(5):
                pub.put(str(i).encode())
            assert got.wait_for(lambda items: len(items) == 5)
        pub.undeclare()
    assert got.payloads() == [b"0", b"1", b"2", b"3", b"4"]


def test_participant_reads_only_its_own_view_and_control(secured):
    router, ep, secrets = secured
    own, other, wild, control = Collector(), Collector(), Collector(), Collector()
    with _open(ep, secrets.participants[1]) as c1:
        c1.declare_subscriber(keys.view(S, 1), own)
        c1.declare_subscriber(keys.view(S, 2), other)
        c1.declare_subscriber(f"chronos/{S}/**", wild)
        c1.declare_subscriber(keys.control(S), control)
        time.sleep(0.3)
        router.put(keys.view(S, 2), b"view of p2")
        router.put(keys.prompt(S, 2), b"prompt of p2")
        router.put(keys.view(S, 1), b"view of p1")
        router.put(keys.control(S), b"control")
        assert own.wait_for(lambda items: len(items) == 1)
        assert control.wait_for(lambda items: len(items) == 1)
        time.sleep(0.2)
    assert own.payloads() == [b"view of p1"]
    assert control.payloads() == [b"control"]
    assert other.items == []
    # the wildcard subscription is not granted by the router; the client session still hands it
    # the samples it receives for its own granted subscriptions (local matching), nothing else
    assert sorted(wild.keys()) == sorted([keys.view(S, 1), keys.control(S)])


def test_presence_tokens_only_for_own_number(secured):
    router, ep, secrets = secured
    live = Collector()
    with router.liveliness().declare_subscriber(keys.presence_all(S), live), \
            router.liveliness().declare_token(keys.server_presence(S)), \
            _open(ep, secrets.participants[3]) as c3:
        fake = c3.liveliness().declare_token(keys.presence(S, 1))   # pretending to be p1: dropped
        own = c3.liveliness().declare_token(keys.presence(S, 3))
        assert live.wait_for(lambda items: len(items) >= 1)
        time.sleep(0.3)
        assert live.keys() == [keys.presence(S, 3)], live.kinds
        # a client sees the server's token (to show "server gone" at once)
        replies = [r.ok for r in c3.liveliness().get(keys.server_presence(S), timeout=2.0) if r.ok]
        assert [str(r.key_expr) for r in replies] == [keys.server_presence(S)]
        own.undeclare()
        fake.undeclare()
        assert live.wait_for(lambda items: len(items) == 2)   # own token gone = presence lost
        time.sleep(0.2)
    assert live.keys() == [keys.presence(S, 3)] * 2 and live.kinds == ["PUT", "DELETE"]


def test_multi_account_acts_for_its_participants_only(secured):
    router, ep, secrets = secured
    got = Collector()
    with router.declare_subscriber(keys.hand_all(S), got), _open(ep, secrets.multi[0]) as synth:
        time.sleep(0.2)
        synth.put(keys.hand(S, 4), b"not covered")
        for pid in (1, 2, 3):
            synth.put(keys.hand(S, pid), str(pid).encode())
        assert got.wait_for(lambda items: len(items) == 3)
        time.sleep(0.2)
    assert got.keys() == [keys.hand(S, 1), keys.hand(S, 2), keys.hand(S, 3)]


def test_unauthenticated_mode_is_open_and_says_so(capsys):
    with RouterSecurity(None, S) as sec:
        cfg, ep = router_config()
        sec.apply(cfg)
        sec.announce()
        got = Collector()
        with zenoh.open(cfg) as router, router.declare_subscriber(keys.hand_all(S), got), \
                _open(ep, None) as anyone:
            time.sleep(0.2)
            anyone.put(keys.hand(S, 2), b"anyone may publish")
            assert got.wait_for(lambda items: len(items) == 1)
    err = capsys.readouterr().err
    assert UNAUTHENTICATED_BANNER in err
    assert "closed lab network" in err


def test_discovery_under_access_control_shows_only_own_session(secured):
    """A participant account finds its session without being told the id (liveliness query on
    chronos/*/server); another session's server token on the same router stays invisible to it."""
    from chronos_py.wire.discovery import NoSession, find_session, has_account, live_sessions

    router, ep, secrets = secured
    cfg = apply_client_auth(client_config(ep), secrets.participants[1])
    assert has_account(cfg) and not has_account(client_config(ep))
    with zenoh.open(cfg) as c1:
        # no server token yet: the error says, in one line, what to do under access control
        with pytest.raises(NoSession) as e:
            find_session(c1, secured=has_account(cfg))
        msg = str(e.value)
        assert "\n" not in msg and "access control" in msg and "--session ID" in msg and "--secrets" in msg
        own = router.liveliness().declare_token(keys.server_presence(S))
        other = router.liveliness().declare_token(keys.server_presence("other-room"))
        try:
            time.sleep(0.3)
            assert sorted(live_sessions(router)) == sorted([S, "other-room"])   # both are on the router
            assert live_sessions(c1, timeout_s=2.0) == [S]                      # ... p1 sees its own only
            assert find_session(c1, secured=True) == S
        finally:
            other.undeclare()
            own.undeclare()
