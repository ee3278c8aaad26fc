"""python benchmarks/bench_acl.py --accounts 200 --round-trips 3000

Cost of authentication + access control in the embedded router: the round trip of a participant's
hand sample to the router's subscriber and of the view it answers with (``hand/1`` -> router
callback -> ``view/1`` -> client), on loopback, with the router open (the baseline, same run)
and with ``chronos_py.security.RouterSecurity`` for ``--accounts`` participant accounts (an ACL of
7 rules per account, default deny). Also the one-way throughput of ``hand/1`` puts. Prints p50 /
p99 round trip and throughput (medians over ``--repeats`` alternating runs) for both and the
ratios (secured / open).
"""

from __future__ import annotations

import argparse
import json
import threading
import time

import numpy as np
import zenoh

from chronos_py.security import RouterSecurity, apply_client_auth, generate_secrets
from chronos_py.wire import keys
from chronos_py.wire.zconfig import free_tcp_port

S = keys.DEFAULT_SESSION


def _router_cfg(ep: str) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps([ep]))
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


def _client_cfg(ep: str) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps([ep]))
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


def run(secured: bool, accounts: int, round_trips: int, burst: int) -> dict:
    secrets = generate_secrets(list(range(1, accounts + 1)), multi_user=None)
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterSecurity(secrets if secured else None, S) as sec:
        rcfg = sec.apply(_router_cfg(ep))
        with zenoh.open(rcfg) as router:
            view_pub = router.declare_publisher(keys.view(S, 1), express=True)
            count = [0]
            last = [0.0]

            def on_hand(sample):
                count[0] += 1
                last[0] = time.perf_counter()
                if sample.payload.to_bytes()[:1] == b"r":
                    view_pub.put(sample.payload.to_bytes())

            router.declare_subscriber(keys.hand(S, 1), on_hand)
            ccfg = apply_client_auth(_client_cfg(ep), secrets.participants[1] if secured else None)
            with zenoh.open(ccfg) as client:
                got = threading.Event()
                client.declare_subscriber(keys.view(S, 1), lambda s: got.set())
                pub = client.declare_publisher(keys.hand(S, 1), express=True)
                time.sleep(0.5)
                rtts = []
                for i in range(round_trips + 50):
                    got.clear()
                    t = time.perf_counter_ns()
                    pub.put(b"r%d" % i)
                    if not got.wait(2.0):
                        raise RuntimeError("round trip lost")
                    if i >= 50:
                        rtts.append(time.perf_counter_ns() - t)
                count[0] = 0
                t0 = time.perf_counter()
                for i in range(burst):
                    pub.put(b"x%d" % i)
                deadline = time.monotonic() + 5
                while count[0] < burst and time.monotonic() < deadline:
                    n0 = count[0]
                    time.sleep(0.2)
                    if count[0] == n0:       # nothing more is coming (the rest was dropped)
                        break
                thr = count[0] / max(1e-9, last[0] - t0)
                delivered = count[0] / burst
    a = np.asarray(rtts) / 1e3
    return {"p50_us": float(np.percentile(a, 50)), "p99_us": float(np.percentile(a, 99)),
            "throughput_per_s": thr, "delivered": delivered, "rules": 7 * accounts if secured else 0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    ap.add_argument("--accounts", type=int, default=200)
    ap.add_argument("--round-trips", type=int, default=3000)
    ap.add_argument("--burst", type=int, default=20000)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    runs = {False: [], True: []}
    for _ in range(args.repeats):            # alternate, so both see the same machine load
        for secured in (False, True):
            runs[secured].append(run(secured, args.accounts, args.round_trips, args.burst))

    def med(rs):
        return {k: (float(np.median([r[k] for r in rs])) if k != "rules" else rs[0][k]) for k in rs[0]}

    open_, sec = med(runs[False]), med(runs[True])
    print(f"router round trip hand -> view, {args.round_trips} samples; throughput of {args.burst} puts")
    for name, r in (("open (baseline)", open_), (f"secured, {args.accounts} accounts, {sec['rules']} rules", sec)):
        print(f"  {name:38s} p50 {r['p50_us']:7.1f} us  p99 {r['p99_us']:7.1f} us  "
              f"{r['throughput_per_s'] / 1e3:7.1f} k msg/s ({r['delivered']:.1%} delivered)")
    print(f"  ratio secured/open: p50 {sec['p50_us'] / open_['p50_us']:.2f}x  p99 {sec['p99_us'] / open_['p99_us']:.2f}x  "
          f"throughput {sec['throughput_per_s'] / open_['throughput_per_s']:.2f}x")
    if args.json:
        print(json.dumps({"open": open_, "secured": sec, "accounts": args.accounts}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
