"""nice python benchmarks/bench_sessions.py --sessions 1,2,3 --trial-s 30

Concurrent sessions on one machine: N real ``chronos-server`` processes at once, each a free
session of 5 participants (ring, no avatar, recording to MCAP) at 40 Hz with its own 5 synthetic
humans (``--synthetic 5``: one ``chronos-synth`` child each), every session under its own
generated key prefix. Each server embeds its own router on its own loopback port, and its
synthetic humans connect to it; ``--mesh`` makes the routers of servers 2..N also join server 1's
(``--listen`` and ``--connect``, as docs/deployment.md's router mesh), so that every session's
liveliness and routing state is shared by one mesh. (Servers 2..N with ``--connect`` alone would
put every session's humans on server 1's router, which closes when server 1's session ends,
before the later sessions end theirs.) ``--realtime`` runs the servers' tick threads with
SCHED_FIFO.

For each N, per process (each session's server, from its closing line): ticks, missed deadlines
(over the whole run, and during its trial from the recording's /tick_stats), tick lateness p99, processing p50 / p99, hand samples accepted and rejected, and CPU seconds used
by the server and its synthetic humans (from /proc); and in all: missed deadlines summed over the
sessions. The baseline is N = 1 measured in the same run (the first entry of ``--sessions``
should be 1): the ratio columns divide the mean per-session processing p50 / CPU by the baseline's.
``--json`` prints the rows as JSON on the last line.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

BIN = Path(sys.executable).parent
_FIELD = re.compile(r"(\w+)=([-\d.]+)")


def _free_port() -> int:
    from chronos_py.wire.zconfig import free_tcp_port
    return free_tcp_port()


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of ``pid`` and its children reaped so far."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    tck = os.sysconf("SC_CLK_TCK")
    return sum(int(v) for v in fields[11:15]) / tck   # utime, stime, cutime, cstime


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(v) for v in f.read().split()]
    except OSError:
        return []


def trial_missed(rec_dir: Path) -> tuple[int, float]:
    """(missed deadlines counted during the trial, the trial's overlap start/end on the server
    clock) from the recording's cumulative /tick_stats and the /control trial interval."""
    from chronos_py.recording.reader import RecordingReader

    path = next(rec_dir.glob("*.mcap"))
    t_start = t_end = None
    stats = []
    for m in RecordingReader(path, typed=False).messages(["/control", "/tick_stats"]):
        if m.topic == "/control":
            if m.message["state"] == "trial" and t_start is None:
                t_start = m.message["server_time_ns"]
            elif t_start is not None and m.message["state"] != "trial" and t_end is None:
                t_end = m.message["server_time_ns"]
        else:
            stats.append((m.message["server_time_ns"], m.message["missed_deadlines"]))
    if t_start is None or not stats:
        return -1, 0.0
    t_end = t_end or stats[-1][0]
    before = max((c for t, c in stats if t <= t_start), default=0)
    during = max((c for t, c in stats if t <= t_end), default=before)
    return during - before, (t_end - t_start) / 1e9


