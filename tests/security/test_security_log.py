"""Failed logins and ACL denials, as the embedded router reports them, in the real server's log:
Zenoh's own log routed into Python logging (chronos_py.security.zlog), bounded under a flood."""

from __future__ import annotations

import logging
import time

import pytest
import yaml
import zenoh

from chronos_py.security import apply_client_auth, generate_secrets
from chronos_py.security.secrets import Account
from chronos_py.security.zlog import FULL_EVENTS, SecurityEvents, parse_line
from chronos_py.wire import keys
from chronos_py.wire.zconfig import free_tcp_port
from deploy_helpers import client_config, start_server, stop_all

pytestmark = pytest.mark.integration

S = "seclog"


def test_parse_and_bound_events(caplog):
    """Lines as Zenoh 1.10 writes them: the ACL's listing of a new key is not a denial; a flood is
    logged FULL_EVENTS times in full, then summed up."""
    acl = "zenoh::net::routing::interceptor::access_control"
    who = "abc on Interface(lo)+Username(p1)+Transport(Tcp)+abc"
    line = f"\x1b[2m2026-01-01T00:00:00.000000Z\x1b[0m \x1b[35mTRACE\x1b[0m  rx-1 ThreadId(10) {acl}: {who} is unauthorized to Put (ingress) on chronos/s/hand/2\n"
    assert parse_line(line) == ("TRACE", "rx-1", acl, f"{who} is unauthorized to Put (ingress) on chronos/s/hand/2")
    assert parse_line("LISTENING tcp/127.0.0.1:1\n") is None
    t = [0.0]
    ev = SecurityEvents(logging.getLogger("test.sec"), summary_every_s=10.0, clock=lambda: t[0])
    caplog.set_level(logging.WARNING, "test.sec")
    assert ev.feed("TRACE", "rx-0", acl, "ACL (ingress): caching permissions for `chronos/s` ...")
    for action in ("Query (ingress)", "Put (ingress)", "Put (egress)"):     # the listing of chronos/s
        assert ev.feed("TRACE", "rx-0", acl, f"{who} is unauthorized to {action} on chronos/s")
    assert ev.counts["acl_denied"] == 0
    assert ev.feed("TRACE", "rx-0", acl, f"{who} is authorized to Put (ingress) on chronos/s/hand/1")
    for _ in range(100):
        ev.feed("TRACE", "rx-1", acl, f"{who} is unauthorized to Put (ingress) on chronos/s/hand/2")
    assert ev.counts["acl_denied"] == 100
    assert len(caplog.records) == FULL_EVENTS
    assert "ACL denied: p1 may not Put (ingress) on chronos/s/hand/2" in caplog.records[0].getMessage()
    t[0] = 11.0
    ev.feed("DEBUG", "acc-0", "zenoh_transport::unicast::establishment::accept",
            "UsrPwd extension - Recv OpenSyn. Invalid password. at usrpwd.rs:424.")
    msgs = [r.getMessage() for r in caplog.records]
    assert "authentication failed: the router refused a login (invalid password)" in msgs[-2]
    assert msgs[-1].startswith("acl_denied: 95 more for p1 Put (ingress) chronos/s/hand/2")
    assert ev.counts["auth_failed"] == 1


def test_real_server_logs_failed_logins_and_denials(tmp_path):
    secrets = generate_secrets([1, 2])
    sfile = tmp_path / "secrets.yaml"
    sfile.write_text(yaml.safe_dump(secrets.model_dump(mode="json", exclude_none=True)))
    sfile.chmod(0o600)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    server, listening = start_server(["--session", S, "--participants", "2", "--duration", "1", "--wait-timeout", "6",
                                      "--countdown", "0", "--secrets", str(sfile), "--listen", ep])
    try:
        assert listening == ep                       # stdout still carries the server's own lines
        for user, pw in (("p1", "not-the-password"), ("intruder", "whatever-123"), ("p2", "wrong-again")):
            with pytest.raises(zenoh.ZError):
                zenoh.open(apply_client_auth(client_config(ep), Account(user=user, password=pw)))
        with zenoh.open(apply_client_auth(client_config(ep), secrets.participants[1])) as c1:
            time.sleep(0.3)
            t0 = time.monotonic()
            for i in range(1000):                     # 1000 denied puts on participant 2's key
                c1.put(keys.hand(S, 2), b"{}")
            c1.put(keys.view(S, 1), b"forged view")
            time.sleep(max(0.0, 1.0 - (time.monotonic() - t0)) + 0.5)
        out, err = server.communicate(timeout=60)
    finally:
        stop_all([server])
    assert server.returncode == 0, err
    assert err.count("authentication failed: the router refused a login") == 3
    hand2 = f"ACL denied: p1 may not Put (ingress) on chronos/{S}/hand/2"
    assert FULL_EVENTS >= err.count(hand2) >= 1                       # bounded, not 1000 lines
    assert f"ACL denied: p1 may not Put (ingress) on chronos/{S}/view/1" in err
    import re
    m = re.search(r"security events: (\d+) failed login\(s\), (\d+) message\(s\) denied by the ACL", out)
    assert m and int(m.group(1)) == 3
    assert 900 <= int(m.group(2)) <= 1001            # puts are sent with congestion control "drop"
    assert "is authorized to" not in out + err                        # Zenoh's per-message lines dropped
    assert len(err.splitlines()) < 60
