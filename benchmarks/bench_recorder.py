"""MCAP recorder throughput: chronos_py.recording.Recorder.write vs the bare mcap Writer.

    python benchmarks/bench_recorder.py            # 60 000 messages of each kind

Both write the same messages, in this process, into a real file in a temporary folder:
- baseline: ``mcap.writer.Writer.add_message`` with JSON bytes encoded beforehand (no pydantic,
  no lock, no flush thread, default 1 MiB chunks) - the floor of what writing MCAP costs here;
- recorder: ``Recorder.write(topic, model)`` as the server calls it: pydantic JSON encoding,
  the channel lookup, the lock, and the flush thread closing a chunk every 0.5 s.
Messages: HandSample (what arrives 40x/s per participant), View with 3 balls, and PhaseEstimates
for 200 participants (one per tick at the capacity target). Prints messages/s and the ratio, and
what the recorder's rate means at the capacity target (200 participants: 16 000 hand + view
messages/s plus 40 PhaseEstimates/s).
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

from mcap.writer import Writer

from chronos_py.recording import Recorder
from chronos_py.wire.messages import BallSlot, HandSample, View
from chronos_py.wire.records import PhaseEstimates


def messages(n: int):
    hands = [HandSample(participant=1 + i % 200, seq=i, client_time_ns=10**18 + i, x=(i % 100) / 25 - 2,
                        device="synthetic") for i in range(n)]
    views = [View(participant=1 + i % 200, tick=i, server_time_ns=10**18 + i, state="trial", trial_index=3,
                  balls=[BallSlot(slot=k + 1, x=0.5 * k) for k in range(3)]) for i in range(n)]
    m = 200
    phases = [PhaseEstimates(tick=i, server_time_ns=10**18 + i, trial_index=3, state="trial",
                             participants=list(range(1, m + 1)), x=[0.1] * m, theta=[0.2] * m,
                             amp_pos=[3.0] * m, amp_neg=[2.5] * m, fresh=[True] * m, r_net=0.9, r_tot=0.91)
              for i in range(max(1, n // 100))]
    return {"/hand": hands, "/view": views, "/phases": phases}


def bench_baseline(path: Path, msgs) -> dict[str, float]:
    out = {}
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        for topic, items in msgs.items():
            schema = w.register_schema(type(items[0]).__name__, "jsonschema",
                                       json.dumps(type(items[0]).model_json_schema()).encode())
            ch = w.register_channel(topic, "json", schema)
            data = [m.model_dump_json().encode() for m in items]  # encoded outside the timing
            t0 = time.perf_counter()
            for i, d in enumerate(data):
                w.add_message(ch, 10**18 + i, d, 10**18 + i)
            out[topic] = len(items) / (time.perf_counter() - t0)
        w.finish()
    return out


def bench_recorder(path: Path, msgs) -> dict[str, float]:
    out = {}
    with Recorder(path, session_id="bench", flush_interval_s=0.5) as rec:
        for topic, items in msgs.items():
            t0 = time.perf_counter()
            for i, m in enumerate(items):
                rec.write(topic, m, 10**18 + i)
            out[topic] = len(items) / (time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("-n", type=int, default=60_000, help="messages per kind (PhaseEstimates: n/100)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    msgs = messages(args.n)
    with tempfile.TemporaryDirectory() as d:
        base = bench_baseline(Path(d) / "base.mcap", msgs)
        rec = bench_recorder(Path(d) / "rec.mcap", msgs)
        size = (Path(d) / "rec.mcap").stat().st_size
    need_s = 16_000 / rec["/hand"] * 0.5 + 16_000 / rec["/view"] * 0.5 + 40 / rec["/phases"]
    res = {"machine": f"{platform.machine()} {platform.python_version()}", "n": args.n,
           "baseline_msgs_per_s": base, "recorder_msgs_per_s": rec,
           "ratio_recorder_over_baseline": {k: rec[k] / base[k] for k in rec},
           "capacity_load_cpu_fraction": need_s, "file_bytes": size}
    if args.json:
        print(json.dumps(res, indent=2))
        return
    for k in rec:
        print(f"{k:8s} recorder {rec[k]:10.0f} msg/s   bare mcap writer {base[k]:10.0f} msg/s   "
              f"ratio {rec[k] / base[k]:.2f}")
    print(f"at the capacity target (200 participants, 40 Hz): recording takes {need_s * 100:.0f} % of one core")


if __name__ == "__main__":
    main()
