"""python -m chronos_py.protocol five_conditions.yaml [--seed N] [--json]

Check a protocol file (a bundled name or a path) and print its seeded schedule, without starting
a server: every mistake is reported as ``file:line: field.path: reason``; exit 0 if the file is
valid, 2 if not.
"""

from __future__ import annotations

import argparse
import sys

from .schedule import make_schedule
from .spec import ProtocolError, load_protocol


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m chronos_py.protocol", description=__doc__.split("\n\n")[1])
    p.add_argument("protocol", help="bundled name or path")
    p.add_argument("--seed", type=int, default=None, help="schedule seed (default: the protocol's)")
    p.add_argument("--json", action="store_true", help="print the schedule as JSON")
    args = p.parse_args(argv)
    try:
        spec = load_protocol(args.protocol)
    except (ProtocolError, FileNotFoundError) as exc:
        print(exc, file=sys.stderr)
        return 2
    sched = make_schedule(spec, args.seed)
    if args.json:
        print(sched.model_dump_json(indent=2))
        return 0
    total = sum(spec.trial_seconds(t.condition) + spec.timing.countdown_s for t in sched.trials)
    total += spec.timing.rest_s * max(0, len(sched) - 1)
    print(f"{spec.name}: {spec.participants} participants {spec.ids}, {len(sched)} trials, seed {sched.seed}, "
          f"at least {total / 60:.1f} min (without questionnaires and waiting)")
    for t in sched.trials:
        c = spec.conditions[t.condition]
        what = f"graph {c.graph}" + (f", avatar {c.avatar}" if c.avatar else "") + \
               (f" replacing the {c.replace}" if isinstance(c.replace, str) else
                (f" replacing p{c.replace}" if c.replace else ""))
        print(f"  {t.index + 1:3d}. {t.condition:<8} {spec.trial_seconds(t.condition):g} s  ({what})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
