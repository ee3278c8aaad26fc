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
matched by its x. All times are CLOCK_MONOTONIC of this machine (shared by the processes);
Zenoh's timestamps (realtime clock, NTP64) are converted with the realtime - monotonic offset
taken at the start and the end of the run (their difference is printed as the drift).
Per sample: transport = e2e - wait - processing, wait = tick start - server receipt,
processing = tick start -> the tick's last view handed to Zenoh (an upper bound for the put of
view 2). Server receipt = the embedded router's reception timestamp (Zenoh stamps each message
it routes, in Rust, on reception): from there on the sample is on the server, and the time it
takes the ingest thread to pick it up (reported as the hand-off) is part of its wait for the
tick. The transport measured with the ingest thread's receipt time (an older definition, kept for
comparison) is printed too, and so are the two legs: inbound (publish -> router stamp) and
outbound (view 2's router stamp -> participant 2's receipt; the router stamps the server's own
puts too). Raw Zenoh is measured twice per period: half a period after the hand sample (a quiet
moment), and one period after the previous view's arrival, i.e. while this tick's views are
being delivered (the conditions of the view's leg). ``--post-view-pause-ms`` sets the tick
thread's sleep after its views (0: none).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time

import numpy as np


def router_stamp_ns(sample) -> int | None:
    """The router's reception timestamp of a Zenoh sample, realtime ns (None if unstamped)."""
    return None if sample.timestamp is None else sample.timestamp.get_time_as_ntp64().as_nanos()


def probe(port: int, seconds: float, session: str, align_ms: float | None) -> None:
    import zenoh

    from chronos_py.clients.synth import align_correction
    from chronos_py.wire import keys
    from chronos_py.wire.codec import hand_payload, json_floats
    from chronos_py.wire.zconfig import make_config

    cfg = lambda: make_config("client", [], [f"tcp/127.0.0.1:{port}"], multicast_scouting=False)  # noqa: E731
    a, b = zenoh.open(cfg()), zenoh.open(cfg())
    sent: dict[float, tuple[int, int]] = {}
    results, raw, raw_tick, raw_in, raw_tick_in = [], [], [], [], []
    real_minus_mono = time.time_ns() - time.monotonic_ns()
    lock = threading.Lock()

    last_view = [0]

    def on_view(s):
        t = time.monotonic_ns()
        last_view[0] = t
        v = json.loads(s.payload.to_bytes())
        # the router stamps the server's own puts too: when view 2 entered the router (realtime ns)
        stamp = router_stamp_ns(s)
        put_ns = None if stamp is None else stamp - real_minus_mono
        with lock:
            for ball in v["balls"]:
                hit = sent.pop(ball["x"], None)
                if hit is not None:
                    results.append((hit[0], hit[1], t, v["tick"], put_ns))

    def on_raw(s):
        t = time.monotonic_ns()
        kind, t_sent = s.payload.to_bytes().split(b":")
        (raw_tick if kind == b"t" else raw).append(t - int(t_sent))
        stamp = router_stamp_ns(s)
        if stamp is not None:
            (raw_tick_in if kind == b"t" else raw_in).append(stamp - real_minus_mono - int(t_sent))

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
        xj1, xj2 = json_floats([x, float(np.cos(0.1 * k))])
        ts = time.monotonic_ns()
        with lock:
            sent[x] = (k, ts)
        # the clients' fast encoder (byte for byte the model's): the probe's own Python is not transport
        p1.put(hand_payload(1, k, ts, xj1))
        p2.put(hand_payload(2, k, ts, xj2))
        # two raw messages A -> router -> B: one half a period later (a quiet moment, not competing
        # with the hand sample), one when the next view is expected at B (competing with the views
        # as they go out to everybody: the outbound leg's conditions)
        mid = d + period // 2
        at = []
        if last_view[0]:
            ta = last_view[0]
            now = time.monotonic_ns()
            if ta < now:
                ta += ((now - ta) // period + 1) * period
            if ta < d + period - 2_000_000 and abs(ta - mid) > 2_000_000:
                at.append((ta, b"t"))
        at.append((mid, b"m"))
        for t_put, kind in sorted(at):
            while time.monotonic_ns() < t_put:
                time.sleep(max(0.0, (t_put - time.monotonic_ns()) / 1e9))
            praw.put(kind + b":" + str(time.monotonic_ns()).encode())
        k += 1
    time.sleep(0.3)
    for s in subs:
        s.undeclare()
    for t in toks:
        t.undeclare()
    a.close()
    b.close()
    print(json.dumps({"results": results, "raw": raw, "raw_tick": raw_tick, "raw_in": raw_in,
                      "raw_tick_in": raw_tick_in, "sent": k}))


def pct(a, q):
    return float(np.percentile(a, q)) / 1e6 if len(a) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--realtime", action="store_true", help="SCHED_FIFO tick thread")
    ap.add_argument("--post-view-pause-ms", type=float, default=1.0,
                    help="the tick thread's sleep after its last view (0: none)")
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

    import zenoh

    from chronos_py.wire import keys

    port = free_tcp_port()
    cfg = make_config("router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False)
    hand_recv: dict[int, int] = {}
    router_stamp: dict[int, int] = {}  # seq -> the router's reception timestamp (realtime ns)
    ticks: dict[int, tuple[int, int]] = {}

    def sink(topic, msg, t):
        if topic == "/hand" and msg.participant == 1:
            hand_recv[msg.seq] = t

    z = zenoh.open(cfg)  # the coordinator's embedded router, opened here to add one local subscriber
    # a router stamps every message it routes on reception (zenoh's timestamping, on by default for
    # routers), in Rust, before any Python thread sees it. Participant 1's samples are kept in a
    # channel read after the run, so this costs the measured process no Python work.
    stamp_sub = z.declare_subscriber(keys.hand(session, 1), zenoh.handlers.FifoChannel(1 << 20))
    real_minus_mono = [time.time_ns() - time.monotonic_ns()]
    with Coordinator(session=session, zenoh_session=z, sink=sink, record_views=False,
                     realtime=args.realtime, post_view_pause_ms=args.post_view_pause_ms) as coord:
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
    while (sample := stamp_sub.try_recv()) is not None:
        if (stamp := router_stamp_ns(sample)) is not None:
            router_stamp[json.loads(sample.payload.to_bytes())["seq"]] = stamp
    stamp_sub.undeclare()
    z.close()
    if not router_stamp:
        raise SystemExit("the router did not timestamp the hand samples (zenoh timestamping off?)")
    real_minus_mono.append(time.time_ns() - time.monotonic_ns())
    # the realtime clock may be slewed (NTP) during the run: take the mean offset, report the drift
    off = sum(real_minus_mono) // 2
    data = json.loads(out)
    e2e, tin, wait, proc, trans, handoff, wait_i, trans_i, out_leg = [], [], [], [], [], [], [], [], []
    for seq, t_send, t_recv, tick, put_ns in data["results"]:
        if seq not in hand_recv or seq not in router_stamp or tick not in ticks:
            continue
        r = to_mono(hand_recv[seq])  # the ingest thread's receipt time
        z_r = router_stamp[seq] - off  # the router's reception time
        wake, end = ticks[tick]
        e = t_recv - t_send
        e2e.append(e)
        tin.append(z_r - t_send)
        handoff.append(r - z_r)
        wait.append(wake - z_r)
        wait_i.append(wake - r)
        proc.append(end - wake)
        trans.append(e - (wake - z_r) - (end - wake))
        trans_i.append(e - (wake - r) - (end - wake))
        if put_ns is not None:
            out_leg.append(t_recv - put_ns)
    raw, raw_tick = data["raw"], data["raw_tick"]
    res = {
        "samples": len(e2e), "sent": data["sent"],
        "e2e_p50_ms": pct(e2e, 50), "e2e_p99_ms": pct(e2e, 99),
        "transport_p50_ms": pct(trans, 50), "transport_p99_ms": pct(trans, 99),
        "transport_in_p50_ms": pct(tin, 50), "transport_in_p99_ms": pct(tin, 99),
        "transport_ingest_p50_ms": pct(trans_i, 50), "transport_ingest_p99_ms": pct(trans_i, 99),
        "out_leg_p50_ms": pct(out_leg, 50), "out_leg_p99_ms": pct(out_leg, 99),
        "handoff_p50_ms": pct(handoff, 50), "handoff_p99_ms": pct(handoff, 99),
        "wait_p50_ms": pct(wait, 50), "wait_p99_ms": pct(wait, 99), "wait_max_ms": pct(wait, 100),
        "wait_ingest_p50_ms": pct(wait_i, 50), "wait_ingest_p99_ms": pct(wait_i, 99),
        "processing_p50_ms": pct(proc, 50), "processing_p99_ms": pct(proc, 99),
        "raw_p50_ms": pct(raw, 50), "raw_p99_ms": pct(raw, 99),
        "raw_in_p50_ms": pct(data["raw_in"], 50), "raw_in_p99_ms": pct(data["raw_in"], 99),
        "raw_tick_in_p50_ms": pct(data["raw_tick_in"], 50), "raw_tick_in_p99_ms": pct(data["raw_tick_in"], 99),
        "raw_tick_p50_ms": pct(raw_tick, 50), "raw_tick_p99_ms": pct(raw_tick, 99), "raw_tick_n": len(raw_tick),
        "clock_drift_us": (real_minus_mono[1] - real_minus_mono[0]) / 1e3,
        "missed_deadlines": stats["missed_deadlines"] - missed0, "realtime": args.realtime,
        "post_view_pause_ms": args.post_view_pause_ms,
        "align_lead_ms": args.align_lead_ms, "participants": n, "avatar": args.avatar,
    }
    for q in ("p50", "p99"):
        res[f"transport_ratio_{q}"] = res[f"transport_{q}_ms"] / res[f"raw_{q}_ms"]
        res[f"transport_ratio_tick_{q}"] = res[f"transport_{q}_ms"] / res[f"raw_tick_{q}_ms"]
        res[f"transport_ingest_ratio_{q}"] = res[f"transport_ingest_{q}_ms"] / res[f"raw_{q}_ms"]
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
    print(f"                 against raw zenoh sent as the views go out: p50 {res['raw_tick_p50_ms']:.3f} ms  p99 "
          f"{res['raw_tick_p99_ms']:.3f} ms ({res['raw_tick_n']} messages; ratio p50 {res['transport_ratio_tick_p50']:.2f},"
          f" p99 {res['transport_ratio_tick_p99']:.2f})")
    print(f"    inbound leg (publish -> router) p50 {res['transport_in_p50_ms']:.3f} ms  p99 {res['transport_in_p99_ms']:.3f} ms;"
          f" raw: p50 {res['raw_in_p50_ms']:.3f} ms  p99 {res['raw_in_p99_ms']:.3f} ms (quiet),"
          f" p50 {res['raw_tick_in_p50_ms']:.3f} ms  p99 {res['raw_tick_in_p99_ms']:.3f} ms (as the views go out)")
    print(f"    outbound leg (view 2 into the router -> participant 2) p50 {res['out_leg_p50_ms']:.3f} ms"
          f"  p99 {res['out_leg_p99_ms']:.3f} ms")
    print(f"    receipt taken by the ingest thread instead of the router: transport p50 "
          f"{res['transport_ingest_p50_ms']:.3f} ms  p99 {res['transport_ingest_p99_ms']:.3f} ms (ratio p50 "
          f"{res['transport_ingest_ratio_p50']:.2f}, p99 {res['transport_ingest_ratio_p99']:.2f})")
    print(f"  wait for tick  p50 {res['wait_p50_ms']:.3f} ms   p99 {res['wait_p99_ms']:.3f} ms   max {res['wait_max_ms']:.3f} ms"
          f"   (of which router -> ingest thread: p50 {res['handoff_p50_ms']:.3f} ms  p99 {res['handoff_p99_ms']:.3f} ms)")
    print(f"  processing     p50 {res['processing_p50_ms']:.3f} ms   p99 {res['processing_p99_ms']:.3f} ms"
          f"   missed deadlines {res['missed_deadlines']}")
    return 0


if __name__ == "__main__":
    from chronos_py.cli.lifecycle import end_process

    end_process(main())  # not sys.exit: see end_process (Zenoh's native threads at finalization)
