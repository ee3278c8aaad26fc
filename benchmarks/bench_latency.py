"""python benchmarks/bench_latency.py --seconds 20

End-to-end latency from a participant's publish to its neighbour's receipt of the view that
contains the sample, p50 / p99, split into transport (both legs through the router), waiting for
the tick, and server processing; against raw Zenoh through the same router in the same run
(client session A -> embedded router -> client session B, same machine, same rate).

Set-up: the coordinator (embedded router, ring of 5, naive avatar; ``--participants N`` and
``--avatar ca`` for the capacity load) in this process; a probe process plays participants 1 and
2 (two Zenoh client sessions, A and B) and sends raw messages; participants 3..N are
chronos-synth humans in other processes (50 per process). Participant 1 publishes a unique x
per sample; participant 2's view shows participant 1's ball, so each sample's journey is
matched by its x. All times are CLOCK_MONOTONIC of this machine (shared by the processes).
Per sample: transport = e2e - wait - processing, wait = tick start - server receipt,
processing = the whole tick's processing time (an upper bound for the put of view 2).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time

import numpy as np


def probe(port: int, seconds: float, session: str, align_ms: float | None) -> None:
    import zenoh

    from chronos_py.clients.synth import align_correction
    from chronos_py.wire import HandSample, encode, keys
    from chronos_py.wire.zconfig import make_config

    cfg = lambda: make_config("client", [], [f"tcp/127.0.0.1:{port}"], multicast_scouting=False)  # noqa: E731
    a, b = zenoh.open(cfg()), zenoh.open(cfg())
    sent: dict[float, tuple[int, int]] = {}
    results, raw = [], []
    lock = threading.Lock()

    last_view = [0]

    def on_view(s):
        t = time.monotonic_ns()
        last_view[0] = t
        v = json.loads(s.payload.to_bytes())
        with lock:
            for ball in v["balls"]:
                hit = sent.pop(ball["x"], None)
                if hit is not None:
                    results.append((hit[0], hit[1], t, v["tick"]))

    def on_raw(s):
        t = time.monotonic_ns()
        raw.append(t - int(s.payload.to_bytes()))

    subs = [b.declare_subscriber(keys.view(session, 2), on_view), b.declare_subscriber(keys.BENCH_RAW, on_raw)]
    toks = [a.liveliness().declare_token(keys.presence(session, 1)),
            b.liveliness().declare_token(keys.presence(session, 2))]
    p1, p2 = a.declare_publisher(keys.hand(session, 1)), b.declare_publisher(keys.hand(session, 2))
    praw = a.declare_publisher(keys.BENCH_RAW)
    time.sleep(1.5)
    period = 25_000_000
    t0 = time.monotonic_ns()
    k = 0
    t_start = t0
    while time.monotonic_ns() - t_start < seconds * 1e9:
        if align_ms is not None and last_view[0]:
            t0 += align_correction(t0, last_view[0], period, int(align_ms * 1e6))
        d = t0 + k * period
        while time.monotonic_ns() < d:
            time.sleep(max(0.0, (d - time.monotonic_ns()) / 1e9))
        x = round(-4.0 + (k % 8000) * 0.001, 3)
        ts = time.monotonic_ns()
        with lock:
            sent[x] = (k, ts)
        p1.put(encode(HandSample(participant=1, seq=k, client_time_ns=ts, x=x, device="other")))
        p2.put(encode(HandSample(participant=2, seq=k, client_time_ns=ts, x=float(np.cos(0.1 * k)))))
        # the raw message half a period later (not competing with the hand sample)
        mid = d + period // 2
        while time.monotonic_ns() < mid:
            time.sleep(max(0.0, (mid - time.monotonic_ns()) / 1e9))
        praw.put(str(time.monotonic_ns()).encode())
        k += 1
    time.sleep(0.3)
    for s in subs:
        s.undeclare()
    for t in toks:
        t.undeclare()
    a.close()
    b.close()
    print(json.dumps({"results": results, "raw": raw, "sent": k}))


def pct(a, q):
    return float(np.percentile(a, q)) / 1e6 if len(a) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--realtime", action="store_true", help="SCHED_FIFO tick thread")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--align-lead-ms", type=float, default=None,
                    help="participant 1 phase-locks its publishing to this many ms before the tick")
    ap.add_argument("--participants", type=int, default=5,
                    help="ring size: participants 3..N are chronos-synth humans, 50 per process")
    ap.add_argument("--avatar", choices=("naive", "ca"), default="naive",
                    help="ca: the bundled ca_dqn.pt attached to everybody (as bench_capacity.py)")
    ap.add_argument("--probe", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    session = "lat"
    if args.probe is not None:
        probe(args.probe, args.seconds, session, args.align_lead_ms)
        return 0

    from chronos_py.server import AvatarSpec, Coordinator, TrialSpec
    from chronos_py.wire.zconfig import free_tcp_port, make_config

    port = free_tcp_port()
    cfg = make_config("router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False)
    hand_recv: dict[int, int] = {}
    ticks: dict[int, tuple[int, int]] = {}

    def sink(topic, msg, t):
        if topic == "/hand" and msg.participant == 1:
            hand_recv[msg.seq] = t

    with Coordinator(session=session, zenoh_config=cfg, sink=sink, record_views=False,
                     realtime=args.realtime) as coord:
        # processing = tick start -> the last view handed to Zenoh (records and periodic traffic follow)
        coord.on_tick = lambda k: ticks.__setitem__(k, (coord.tick_wake_mono_ns,
                                                        coord.tick_wake_mono_ns + coord.views_ns[-1]))
        n = max(3, args.participants)
        synths = [subprocess.Popen([sys.executable, "-m", "chronos_py.cli.synth", "--participants",
                                    f"{lo}-{min(lo + 49, n)}", "--connect", f"tcp/127.0.0.1:{port}",
                                    "--session", session, "--no-multicast-scouting", "--no-exit-on-end",
                                    "--duration", str(args.seconds + 6 + n / 10)])
                  for lo in range(3, n + 1, 50)]
        if args.avatar == "ca":
            coord.preload_policy("ca_dqn.pt")
        pcmd = [sys.executable, __file__, "--probe", str(port), "--seconds", str(args.seconds)]
        if args.align_lead_ms is not None:
            pcmd += ["--align-lead-ms", str(args.align_lead_ms)]
        want = set(range(1, n + 1))
        t_end = time.monotonic() + 20 + n / 5
        while not want - {1, 2} <= coord.present() and time.monotonic() < t_end:
            time.sleep(0.05)
        pr = subprocess.Popen(pcmd, stdout=subprocess.PIPE, text=True)
        while coord.present() != want and time.monotonic() < t_end:
            time.sleep(0.05)
        avatar = AvatarSpec(kind="naive") if args.avatar == "naive" else AvatarSpec(kind="ca", policy="ca_dqn.pt")
        coord.apply_trial(TrialSpec(participants=tuple(range(1, n + 1)), graph="ring",
                                    avatar=avatar, trial_index=0))
        coord.set_state("trial", 0)
        missed0 = coord.stats()["missed_deadlines"]  # the load generators' start-up is not measured
        out, _ = pr.communicate(timeout=args.seconds + 60)
        for synth in synths:
            synth.terminate()
        for synth in synths:
            synth.wait(10)
        stats = coord.stats()
        to_mono = lambda t: t - coord.clock.wall0 + coord.clock.mono0  # noqa: E731
    data = json.loads(out)
    e2e, tin, wait, proc, trans = [], [], [], [], []
    for seq, t_send, t_recv, tick in data["results"]:
        if seq not in hand_recv or tick not in ticks:
            continue
        r = to_mono(hand_recv[seq])
        wake, end = ticks[tick]
        e = t_recv - t_send
        e2e.append(e)
        tin.append(r - t_send)
        wait.append(wake - r)
        proc.append(end - wake)
        trans.append(e - (wake - r) - (end - wake))
    raw = data["raw"]
    res = {
        "samples": len(e2e), "sent": data["sent"],
        "e2e_p50_ms": pct(e2e, 50), "e2e_p99_ms": pct(e2e, 99),
        "transport_p50_ms": pct(trans, 50), "transport_p99_ms": pct(trans, 99),
        "transport_in_p50_ms": pct(tin, 50),
        "wait_p50_ms": pct(wait, 50), "wait_p99_ms": pct(wait, 99), "wait_max_ms": pct(wait, 100),
        "processing_p50_ms": pct(proc, 50), "processing_p99_ms": pct(proc, 99),
        "raw_p50_ms": pct(raw, 50), "raw_p99_ms": pct(raw, 99),
        "missed_deadlines": stats["missed_deadlines"] - missed0, "realtime": args.realtime,
        "align_lead_ms": args.align_lead_ms, "participants": n, "avatar": args.avatar,
    }
    res["transport_ratio_p50"] = res["transport_p50_ms"] / res["raw_p50_ms"]
    res["transport_ratio_p99"] = res["transport_p99_ms"] / res["raw_p99_ms"]
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"end-to-end latency, participant 1 -> view of participant 2, ring of {n} ({args.avatar} avatar), "
          f"{args.seconds:g} s, {res['samples']} of {res['sent']} samples matched, realtime={args.realtime}, "
          f"align_lead_ms={args.align_lead_ms}")
    print(f"  end to end     p50 {res['e2e_p50_ms']:.3f} ms   p99 {res['e2e_p99_ms']:.3f} ms")
    print(f"  transport      p50 {res['transport_p50_ms']:.3f} ms   p99 {res['transport_p99_ms']:.3f} ms"
          f"   (raw zenoh via the same router: p50 {res['raw_p50_ms']:.3f} ms  p99 {res['raw_p99_ms']:.3f} ms;"
          f" ratio p50 {res['transport_ratio_p50']:.2f}, p99 {res['transport_ratio_p99']:.2f})")
    print(f"  wait for tick  p50 {res['wait_p50_ms']:.3f} ms   p99 {res['wait_p99_ms']:.3f} ms   max {res['wait_max_ms']:.3f} ms")
    print(f"  processing     p50 {res['processing_p50_ms']:.3f} ms   p99 {res['processing_p99_ms']:.3f} ms"
          f"   missed deadlines {res['missed_deadlines']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
