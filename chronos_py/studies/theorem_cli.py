"""``chronos-sim theorem``: Theorem 1's constants and, for given (omega1, omega2, c), the locked state.

    chronos-sim theorem --json --omega1 4.6 --omega2 3.4 --c 0.5
"""

from __future__ import annotations

import argparse
import json
import math

from chronos_py.core import theorem


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return v


def add_parser(sub) -> None:
    p = sub.add_parser("theorem", help="Theorem 1: chi, nu, the locked theta12 and its stability")
    p.add_argument("--omega1", type=_finite, help="natural frequency of human 1 (rad/s)")
    p.add_argument("--omega2", type=_finite, help="natural frequency of human 2 (rad/s)")
    p.add_argument("--c", type=_finite, help="coupling gain on every edge (> 0)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--out", help="directory for the study's figure and summary (optional)")
    p.set_defaults(run=run, _parser=p)


def run(args) -> int:
    given = [v is not None for v in (args.omega1, args.omega2, args.c)]
    if any(given) and not all(given):
        args._parser.error("--omega1, --omega2 and --c go together")
    if all(given) and args.c <= 0:
        args._parser.error(f"--c must be > 0, got {args.c}")
    res = theorem.analyse(args.omega1, args.omega2, args.c).as_dict()
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k}: {v}")
    if args.out:
        from chronos_py.studies import theorem_study  # figures need matplotlib (viz extra)
        theorem_study.run_study(args.out)
    return 0
