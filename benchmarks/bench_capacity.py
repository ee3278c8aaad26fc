"""python benchmarks/bench_capacity.py --graphs ring complete --sizes 25 50 100 200 --seconds 10

Capacity: the largest group one coordinator holds at 40 Hz with no missed deadline, in one
session, ring and complete graphs, with the CA avatar attached to everybody. The load comes from
synthetic humans (chronos-synth, the real model: views decoded, Algorithm 1, Kuramoto, 40 Hz
publishing) in other processes (one per 50 humans), or with ``--load raw`` from light publishers
(sine positions, views counted but not decoded) that leave more of the two cores to the server. A size passes when, over the measurement
window, the tick missed no deadline and at least 95 % of the nominal samples (N x 40 Hz) were
accepted. Prints per size: missed deadlines, tick lateness p99, server processing p50/p99 (tick
start -> the last view handed to Zenoh) and, of it, the put loop alone (the first view's put -> the
last one's: the Zenoh floor under the processing, whatever the formatting), the whole tick's work p50/p99 (also the records and the
periodic clock pings / admission / control traffic that follow the views), accepted rate, and
finally the largest passing size per graph next to the original Chronos' 7. ``--baseline`` runs
each size a second time with the views built at the deadline (``--prepare-lead-ms 0``; the
avatar still steps after the views) and prints the processing ratio. ``--sections``
adds the mean time per section of the tick (ingest, patch: re-writing the views a late sample
is in, views, estimator, avatar, order, records,
periodic).

The CA policy: ``--policy`` (a TorchScript file with its metadata), else the bundled
``ca_dqn.pt`` when it exists, else the hand-written phase-tracking TorchScript stand-in of
standin_policy.py (the cost of a policy step does not depend on its weights).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import deque
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from standin_policy import write_tracking_policy  # noqa: E402

ORIGINAL_CHRONOS_MAX = 7


def resolve_policy(arg: str | None, tmp: Path) -> str:
    if arg:
        return arg
    from chronos_py import resources
    try:
        return str(resources.find("policies", "ca_dqn.pt"))
    except FileNotFoundError:
        return str(write_tracking_policy(tmp / "bench_tracker.pt", dt=0.01, name="bench_tracker"))


def loadgen(port: int, lo: int, hi: int, seconds: float) -> None:
    """Light load: participants lo..hi publish sine positions at 40 Hz (absolute deadlines) and
    receive their views without decoding them (to push the server, not the load process)."""
    import math

    import zenoh

    from chronos_py.wire import keys
    from chronos_py.wire.zconfig import make_config

    z = zenoh.open(make_config("client", [], [f"tcp/127.0.0.1:{port}"], multicast_scouting=False))
    got = [0]

    def on_view(_s):
        got[0] += 1

    pids = list(range(lo, hi + 1))
    subs = [z.declare_subscriber(keys.view("cap", "*"), on_view)]
    toks = [z.liveliness().declare_token(keys.presence("cap", p)) for p in pids]
    pubs = {p: z.declare_publisher(keys.hand("cap", p)) for p in pids}
    period = 25_000_000
    t0 = time.monotonic_ns()
    k = 0
    try:
        while time.monotonic_ns() - t0 < seconds * 1e9:
            d = t0 + k * period
            now = time.monotonic_ns()
            if d > now:
                time.sleep((d - now) / 1e9)
            for p in pids:
                x = 3.0 * math.cos(0.1 * k + p)
                pubs[p].put(('{"v":1,"participant":%d,"seq":%d,"client_time_ns":%d,"x":%r,"device":"other"}'
                             % (p, k, d, x)).encode())
            k += 1
    finally:
        for t in toks:
            t.undeclare()
        for s_ in subs:
            s_.undeclare()
        z.close()


def run_one(n: int, graph: str, seconds: float, policy: str, realtime: bool, per_proc: int,
            load: str = "synth", sections: bool = False, prepare_lead_ms: float = 1.0,
            post_view_pause_ms: float = 1.0, zenoh_cfg: tuple = ()) -> dict:
    from chronos_py.server import AvatarSpec, Coordinator, TrialSpec
    from chronos_py.wire.zconfig import free_tcp_port, make_config

    port = free_tcp_port()
    cfg = make_config("router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False, entries=zenoh_cfg)
    pids = list(range(1, n + 1))
    coord = Coordinator(session="cap", zenoh_config=cfg, roster=set(pids), realtime=realtime,
                        record_views=False, prepare_lead_ms=prepare_lead_ms,
                        post_view_pause_ms=post_view_pause_ms)
    coord.preload_policy(policy)
    procs = []
    with coord:
        for lo in range(1, n + 1, per_proc):
            hi = min(n, lo + per_proc - 1)
            if load == "synth":
                cmd = [sys.executable, "-m", "chronos_py.cli.synth", "--participants", f"{lo}-{hi}",
                       "--connect", f"tcp/127.0.0.1:{port}", "--session", "cap", "--no-multicast-scouting",
                       "--no-exit-on-end", "--duration", str(seconds + 40), "--seed", str(lo)]
            else:
                cmd = [sys.executable, __file__, "--loadgen", str(port), str(lo), str(hi), str(seconds + 40)]
            procs.append(subprocess.Popen(cmd))
        try:
            t_end = time.monotonic() + 30
            while coord.present() != set(pids) and time.monotonic() < t_end:
                time.sleep(0.1)
            present = len(coord.present())
            coord.apply_trial(TrialSpec(participants=tuple(pids), graph=graph, trial_index=0,
                                        avatar=AvatarSpec(kind="ca", policy=policy)))
            coord.set_state("trial", 0)
            time.sleep(2.0)  # warm-up
            m0, a0, k0 = coord.pacer.missed, coord.gate.accepted, coord.tick
            coord.pacer.lateness.clear()
            coord.proc_ns.clear()
            coord.views_ns.clear()
            coord.puts_ns.clear()
            if sections:
                coord.trace = deque(maxlen=100_000)
            t0 = time.monotonic()
            time.sleep(seconds)
            dt = time.monotonic() - t0
            late = np.asarray(coord.pacer.lateness, float)
            proc = np.asarray(coord.proc_ns, float)
            views = np.asarray(coord.views_ns, float)
            puts = np.asarray(coord.puts_ns, float)
            trace = list(coord.trace or [])
            coord.trace = None
            missed = coord.pacer.missed - m0
            accepted = coord.gate.accepted - a0
            ticks = coord.tick - k0
            rejected = dict(coord.gate.counts)
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    p.kill()
    rate = accepted / (n * 40.0 * dt)

    def pct_ms(a, q):
        return float(np.percentile(a, q)) / 1e6 if a.size else float("nan")

    # per tick, processing minus its put loop: waking, taking the samples, re-writing views
    before_puts = views[-len(puts):] - puts if puts.size else puts
    sec = {}
    if trace:
        for name in trace[0]:
            sec[name] = float(np.mean([t.get(name, 0) for t in trace])) / 1e6
    return {"n": n, "graph": graph, "load": load, "present": present, "ticks": ticks, "missed": int(missed),
            "late_p99_ms": pct_ms(late, 99), "late_max_ms": pct_ms(late, 100),
            "proc_max_ms": pct_ms(proc, 100),
            "views_p50_ms": pct_ms(views, 50), "views_p99_ms": pct_ms(views, 99),
            "puts_p50_ms": pct_ms(puts, 50), "puts_p99_ms": pct_ms(puts, 99),
            "before_puts_p50_ms": pct_ms(before_puts, 50), "before_puts_p99_ms": pct_ms(before_puts, 99),
            "proc_p50_ms": pct_ms(proc, 50), "proc_p99_ms": pct_ms(proc, 99),
            "sections_mean_ms": sec, "load_avg_1min": os.getloadavg()[0],
            "accepted_rate": rate, "rejected": rejected,
            "passed": bool(missed == 0 and rate >= 0.95 and present == n)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--graphs", nargs="+", default=["ring", "complete"])
    ap.add_argument("--sizes", nargs="+", type=int, default=[25, 50, 100, 150, 200, 300])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--policy", default=None)
    ap.add_argument("--realtime", action="store_true", help="SCHED_FIFO tick thread")
    ap.add_argument("--post-view-pause-ms", type=float, default=1.0,
                    help="the tick thread's sleep after its last view (0: none)")
    ap.add_argument("--per-process", type=int, default=50, help="synthetic humans per load process")
    ap.add_argument("--keep-going", action="store_true", help="do not stop a graph at its first failure")
    ap.add_argument("--load", choices=("synth", "raw"), default="synth",
                    help="synth: chronos-synth humans (default); raw: light sine publishers")
    ap.add_argument("--sections", action="store_true", help="mean time per section of the tick")
    ap.add_argument("--prepare-lead-ms", type=float, default=1.0,
                    help="the coordinator's view preparation lead (0: views built at the deadline)")
    ap.add_argument("--baseline", action="store_true",
                    help="also run each size with --prepare-lead-ms 0 (same run) and print the ratio")
    ap.add_argument("--cfg", action="append", default=[], metavar="KEY:VALUE",
                    help="a zenoh config entry for the server, e.g. 'transport/shared_memory/enabled:false'")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--loadgen", nargs=4, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.loadgen:
        port, lo, hi, secs = args.loadgen
        loadgen(int(port), int(lo), int(hi), float(secs))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        policy = resolve_policy(args.policy, Path(tmp))
        print(f"capacity at 40 Hz, CA avatar ({Path(policy).name}) attached to all, {args.seconds:g} s "
              f"per size, load={args.load}, realtime={args.realtime}, "
              f"post_view_pause_ms={args.post_view_pause_ms}", flush=True)
        rows, best, failed = [], {}, {}
        for graph in args.graphs:
            best[graph] = 0
            for n in args.sizes:
                r = run_one(n, graph, args.seconds, policy, args.realtime, args.per_process, args.load,
                            args.sections, args.prepare_lead_ms, args.post_view_pause_ms, args.cfg)
                r["prepare_lead_ms"] = args.prepare_lead_ms
                r["post_view_pause_ms"] = args.post_view_pause_ms
                rows.append(r)
                print(f"  {graph:8s} N={n:4d}  missed {r['missed']:4d}  late p99 {r['late_p99_ms']:7.3f} ms  "
                      f"processing p50 {r['views_p50_ms']:6.3f} p99 {r['views_p99_ms']:6.3f} ms "
                      f"(the puts alone {r['puts_p50_ms']:6.3f} / {r['puts_p99_ms']:6.3f})  "
                      f"whole tick p50 {r['proc_p50_ms']:6.3f} p99 {r['proc_p99_ms']:6.3f} max {r['proc_max_ms']:6.2f} ms  "
                      f"late max {r['late_max_ms']:6.2f} ms  "
                      f"accepted {100 * r['accepted_rate']:5.1f} %  present {r['present']}  "
                      f"load {r['load_avg_1min']:.1f}  {'PASS' if r['passed'] else 'FAIL'}", flush=True)
                if r["sections_mean_ms"]:
                    print("      sections (mean ms): " + "  ".join(
                        f"{k} {v:.3f}" for k, v in r["sections_mean_ms"].items()), flush=True)
                if args.baseline:
                    b = run_one(n, graph, args.seconds, policy, args.realtime, args.per_process, args.load,
                                False, 0.0, args.post_view_pause_ms, args.cfg)
                    b["prepare_lead_ms"] = 0.0
                    r["baseline"] = b
                    print(f"      baseline (views built at the deadline): processing p50 {b['views_p50_ms']:6.3f} "
                          f"p99 {b['views_p99_ms']:6.3f} ms, missed {b['missed']}; ratio prepared/baseline "
                          f"p50 {r['views_p50_ms'] / b['views_p50_ms']:.2f} p99 {r['views_p99_ms'] / b['views_p99_ms']:.2f}",
                          flush=True)
                if r["passed"] and not failed.get(graph):
                    best[graph] = n  # every size up to n passed
                if not r["passed"]:
                    failed[graph] = True
                    if not args.keep_going:
                        break
    for graph, n in best.items():
        print(f"largest group held ({graph}, every size up to it passed): {n} participants  "
              f"(original Chronos: {ORIGINAL_CHRONOS_MAX}; ratio {n / ORIGINAL_CHRONOS_MAX:.1f}x)")
    if args.json:
        print(json.dumps({"rows": rows, "best": best}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
