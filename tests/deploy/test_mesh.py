"""Several sessions on one Zenoh router mesh, on Zenoh's own routing (network namespaces).

Three hosts: A (server namespace) and B are router hosts, C a participants' host linked to A.
Session 1's server embeds its router on A; session 2's server embeds its router on B and joins
A's with ``--connect`` (one mesh of two linked routers). Each session has five synthetic humans,
split over the two routers: some connect to A from C, some to B locally, so that every session's
traffic crosses the router link. A bystander with multicast scouting on, in peer mode, connects to
both routers and subscribes to everything (as a monitoring tool left in Zenoh's default mode
would).

With the sessions' own ids as key prefixes (the default), each recording holds exactly its own
five participants' samples (their instances; every sequence strictly increasing, so nothing was
delivered twice through the bystander's second path), and nothing is rejected in either session.
The same mesh with both sessions forced onto ``--session default`` mixes them (the control case:
rejections in the sessions, from the other one's participants).
"""

from __future__ import annotations

import random
import subprocess
import sys
import time

import pytest

from deploy_helpers import BIN, cli_env, read_recording
from netns import NetnsLab, _ip, unavailable_reason

pytestmark = [pytest.mark.integration, pytest.mark.slow]

PORT = 7447
TRIAL_S = 10
WAIT = ["--cfg", "connect/timeout_ms:30000",
        "--cfg", "connect/retry:{period_init_ms:100,period_max_ms:500,period_increase_factor:2}"]
SEEDS = {1: 11, 2: 22}
#: participants of each session on router A (from host C); the others connect to router B
ON_A = {1: [1, 2, 3], 2: [1, 2]}

BYSTANDER = """
import json, sys, time, zenoh
cfg = zenoh.Config()
cfg.insert_json5("mode", '"peer"')
cfg.insert_json5("connect/endpoints", json.dumps(sys.argv[1:]))
cfg.insert_json5("scouting/multicast/enabled", "true")
z = zenoh.open(cfg)
n = [0]
sub = z.declare_subscriber("chronos/**", lambda s: n.__setitem__(0, n[0] + 1))
sys.stdin.read()
print(n[0], flush=True)
z.close()
"""


def _instance(seed: int, pid: int) -> int:
    """The instance id chronos-synth gives ``pid`` with ``--seed seed``."""
    return random.Random(seed * 7919 + pid + 17).randrange(1, 2**53 - 1)


@pytest.fixture
def lab():
    reason = unavailable_reason()
    if reason:
        pytest.skip(reason)
    with NetnsLab(2) as lab:
        _ip("-n", lab.server_ns, "link", "set", "lo", "multicast", "on")
        yield lab


def _server(lab, ns: str, rec, extra) -> tuple[subprocess.Popen, str]:
    p = lab.popen(ns, [
        str(BIN / "chronos-server"), "--participants", "5", "--listen", f"tcp/0.0.0.0:{PORT}",
        "--duration", str(TRIAL_S), "--countdown", "1", "--wait-timeout", "60", "--record", str(rec),
        "--no-multicast-scouting", *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=cli_env())
    line = p.stdout.readline()
    while line and not line.startswith("LISTENING"):   # notes may come first
        line = p.stdout.readline()
    assert line.startswith("LISTENING"), line + p.stderr.read()
    return p, p.stdout.readline().split()[1]


def _run_mesh(lab, tmp_path, forced_session: str | None):
    a_on_b = f"tcp/{lab.server_addr(1)}:{PORT}"     # router A as host B sees it
    a_on_c = f"tcp/{lab.server_addr(2)}:{PORT}"     # router A as host C sees it
    host_b, host_c = lab.client_ns
    forced = ["--session", forced_session] if forced_session else []
    s1, sid1 = _server(lab, lab.server_ns, tmp_path / "s1", forced)
    s2, sid2 = _server(lab, host_b, tmp_path / "s2", [*forced, "--connect", a_on_b, *WAIT])
    sids = {1: sid1, 2: sid2}
    bystander = lab.popen(lab.server_ns, [sys.executable, "-c", BYSTANDER, f"tcp/127.0.0.1:{PORT}",
                                          f"tcp/{lab.client_addr(1)}:{PORT}"],
                          stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=cli_env())
    synths = []
    for k in (1, 2):
        on_a = ON_A[k]
        on_b = [p for p in range(1, 6) if p not in on_a]
        for ns, ep, pids in ((host_c, a_on_c, on_a), (host_b, f"tcp/127.0.0.1:{PORT}", on_b)):
            synths.append(lab.popen(ns, [
                str(BIN / "chronos-synth"), "--participants", ",".join(map(str, pids)),
                "--seed", str(SEEDS[k]), "--session", sids[k], "--connect", ep, "--no-multicast-scouting",
                *WAIT], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=cli_env()))
    outs = {}
    for k, p in ((1, s1), (2, s2)):
        outs[k] = p.communicate(timeout=TRIAL_S + 120)
        assert p.returncode == 0, outs[k]
    for p in synths:
        p.wait(timeout=30)
    seen_by_bystander = int(bystander.communicate("", timeout=10)[0].strip() or 0)
    recs = {k: read_recording(next((tmp_path / f"s{k}").glob("*.mcap"))) for k in (1, 2)}
    return recs, sids, seen_by_bystander


def test_two_sessions_on_one_mesh_stay_apart(lab, tmp_path):
    recs, sids, seen = _run_mesh(lab, tmp_path, None)
    assert sids[1] != sids[2]
    assert seen > 0   # the bystander was on the mesh and saw traffic
    for k, rec in recs.items():
        hands = [m.message for m in rec["/hand"]]
        assert {h["participant"] for h in hands} == {1, 2, 3, 4, 5}, k
        # only this session's participants (their instances), from both routers
        assert {h["instance"] for h in hands} == {_instance(SEEDS[k], p) for p in range(1, 6)}, k
        # nothing delivered twice (the bystander's second path), nothing refused
        for p in range(1, 6):
            seqs = [h["seq"] for h in hands if h["participant"] == p]
            assert all(b > a for a, b in zip(seqs, seqs[1:])), (k, p)
        assert [m.message["kind"] for m in rec.get("/rejected", [])] == [], k
        assert [m.message["state"] for m in rec["/control"]][-1] == "end"


def test_the_same_mesh_under_one_shared_prefix_mixes_the_sessions(lab, tmp_path):
    """The control case: the old shared default prefix on the same mesh."""
    recs, _, _ = _run_mesh(lab, tmp_path, "default")
    kinds = [m.message["kind"] for k in (1, 2) for m in recs[k].get("/rejected", [])]
    foreign = {k: {m.message["instance"] for m in recs[k]["/hand"]} -
               {_instance(SEEDS[k], p) for p in range(1, 6)} for k in (1, 2)}
    assert "duplicate_participant" in kinds or any(foreign.values()), (kinds, foreign)
