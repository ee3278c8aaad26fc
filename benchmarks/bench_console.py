"""python benchmarks/bench_console.py --sizes 5 200 --seconds 10 --repeats 2

Does the experimenter's console cost the tick anything? For each group size, one coordinator
runs a ring trial with the CA avatar at 40 Hz, loaded by light publishers (bench_capacity's
``--load raw``: sine positions at 40 Hz from other processes), with the console server running;
measurement windows alternate between 0 consoles open and 3 consoles open (3 WebSocket clients in
another process that read and parse every frame, as browsers do), ``--repeats`` times each,
interleaved so that the machine's load drifts into both alike. Prints per size and console count:
ticks, missed deadlines, the tick's processing p50/p99 (whole tick: views, records, periodic
traffic), lateness p99, and the frames per second each console received; then the p99 ratio
(3 consoles / 0) per size, next to its same-run baseline.

The console serves the coordinator's own ``latest_snapshot`` when it publishes one, else a
hand-built snapshot of the same size (rows of the same shape; said in the output).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def clients_main(url: str, n: int, seconds: float) -> None:
    """``n`` WebSocket consoles reading ``url`` for ``seconds``; prints their frame rates (JSON)."""
    from websockets.sync.client import connect

    counts = [0] * n

    def run(i):
        with connect(url, open_timeout=10, max_size=2**24) as ws:
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                try:
                    json.loads(ws.recv(timeout=1.0))
                    counts[i] += 1
                except TimeoutError:
                    pass

    ts = [threading.Thread(target=run, args=(i,)) for i in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    print(json.dumps([c / seconds for c in counts]), flush=True)


def hand_built(coord, n: int):
    from chronos_py.server.snapshot import CoordinatorSnapshot, ParticipantSnapshot

    now = coord.now_ns()
    parts = tuple(ParticipantSnapshot(pid=p, present=True, present_since_ns=now, instance=f"host-{p}",
                                      rtt_ms=1.2, offset_ms=0.1, samples_hz=40.0, amplitude_2s=3.0,
                                      rejected=0, last_rejection=None, device="other")
                  for p in range(1, n + 1))
    return CoordinatorSnapshot(t_ns=now, session="cap", state="trial", trial_index=0, tick=coord.tick,
                               missed_deadlines=0, r_net=0.5, r_tot=0.5,
                               r_history=tuple((now, 0.5, 0.5) for _ in range(120)), participants=parts)


def window(coord, seconds: float, url: str | None, n_consoles: int) -> dict:
    m0, k0 = coord.pacer.missed, coord.tick
    coord.pacer.lateness.clear()
    coord.proc_ns.clear()
    proc = None
    if n_consoles:
        proc = subprocess.Popen([sys.executable, __file__, "--clients", url, str(n_consoles), str(seconds)],
                                stdout=subprocess.PIPE, text=True)
        time.sleep(0.5)  # connected
        m0, k0 = coord.pacer.missed, coord.tick
        coord.pacer.lateness.clear()
        coord.proc_ns.clear()
    time.sleep(seconds - (0.5 if n_consoles else 0.0))
    late = np.asarray(coord.pacer.lateness, float)
    pr = np.asarray(coord.proc_ns, float)
    out = {"ticks": coord.tick - k0, "missed": coord.pacer.missed - m0,
           "proc_p50_ms": float(np.percentile(pr, 50)) / 1e6, "proc_p99_ms": float(np.percentile(pr, 99)) / 1e6,
           "late_p99_ms": float(np.percentile(late, 99)) / 1e6, "fps": []}
    if proc is not None:
        txt, _ = proc.communicate(timeout=seconds + 30)
        out["fps"] = json.loads(txt.strip().splitlines()[-1])
    return out


def run_size(n: int, seconds: float, repeats: int, policy: str) -> dict:
    sys.path.insert(0, str(HERE))
    from chronos_py.console import ConsoleServer
    from chronos_py.server import AvatarSpec, Coordinator, TrialSpec
    from chronos_py.wire.zconfig import free_tcp_port, make_config

    port = free_tcp_port()
    cfg = make_config("router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False)
    pids = list(range(1, n + 1))
    coord = Coordinator(session="cap", zenoh_config=cfg, roster=set(pids), record_views=False)
    coord.preload_policy(policy)
    total = 4 + 2 * repeats * (seconds + 1) + 30
    load = []
    res = {"n": n, "windows": []}
    with coord:
        for lo in range(1, n + 1, 50):
            hi = min(n, lo + 49)
            load.append(subprocess.Popen([sys.executable, str(HERE / "bench_capacity.py"), "--loadgen",
                                          str(port), str(lo), str(hi), str(total)]))
        try:
            t_end = time.monotonic() + 30
            while coord.present() != set(pids) and time.monotonic() < t_end:
                time.sleep(0.1)
            res["present"] = len(coord.present())
            coord.apply_trial(TrialSpec(participants=tuple(pids), graph="ring", trial_index=0,
                                        avatar=AvatarSpec(kind="ca", policy=policy)))
            coord.set_state("trial", 0)
            real = hasattr(coord, "latest_snapshot")
            res["snapshot"] = "coordinator" if real else "hand-built"
            snap = (lambda: coord.latest_snapshot) if real else (lambda: hand_built(coord, n))
            with ConsoleServer(snapshot=snap, now_ns=coord.now_ns, port=0) as console:
                url = f"ws://127.0.0.1:{console.port}/ws?token={console.token}"
                time.sleep(2.0)  # warm-up
                for _ in range(repeats):
                    for k in (0, 3):
                        w = window(coord, seconds, url, k)
                        w["consoles"] = k
                        res["windows"].append(w)
                res["console_counts"] = dict(console.hub.counts)
                b = np.asarray(console.hub.build_cpu_ns, float) / 1e6
                res["build_cpu_ms"] = {"p50": float(np.percentile(b, 50)), "p99": float(np.percentile(b, 99)),
                                       "pushes": int(b.size)}
        finally:
            for p in load:
                p.terminate()
            for p in load:
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    p.kill()
    return res


def summarize(res: dict) -> list[dict]:
    rows = []
    for k in (0, 3):
        ws = [w for w in res["windows"] if w["consoles"] == k]
        fps = [f for w in ws for f in w["fps"]]
        rows.append({"n": res["n"], "consoles": k, "ticks": sum(w["ticks"] for w in ws),
                     "missed": sum(w["missed"] for w in ws),
                     "proc_p50_ms": float(np.median([w["proc_p50_ms"] for w in ws])),
                     "proc_p99_ms": float(np.median([w["proc_p99_ms"] for w in ws])),
                     "late_p99_ms": float(np.median([w["late_p99_ms"] for w in ws])),
                     "fps_min": min(fps) if fps else None})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--sizes", nargs="+", type=int, default=[5, 200])
    ap.add_argument("--seconds", type=float, default=10.0, help="per measurement window")
    ap.add_argument("--repeats", type=int, default=2, help="windows per console count, interleaved")
    ap.add_argument("--policy", default=None)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--clients", nargs=3, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.clients:
        clients_main(args.clients[0], int(args.clients[1]), float(args.clients[2]))
        return 0
    sys.path.insert(0, str(HERE))
    from bench_capacity import resolve_policy

    with tempfile.TemporaryDirectory() as tmp:
        policy = resolve_policy(args.policy, Path(tmp))
        results = [run_size(n, args.seconds, args.repeats, policy) for n in args.sizes]
    rows = [r for res in results for r in summarize(res)]
    if args.json:
        print(json.dumps({"results": results, "rows": rows}, indent=1))
    print(f"load average (1 min) at the end: {os.getloadavg()[0]:.2f}; windows of {args.seconds:g} s, "
          f"{args.repeats} per console count, interleaved; snapshot: "
          + ", ".join(f"{r['n']}: {r['snapshot']}" for r in results))
    print(f"{'n':>4} {'consoles':>8} {'ticks':>6} {'missed':>6} {'proc p50':>9} {'proc p99':>9} "
          f"{'late p99':>9} {'frames/s':>9}")
    for r in rows:
        fps = "-" if r["fps_min"] is None else f"{r['fps_min']:.1f}"
        print(f"{r['n']:>4} {r['consoles']:>8} {r['ticks']:>6} {r['missed']:>6} {r['proc_p50_ms']:>8.3f}m "
              f"{r['proc_p99_ms']:>8.3f}m {r['late_p99_ms']:>8.3f}m {fps:>9}")
    for n, res in zip(args.sizes, results):
        a, b = [r for r in rows if r["n"] == n]
        bc = res["build_cpu_ms"]
        print(f"n={n}: proc p99 ratio 3 consoles / 0 = {b['proc_p99_ms'] / a['proc_p99_ms']:.2f} "
              f"({b['proc_p99_ms']:.3f} / {a['proc_p99_ms']:.3f} ms); the console thread's CPU per "
              f"push p50 {bc['p50']:.2f} ms, p99 {bc['p99']:.2f} ms ({bc['pushes']} pushes, "
              f"{5 * bc['p50'] / 10:.2f} % of a core at 5 Hz)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
