"""Replay to Rerun: columnar conversion (chronos-replay) vs per-record logging (the live sink), and
the analysis of a session.

    python benchmarks/bench_replay.py            # a simulated 12-trial session, 6 s trials

Both Rerun paths write an .rrd of the same simulated recording (``write_simulated_session``) in
this process: ``replay_recording`` (``rr.send_columns`` per entity and trial) against
``LiveRerunSink`` fed every record one by one (``rr.log`` per entity, as during a live session; the
records are read beforehand, so only the logging is timed). Also times ``load_session`` and
``analyse_session`` (5 replications per trial). Prints records/s, the ratio, and the live cost per tick.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trial-s", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    import rerun as rr

    from chronos_py.analysis.report import analyse_session
    from chronos_py.analysis.session import load_session
    from chronos_py.analysis.simulated_session import write_simulated_session
    from chronos_py.recording import RecordingReader
    from chronos_py.replay.convert import replay_recording
    from chronos_py.replay.live import LiveRerunSink

    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        src = write_simulated_session(d / "s.mcap", seed=args.seed, trial_s=args.trial_s)
        reader = RecordingReader(src)
        msgs = list(reader.messages())
        n_ticks = reader.message_counts["/phases"]

        t0 = time.perf_counter()
        rec = rr.RecordingStream("bench", recording_id="columns")
        rec.save(str(d / "columns.rrd"))
        replay_recording(src, rec)  # includes reading the MCAP
        rec.flush()
        rec.disconnect()
        t_columns = time.perf_counter() - t0

        t0 = time.perf_counter()
        with LiveRerunSink(save=d / "live.rrd") as live:
            for m in msgs:
                live(m.topic, m.message, m.log_time_ns)
        t_live = time.perf_counter() - t0

        t0 = time.perf_counter()
        session = load_session(src)
        t_load = time.perf_counter() - t0
        t0 = time.perf_counter()
        analyse_session(session, window_s=2.0, n_replications=5)
        t_analyse = time.perf_counter() - t0

    out = {
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "python": platform.python_version(), "rerun": rr.__version__,
        "records": len(msgs), "ticks": n_ticks, "session_s": n_ticks * 0.025,
        "columns_s": round(t_columns, 3), "live_s": round(t_live, 3),
        "columns_records_per_s": round(len(msgs) / t_columns), "live_records_per_s": round(len(msgs) / t_live),
        "ratio_columns_over_live": round(t_live / t_columns, 2),
        "live_ms_per_tick": round(1e3 * t_live / n_ticks, 3),
        "load_session_s": round(t_load, 3), "analyse_session_s": round(t_analyse, 3),
    }
    print(json.dumps(out, indent=1))
    print(f"columnar replay {out['ratio_columns_over_live']}x faster than per-record logging; "
          f"live view costs {out['live_ms_per_tick']} ms per 40 Hz tick (5 participants)")


if __name__ == "__main__":
    main()
