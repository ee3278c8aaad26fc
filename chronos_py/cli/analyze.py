"""chronos-analyze recordings/session.mcap --out analysis/ [--json]

Analyse recorded sessions: per-trial <r_net>, <r_tot>, <rho_net>, <rho_tot> from the recorded
phases, from Algorithm 1 re-run on the raw hand samples and from the offline Hilbert phase; per
condition the paper's metric; exact one-sided Wilcoxon tests of each condition against P; z-tests
of the questionnaire answers against the recorded chance level; the coupling c estimated per group
and synthetic replications of every trial with it; one-way ANOVA synthetic vs real (Bonferroni).

A folder argument analyses every ``*.mcap`` in it, one session = one group (the files of a resumed
session, which share its session id, are merged: a trial cut by the kill counts once, finished). ``--out DIR`` writes
``report.md``, ``analysis.json`` and the figures (PNG and SVG: conditions, r_of_t, solo_frequencies,
questionnaire); ``--json`` prints the same numbers
as JSON on stdout. Exit status 0; 2 on bad arguments, a file that is empty or not MCAP, or when no recording
holds a trial (one line per problem; a recording without trials among others is left out).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from chronos_py.analysis.metrics import DEFAULT_WINDOW_S
from chronos_py.export.files import expand_inputs, mcap_file_problem


def _sessions(inputs: list[str]) -> list[Path]:
    return expand_inputs(inputs)


def _part_number(session) -> int:
    """0 for a session's first file, k for its k-th resume (recording metadata ``session.part``)."""
    try:
        return int(session.metadata.get("session", {}).get("part", 0))
    except (TypeError, ValueError):
        return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="chronos-analyze", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sessions", nargs="+", help="session recordings (.mcap) or folders of them")
    ap.add_argument("--out", help="folder for report.md, analysis.json and the figures")
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON on stdout")
    ap.add_argument("--rho-window", type=float, default=DEFAULT_WINDOW_S, metavar="S",
                    help=f"window T_w of the group synchronization index rho, s (default {DEFAULT_WINDOW_S})")
    ap.add_argument("--replications", type=int, default=5, metavar="N",
                    help="simulated replications per recorded trial (default 5; 0 = none)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the replications (default 0)")
    ap.add_argument("--sim-dt", type=float, default=0.01, metavar="S",
                    help="Euler step of the replications, s (default 0.01, the CA's training step)")
    ap.add_argument("--coupling-source", choices=("auto", "recorded", "alg1", "hilbert"),
                    default="auto", help="phases the coupling is estimated from (default auto)")
    ap.add_argument("--coupling-normalization", choices=("none", "degree", "group_size"),
                    default="none", help="how each ball a human sees is weighted in the fitted model "
                    "(none: c per ball, eq. (1); degree: c / balls seen; default none)")
    ap.add_argument("--coupling-lag", default="auto", metavar="S|auto",
                    help="perception lag of the fitted model, s, or auto: the best fit over 0-0.3 s "
                         "(default auto)")
    ap.add_argument("--jitter", type=float, default=None, metavar="SIGMA",
                    help="per-step frequency jitter of the replications, rad/s (default: estimated)")
    ap.add_argument("--no-figures", action="store_true", help="do not draw figures")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="chronos-analyze: %(message)s")
    if args.rho_window <= 0 or args.sim_dt <= 0 or args.replications < 0:
        print("chronos-analyze: --rho-window and --sim-dt must be > 0, --replications >= 0",
              file=sys.stderr)
        return 2
    if args.coupling_lag != "auto":
        try:
            args.coupling_lag = float(args.coupling_lag)
            if args.coupling_lag < 0:
                raise ValueError
        except ValueError:
            print(f"chronos-analyze: --coupling-lag must be 'auto' or seconds >= 0, got "
                  f"{args.coupling_lag!r}", file=sys.stderr)
            return 2
    try:
        paths = _sessions(args.sessions)
    except FileNotFoundError as exc:
        print(f"chronos-analyze: {exc}", file=sys.stderr)
        return 2
    problems = [(p, mcap_file_problem(p)) for p in paths]
    if any(why for _, why in problems):
        for p, why in problems:
            if why:
                print(f"chronos-analyze: {p} {why}", file=sys.stderr)
        return 2
    from chronos_py.analysis.report import analyse_session, make_figures, render_markdown
    from chronos_py.analysis.session import load_session, merge_sessions

    loaded = []
    for p in paths:
        try:
            loaded.append(load_session(p))
        except Exception as exc:  # noqa: BLE001 - name the file
            print(f"chronos-analyze: {p}: cannot read the recording: {type(exc).__name__}: {exc}",
                  file=sys.stderr)
            return 2
    # the files of a resumed session (same session id) are one group
    by_sid: dict[str, list] = {}
    for s in loaded:
        by_sid.setdefault(s.session_id or s.path, []).append(s)
    groups: list[dict] = []
    sessions = []
    skipped: list[str] = []
    for parts in by_sid.values():
        parts.sort(key=_part_number)
        session = merge_sessions(parts)
        if not session.trials:
            skipped.append(session.path)
            continue
        sessions.append(session)
        groups.append(analyse_session(
            session, window_s=args.rho_window, n_replications=args.replications, seed=args.seed,
            sim_dt=args.sim_dt, coupling_source=args.coupling_source, jitter_std=args.jitter,
            replicate=args.replications > 0, coupling_normalization=args.coupling_normalization,
            coupling_lag=args.coupling_lag))
    for path in skipped:
        print(f"chronos-analyze: {path}: no trial recorded, nothing to analyse"
              + (" (left out)" if groups else ""), file=sys.stderr)
    if not groups:
        return 2
    result = {"groups": groups}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        figs = []
        if not args.no_figures:
            try:
                figs = make_figures(groups, out, sessions)
            except ImportError as exc:  # matplotlib comes with the viz extra
                print(f"chronos-analyze: no figures ({exc}; install chronos-py[viz])", file=sys.stderr)
        (out / "report.md").write_text(render_markdown(groups, figs), encoding="utf-8")
        (out / "analysis.json").write_text(json.dumps(result, indent=1, allow_nan=False),
                                           encoding="utf-8")
        print(f"chronos-analyze: wrote {out / 'report.md'}", file=sys.stderr)
    if args.json:
        json.dump(result, sys.stdout, indent=1, allow_nan=False)
        sys.stdout.write("\n")
    elif not args.out:
        sys.stdout.write(render_markdown(groups))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
