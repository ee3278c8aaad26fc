"""Two sessions side by side on one machine: the path that mixed them, and that it is closed.

Everything runs in a network namespace of its own whose loopback carries multicast, so that
Zenoh's multicast scouting works there as on a lab network, and cannot reach any other test run.

The path (reproduced by :func:`test_old_defaults_mix_two_sessions_through_a_scouting_peer`): two
servers, each with its embedded router on its own port, both under the shared prefix
``chronos/default/`` and with multicast scouting on. Two routers do not link by scouting (Zenoh's
routers do not autoconnect to routers), and a *client*-mode participant with an endpoint does not
scout. But a participant process in *peer* mode with scouting on (``-m peer``; and Zenoh's own
default mode is peer) connects to every router that answers its scout: its hand samples reach
both servers. The other session's server, whose own participant 5 holds the number, rejects
them as ``duplicate_participant`` and answers ``taken`` on ``chronos/default/status/5``, which
its rightful participant 5 receives too. The same happens on one shared router (a second server
joining the first with ``--connect``; tests/deploy/test_mesh.py), scouting or not.

Closed by :func:`test_new_defaults_keep_two_sessions_apart`: each session's key prefix is its own
generated id, so the other server never subscribes to the stray samples, and scouting is off
unless asked for. A client not told the id joins the one live session on its router, and
refuses, listing them, when several are live there
(:func:`test_a_client_that_sees_two_sessions_lists_them_and_asks`).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from deploy_helpers import BIN, cli_env, read_recording
from netns import NetnsLab, _ip, unavailable_reason

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SCOUT = ["--cfg", "scouting/multicast/enabled:true"]
WAIT = ["--cfg", "connect/timeout_ms:30000",
        "--cfg", "connect/retry:{period_init_ms:100,period_max_ms:500,period_increase_factor:2}"]
PORT_A, PORT_B = 17447, 17448
TRIAL_S = 8

#: an observer on one router: prints every status/5 message it receives, and at the end the
#: number of participant-5 hand samples that reached this router per session prefix
OBSERVER = """
import collections, json, sys, zenoh
cfg = zenoh.Config()
cfg.insert_json5("mode", '"client"')
cfg.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
cfg.insert_json5("scouting/multicast/enabled", "false")
z = zenoh.open(cfg)
hands = collections.Counter()
sub = z.declare_subscriber("chronos/*/status/5", lambda s: print(s.payload.to_string(), flush=True))
sub2 = z.declare_subscriber("chronos/*/hand/5", lambda s: hands.update([str(s.key_expr).split("/")[1]]))
sys.stdin.read()
print(json.dumps({"hands": dict(hands)}), flush=True)
z.close()
"""


@pytest.fixture
def ns():
    reason = unavailable_reason()
    if reason:
        pytest.skip(reason)
    with NetnsLab(1) as lab:
        # multicast on the namespace's loopback: scouting works inside it, and only inside it
        _ip("-n", lab.server_ns, "link", "set", "lo", "multicast", "on")
        _ip("-n", lab.server_ns, "route", "add", "224.0.0.0/4", "dev", "lo")
        yield lab


def _server(lab, port: int, rec: Path, extra: list[str]) -> tuple[subprocess.Popen, str]:
    """A free session of participant 5 alone; returns (process, its session id)."""
    p = lab.popen(lab.server_ns, [
        str(BIN / "chronos-server"), "--participants", "5-5", "--listen", f"tcp/127.0.0.1:{port}",
        "--duration", str(TRIAL_S), "--countdown", "0.5", "--wait-timeout", "30", "--record", str(rec),
        *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=cli_env())
    line = p.stdout.readline()
    while line and not line.startswith("LISTENING"):   # notes may come first
        line = p.stdout.readline()
    assert line.startswith("LISTENING"), line + p.stderr.read()
    line = p.stdout.readline()
    assert line.startswith("SESSION "), line
    return p, line.split()[1]


def _synth(lab, port: int, seed: int, extra: list[str], **kw) -> subprocess.Popen:
    kw.setdefault("stdout", subprocess.DEVNULL)
    kw.setdefault("stderr", subprocess.PIPE)
    return lab.popen(lab.server_ns, [
        str(BIN / "chronos-synth"), "--participants", "5-5", "--seed", str(seed),
        "--connect", f"tcp/127.0.0.1:{port}", *WAIT, *extra], text=True, env=cli_env(), **kw)


def _instance(seed: int, pid: int = 5) -> int:
    """The instance id chronos-synth gives participant ``pid`` with ``--seed seed``."""
    import random
    return random.Random(seed * 7919 + pid + 17).randrange(1, 2**53 - 1)


def _run_pair(lab, tmp: Path, server_extra, b5_extra, intruder_extra):
    """Servers A and B; B's own participant 5 (client mode, seed 1), then the intruder: a
    participant 5 of session A in peer mode with scouting on (seed 9). Returns the recordings,
    the status/5 messages seen on B's router, and the processes' outputs."""
    a, sid_a = _server(lab, PORT_A, tmp / "a", server_extra)
    b, sid_b = _server(lab, PORT_B, tmp / "b", server_extra)
    obs = lab.popen(lab.server_ns, [sys.executable, "-c", OBSERVER, f"tcp/127.0.0.1:{PORT_B}"],
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=cli_env())
    b5 = _synth(lab, PORT_B, 1, b5_extra)
    time.sleep(2.0)   # B's participant 5 holds the number first
    intruder = _synth(lab, PORT_A, 9, ["-m", "peer", *SCOUT, *intruder_extra(sid_a)])
    out = {}
    for name, p in (("a", a), ("b", b)):
        out[name] = p.communicate(timeout=TRIAL_S + 60)
        assert p.returncode == 0, out[name]
    for p in (b5, intruder):
        p.wait(timeout=20)
    lines = [json.loads(line) for line in obs.communicate("", timeout=10)[0].splitlines() if line.strip()]
    recs = {k: read_recording(next((tmp / k).glob("*.mcap"))) for k in ("a", "b")}
    status = [m for m in lines if "status" in m]
    hands_on_b = next(m["hands"] for m in lines if "hands" in m)
    return recs, status, hands_on_b, (sid_a, sid_b)


def _rejected(rec) -> list[str]:
    return [m.message["kind"] for m in rec.get("/rejected", [])]


def _hand_instances(rec) -> set[int]:
    return {m.message["instance"] for m in rec.get("/hand", [])}


def test_old_defaults_mix_two_sessions_through_a_scouting_peer(ns, tmp_path):
    """The report, reproduced: both sessions under chronos/default/, scouting on everywhere."""
    old = ["--session", "default", *SCOUT]
    recs, status, _, _ = _run_pair(ns, tmp_path, old, old, lambda _sid: ["--session", "default"])
    intruder, rightful = _instance(9), _instance(1)
    # session A's participant 5 reached B's server, which rejected it as a duplicate ...
    assert "duplicate_participant" in _rejected(recs["b"]), _rejected(recs["b"])
    # ... and told "taken" on the key B's rightful participant 5 listens to
    taken = [s for s in status if s["status"] == "taken"]
    assert taken and {s["instance"] for s in taken} == {intruder}, status
    # B recorded only its own participant's samples (the stray ones were refused), A the intruder's
    assert _hand_instances(recs["b"]) == {rightful}
    assert _hand_instances(recs["a"]) == {intruder}


def test_new_defaults_keep_two_sessions_apart(ns, tmp_path):
    """Own ids as prefixes: the same scouting peer (the servers' routers answer its scouts, as
    before) still reaches B's router, and changes nothing for session B."""
    seen = {}

    def intruder_extra(sid_a):
        seen["a"] = sid_a
        return ["--session", sid_a]   # its own session, as the experimenter would give it

    recs, status, hands_on_b, (sid_a, sid_b) = _run_pair(ns, tmp_path, SCOUT, [], intruder_extra)
    assert sid_a != sid_b and seen["a"] == sid_a
    assert hands_on_b.get(sid_a, 0) > 0 and hands_on_b.get(sid_b, 0) > 0   # the path is there
    assert _rejected(recs["a"]) == [] and _rejected(recs["b"]) == []
    assert all(s["status"] == "accepted" for s in status) and status, status
    assert _hand_instances(recs["b"]) == {_instance(1)}
    assert _hand_instances(recs["a"]) == {_instance(9)}
    # the recording's session id is the printed one, and the key prefix
    from chronos_py.recording.reader import RecordingReader
    for k, sid in (("a", sid_a), ("b", sid_b)):
        assert RecordingReader(next((tmp_path / k).glob("*.mcap"))).session_id == sid


