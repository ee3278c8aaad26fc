"""nice python benchmarks/bench_soak.py --participants 100 --minutes 10 --realtime

Soak: one long free session of the real ``chronos-server`` (embedded router, 40 Hz coordinator,
MCAP recording, CA avatar attached to everybody, ring graph) with N synthetic humans
(``chronos-synth``, other processes, at most ``--per-process`` humans each) on loopback, for
``--minutes`` of trial. Reports:

* missed ticks: the server's missed deadlines (from its /tick_stats records) against the
  nominal number of ticks;
* dropped samples: per participant, hand sequence numbers that never reached the recording
  (gaps between the first and the last sample received, i.e. lost in transport), and samples the
  server received but rejected (/rejected), against the nominal N x 40 Hz x T;
* memory growth: the server process's resident set size (VmRSS, sampled every 5 s) after the
  first minute of trial and at the end, and the slope of a least-squares line through the
  samples of the trial (MiB per minute);
* recording size: bytes of the MCAP file and bytes per minute.

Baseline in the same run: the first minute of trial is the reference for the memory figures
(growth = end / 1-minute RSS), and the nominal tick and sample counts for the loss ratios.
``--json`` prints the result as JSON on the last line.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent


def rss_bytes(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def analyse(path: Path, n: int, trial_s: float, hz: float) -> dict:
    """Missed ticks, dropped/rejected samples within the trial, from the recording (one pass)."""
    from array import array

    from chronos_py.recording.reader import RecordingReader

    reader = RecordingReader(path, typed=False)
    pid_a, seq_a, t_a = array("q"), array("q"), array("q")
    rej_t = array("q")
    rej_kinds: dict[str, int] = {}
    missed_t, missed_v = array("q"), array("q")
    ticks_trial = 0
    t_first = t_last = None
    for m in reader.messages(["/hand", "/rejected", "/tick_stats", "/phases"]):
        msg = m.message
        if m.topic == "/hand":
            pid_a.append(msg["participant"])
            seq_a.append(msg["seq"])
            t_a.append(m.log_time_ns)
        elif m.topic == "/rejected":
            rej_t.append(m.log_time_ns)
            rej_kinds[msg.get("kind", "?")] = rej_kinds.get(msg.get("kind", "?"), 0) + 1
        elif m.topic == "/tick_stats":
            missed_t.append(m.log_time_ns)
            missed_v.append(int(msg["missed_deadlines"]))
        elif m.topic == "/phases" and msg.get("state") == "trial":
            ticks_trial += 1
            t_first = m.log_time_ns if t_first is None else t_first
            t_last = m.log_time_ns
    pid, seq, t = np.frombuffer(pid_a, np.int64), np.frombuffer(seq_a, np.int64), np.frombuffer(t_a, np.int64)
    if t_first is None:
        t_first = t_last = 0
    inside = (t >= t_first) & (t <= t_last)
    received = int(inside.sum())
    span = lost = 0
    for p in np.unique(pid[inside]):
        s = np.sort(seq[inside & (pid == p)])
        span += int(s[-1] - s[0] + 1)
        lost += int(s[-1] - s[0] + 1 - len(np.unique(s)))
    rej = np.frombuffer(rej_t, np.int64)
    mt, mv = np.frombuffer(missed_t, np.int64), np.frombuffer(missed_v, np.int64)
    before = mv[mt < t_first].max() if (mt < t_first).any() else 0
    missed_trial = int((mv.max() if len(mv) else 0) - before)    # cumulative counter, 1 Hz records
    trial_len = (t_last - t_first) / 1e9
    return {"participants_seen": int(len(np.unique(pid))), "hand_received": received, "hand_sent_span": span,
            "hand_lost_in_transport": lost, "hand_rejected": int(((rej >= t_first) & (rej <= t_last)).sum()),
            "rejected_kinds_whole_session": rej_kinds,
            "nominal_samples": int(round(n * hz * trial_len)), "missed_deadlines": missed_trial,
            "ticks_in_trial": ticks_trial, "nominal_ticks": int(round(hz * trial_len)),
            "trial_seconds_recorded": trial_len}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--participants", type=int, default=100)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--avatar", choices=("ca", "naive", "none"), default="ca")
    ap.add_argument("--graph", default="ring")
    ap.add_argument("--policy", default=None, help="CA policy (default: the bundled ca_dqn.pt, else ca_dqn_paper.pt)")
    ap.add_argument("--per-process", type=int, default=100)
    ap.add_argument("--realtime", action="store_true", help="the server's tick thread runs SCHED_FIFO (root)")
    ap.add_argument("--record", default=None, help="recording folder (default: a temporary one, deleted)")
    ap.add_argument("--keep", action="store_true", help="keep the recording")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from chronos_py.wire.zconfig import free_tcp_port

    n, trial_s, hz = args.participants, args.minutes * 60.0, 40.0
    policy = args.policy
    if args.avatar == "ca" and policy is None:
        from chronos_py.resources import find

        for name in ("ca_dqn.pt", "ca_dqn_paper.pt"):
            try:
                policy = str(find("policies", name))
                break
            except FileNotFoundError:
                continue
    tmp = None
    if args.record:
        rec_dir = Path(args.record)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="chronos-soak-")
        rec_dir = Path(tmp.name)
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    server = subprocess.Popen(
        [str(BIN / "chronos-server"), "--participants", str(n), "--graph", args.graph,
         "--avatar", args.avatar, *(["--policy", policy] if policy else []), "--countdown", "1", "--duration", str(trial_s), "--wait-timeout", "120",
         "--session", "soak", "--record", str(rec_dir), "--listen", ep, "--no-multicast-scouting",
         *(["--realtime"] if args.realtime else [])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    line = server.stdout.readline()
    if not line.startswith("LISTENING"):
        print(f"server did not start: {line} {server.stderr.read()}", file=sys.stderr)
        return 1
    synths = []
    for lo in range(1, n + 1, args.per_process):
        hi = min(n, lo + args.per_process - 1)
        synths.append(subprocess.Popen(
            [str(BIN / "chronos-synth"), "--participants", f"{lo}-{hi}", "--session", "soak",
             "--connect", ep, "--no-multicast-scouting", "--seed", str(lo),
             # the router opens only after the policy is loaded: keep retrying for up to 2 min
             "--cfg", "connect/timeout_ms:120000",
             "--cfg", "connect/retry:{period_init_ms:250,period_max_ms:1000,period_increase_factor:2}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True))

    out_lines: list[str] = []

    def pump():
        for ln in server.stdout:
            out_lines.append(ln)

    threading.Thread(target=pump, daemon=True).start()
    samples: list[tuple[float, int]] = []      # (seconds since start, rss)
    t0 = time.monotonic()
    load_start = os.getloadavg()
    try:
        while server.poll() is None:
            r = rss_bytes(server.pid)
            if r is not None:
                samples.append((time.monotonic() - t0, r))
            time.sleep(5.0)
        server.wait()
    except KeyboardInterrupt:
        server.send_signal(signal.SIGINT)
        server.wait(60)
    finally:
        for p in synths:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in synths:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
    wall = time.monotonic() - t0
    load_end = os.getloadavg()
    err = server.stderr.read()
    for p in synths:
        if p.returncode not in (0, None, -signal.SIGTERM):
            print(f"synthetic humans exited {p.returncode}: {p.stderr.read()[-1000:]}", file=sys.stderr)
    files = sorted(rec_dir.glob("*.mcap"))
    if server.returncode != 0 or not files:
        print(f"server exited {server.returncode}: {err[-2000:]}", file=sys.stderr)
        return 1
    rec = files[-1]
    size = rec.stat().st_size
    res = analyse(rec, n, trial_s, hz)
    # memory: the trial is the last `trial_s` seconds of the server's life (+~0.5 s of end)
    t_end = samples[-1][0] if samples else 0.0
    trial_samples = [(t, r) for t, r in samples if t >= t_end - trial_s]
    after_1min = [r for t, r in trial_samples if t >= trial_samples[0][0] + 60] if trial_samples else []
    rss_1min = after_1min[0] if after_1min else (trial_samples[0][1] if trial_samples else 0)
    rss_end = trial_samples[-1][1] if trial_samples else 0
    if len(trial_samples) >= 3:
        tt = np.array([t for t, _ in trial_samples]) / 60.0
        rr = np.array([r for _, r in trial_samples]) / 2**20
        slope = float(np.polyfit(tt, rr, 1)[0])
    else:
        slope = float("nan")
    res.update({
        "participants": n, "minutes": args.minutes, "avatar": args.avatar, "graph": args.graph,
        "policy": Path(policy).name if policy else None, "realtime": args.realtime,
        "wall_s": wall, "rss_start_mib": trial_samples[0][1] / 2**20 if trial_samples else None,
        "rss_1min_mib": rss_1min / 2**20, "rss_end_mib": rss_end / 2**20,
        "rss_growth_ratio": (rss_end / rss_1min) if rss_1min else None, "rss_slope_mib_per_min": slope,
        "recording_bytes": size, "recording_mib_per_min": size / 2**20 / args.minutes,
        "loadavg_start": load_start, "loadavg_end": load_end, "cpus": os.cpu_count(),
        "server_summary": next((ln.strip() for ln in reversed(out_lines) if "missed_deadlines" in ln), ""),
    })
    nom = res["nominal_samples"]
    print(f"soak: {n} participants, {args.avatar} avatar"
          + (f" ({Path(policy).name})" if policy else "") + f", {args.graph}{', realtime tick' if args.realtime else ''}, {args.minutes:g} min of trial "
          f"({wall:.0f} s wall)")
    print(f"  missed ticks      {res['missed_deadlines']} of {res['nominal_ticks']} nominal "
          f"({res['missed_deadlines'] / max(1, res['nominal_ticks']):.2%}); ticks recorded in trial "
          f"{res['ticks_in_trial']}")
    print(f"  hand samples      received {res['hand_received']} of {nom} nominal "
          f"(ratio {res['hand_received'] / max(1, nom):.4f}); lost in transport "
          f"{res['hand_lost_in_transport']} ({res['hand_lost_in_transport'] / max(1, nom):.4%}); "
          f"rejected {res['hand_rejected']} {res['rejected_kinds_whole_session'] or ''}; never sent (the load generator fell behind its 40 Hz) "
          f"{nom - res['hand_sent_span']}")
    print(f"  server RSS        {res['rss_1min_mib']:.1f} MiB after 1 min -> {res['rss_end_mib']:.1f} MiB at the end "
          f"(ratio {res['rss_growth_ratio'] or float('nan'):.3f}; slope {slope:+.2f} MiB/min)")
    print(f"  recording         {size / 2**20:.1f} MiB ({res['recording_mib_per_min']:.2f} MiB/min)")
    print(f"  machine           {os.cpu_count()} CPUs; load average (1/5/15 min) at start "
          f"{'/'.join(f'{x:.1f}' for x in load_start)}, at end {'/'.join(f'{x:.1f}' for x in load_end)}")
    print(f"  server            {res['server_summary']}")
    if args.json:
        print(json.dumps(res))
    if tmp is not None and not args.keep:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
