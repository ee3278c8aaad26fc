"""``chronos-sim all``: every numerical study of the paper (and the delay study) into one folder.

    chronos-sim all --quick --out results/

Writes ``<out>/<study>/`` for theorem, robustness, literature-table, frequency-sweep, degree and
delay, and ``<out>/index.md`` with each study's wall time and headline numbers.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from . import common, degree, delay, frequency_sweep, literature_table, robustness, theorem_study

STUDIES = ("theorem", "robustness", "literature-table", "frequency-sweep", "degree", "delay")


def add_parser(sub) -> None:
    p = sub.add_parser("all", help="run every study into OUT/<study>/")
    common.add_common_arguments(p)
    p.add_argument("--only", action="append", choices=STUDIES, help="run only these (repeatable)")
    p.set_defaults(run=run)


def run(args) -> int:
    out = common.out_dir(args.out)
    which = args.only or list(STUDIES)
    cas = common.resolve_avatars(args)  # primary + shipped + reference
    primary = cas[:1]
    if getattr(args, "reference_json", None):
        primary = primary + [cas[-1]]
    kw = dict(quick=args.quick, seed=args.seed, progress=not args.no_progress)
    done = []
    t0 = time.perf_counter()
    for name in which:
        d = out / name
        print(f"chronos-sim all: {name} ...", flush=True)
        if name == "theorem":
            r = theorem_study.run_study(d, quick=args.quick)
        elif name == "robustness":
            r = robustness.run_study(d, primary, **kw)
        elif name == "literature-table":
            r = literature_table.run_study(d, cas, **kw)
        elif name == "frequency-sweep":
            r = frequency_sweep.run_study(d, cas, **kw)
        elif name == "degree":
            r = degree.run_study(d, primary, **kw)
        else:
            r = delay.run_study(d, cas, **kw)
        print(f"chronos-sim all: {name} done in {r.seconds:.1f} s", flush=True)
        done.append(r)
    total = time.perf_counter() - t0
    lines = ["# chronos-sim all", "", f"quick: {args.quick}; seed: {args.seed}; total {total:.1f} s", "",
             "| study | seconds | summary |", "|---|---|---|"]
    for r in done:
        lines.append(f"| [{r.name}]({r.name}/summary.md) | {r.seconds:.1f} | "
                     f"`{json.dumps(common._jsonable(r.summary))[:300]}` |")
    (out / "index.md").write_text("\n".join(lines) + "\n")
    common.write_json(out / "timings.json", {"total_s": total, "quick": args.quick,
                                              "studies": {r.name: r.seconds for r in done}})
    print(f"chronos-sim all: {len(done)} studies in {total:.1f} s -> {Path(out)}")
    return 0
