"""chronos-export SESSION.mcap [MORE.mcap ...] --format csv|parquet --out DIR

Export a recorded session as tidy tables for pandas, polars, R, PsychoPy or a spreadsheet: hand
samples, per-tick phase estimates and order parameters, the avatar's state, trials and their
set-up, questionnaire answers, Solo frequencies, participant information, operator actions,
clock probes and session events, one file per table, plus tables.json (columns and types) and dictionary.md (what every column means).

The files of one session - S.mcap and its resumptions S.resume1.mcap, ... (or a folder holding
them) - are merged into one table set; the column ``part`` says which file a row came from. The
file of a killed server is exported up to its last complete chunk. Exit status 0; 2 when an input
is missing, empty or not MCAP, or the files belong to several sessions (one line per problem).
"""

from __future__ import annotations

import argparse
import sys
import time

from chronos_py.export.files import expand_inputs


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="chronos-export", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recordings", nargs="+", help="the session's .mcap files, or a folder of them")
    ap.add_argument("--format", choices=("csv", "parquet"), default="csv",
                    help="csv (default) or parquet (needs pyarrow: pip install chronos-py[export])")
    ap.add_argument("--out", required=True, metavar="DIR", help="folder for the tables")
    ap.add_argument("-q", "--quiet", action="store_true", help="print nothing but problems")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        paths = expand_inputs(args.recordings)
    except FileNotFoundError as exc:
        print(f"chronos-export: {exc}", file=sys.stderr)
        return 2
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        print("chronos-export: needs pyarrow (pip install chronos-py[export])", file=sys.stderr)
        return 2
    from chronos_py.export import ExportError, export_session

    t0 = time.perf_counter()
    try:
        res = export_session(paths, args.out, args.format)
    except ExportError as exc:
        for p in exc.problems:
            print(f"chronos-export: {p}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    for f in res.files:
        if f.truncated:
            print(f"chronos-export: {f.path} is truncated (its writer was killed: "
                  f"{f.truncation_reason}); exported up to its last complete chunk", file=sys.stderr)
    for topic, n in sorted(res.undecodable.items()):
        print(f"chronos-export: {n} message(s) on {topic} are not JSON objects: left out",
              file=sys.stderr)
    for (table, col), n in sorted(res.bad_values.items()):
        print(f"chronos-export: {n} value(s) of {table}.{col} do not fit the column's type: "
              "written as empty (null)", file=sys.stderr)
    if not args.quiet:
        from chronos_py.export.spec import TABLES
        print(f"session {res.session_id or '(no id)'}: {len(res.files)} file(s) -> {args.out} "
              f"({args.format}, {wall:.1f} s)")
        for spec in TABLES:
            print(f"  {res.paths[spec.name].name:28s} {res.rows[spec.name]:>9d} rows "
                  f"({res.messages.get(spec.topic, 0)} {spec.topic} messages)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
