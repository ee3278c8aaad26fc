"""What benchmarks/bench_latency.py relies on, over real Zenoh on loopback: a session opened with
the project's router configuration stamps every message it routes on reception - a client's
publication and its own puts alike - with its realtime clock, so that the stamp lies between the
sender's clock read before the put and the receiver's after it."""

import threading
import time

import pytest
import zenoh

from chronos_py.wire.zconfig import free_tcp_port, make_config

pytestmark = pytest.mark.integration


def test_the_router_stamps_what_it_routes_between_send_and_receipt():
    port = free_tcp_port()
    router = zenoh.open(make_config("router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False))
    a = zenoh.open(make_config("client", [], [f"tcp/127.0.0.1:{port}"], multicast_scouting=False))
    b = zenoh.open(make_config("client", [], [f"tcp/127.0.0.1:{port}"], multicast_scouting=False))
    got, lock = [], threading.Lock()

    def on(where):
        def cb(sample):
            t = time.time_ns()
            stamp = None if sample.timestamp is None else sample.timestamp.get_time_as_ntp64().as_nanos()
            with lock:
                got.append((where, sample.payload.to_bytes().decode(), stamp, t))
        return cb

    subs = [router.declare_subscriber("t/**", on("router")), b.declare_subscriber("t/**", on("b"))]
    try:
        time.sleep(1.0)  # the subscriptions reach the router
        sent = {}
        for i in range(5):
            for name, session in (("client", a), ("own", router)):
                key = f"t/{name}/{i}"
                sent[key] = time.time_ns()
                session.put(key, key)
            time.sleep(0.02)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and len({(w, k) for w, k, _, _ in got}) < 20:
            time.sleep(0.02)
    finally:
        for s in subs:
            s.undeclare()
        for s in (a, b, router):
            s.close()
    seen = {(w, k): (stamp, t) for w, k, stamp, t in got}
    for i in range(5):
        # a client's message and the router's own put, each as the router's own subscriber and
        # as the other client receive it
        for where, key in (("router", f"t/client/{i}"), ("b", f"t/client/{i}"),
                           ("router", f"t/own/{i}"), ("b", f"t/own/{i}")):
            stamp, t_recv = seen[(where, key)]
            assert stamp is not None, (where, key)
            assert sent[key] - 1_000_000 <= stamp <= t_recv + 1_000_000, (where, key, sent[key], stamp, t_recv)
