"""A WebSocket client that never reads, while a real coordinator runs a trial over real Zenoh on
loopback: the tick is not held by it, the other console keeps its pushes, the hung one is dropped."""

from __future__ import annotations

import base64
import json
import math
import os
import socket
import sys
import threading
import time
from pathlib import Path

import pytest
from console_helpers import participant
from websockets.sync.client import connect

sys.path.insert(0, str(Path(__file__).parents[1] / "server"))
from server_helpers import ScriptedClient, router_config, run_clients, wait_for  # noqa: E402

from chronos_py.console import ConsoleServer  # noqa: E402
from chronos_py.server import Coordinator, TrialSpec  # noqa: E402
from chronos_py.server.snapshot import CoordinatorSnapshot  # noqa: E402
from chronos_py.wire.zconfig import free_tcp_port  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("realtime")]  # counts missed deadlines


def hung_websocket(port: int, token: str) -> socket.socket:
    """Open a WebSocket (handshake sent) with a tiny receive buffer, then never read."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    s.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET /ws?token={token} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    return s


def big_snapshot(coord) -> CoordinatorSnapshot:
    """The coordinator's own snapshot when it publishes one, else 200 participants' worth of rows
    (large frames fill the hung client's buffers fast)."""
    real = getattr(coord, "latest_snapshot", None)
    if real is not None:
        return real
    return CoordinatorSnapshot(t_ns=coord.now_ns(), session="t", state="trial", trial_index=0, tick=coord.tick,
                               missed_deadlines=0, r_net=0.5, r_tot=0.5,
                               r_history=tuple((coord.now_ns(), 0.5, 0.5) for _ in range(120)),
                               participants=tuple(participant(p) for p in range(1, 201)))


def test_a_hung_websocket_client_delays_no_tick():
    zport = free_tcp_port()
    # realtime: the tick thread runs SCHED_FIFO as with `chronos-server --realtime`, so that the other
    # test workers sharing the cores cannot take its deadlines; the console thread stays normal
    with Coordinator(session="t", zenoh_config=router_config(zport), roster={1, 2, 3, 4, 5},
                     realtime=True) as coord:
        clients = [ScriptedClient(zport, p) for p in (1, 2, 3, 4, 5)]
        try:
            for c in clients:
                c.join()
            assert wait_for(lambda: coord.present() == {1, 2, 3, 4, 5})
            coord.apply_trial(TrialSpec(participants=(1, 2, 3, 4, 5), graph="ring", slot_seed=1, trial_index=0))
            coord.set_state("trial", 0, coord.now_ns() + 60 * 10**9)
            stop = threading.Event()
            sender = threading.Thread(target=run_clients, args=(clients, 30.0, lambda p, t: 3 * math.cos(4 * t + p)),
                                      kwargs={"stop": stop}, daemon=True)
            sender.start()
            with ConsoleServer(snapshot=lambda: big_snapshot(coord), now_ns=coord.now_ns, port=0,
                               ping_s=1.0, send_timeout_s=2.0) as console:
                time.sleep(1.0)  # warm-up
                missed0 = coord.stats()["missed_deadlines"]
                ticks0 = coord.tick
                hung = hung_websocket(console.port, console.token)
                got = []
                with connect(f"ws://127.0.0.1:{console.port}/ws?token={console.token}",
                             open_timeout=5, max_size=2**24) as good:
                    assert wait_for(lambda: len(console.hub.clients) == 2, timeout=5)
                    t0 = time.monotonic()
                    while time.monotonic() - t0 < 6.0:
                        got.append(json.loads(good.recv(timeout=2)))
                    rate = len(got) / (time.monotonic() - t0)
                    # the hung client was dropped (keepalive unanswered or a send that never completed)
                    assert wait_for(lambda: len(console.hub.clients) == 1, timeout=5)
                missed = coord.stats()["missed_deadlines"] - missed0
                ticks = coord.tick - ticks0
            stop.set()
            sender.join(5)
            hung.close()
        finally:
            for c in clients:
                c.close()
    assert ticks >= 6.0 * 40 * 0.9, ticks
    # A tick that waited on the hung client would miss a run of deadlines as long as the console's
    # 2 s send timeout (80 of them); the few allowed here are the shared machine's scheduling (a
    # deadline is missed when a tick starts a whole period late).
    assert missed <= 3, f"{missed} missed deadlines in {ticks} ticks with a hung console"
    assert rate >= 4.0, rate
    assert len(got[-1]["participants"]) in (5, 200)
