"""python benchmarks/bench_browser.py --sizes 25 50 100 --seconds 8 --repeats 2

What does a browser participant cost the server, against a native Zenoh client? For each group
size N, one coordinator runs a ring trial with the CA avatar at 40 Hz and the console's web server
with the participant pages, their WebSockets and bridge in the pages' process (as ``chronos-server
--web`` runs them: chronos_py.console.pages, handed each connection by the console's server).
Measurement windows alternate between N native clients (bench_capacity's light Zenoh publishers in
other processes: sine positions at 40 Hz, views received undecoded) and N emulated browsers (one
other process holding N WebSockets on the participants' links: hand frames at 40 Hz on a fixed
grid, pings answered, views received undecoded), ``--repeats`` times each, interleaved; with
``--in-process`` also N emulated browsers served by a bridge inside the server's process (as over
uvicorn's own TLS). Per window: ticks, missed deadlines, the tick's processing p99, the CPU of
every server-side process (the server's, all its threads, plus the pages' process) per
participant, and the samples per second the server counted per participant (its own snapshot, min
over participants). The largest N with 0 missed deadlines and every participant at 40 Hz
(>= 39.2/s) is the capacity; the CPU ratio browser / native is the bridge's cost in the same run.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SESSION = "cap"


def browsers_main(spec_file: str, seconds: float) -> None:
    """Emulated browsers: one WebSocket per link of ``spec_file`` ({pid: ws url}) for ``seconds``."""
    import math

    from websockets.asyncio.client import connect

    links = {int(k): v for k, v in json.loads(Path(spec_file).read_text()).items()}

    async def main():
        conns = {}
        for pid, url in links.items():
            conns[pid] = await connect(url, open_timeout=20, max_size=2**20, proxy=None, compression=None)
        got = {pid: 0 for pid in links}

        async def reader(pid, ws):
            async for frame in ws:
                got[pid] += 1
                if frame.startswith('{"t":"ping"'):
                    t = time.monotonic_ns()
                    await ws.send('{"t":"pong","seq":%d,"rx":%d,"tx":%d}' % (json.loads(frame)["seq"], t, t))

        readers = [asyncio.ensure_future(reader(p, w)) for p, w in conns.items()]
        period, t0, k = 25_000_000, time.monotonic_ns(), 0
        while time.monotonic_ns() - t0 < seconds * 1e9:
            d = t0 + k * period
            now = time.monotonic_ns()
            if d > now:
                await asyncio.sleep((d - now) / 1e9)
            for pid, ws in conns.items():
                x = 3.0 * math.cos(0.1 * k + pid)
                await ws.send('{"t":"hand","participant":%d,"seq":%d,"client_time_ns":%d,"x":%.5f}'
                              % (pid, k, d, x))
            k += 1
        for ws in conns.values():
            await ws.close()
        for r in readers:
            r.cancel()
        print(json.dumps({"frames_per_s": min(got.values()) / seconds}), flush=True)

    asyncio.run(main())


def _wait_present(coord, pids, timeout=40.0) -> int:
    t_end = time.monotonic() + timeout
    while coord.present() != set(pids) and time.monotonic() < t_end:
        time.sleep(0.1)
    return len(coord.present())


def _wait_absent(coord, timeout=20.0) -> None:
    t_end = time.monotonic() + timeout
    while coord.present() and time.monotonic() < t_end:
        time.sleep(0.1)


def _proc_cpu_s(pid: int | None) -> float:
    """User + system CPU seconds of process ``pid`` so far (0 without one)."""
    if pid is None:
        return 0.0
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def window(coord, pids, seconds: float, mode: str, port: int, spec: Path, pages_pid: int | None) -> dict:
    procs = []
    if mode == "native":
        for lo in range(pids[0], pids[-1] + 1, 50):
            hi = min(pids[-1], lo + 49)
            procs.append(subprocess.Popen([sys.executable, str(HERE / "bench_capacity.py"), "--loadgen",
                                           str(port), str(lo), str(hi), str(seconds + 8)]))
    else:  # browser, in-process: the same emulated browsers, another server side
        procs.append(subprocess.Popen([sys.executable, __file__, "--browsers", str(spec), str(seconds + 8)],
                                      stdout=subprocess.PIPE, text=True))
    present = _wait_present(coord, pids)
    time.sleep(2.0)  # samples flowing, rates settled
    m0, k0 = coord.pacer.missed, coord.tick
    coord.pacer.lateness.clear()
    coord.proc_ns.clear()
    side = pages_pid if mode == "browser" else None  # the pages' process serves these browsers
    c0, s0, w0 = time.process_time(), _proc_cpu_s(side), time.monotonic()
    rates = []
    t_end = w0 + seconds
    while time.monotonic() < t_end:
        time.sleep(0.5)
        snap = coord.latest_snapshot
        if snap is not None and time.monotonic() > w0 + 2.0:  # the 2 s rate window inside this window
            rates.append(min((p.samples_hz or 0.0) for p in snap.participants if p.pid in set(pids)))
    own, wall = time.process_time() - c0, time.monotonic() - w0
    pages = _proc_cpu_s(side) - s0
    cpu = own + pages
    pr = np.asarray(coord.proc_ns, float)
    out = {"mode": mode, "present": present, "ticks": coord.tick - k0, "missed": coord.pacer.missed - m0,
           "proc_p99_ms": float(np.percentile(pr, 99)) / 1e6 if pr.size else None,
           "cpu_pct": 100.0 * cpu / wall, "cpu_ms_per_participant_s": 1000.0 * cpu / wall / len(pids),
           "server_cpu_pct": 100.0 * own / wall, "pages_cpu_pct": 100.0 * pages / wall,
           "samples_hz_min": float(min(rates)) if rates else None}
    for p in procs:
        try:
            txt, _ = p.communicate(timeout=seconds + 40)
        except subprocess.TimeoutExpired:
            p.kill()
            txt, _ = p.communicate()
        if mode != "native" and txt:
            out["frames_per_s_min"] = json.loads(txt.strip().splitlines()[-1])["frames_per_s"]
    _wait_absent(coord)
    return out


def run_size(n: int, seconds: float, repeats: int, policy: str, in_process: bool = False,
             realtime: bool = False, floor: bool = False) -> dict:
    from chronos_py.console import ConsoleServer
    from chronos_py.console.bridge import Bridge
    from chronos_py.console.handoff import PagesProcess
    from chronos_py.console.participant import Links, ParticipantWeb
    from chronos_py.server import AvatarSpec, Coordinator, TrialSpec
    from chronos_py.wire.zconfig import free_tcp_port, make_config

    port = free_tcp_port()
    cfg = make_config("router", [f"tcp/127.0.0.1:{port}"], [], multicast_scouting=False)
    pids = list(range(1, n + 1))
    coord = Coordinator(session=SESSION, zenoh_config=cfg, roster=set(pids), record_views=False, realtime=realtime)
    coord.preload_policy(policy)
    res = {"n": n, "windows": []}
    with coord, tempfile.TemporaryDirectory() as tmp:
        coord.apply_trial(TrialSpec(participants=tuple(pids), graph="ring", trial_index=0,
                                    avatar=AvatarSpec(kind="ca", policy=policy)))
        coord.set_state("trial", 0)
        links = Links(pids, SESSION)
        endpoint = f"tcp/127.0.0.1:{port}"
        pages = PagesProcess(session=SESSION, endpoint=endpoint, tokens=links.tokens, now_ns=coord.now_ns).open()
        web = ParticipantWeb(links, pages)
        inner = iweb = None
        if in_process:
            inner = Bridge(SESSION, lambda: make_config("client", [], [endpoint], multicast_scouting=False),
                           coord.now_ns).open()
            iweb = ParticipantWeb(links, inner)
        try:
            kw = dict(snapshot=lambda: coord.latest_snapshot, now_ns=coord.now_ns, port=0,
                      max_connections=64 + 2 * n, ws_deflate=False)
            with ConsoleServer(routes=web.routes(), ws_handoff=pages.handoff, **kw) as console, \
                    ConsoleServer(routes=iweb.routes() if iweb else [], **kw) as iconsole:
                spec = Path(tmp) / "links.json"
                spec.write_text(json.dumps({p: f"ws://127.0.0.1:{console.port}/p/{p}/ws?token={links.tokens[p]}"
                                            for p in pids}))
                ispec = Path(tmp) / "links-in-process.json"
                ispec.write_text(json.dumps({p: f"ws://127.0.0.1:{iconsole.port}/p/{p}/ws?token={links.tokens[p]}"
                                             for p in pids}))
                modes = ("native", "browser") + (("in-process",) if in_process else ())
                for _ in range(repeats):
                    for mode in modes:
                        res["windows"].append(window(coord, pids, seconds, mode, port,
                                                     ispec if mode == "in-process" else spec, pages.pid))
                res["web"] = web.info()
        finally:
            pages.close()
            if inner is not None:
                inner.close()
    if floor:  # the same participants' sockets served with nothing but their system calls
        from bench_socket_floor import measure_floor  # beside this file: on the path as for bench_capacity

        res["floor"] = [measure_floor(n, seconds) for _ in range(repeats)]
    return res


def summarize(res: dict) -> list[dict]:
    rows = []
    for mode in ("native", "browser", "in-process"):
        ws = [w for w in res["windows"] if w["mode"] == mode]
        if not ws:
            continue
        hz = [w["samples_hz_min"] for w in ws if w["samples_hz_min"] is not None]
        rows.append({"n": res["n"], "mode": mode, "present": min(w["present"] for w in ws),
                     "ticks": sum(w["ticks"] for w in ws), "missed": sum(w["missed"] for w in ws),
                     "proc_p99_ms": float(np.median([w["proc_p99_ms"] for w in ws])),
                     "cpu_pct": float(np.median([w["cpu_pct"] for w in ws])),
                     "server_cpu_pct": float(np.median([w["server_cpu_pct"] for w in ws])),
                     "pages_cpu_pct": float(np.median([w["pages_cpu_pct"] for w in ws])),
                     "cpu_ms_pp": float(np.median([w["cpu_ms_per_participant_s"] for w in ws])),
                     "hz_min": min(hz) if hz else None})
    if res.get("floor"):
        rows.append({"n": res["n"], "mode": "floor",
                     "cpu_pct": float(np.median([f["cpu_pct"] for f in res["floor"]])),
                     "cpu_ms_pp": float(np.median([f["cpu_ms_per_participant_s"] for f in res["floor"]]))})
    return rows


def markdown(rows: list[dict], sizes) -> str:
    """The table of docs/performance.md: per size, native clients, then the browsers served by the
    pages' process, then (with --in-process) by a bridge in the server's process."""
    def cells(r, nat):
        hz = "-" if r["hz_min"] is None else f"{r['hz_min']:.1f}"
        return f"{r['cpu_pct'] / nat['cpu_pct']:.2f}× | {r['missed']} | {hz}"

    has_floor = any(r["mode"] == "floor" for r in rows)
    out = ["| N | native: CPU | missed | min Hz | browsers: CPU (server + pages) | ratio | missed | min Hz "
           "| in-process: CPU | ratio | missed | min Hz |" + (" socket floor: CPU | least ratio |" if has_floor else ""),
           "|" + "---|" * (14 if has_floor else 12)]
    for n in sizes:
        by = {r["mode"]: r for r in rows if r["n"] == n}
        nat, brw, inp = by["native"], by["browser"], by.get("in-process")
        line = (f"| {n} | {nat['cpu_pct']:.1f} % | {nat['missed']} | {nat['hz_min']:.1f} | {brw['cpu_pct']:.1f} % "
                f"({brw['server_cpu_pct']:.1f} + {brw['pages_cpu_pct']:.1f}) | {cells(brw, nat)} | ")
        line += (f"{inp['cpu_pct']:.1f} % | {cells(inp, nat)} |" if inp else "- | - | - | - |")
        flo = by.get("floor")
        if flo:
            line += f" {flo['cpu_pct']:.1f} % | {(brw['server_cpu_pct'] + flo['cpu_pct']) / nat['cpu_pct']:.2f}× |"
        out.append(line)
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--sizes", nargs="+", type=int, default=[25, 50, 100])
    ap.add_argument("--seconds", type=float, default=8.0, help="per measurement window")
    ap.add_argument("--repeats", type=int, default=2, help="windows per mode, interleaved")
    ap.add_argument("--policy", default=None)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--markdown", action="store_true", help="also print the table of docs/performance.md")
    ap.add_argument("--realtime", action="store_true",
                    help="the tick SCHED_FIFO, as chronos-server --realtime (other work on the machine then "
                         "takes no deadlines; the bridge in the server's process still can, through the GIL)")
    ap.add_argument("--in-process", action="store_true",
                    help="also measure browsers served by a bridge in the server's process (as over uvicorn's TLS)")
    ap.add_argument("--floor", action="store_true",
                    help="also measure the socket floor (bench_socket_floor.py) per size: the least a process "
                         "holding the participants' sockets costs, and so the least browser / native ratio")
    ap.add_argument("--browsers", nargs=2, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.browsers:
        browsers_main(args.browsers[0], float(args.browsers[1]))
        return 0
    sys.path.insert(0, str(HERE))
    from bench_capacity import resolve_policy

    with tempfile.TemporaryDirectory() as tmp:
        policy = resolve_policy(args.policy, Path(tmp))
        results = [run_size(n, args.seconds, args.repeats, policy, args.in_process, args.realtime, args.floor)
                   for n in args.sizes]
    rows = [r for res in results for r in summarize(res)]
    if args.json:
        print(json.dumps({"results": results, "rows": rows}, indent=1))
    print(f"load average (1 min) at the end: {os.getloadavg()[0]:.2f}; windows of {args.seconds:g} s, "
          f"{args.repeats} per mode, interleaved; {os.cpu_count()} cores; realtime={args.realtime}")
    print(f"{'n':>4} {'clients':>10} {'present':>7} {'ticks':>6} {'missed':>6} {'proc p99':>9} "
          f"{'CPU':>7} {'server':>7} {'pages':>7} {'CPU/part.':>10} {'min Hz':>7}")
    for r in rows:
        if r["mode"] == "floor":
            continue
        hz = "-" if r["hz_min"] is None else f"{r['hz_min']:.1f}"
        print(f"{r['n']:>4} {r['mode']:>10} {r['present']:>7} {r['ticks']:>6} {r['missed']:>6} "
              f"{r['proc_p99_ms']:>8.3f}m {r['cpu_pct']:>6.1f}% {r['server_cpu_pct']:>6.1f}% "
              f"{r['pages_cpu_pct']:>6.1f}% {r['cpu_ms_pp']:>8.2f}ms {hz:>7}")
    held = 0
    for n in args.sizes:
        by = {r["mode"]: r for r in rows if r["n"] == n}
        nat = by["native"]
        for mode in ("browser", "in-process"):
            if mode not in by:
                continue
            brw = by[mode]
            ok = brw["missed"] == 0 and brw["present"] == n and (brw["hz_min"] or 0) >= 39.2
            if mode == "browser":
                held = max(held, n if ok else 0)
            extra = brw["cpu_ms_pp"] - nat["cpu_ms_pp"]
            # frames per participant and second: 40 hand frames in, 40 views out (pings aside)
            print(f"n={n} {mode}: CPU browser / native = {brw['cpu_pct'] / nat['cpu_pct']:.2f} "
                  f"({brw['cpu_pct']:.1f} % / {nat['cpu_pct']:.1f} % of a core); the bridge's cost "
                  f"{extra:.2f} ms of CPU per participant per second, {1000.0 * extra / 80:.0f} us per frame; "
                  f"tick p99 ratio {brw['proc_p99_ms'] / nat['proc_p99_ms']:.2f}; "
                  f"held at 40 Hz with 0 missed: {'yes' if ok else 'no'}")
        if "floor" in by:
            flo, brw = by["floor"], by["browser"]
            print(f"n={n} socket floor: {flo['cpu_pct']:.1f} % of a core, {flo['cpu_ms_pp']:.2f} ms per participant "
                  f"per second ({flo['cpu_pct'] / nat['cpu_pct']:.2f}× native); with the server's own share in "
                  f"this mode the least ratio a bridge process can reach is "
                  f"{(brw['server_cpu_pct'] + flo['cpu_pct']) / nat['cpu_pct']:.2f}×")
    print(f"largest number of browser participants held at 40 Hz with 0 missed deadlines: {held}")
    if args.markdown:
        print(markdown(rows, args.sizes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
