"""chronos-check PROTOCOL.yaml: is this protocol ready to run?

Validates the protocol file (every field, every name it refers to), builds every graph it names
for its participants, loads every policy it names (the TorchScript file and its metadata, as the
server will), and prints the seeded schedule and the timing of the whole session. Exit status 0
when it is ready; 2 with one line per problem (file:line: field: reason) otherwise.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _duration(s: float) -> str:
    s = float(s)
    if s < 60:
        return f"{s:.3g} s"
    m, sec = divmod(round(s), 60)
    h, m = divmod(m, 60)
    return (f"{h} h {m:02d} min" if h else f"{m} min") + (f" {sec:02d} s" if sec else "")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="chronos-check", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("protocol", help="a protocol file, or the bare name of a bundled one (demo)")
    ap.add_argument("--seed", type=int, default=None, help="schedule seed (default: the protocol's)")
    ap.add_argument("--no-policies", action="store_true",
                    help="do not load the policies (a machine without torch)")
    return ap


def check(protocol: str, seed: int | None = None, load_policies: bool = True,
          out=sys.stdout) -> list[str]:
    """Check ``protocol``; print its schedule and timing to ``out``; return the problems."""
    from chronos_py.protocol.schedule import make_schedule
    from chronos_py.protocol.spec import (ProtocolError, load_protocol, resolve_policy_file,
                                          resolve_protocol)
    from chronos_py.protocol.trial import graph_adjacency

    try:
        path = resolve_protocol(protocol)
    except FileNotFoundError as exc:
        return [str(exc)]
    try:
        spec = load_protocol(path)
    except ProtocolError as exc:
        return [f"{exc.file}{f':{ln}' if ln else ''}: {where or '<top>'}: {reason}"
                for ln, where, reason in exc.problems]
    problems: list[str] = []
    ids = spec.ids
    print(f"protocol {spec.name} ({path}): {spec.participants} participants {ids}, seed "
          f"{spec.seed if seed is None else seed}", file=out)
    for name, g in spec.graphs.items():
        try:
            graph_adjacency(g.kind, ids, g.directed, g.edges, g.center)
        except Exception as exc:  # noqa: BLE001 - any failure to build is a problem of the file
            problems.append(f"{path}: graphs.{name}: cannot be built for participants {ids}: {exc}")
    for name, p in spec.policies.items():
        if not load_policies:
            print(f"policy {name}: {p.file} (not loaded: --no-policies)", file=out)
            continue
        try:
            f = resolve_policy_file(path, p.file)
            from chronos_py.policy.runtime import load_policy
            pol = load_policy(f)
        except ImportError as exc:
            problems.append(f"{path}: policies.{name}: cannot load {p.file}: {exc} "
                            "(install chronos-py[server], or give --no-policies)")
            continue
        except Exception as exc:  # noqa: BLE001 - PolicyError, FileNotFoundError: say which
            problems.append(f"{path}: policies.{name}: {exc}")
            continue
        print(f"policy {name}: {f.name} loaded ({pol.kind}, controller step {pol.dt:.3g} s, "
              f"omega_a in [{pol.omega_bounds[0]:.3g}, {pol.omega_bounds[1]:.3g}] rad/s)", file=out)
    schedule = make_schedule(spec, seed)
    t = spec.timing
    q_max = spec.questionnaire.timeout_s
    print(f"\nschedule: {len(schedule)} trials "
          + ", ".join(f"{c} x{n}" for c, n in schedule.counts().items()), file=out)
    print(f"{'#':>4}  {'block':>5}  {'condition':<10} {'trial':>8}  {'avatar':<32} questionnaire",
          file=out)
    lo = hi = 0.0
    for tr in schedule.trials:
        c = spec.conditions[tr.condition]
        dur = spec.trial_seconds(tr.condition)
        av = "-"
        if c.avatar:
            a = spec.avatars[c.avatar]
            av = a.kind + (f" {spec.policies[a.policy].file}" if a.policy else "")
            av += f", replaces {c.replace}" if c.replace is not None else ", added"
        base = t.countdown_s + dur + t.rest_s
        lo += base
        hi += base + (q_max if c.questionnaire else 0.0)
        print(f"{tr.index:>4}  {tr.block:>5}  {tr.condition:<10} {_duration(dur):>8}  {av:<32} "
              f"{'yes' if c.questionnaire else 'no'}", file=out)
    print(f"\ntiming per trial: countdown {_duration(t.countdown_s)} + trial + questionnaire "
          f"(up to {_duration(q_max)}) + rest {_duration(t.rest_s)}", file=out)
    print(f"whole session: {_duration(lo)} if every questionnaire is answered at once, "
          f"{_duration(hi)} if every one times out; plus the wait for participants "
          + (f"(gives up after {_duration(t.wait_timeout_s)})" if t.wait_timeout_s else
             "(no time limit)"), file=out)
    return problems


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    problems = check(args.protocol, args.seed, not args.no_policies)
    for p in problems:
        print(f"chronos-check: {p}", file=sys.stderr)
    if not problems:
        print(f"\n{Path(args.protocol).name}: ready to run")
    return 2 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
