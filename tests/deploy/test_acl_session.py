"""A whole authenticated session through the real CLIs: the ACL covers everything the server and
the synthetic humans use, and a participant who tries to impersonate others is stopped.

The accounts come from one secrets file: ``chronos-server --secrets FILE`` (usrpwd + ACL on the
embedded router) and ``chronos-synth --participants K-K --secrets FILE`` (picks participant K's
own account). Participants 1 and 2 are synthetic humans with their own accounts; participant 3 is played by this test with p3's
account: it publishes its own hand samples, and also forged samples for participant 1, a forged
view for participant 2 and a forged "end" control event. An observer logged in as p2 watches
p2's view.
"""

from __future__ import annotations

import json
import subprocess
import threading
import time

import pytest
import yaml
import zenoh

from chronos_py.security import apply_client_auth, generate_secrets
from chronos_py.wire import keys
from chronos_py.wire.codec import encode
from chronos_py.wire.messages import BallSlot, ControlEvent, HandSample, View
from chronos_py.wire.zconfig import free_tcp_port
from deploy_helpers import BIN, Collector, client_config, read_recording, start_server, start_synth, stop_all

pytestmark = pytest.mark.integration

S = keys.DEFAULT_SESSION
FORGED_INSTANCE = 424242


def test_authenticated_session_and_impersonation_denied(tmp_path):
    secrets = generate_secrets([1, 2, 3], multi_user=None)
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    rec_dir = tmp_path / "rec"
    procs = []
    secrets_file = tmp_path / "secrets.yaml"
    secrets_file.write_text(yaml.safe_dump(secrets.model_dump(mode="json")))
    secrets_file.chmod(0o600)
    try:
        server, _ = start_server(["--session", S, "--participants", "3", "--avatar", "naive", "--countdown", "1",
                                  "--duration", "6", "--wait-timeout", "30", "--record", str(rec_dir),
                                  "--secrets", str(secrets_file), "--listen", ep, "--no-multicast-scouting"])
        procs.append(server)
        time.sleep(0.5)
        synths = {k: start_synth(k, ep, ["--secrets", str(secrets_file)]) for k in (1, 2)}
        procs += list(synths.values())
        watch = Collector()
        stop = threading.Event()
        with zenoh.open(apply_client_auth(client_config(ep, 30000), secrets.participants[3])) as p3, \
                zenoh.open(apply_client_auth(client_config(ep, 30000), secrets.participants[2])) as obs:
            obs.declare_subscriber(keys.view(S, 2), watch)
            token = p3.liveliness().declare_token(keys.presence(S, 3))

            def play():
                seq = 0
                while not stop.is_set():
                    now = time.monotonic_ns()
                    p3.put(keys.hand(S, 3), encode(HandSample(participant=3, seq=seq, client_time_ns=now,
                                                              x=0.5, device="other", instance=7)))
                    if seq % 10 == 5:     # impersonation attempts, 4 per second
                        p3.put(keys.hand(S, 1), encode(HandSample(
                            participant=1, seq=10**6 + seq, client_time_ns=now, x=4.9,
                            instance=FORGED_INSTANCE)))
                        p3.put(keys.view(S, 2), encode(View(
                            participant=2, tick=999_999, server_time_ns=now, state="trial",
                            balls=[BallSlot(slot=1, x=-4.9)])))
                        p3.put(keys.control(S), encode(ControlEvent(state="end", server_time_ns=now,
                                                                    message="forged")))
                    seq += 1
                    stop.wait(0.025)

            t = threading.Thread(target=play, daemon=True)
            t.start()
            out, err = server.communicate(timeout=60)
            stop.set()
            t.join(5)
            token.undeclare()
        assert server.returncode == 0, err
        assert "access control on" in err and "UNAUTHENTICATED" not in err
        for p in synths.values():
            assert p.wait(timeout=20) == 0           # they ended on the REAL end event
    finally:
        stop_all(procs)
    rec = read_recording(next(rec_dir.glob("*.mcap")))
    hands: dict[int, list[dict]] = {}
    for m in rec["/hand"]:
        hands.setdefault(m.message["participant"], []).append(m.message)
    # the authenticated session works: all three play, views go out, clocks are probed
    assert sorted(hands) == [1, 2, 3]
    trial_s = 6.0
    for pid in (1, 2, 3):
        assert len(hands[pid]) > 0.8 * 40 * trial_s, (pid, len(hands[pid]))
    assert {m.message["participant"] for m in rec["/latency"]} >= {1, 2}   # (p3 here answers no pings)
    # ... and nothing forged got through the router
    assert all(h["instance"] != FORGED_INSTANCE and h["seq"] < 10**6 for h in hands[1])
    assert not [m for m in rec.get("/rejected", []) if str(FORGED_INSTANCE) in m.message["payload"]]
    states = [m.message["state"] for m in rec["/control"]]
    assert states.count("end") == 1 and states[-1] == "end"
    views = [json.loads(p) for p in watch.payloads()]
    assert len(views) > 0.8 * 40 * trial_s
    assert all(v["tick"] != 999_999 for v in views)


def _server_run(args: list[str], env: dict | None = None) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([str(BIN / "chronos-server"), "--participants", "1", "--countdown", "0",
                           "--duration", "0.2", "--wait-timeout", "0.2", "--listen", "tcp/127.0.0.1:0",
                           "--no-multicast-scouting", *args], capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, **(env or {})))


