"""The maximum message size over real Zenoh on loopback: an oversized put on a participant's own
hand key is dropped by the server's Zenoh transport before reassembly and never reaches the
coordinator's handlers (no rejection counted, nothing recorded); the session goes on.

The participant here has Zenoh's shared memory off, as every participant on another computer
(shared memory only works within one host). A process on the server's own host with shared
memory on passes a payload above 3 KB as a reference the transport limit does not see: the
second test pins what happens then (the codec's own size check refuses it, counted)."""

from __future__ import annotations

import threading
import time
from collections import defaultdict

import pytest
import zenoh

from chronos_py.server import Coordinator
from chronos_py.wire import HandSample, encode, keys
from chronos_py.wire.codec import MAX_PAYLOAD_BYTES
from chronos_py.wire.zconfig import MAX_MESSAGE_SIZE, free_tcp_port, make_config

pytestmark = pytest.mark.integration

S, PID = "msz", 1
SHM_OFF = "transport/shared_memory/enabled:false"
SHM_ON = "transport/shared_memory/enabled:true"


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


class Participant:
    """A raw participant on its own hand key: presence token, hand publisher, view counter."""

    def __init__(self, z: zenoh.Session):
        self.views = []
        self.sub = z.declare_subscriber(keys.view(S, PID), lambda s: self.views.append(1))
        self.token = z.liveliness().declare_token(keys.presence(S, PID))
        self.pub = z.declare_publisher(keys.hand(S, PID))
        self.seq = 0

    def send(self, n: int) -> None:
        for _ in range(n):
            self.pub.put(encode(HandSample(participant=PID, seq=self.seq, client_time_ns=time.monotonic_ns(),
                                           x=0.5, device="file", instance=77)))
            self.seq += 1
            time.sleep(0.025)

    def close(self) -> None:
        self.token.undeclare()
        self.sub.undeclare()


def run(participant_entries: list[str], payloads: tuple[bytes, ...]):
    """Join, send 10 samples, put ``payloads``, send until 10 more are accepted; returns the
    coordinator's stats, the recorded /hand seqs and /rejected records, and views seen after."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    sink = ListSink()
    with Coordinator(session=S, zenoh_config=make_config("router", [ep]), sink=sink, roster={PID}) as coord, \
            zenoh.open(make_config("client", connect=[ep], entries=participant_entries)) as z:
        p = Participant(z)
        try:
            assert wait_for(lambda: coord.present() == {PID}, timeout=20)
            time.sleep(1.0)  # long enough for shared memory to be set up where it is on
            p.send(10)
            assert wait_for(lambda: coord.stats()["accepted"] == 10, timeout=20), coord.stats()
            for b in payloads:
                p.pub.put(b)
            # then samples on the same link until 10 more are accepted: while the oversized ones'
            # fragments drain from the participant's queue its publisher drops what it cannot queue
            # (congestion control DROP, the hand samples' policy), which on a loaded machine can be
            # the first few behind them
            t_end = time.monotonic() + 60
            while coord.stats()["accepted"] < 20 and time.monotonic() < t_end:
                p.send(1)
            assert wait_for(lambda: coord.stats()["accepted"] >= 20, timeout=5), coord.stats()
            time.sleep(0.5)
            n_views = len(p.views)
            assert wait_for(lambda: len(p.views) > n_views + 10, timeout=20)  # views keep coming
            with sink.lock:
                seqs = [m.seq for m in sink.by_topic["/hand"]]
            # everything before the oversized puts, then only increasing seqs of samples sent
            assert seqs[:10] == list(range(10)) and len(seqs) >= 20, seqs
            assert all(a < b for a, b in zip(seqs, seqs[1:])) and seqs[-1] < p.seq, seqs
            with sink.lock:
                return (coord.stats(), seqs,
                        [(m.kind, len(m.payload)) for m in sink.by_topic["/rejected"]])
        finally:
            p.close()


def test_oversized_put_never_reaches_the_handlers_and_the_session_goes_on():
    # just over the limit, 16 and 64 times it
    stats, seqs, rejected = run([SHM_OFF], tuple(oversized(n) for n in (MAX_MESSAGE_SIZE + 4096, 1 << 20, 4 << 20)))
    assert stats["rejected"] == {} and rejected == []
    assert stats.get("ingest_errors", 0) == 0
    assert seqs[:10] == list(range(10))


def test_below_the_limit_garbage_reaches_the_handler_and_is_refused():
    """The counting path above is live: a payload under the limit is seen and rejected."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with Coordinator(session=S, zenoh_config=make_config("router", [ep]), sink=ListSink(), roster={PID}) as coord, \
            zenoh.open(make_config("client", connect=[ep], entries=[SHM_OFF])) as z:
        p = Participant(z)
        try:
            assert wait_for(lambda: coord.present() == {PID})
            p.pub.put(b"{" * (MAX_MESSAGE_SIZE // 2))
            assert wait_for(lambda: coord.stats()["rejected"] == {"malformed_json": 1})
        finally:
            p.close()


def test_same_host_shared_memory_passes_the_transport_but_not_the_codec():
    """Shared memory on both sides (Zenoh's default): a payload within the 16 MiB pool may arrive
    as a reference (once Zenoh has set its shared memory up, which it does lazily) and is then
    refused by the codec's size check, counted and recorded truncated to 512 bytes; never accepted.
    (A payload beyond the pool goes over the link, the first test's case; sent here, it was seen
    on a loaded machine to hold the samples behind it back for over a minute, so it is not sent.)"""
    stats, seqs, rejected = run([SHM_ON], (b"{" * 8192, oversized(MAX_MESSAGE_SIZE + 4096)))
    assert seqs[:10] == list(range(10))
    # the 8 KB one (under the limit) is always seen; the oversized ones at most as "invalid"
    assert stats["rejected"].get("malformed_json") == 1
    assert set(stats["rejected"]) <= {"malformed_json", "invalid"}
    assert stats["rejected"].get("invalid", 0) <= 1
    assert all(n <= 512 for _, n in rejected)
    assert MAX_PAYLOAD_BYTES == MAX_MESSAGE_SIZE


def test_the_limit_is_configurable():
    """A router with a larger limit lets a message between the two sizes through."""
    got = {}
    for limit in (None, 256 * 1024):
        ep = f"tcp/127.0.0.1:{free_tcp_port()}"
        seen = []
        with zenoh.open(make_config("router", [ep], max_message_size=limit)) as r, \
                zenoh.open(make_config("client", connect=[ep], entries=[SHM_OFF])) as c:
            sub = r.declare_subscriber("chronos/msz/**", lambda s: seen.append(len(s.payload.to_bytes())))
            time.sleep(0.3)
            c.put("chronos/msz/x", b"x" * (128 * 1024))
            c.put("chronos/msz/x", b"y" * 10)
            assert wait_for(lambda: 10 in seen)
            got[limit] = sorted(seen)
            sub.undeclare()
    assert got == {None: [10], 256 * 1024: [10, 128 * 1024]}