def run_sessions(n: int, trial_s: float, mesh: bool, workdir: Path, realtime: bool = False) -> dict:
    """N concurrent free sessions of 5; per-session figures and the totals."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs, ports = [], []
    first_ep = None
    for k in range(n):
        port = _free_port()
        net = ["--listen", f"tcp/127.0.0.1:{port}"]
        if mesh and first_ep is not None:
            net += ["--connect", first_ep, "--cfg", "connect/timeout_ms:30000"]
        cmd = [str(BIN / "chronos-server"), *net, "--no-multicast-scouting", "--participants", "5",
               "--synthetic", "5", "--synthetic-seed", str(k), "--countdown", "1", "--duration", str(trial_s),
               "--wait-timeout", "60", "--record", str(workdir / f"n{n}-s{k}")]
        if realtime:
            cmd.append("--realtime")
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                             start_new_session=True)
        line = p.stdout.readline()
        if not line.startswith(("LISTENING", "CONNECTED")):
            raise RuntimeError(f"session {k} did not start: {line!r} {p.stderr.read()}")
        if first_ep is None:
            first_ep = f"tcp/127.0.0.1:{port}"
        procs.append(p)
        ports.append(port)
    # the synthetic humans' CPU, sampled while they run (they are not reaped by the server's
    # wait before it exits, so their time is read from their own /proc entries)
    synth_cpu: dict[tuple[int, int], float] = {}   # (session, child pid) -> CPU s
    stop = threading.Event()

    def sample():
        while not stop.wait(0.5):
            for k, p in enumerate(procs):
                for c in _children(p.pid):
                    v = _cpu_s(c)
                    if v == v:
                        synth_cpu[(k, c)] = max(synth_cpu.get((k, c), 0.0), v)

    t = threading.Thread(target=sample, daemon=True)
    t.start()
    rows = []
    server_cpu = {}
    for k, p in enumerate(procs):
        # the server's own CPU just before it exits: sampled while waiting
        last = 0.0
        while p.poll() is None:
            v = _cpu_s(p.pid)
            if v == v:
                last = v
            time.sleep(0.25)
        server_cpu[k] = last
    stop.set()
    t.join(2)
    for k, p in enumerate(procs):
        out, err = p.communicate()
        summary = next((ln for ln in out.splitlines() if "missed_deadlines=" in ln), "")
        f = {m.group(1): float(m.group(2)) for m in _FIELD.finditer(summary)}
        rows.append({"session": k, "rc": p.returncode, "ticks": int(f.get("ticks", 0)),
                     "missed": int(f.get("missed_deadlines", -1)), "late_p99_ms": f.get("late_p99_ms"),
                     "proc_p50_ms": f.get("proc_p50_ms"), "proc_p99_ms": f.get("proc_p99_ms"),
                     "accepted": int(f.get("accepted", 0)), "rejected": int(f.get("rejected", 0)),
                     "trial_missed": None, "trial_s_recorded": None,
                     "server_cpu_s": round(server_cpu[k], 2),
                     "synth_cpu_s": round(sum(v for (kk, _), v in synth_cpu.items() if kk == k), 2)})
    for k, row in enumerate(rows):
        row["trial_missed"], row["trial_s_recorded"] = trial_missed(workdir / f"n{n}-s{k}")
    synth_total = sum(synth_cpu.values())
    return {"n": n, "mesh": mesh, "realtime": realtime, "trial_s": trial_s, "sessions": rows,
            "missed_total": sum(r["missed"] for r in rows),
            "trial_missed_total": sum(r["trial_missed"] for r in rows),
            "server_cpu_s_total": round(sum(r["server_cpu_s"] for r in rows), 2),
            "synth_cpu_s_total": round(synth_total, 2),
            "load_avg": os.getloadavg()[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--sessions", default="1,2,3", help="numbers of concurrent sessions, comma-separated "
                                                        "(the first, 1, is the baseline; default 1,2,3)")
    ap.add_argument("--trial-s", type=float, default=30.0, help="trial length of every session, s (default 30)")
    ap.add_argument("--mesh", action="store_true", help="servers 2..N join server 1's router")
    ap.add_argument("--realtime", action="store_true",
                    help="the servers' tick threads with SCHED_FIFO (chronos-server --realtime; needs root)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON on the last line")
    args = ap.parse_args(argv)
    ns = [int(v) for v in args.sessions.split(",")]
    results = []
    with tempfile.TemporaryDirectory(prefix="bench_sessions_") as d:
        for n in ns:
            r = run_sessions(n, args.trial_s, args.mesh, Path(d), args.realtime)
            results.append(r)
    base = results[0]
    b_p50 = sum(s["proc_p50_ms"] for s in base["sessions"]) / len(base["sessions"])
    b_cpu = base["server_cpu_s_total"] / base["n"]
    print(f"{'N':>2} {'session':>7} {'ticks':>6} {'missed':>6} {'in trial':>8} {'late p99':>9} {'proc p50':>9} "
          f"{'proc p99':>9} {'accepted':>8} {'rejected':>8} {'server CPU s':>12}")
    for r in results:
        for s in r["sessions"]:
            print(f"{r['n']:>2} {s['session']:>7} {s['ticks']:>6} {s['missed']:>6} {s['trial_missed']:>8} "
                  f"{s['late_p99_ms']:>9.3f} "
                  f"{s['proc_p50_ms']:>9.3f} {s['proc_p99_ms']:>9.3f} {s['accepted']:>8} {s['rejected']:>8} "
                  f"{s['server_cpu_s']:>12.2f}")
        p50 = sum(s["proc_p50_ms"] for s in r["sessions"]) / r["n"]
        r["proc_p50_ratio"] = round(p50 / b_p50, 3) if b_p50 else None
        r["server_cpu_ratio"] = round(r["server_cpu_s_total"] / r["n"] / b_cpu, 3) if b_cpu else None
        print(f"{r['n']:>2} {'all':>7} missed {r['missed_total']} of {sum(s['ticks'] for s in r['sessions'])} ticks "
              f"({r['trial_missed_total']} during the trials); "
              f"mean proc p50 x{r['proc_p50_ratio']} of one session; server CPU {r['server_cpu_s_total']} s "
              f"(x{r['server_cpu_ratio']} per session), synthetic humans {r['synth_cpu_s_total']} s; "
              f"load {r['load_avg']:.1f}")
    if args.json:
        print(json.dumps(results))
    return 0 if all(s["rc"] == 0 for r in results for s in r["sessions"]) else 1


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.exit(main())