def test_a_client_that_sees_two_sessions_lists_them_and_asks(tmp_path):
    """Two sessions on one router (B joins A's router with --connect): a participant not told
    the id lists both and stops; told it, it joins that one. Loopback, scouting off."""
    from chronos_py.wire.zconfig import free_tcp_port

    port = free_tcp_port()
    env = cli_env()

    def server(extra):
        p = subprocess.Popen([str(BIN / "chronos-server"), "--participants", "5-5", "--duration", "30",
                              "--wait-timeout", "30", *extra], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
        first, second = p.stdout.readline(), p.stdout.readline()
        assert second.startswith("SESSION "), first + second + p.stderr.read()
        return p, second.split()[1]

    a, sid_a = server(["--listen", f"tcp/127.0.0.1:{port}"])
    b = None
    try:
        b, sid_b = server(["--connect", f"tcp/127.0.0.1:{port}", *WAIT])
        synth = [str(BIN / "chronos-synth"), "--participants", "5-5", "--connect", f"tcp/127.0.0.1:{port}",
                 *WAIT, "-v", "--duration", "2"]
        both = subprocess.run(synth, capture_output=True, text=True, env=env, timeout=60)
        assert both.returncode == 2, both.stderr
        assert sid_a in both.stderr and sid_b in both.stderr and "--session" in both.stderr
        one = subprocess.run([*synth, "--session", sid_b], capture_output=True, text=True, env=env, timeout=60)
        assert one.returncode == 0, one.stderr
        assert "received 0 views" not in one.stderr, one.stderr
    finally:
        for p in (a, b):
            if p is not None:
                p.kill()
                p.wait(timeout=10)
