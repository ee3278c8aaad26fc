"""python benchmarks/bench_zlog.py --accounts 50 --round-trips 2000

Cost of routing Zenoh's log into the server's log (chronos_py.security.zlog, on by default with
--secrets): Zenoh writes a TRACE line for every message its ACL checks, which the bridge's thread
reads and drops. Measures the secured router round trip and put throughput of
``benchmarks/bench_acl.py`` (hand -> router -> view) in two fresh processes per repeat (Zenoh's
logger is global to a process): without the bridge (the baseline, same run) and with it; prints
medians and ratios (with / without), and how many Zenoh lines the bridge read.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np


def _child(args) -> int:
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
    from bench_acl import run

    bridge = None
    if args.bridge:
        from chronos_py.security.zlog import ZenohLogBridge
        bridge = ZenohLogBridge()
        bridge.start()
    r = run(True, args.accounts, args.round_trips, args.burst)
    if bridge is not None:
        import time
        time.sleep(0.5)
        r["zenoh_lines"] = sum(bridge.lines.values())
    print("RESULT " + json.dumps(r), flush=True)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--accounts", type=int, default=50)
    ap.add_argument("--round-trips", type=int, default=2000)
    ap.add_argument("--burst", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--bridge", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return _child(args)
    runs: dict[bool, list[dict]] = {False: [], True: []}
    for _ in range(args.repeats):            # alternate, so both see the same machine load
        for bridge in (False, True):
            cmd = [sys.executable, __file__, "--child", "--accounts", str(args.accounts), "--round-trips",
                   str(args.round_trips), "--burst", str(args.burst)] + (["--bridge"] if bridge else [])
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True).stdout
            line = [x for x in out.splitlines() if x.startswith("RESULT ")][-1]
            runs[bridge].append(json.loads(line[7:]))

    def med(rs, k):
        return float(np.median([r[k] for r in rs]))

    print(f"secured router ({args.accounts} accounts), round trip hand -> view and throughput of "
          f"{args.burst} puts, medians of {args.repeats}")
    for name, b in (("without the log bridge (baseline)", False), ("with the log bridge", True)):
        print(f"  {name:34s} p50 {med(runs[b], 'p50_us'):7.1f} us  p99 {med(runs[b], 'p99_us'):7.1f} us  "
              f"{med(runs[b], 'throughput_per_s') / 1e3:7.1f} k msg/s")
    print(f"  ratio with/without: p50 {med(runs[True], 'p50_us') / med(runs[False], 'p50_us'):.2f}x  "
          f"p99 {med(runs[True], 'p99_us') / med(runs[False], 'p99_us'):.2f}x  throughput "
          f"{med(runs[True], 'throughput_per_s') / med(runs[False], 'throughput_per_s'):.2f}x; "
          f"Zenoh lines read {med(runs[True], 'zenoh_lines'):.0f} per run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
