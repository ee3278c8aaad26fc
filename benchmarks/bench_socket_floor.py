"""python benchmarks/bench_socket_floor.py --sizes 25 50 100 --seconds 8

The floor of any process that serves N browser participants itself: what one read of a hand
frame and one send of a view per participant and tick (40 Hz) cost in system calls alone, with no
WebSocket framing, no JSON, no validation and no Zenoh. One process (uvloop, as the pages'
process) accepts N TCP connections on loopback from another process that writes one
``--frame-bytes`` frame per connection every 25 ms on a fixed grid; the first writes one
``--view-bytes`` payload to every connection every 25 ms and reads whatever arrives. Its own CPU
(user + system) per participant is the floor: a bridge process that holds the participants'
sockets costs at least this on top of what the server spends on them (``bench_browser.py
--floor`` sets it beside the native clients' cost in the same run).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import resource
import socket
import subprocess
import sys
import time

TICK_S = 0.025


class _Sink(asyncio.Protocol):
    """One accepted connection: reads are drained and dropped (one read per arriving frame)."""

    def __init__(self, conns: list):
        self.conns = conns

    def connection_made(self, transport) -> None:
        transport.get_extra_info("socket").setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.conns.append(transport)

    def data_received(self, data: bytes) -> None:
        pass


async def _serve(n: int, seconds: float, view_bytes: int, port_out) -> dict:
    loop = asyncio.get_running_loop()
    conns: list = []
    server = await loop.create_server(lambda: _Sink(conns), "127.0.0.1", 0)
    print(server.sockets[0].getsockname()[1], file=port_out, flush=True)
    try:
        t_wait = time.monotonic() + 30.0
        while len(conns) < n and time.monotonic() < t_wait:
            await asyncio.sleep(0.01)
        if len(conns) < n:
            raise RuntimeError(f"only {len(conns)} of {n} connections arrived")
        view = b"v" * view_bytes
        due = time.monotonic()
        warm_until = due + 1.0  # connections' buffers and the frame grid settled
        r0 = t0 = None
        ticks = 0
        while True:
            now = time.monotonic()
            if r0 is None and now >= warm_until:
                r0, t0 = resource.getrusage(resource.RUSAGE_SELF), now
            if t0 is not None and now - t0 >= seconds:
                break
            for tr in conns:
                tr.write(view)
            ticks += t0 is not None
            due += TICK_S
            await asyncio.sleep(max(0.0, due - time.monotonic()))
        r1, wall = resource.getrusage(resource.RUSAGE_SELF), time.monotonic() - t0
        user, system = r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime
        return {"n": n, "seconds": wall, "ticks": ticks, "cpu_pct": 100.0 * (user + system) / wall,
                "user_pct": 100.0 * user / wall, "system_pct": 100.0 * system / wall,
                "cpu_ms_per_participant_s": 1000.0 * (user + system) / wall / n}
    finally:
        for tr in conns:
            tr.close()
        server.close()


async def _send(port: int, n: int, seconds: float, frame_bytes: int) -> None:
    loop = asyncio.get_running_loop()
    transports = []
    for _ in range(n):
        tr, _p = await loop.create_connection(asyncio.Protocol, "127.0.0.1", port)
        tr.get_extra_info("socket").setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        transports.append(tr)
    frame = b"h" * frame_bytes
    due = time.monotonic()
    t_end = due + seconds
    try:
        while time.monotonic() < t_end:
            if any(tr.is_closing() for tr in transports):
                return  # the serving side has finished its window
            for tr in transports:
                tr.write(frame)
            due += TICK_S
            await asyncio.sleep(max(0.0, due - time.monotonic()))
    finally:
        for tr in transports:
            tr.close()


def _run(coro) -> object:
    import uvloop

    return uvloop.run(coro)


def measure_floor(n: int, seconds: float = 8.0, view_bytes: int = 220, frame_bytes: int = 120) -> dict:
    """The floor's CPU for ``n`` participants over ``seconds``: the serving process and the
    frames' process are both children of this one (their CPU is their own). Returns the serving
    process's figures (see the module docstring)."""
    server = subprocess.Popen([sys.executable, __file__, "--serve", str(n), str(seconds), str(view_bytes)],
                              stdout=subprocess.PIPE, text=True)
    frames = None
    try:
        port = int(server.stdout.readline())
        frames = subprocess.Popen([sys.executable, __file__, "--frames", str(port), str(n),
                                   str(seconds + 4.0), str(frame_bytes)])
        out, _ = server.communicate(timeout=seconds + 60.0)
        return json.loads(out.strip().splitlines()[-1])
    finally:
        for p in (server, frames):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--sizes", nargs="+", type=int, default=[25, 50, 100])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--view-bytes", type=int, default=220, help="one view's payload (a ring's view: about 220)")
    ap.add_argument("--frame-bytes", type=int, default=120, help="one hand frame (the page's JSON: about 120)")
    ap.add_argument("--serve", nargs=3, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--frames", nargs=4, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.serve:
        n, seconds, view_bytes = int(args.serve[0]), float(args.serve[1]), int(args.serve[2])
        print(json.dumps(_run(_serve(n, seconds, view_bytes, sys.stdout))), flush=True)
        return 0
    if args.frames:
        port, n, seconds, frame_bytes = (int(args.frames[0]), int(args.frames[1]), float(args.frames[2]),
                                         int(args.frames[3]))
        _run(_send(port, n, seconds, frame_bytes))
        return 0
    print(f"{os.cpu_count()} cores; load average (1 min) {os.getloadavg()[0]:.2f}; views {args.view_bytes} B, "
          f"frames {args.frame_bytes} B, 40 Hz each way per participant")
    for n in args.sizes:
        r = measure_floor(n, args.seconds, args.view_bytes, args.frame_bytes)
        print(f"n={n}: floor {r['cpu_pct']:.1f} % of a core (user {r['user_pct']:.1f}, system "
              f"{r['system_pct']:.1f}); {r['cpu_ms_per_participant_s']:.2f} ms of CPU per participant per second")
    return 0


if __name__ == "__main__":
    sys.exit(main())
