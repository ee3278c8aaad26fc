"""The maximum message size over real Zenoh on loopback: an oversized put on a participant's own
hand key is dropped by the server's Zenoh transport before reassembly and never reaches the
coordinator's handlers (no rejection counted, nothing recorded); the session goes on. The
participant here is a process of the same host with Zenoh's shared memory on (its default), the
way a payload could otherwise pass the limit as a shared-memory reference."""

from __future__ import annotations

import threading
import time
from collections import defaultdict

import pytest
import zenoh

from chronos_py.server import Coordinator
from chronos_py.wire import HandSample, encode, keys
from chronos_py.wire.zconfig import MAX_MESSAGE_SIZE, free_tcp_port, make_config

pytestmark = pytest.mark.integration

S, PID = "msz", 1


class ListSink:
    def __init__(self):
        self.by_topic = defaultdict(list)
        self.lock = threading.Lock()

    def __call__(self, topic, msg, t):
        with self.lock:
            self.by_topic[topic].append(msg)


def wait_for(cond, timeout=5.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not cond():
        time.sleep(0.02)
    return cond()


def oversized(n: int) -> bytes:
    """A HandSample-shaped payload of n bytes (valid JSON; too long a device name)."""
    head = b'{"v":1,"participant":1,"seq":999999,"client_time_ns":1,"x":0.0,"device":"'
    return head + b"a" * (n - len(head) - 2) + b'"}'


def test_oversized_put_never_reaches_the_handlers_and_the_session_goes_on():
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    sink = ListSink()
    # the server with the chronos defaults; the participant with Zenoh's shared memory on
    intruder = make_config("client", connect=[ep], entries=["transport/shared_memory/enabled:true"])
    with Coordinator(session=S, zenoh_config=make_config("router", [ep]), sink=sink, roster={PID}) as coord, \
            zenoh.open(intruder) as z:
        views = []
        sub = z.declare_subscriber(keys.view(S, PID), lambda s: views.append(len(s.payload.to_bytes())))
        token = z.liveliness().declare_token(keys.presence(S, PID))
        pub = z.declare_publisher(keys.hand(S, PID))
        seq = 0

        def send(n):
            nonlocal seq
            for _ in range(n):
                pub.put(encode(HandSample(participant=PID, seq=seq, client_time_ns=time.monotonic_ns(),
                                          x=0.5, device="file", instance=77)))
                seq += 1
                time.sleep(0.025)

        assert wait_for(lambda: coord.present() == {PID})
        time.sleep(1.0)  # long enough for shared memory to be set up, were it allowed
        send(10)
        assert wait_for(lambda: coord.stats()["accepted"] == 10)
        # below the limit, garbage reaches the handler and is rejected there (counted, recorded)
        pub.put(b"{" * (MAX_MESSAGE_SIZE // 2))
        assert wait_for(lambda: coord.stats()["rejected"].get("malformed_json") == 1)
        # above it: dropped by the transport, whatever its size
        for n in (MAX_MESSAGE_SIZE + 4096, 1 << 20, 32 << 20):
            pub.put(oversized(n))
        send(10)  # behind the oversized ones, on the same link
        assert wait_for(lambda: coord.stats()["accepted"] == 20)
        time.sleep(0.5)
        st = coord.stats()
        assert st["rejected"] == {"malformed_json": 1}, st["rejected"]
        assert st.get("ingest_errors", 0) == 0
        with sink.lock:
            assert len(sink.by_topic["/rejected"]) == 1
            assert [m.seq for m in sink.by_topic["/hand"]] == list(range(20))
        n_views = len(views)
        assert n_views > 0 and wait_for(lambda: len(views) > n_views + 10)  # views keep coming
        token.undeclare()
        sub.undeclare()


def test_the_limit_is_configurable():
    """A router with a larger limit lets a message between the two sizes through."""
    got = {}
    for limit in (None, 256 * 1024):
        ep = f"tcp/127.0.0.1:{free_tcp_port()}"
        seen = []
        with zenoh.open(make_config("router", [ep], max_message_size=limit)) as r, \
                zenoh.open(make_config("client", connect=[ep])) as c:
            sub = r.declare_subscriber("chronos/msz/**", lambda s: seen.append(len(s.payload.to_bytes())))
            time.sleep(0.3)
            c.put("chronos/msz/x", b"x" * (128 * 1024))
            c.put("chronos/msz/x", b"y" * 10)
            assert wait_for(lambda: 10 in seen)
            got[limit] = sorted(seen)
            sub.undeclare()
    assert got == {None: [10], 256 * 1024: [10, 128 * 1024]}
