"""python benchmarks/bench_tick.py --participants 5 --seconds 20

Tick pacing of the coordinator at 40 Hz: lateness of each tick's wake-up against its absolute
deadline (p50 / p99 / max), missed deadlines, the server processing time (tick start -> the
last view handed to Zenoh) and the whole tick's work (also records and periodic traffic), and the
cost of building the observers' snapshot (``Coordinator.latest_snapshot``, every 4th tick), with N synthetic
humans (chronos-synth, another process) connected over Zenoh on loopback and a naive avatar.
Baseline in the same run: a bare pacer loop (same TickPacer, no work, no network) for the same
time, immediately before. Prints the ratio of the p99 lateness (coordinator / bare) and the
absolute numbers. ``--realtime`` runs both with SCHED_FIFO for the tick thread (needs root).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time

import numpy as np

from chronos_py.server import AvatarSpec, Coordinator, TrialSpec
from chronos_py.server.clock import TickPacer
from chronos_py.wire.zconfig import free_tcp_port, make_config


def bare_pacer(seconds: float, hz: float, realtime: bool) -> np.ndarray:
    out = []

    def run():
        if realtime:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            except (PermissionError, OSError):
                pass
        p = TickPacer(hz)
        n = int(seconds * hz)
        for _ in range(n):
            out.append(p.wait()[2])
        out.append(-p.missed)  # sentinel

    t = threading.Thread(target=run)
    t.start()
    t.join()
    missed = -out.pop()
    return np.asarray(out, float), missed


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--participants", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--hz", type=float, default=40.0)
    ap.add_argument("--graph", default="ring")
    ap.add_argument("--realtime", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    base_late, base_missed = bare_pacer(args.seconds, args.hz, args.realtime)

    port = free_tcp_port()
    pids = list(range(1, args.participants + 1))
    cfg = make_config("router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False)
    with Coordinator(session="bench", zenoh_config=cfg, roster=set(pids), tick_hz=args.hz,
                     realtime=args.realtime) as coord:
        synth = subprocess.Popen([sys.executable, "-m", "chronos_py.cli.synth", "--participants",
                                  f"1-{args.participants}", "--connect", f"tcp/127.0.0.1:{port}",
                                  "--session", "bench", "--no-multicast-scouting", "--no-exit-on-end",
                                  "--duration", str(args.seconds + 8)])
        try:
            t_end = time.monotonic() + 20
            while coord.present() != set(pids) and time.monotonic() < t_end:
                time.sleep(0.05)
            coord.apply_trial(TrialSpec(participants=tuple(pids), graph=args.graph,
                                        avatar=AvatarSpec(kind="naive"), trial_index=0))
            coord.set_state("trial", 0)
            time.sleep(1.0)  # warm-up
            missed0 = coord.pacer.missed
            coord.pacer.lateness = type(coord.pacer.lateness)(maxlen=int(args.seconds * args.hz) + 100)
            coord.proc_ns = type(coord.proc_ns)(maxlen=int(args.seconds * args.hz) + 100)
            coord.views_ns = type(coord.views_ns)(maxlen=int(args.seconds * args.hz) + 100)
            snap_ns = getattr(coord, "snapshot_ns", None)  # absent in coordinators without snapshots
            if snap_ns is not None:
                snap_ns.clear()
            time.sleep(args.seconds)
            late = np.asarray(coord.pacer.lateness, float)
            proc = np.asarray(coord.proc_ns, float)
            views = np.asarray(coord.views_ns, float)
            missed = coord.pacer.missed - missed0
            snaps = np.asarray(snap_ns if snap_ns is not None else [], float)
            accepted = coord.gate.accepted
        finally:
            synth.terminate()
            synth.wait(10)
    res = {
        "participants": args.participants, "graph": args.graph, "seconds": args.seconds,
        "realtime": args.realtime, "ticks": int(late.size),
        "bare_late_p50_ms": pct(base_late, 50) / 1e6, "bare_late_p99_ms": pct(base_late, 99) / 1e6,
        "bare_late_max_ms": pct(base_late, 100) / 1e6, "bare_missed": int(base_missed),
        "late_p50_ms": pct(late, 50) / 1e6, "late_p99_ms": pct(late, 99) / 1e6,
        "late_max_ms": pct(late, 100) / 1e6, "missed_deadlines": int(missed),
        "proc_p50_ms": pct(proc, 50) / 1e6, "proc_p99_ms": pct(proc, 99) / 1e6,
        "views_p50_ms": pct(views, 50) / 1e6, "views_p99_ms": pct(views, 99) / 1e6,
        "snapshots": int(snaps.size), "snapshot_mean_ms": float(snaps.mean()) / 1e6 if snaps.size else float("nan"),
        "snapshot_p99_ms": pct(snaps, 99) / 1e6,
        "snapshot_per_tick_ms": float(snaps.sum()) / 1e6 / max(late.size, 1),
        "load_avg_1min": os.getloadavg()[0],
        "samples_accepted": int(accepted),
    }
    res["ratio_p99_vs_bare"] = res["late_p99_ms"] / max(res["bare_late_p99_ms"], 1e-6)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"tick pacing, {args.participants} synthetic humans ({args.graph}, naive avatar), "
              f"{args.seconds:g} s at {args.hz:g} Hz, realtime={args.realtime}")
        print(f"  bare pacer:   lateness p50 {res['bare_late_p50_ms']:.3f} ms  p99 {res['bare_late_p99_ms']:.3f} ms"
              f"  max {res['bare_late_max_ms']:.3f} ms  missed {res['bare_missed']}")
        print(f"  coordinator:  lateness p50 {res['late_p50_ms']:.3f} ms  p99 {res['late_p99_ms']:.3f} ms"
              f"  max {res['late_max_ms']:.3f} ms  missed {res['missed_deadlines']}  "
              f"processing p50 {res['views_p50_ms']:.3f} ms p99 {res['views_p99_ms']:.3f} ms  "
              f"whole tick p50 {res['proc_p50_ms']:.3f} ms p99 {res['proc_p99_ms']:.3f} ms  "
              f"(load average {res['load_avg_1min']:.1f})")
        print(f"  ratio (p99 lateness, coordinator / bare): {res['ratio_p99_vs_bare']:.2f}")
        if res["snapshots"]:
            print(f"  snapshot: {res['snapshots']} built, mean {res['snapshot_mean_ms']:.3f} ms, p99 "
                  f"{res['snapshot_p99_ms']:.3f} ms, {res['snapshot_per_tick_ms']:.4f} ms per tick on average")
    return 0


if __name__ == "__main__":
    sys.exit(main())
