"""chronos-export of a long session against reading the same file with the plain mcap reader.

    python benchmarks/bench_export.py                 # a one-hour session of 5 (~1.6 M records)
    python benchmarks/bench_export.py --minutes 5     # shorter
    python benchmarks/bench_export.py --keep DIR      # keep (and reuse) the synthesized recording

The recording is synthesized, seeded, by :func:`chronos_py.analysis.simulated_session.
write_simulated_session` (a core Kuramoto group of 5 through the project's own Recorder and
message models: hand samples, views, phase estimates, avatar states, trials, questionnaire), 60 s
trials cycling through Solo, P, CA, NA, CA-RC, CA-RF with 5 s countdowns and rests. Timed, in this
process, on the same file (the first pass only warms the page cache and is not counted):

- baseline: ``mcap.reader.make_reader(f).iter_messages()`` over every message (decompression,
  no decoding) - what touching every record costs with the plain mcap library;
- baseline + JSON: the same, with ``json.loads`` of every message's data;
- export: ``export_session`` to CSV and to Parquet (read, decode, type, sort, write every table).

Prints the records, the seconds and the ratios to the plain reader, and the table for
docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

CONDITIONS = ("Solo", "P", "CA", "NA", "CA-RC", "CA-RF")


def synthesize(path: Path, minutes: float, seed: int) -> Path:
    from chronos_py.analysis.simulated_session import write_simulated_session

    trial_s, rest_s = 60.0, 5.0
    n_trials = max(1, round(minutes * 60 / (trial_s + 2 * rest_s)))
    conds = [CONDITIONS[i % len(CONDITIONS)] for i in range(n_trials)]
    return write_simulated_session(path, seed=seed, conditions=conds, trial_s=trial_s,
                                   rest_s=rest_s, session_id=f"bench-{seed}")


def plain_read(path: Path, decode: bool) -> tuple[int, float]:
    from mcap.reader import make_reader

    t0 = time.perf_counter()
    n = 0
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages():
            if decode:
                json.loads(message.data)
            n += 1
    return n, time.perf_counter() - t0


def export(path: Path, out: Path, fmt: str) -> tuple[dict, float]:
    from chronos_py.export import export_session

    t0 = time.perf_counter()
    res = export_session([path], out, fmt)
    return res.rows, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="session length (default 60)")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--keep", metavar="DIR", help="keep the recording here (reused if present)")
    args = ap.parse_args(argv)
    tmp = tempfile.TemporaryDirectory()
    folder = Path(args.keep or tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    rec = folder / f"bench_export_{args.minutes:g}min_seed{args.seed}.mcap"
    if not rec.exists():
        t0 = time.perf_counter()
        synthesize(rec, args.minutes, args.seed)
        print(f"synthesized {rec.name} in {time.perf_counter() - t0:.0f} s")
    size = rec.stat().st_size
    import pyarrow.csv  # noqa: F401 - imported before any timing
    import pyarrow.parquet  # noqa: F401

    plain_read(rec, False)  # page cache
    n, t_plain = plain_read(rec, False)
    _, t_json = plain_read(rec, True)
    rows_csv, t_csv = export(rec, folder / "csv", "csv")
    rows_pq, t_pq = export(rec, folder / "parquet", "parquet")
    assert rows_csv == rows_pq
    print(f"{platform.processor() or platform.machine()}, python {platform.python_version()}; "
          f"{args.minutes:g} min session of 5, {n} records, {size / 2**20:.0f} MiB")
    print("| read | s | records/s | ratio to plain mcap reader |")
    print("|---|---|---|---|")
    for name, t in (("plain mcap reader (`iter_messages`)", t_plain),
                    ("plain mcap reader + `json.loads`", t_json),
                    ("`chronos-export --format csv`", t_csv),
                    ("`chronos-export --format parquet`", t_pq)):
        print(f"| {name} | {t:.1f} | {n / t / 1e3:.0f} k | {t / t_plain:.2f} |")
    print("rows: " + ", ".join(f"{k} {v}" for k, v in rows_pq.items()))
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