def test_server_cli_security_modes(tmp_path):
    # unauthenticated: runs, and says so loudly before anything else
    r = _server_run([], env={"CHRONOS_SECRETS": ""})
    assert r.returncode == 0, r.stderr
    assert r.stderr.lstrip().startswith("#####") and "UNAUTHENTICATED MODE" in r.stderr
    # secrets on the command line are refused
    r = _server_run(["--cfg", 'transport/auth/usrpwd/password:"hunter22"'])
    assert r.returncode == 2 and "not accepted on the command line" in r.stderr
    assert "LISTENING" not in r.stdout
    # a bad secrets file: one line naming the file, the field and the reason, before listening
    bad = tmp_path / "bad.yaml"
    bad.write_text("participants:\n  1: {user: p1, password: short}\n")
    r = _server_run(["--secrets", str(bad)])
    assert r.returncode == 2 and str(bad) in r.stderr and "participants.1.password" in r.stderr
    assert "LISTENING" not in r.stdout
    # $CHRONOS_SECRETS selects the file
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(generate_secrets([1]).model_dump(mode="json")))
    good.chmod(0o600)
    r = _server_run([], env={"CHRONOS_SECRETS": str(good)})
    assert r.returncode == 0 and "access control on" in r.stderr and "UNAUTHENTICATED" not in r.stderr


@pytest.mark.parametrize("account", ["own", "another participant's"])
def test_participant_client_logs_in_with_its_own_account_only(tmp_path, account):
    """The real GUI client (offscreen) as participant 3 with p3's account plays a whole session
    through the ACL; with p2's account it may connect, but nothing it sends as participant 3
    (hand samples, presence) gets through."""
    import os

    secrets = generate_secrets([1, 2, 3], multi_user="synth")    # the server's synthetic humans 1-2
    full = tmp_path / "secrets.yaml"
    full.write_text(yaml.safe_dump(secrets.model_dump(mode="json")))
    full.chmod(0o600)
    own = tmp_path / "client.yaml"
    acc = secrets.participants[3 if account == "own" else 2]
    own.write_text(yaml.safe_dump({"user": acc.user, "password": acc.password}))
    own.chmod(0o600)
    rec_dir = tmp_path / "rec"
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    procs = []
    try:
        server, _ = start_server(["--participants", "3", "--synthetic", "1-2", "--countdown", "1",
                                  "--duration", "4", "--wait-timeout", "6", "--record", str(rec_dir),
                                  "--secrets", str(full), "--listen", ep, "--no-multicast-scouting"])
        procs.append(server)
        env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
        client = subprocess.Popen([str(BIN / "chronos-client"), "--participant", "3", "--connect", ep,
                                   "--no-multicast-scouting", "--secrets", str(own), "--input", "keyboard",
                                   "--max-seconds", "25" if account == "own" else "12"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, env=env, start_new_session=True)
        procs.append(client)
        out, err = server.communicate(timeout=60)
        assert server.returncode == 0, err
        c_out, c_err = client.communicate(timeout=40)
    finally:
        stop_all(procs)
    rec = read_recording(next(rec_dir.glob("*.mcap")))
    hand_pids = {m.message["participant"] for m in rec["/hand"]}
    present = {m.message["participant"] for m in rec["/presence"] if m.message["present"]}
    if account == "own":
        assert client.returncode == 0, c_err
        assert hand_pids == {1, 2, 3} and present == {1, 2, 3}
        assert 3 in {m.message["participant"] for m in rec["/latency"]}
        assert [m.message["status"] for m in rec["/admission"] if m.message["participant"] == 3][0] == "accepted"
    else:
        assert hand_pids == {1, 2} and present == {1, 2}      # the impostor never got in


def test_secured_clients_find_the_session_without_its_id(tmp_path):
    """chronos-server --secrets with a generated session id: chronos-synth with each participant's
    own account and no --session finds the session through the ACL and plays it."""
    secrets = generate_secrets([1, 2], multi_user=None)
    sfile = tmp_path / "secrets.yaml"
    sfile.write_text(yaml.safe_dump(secrets.model_dump(mode="json")))
    sfile.chmod(0o600)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    rec_dir = tmp_path / "rec"
    procs = []
    try:
        server, _ = start_server(["--participants", "2", "--countdown", "0", "--duration", "2",
                                  "--wait-timeout", "20", "--record", str(rec_dir), "--secrets", str(sfile),
                                  "--listen", ep, "--no-multicast-scouting"])
        procs.append(server)
        synths = [subprocess.Popen([str(BIN / "chronos-synth"), "--participants", f"{k}-{k}", "--connect", ep,
                                    "--secrets", str(sfile), "--no-multicast-scouting", "--duration", "20"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k in (1, 2)]
        procs += synths
        out, err = server.communicate(timeout=60)
        results = [p.communicate(timeout=30) for p in synths]
    finally:
        stop_all(procs)
    assert server.returncode == 0 and "access control on" in err, err
    for p, (_, s_err) in zip(synths, results):
        assert p.returncode == 0, s_err
    rec = read_recording(next(rec_dir.glob("*.mcap")))
    assert {m.message["participant"] for m in rec["/hand"]} == {1, 2}
    assert {m.message["participant"] for m in rec["/admission"] if m.message["status"] == "accepted"} == {1, 2}
