"""python benchmarks/bench_zenoh_floor.py --sizes 25 50 100 --seconds 8

The Zenoh side of the floor of a bridge process written in Python: what N participants' Zenoh
traffic alone costs the process that carries it for them, with no WebSocket, no JSON, no
validation. A router process (standing for the server's) publishes one ``--view-bytes`` view per
participant every 25 ms on ``view/<pid>``; a client process (standing for the bridge) holds one
client session with a FIFO channel per participant's view and a publisher per participant's hand
key, as the bridge does, publishes one ``--frame-bytes`` sample per participant every 25 ms on a
fixed grid (not express: Zenoh batches them) and drains the channels every millisecond until the
tick's views are in. The client's CPU (user + system, its own ``getrusage``) is the figure.

Same-run baseline: the socket floor (``bench_socket_floor.py``: one read and one send per
participant and tick on plain TCP, nothing else). The sum of the two is the least a bridge
process in Python can cost per participant, before it frames, parses or checks anything.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

TICK_S = 0.025
WARM_S = 1.0


def _config(mode: str, endpoint: str):
    """The project's own Zenoh config (as the server's router and the bridge's client get it)."""
    from chronos_py.wire.zconfig import make_config

    if mode == "router":
        return make_config("router", listen=[endpoint], multicast_scouting=False)
    return make_config("client", connect=[endpoint], multicast_scouting=False)


def _router(endpoint: str, n: int, seconds: float, view_bytes: int) -> None:
    import zenoh

    with zenoh.open(_config("router", endpoint)) as s:
        got = [0]
        sub = s.declare_subscriber("floor/hand/*", zenoh.handlers.Callback(
            lambda _smp: got.__setitem__(0, got[0] + 1), indirect=False))
        pubs = [s.declare_publisher(f"floor/view/{p}") for p in range(1, n + 1)]
        view = b"v" * view_bytes
        print("READY", flush=True)
        due = time.monotonic()
        t_end = due + seconds
        while time.monotonic() < t_end:
            for pub in pubs:
                pub.put(view)
            due += TICK_S
            time.sleep(max(0.0, due - time.monotonic()))
        sub.undeclare()
        print(json.dumps({"hand_samples": got[0]}), flush=True)


def _client(endpoint: str, n: int, seconds: float, frame_bytes: int) -> dict:
    import zenoh

    with zenoh.open(_config("client", endpoint)) as s:
        subs = [s.declare_subscriber(f"floor/view/{p}", zenoh.handlers.FifoChannel(64)) for p in range(1, n + 1)]
        pubs = [s.declare_publisher(f"floor/hand/{p}", express=False) for p in range(1, n + 1)]
        frame = b"h" * frame_bytes
        due = time.monotonic()
        warm_until = due + WARM_S
        r0 = t0 = None
        views = ticks = 0
        while True:
            now = time.monotonic()
            if r0 is None and now >= warm_until:
                r0, t0, views = resource.getrusage(resource.RUSAGE_SELF), now, 0
            if t0 is not None and now - t0 >= seconds:
                break
            for pub in pubs:
                pub.put(frame)
            ticks += t0 is not None
            due += TICK_S
            tick_views = 0
            while time.monotonic() < due - 0.002:  # drain as the bridge's pump does, then sleep
                time.sleep(0.001)
                for sub in subs:
                    while sub.try_recv() is not None:
                        tick_views += 1
                if tick_views >= n:
                    break
            views += tick_views
            time.sleep(max(0.0, due - time.monotonic()))
        r1, wall = resource.getrusage(resource.RUSAGE_SELF), time.monotonic() - t0
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return {"n": n, "seconds": wall, "ticks": ticks, "views": views, "cpu_pct": 100.0 * cpu / wall,
            "cpu_ms_per_participant_s": 1000.0 * cpu / wall / n}


def measure_zenoh_floor(n: int, seconds: float = 8.0, view_bytes: int = 220, frame_bytes: int = 120) -> dict:
    """The client process's figures (see the module docstring), router and client both children
    of this process on a free loopback port."""
    from chronos_py.wire.zconfig import free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = subprocess.Popen([sys.executable, __file__, "--router", endpoint, str(n), str(seconds + WARM_S + 6.0),
                               str(view_bytes)], stdout=subprocess.PIPE, text=True)
    try:
        if router.stdout.readline().strip() != "READY":
            raise RuntimeError("the router did not start")
        out = subprocess.run([sys.executable, __file__, "--client", endpoint, str(n), str(seconds), str(frame_bytes)],
                             capture_output=True, text=True, timeout=seconds + 60.0, check=True).stdout
        return json.loads(out.strip().splitlines()[-1])
    finally:
        router.kill()
        router.wait()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--sizes", nargs="+", type=int, default=[25, 50, 100])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--view-bytes", type=int, default=220)
    ap.add_argument("--frame-bytes", type=int, default=120)
    ap.add_argument("--router", nargs=4, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--client", nargs=4, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.router:
        _router(args.router[0], int(args.router[1]), float(args.router[2]), int(args.router[3]))
        return 0
    if args.client:
        r = _client(args.client[0], int(args.client[1]), float(args.client[2]), int(args.client[3]))
        print(json.dumps(r), flush=True)
        return 0
    from bench_socket_floor import measure_floor  # beside this file

    print("| N | Zenoh side: CPU | per participant-second | socket floor: CPU | both (least Python bridge) | ratio Zenoh / socket |")
    print("|---|---|---|---|---|---|")
    for n in args.sizes:
        z = measure_zenoh_floor(n, args.seconds, args.view_bytes, args.frame_bytes)
        f = measure_floor(n, args.seconds, args.view_bytes, args.frame_bytes)
        print(f"| {n} | {z['cpu_pct']:.1f} % | {z['cpu_ms_per_participant_s']:.2f} ms | {f['cpu_pct']:.1f} % | "
              f"{z['cpu_pct'] + f['cpu_pct']:.1f} % | {z['cpu_pct'] / f['cpu_pct']:.2f}× |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
