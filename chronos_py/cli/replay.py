"""chronos-replay recordings/session.mcap --save session.rrd

Convert a session recording (MCAP) into a Rerun recording: timelines ``wall_clock``, ``tick`` and
one per trial (``trial_00``, ...); every participant's position and phase, the avatar's position,
phase and omega_a, r_net(t) and r_tot(t), trial events and questionnaire answers as text logs, and
a 2D view of the balls as each participant saw them (``views/p<id>``).

Exactly one output: ``--save out.rrd`` (open later with ``rerun out.rrd``), ``--spawn`` (start a
Rerun viewer) or ``--connect ADDR`` (a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy).
Exit status 0; 1 if the viewer does not take the data (``--timeout``); 2 on bad arguments or an
unreadable recording.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="chronos-replay", description=__doc__.split("\n\n")[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording", help="session recording (.mcap), finished or recovered")
    out = ap.add_mutually_exclusive_group(required=True)
    out.add_argument("--save", metavar="OUT.rrd", help="write a Rerun file")
    out.add_argument("--spawn", action="store_true", help="start a Rerun viewer and stream to it")
    out.add_argument("--connect", metavar="ADDR", help="stream to a running Rerun viewer (gRPC URL)")
    ap.add_argument("--timeout", type=float, default=20.0, metavar="S",
                    help="with --spawn/--connect: give up after S seconds if the viewer does not take "
                         "the data (default 20)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    src = Path(args.recording)
    if not src.is_file():
        print(f"chronos-replay: {src}: no such recording", file=sys.stderr)
        return 2
    import rerun as rr

    from chronos_py.replay.convert import replay_recording
    from chronos_py.replay.entities import APPLICATION_ID

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=src.stem)
    if args.save:
        Path(args.save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(args.save)
    elif args.spawn:
        rec.spawn()
    else:
        rec.connect_grpc(args.connect)
    undelivered = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            stats = replay_recording(src, rec)
    except Exception as exc:  # noqa: BLE001 - name the file
        print(f"chronos-replay: {src}: cannot replay: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    finally:
        try:
            # a viewer that is not there must not hang us: wait a bounded time for delivery
            rec.flush(timeout_sec=1e38 if args.save else args.timeout)
        except Exception as exc:  # noqa: BLE001
            undelivered = exc
        rec.disconnect()
    if undelivered is not None:
        print(f"chronos-replay: the viewer at {args.connect or 'the spawned viewer'} did not take the "
              f"data within {args.timeout} s ({undelivered}); is it running?", file=sys.stderr)
        return 1
    where = args.save or args.connect or "the spawned viewer"
    note = " (recording truncated: replayed up to its last complete chunk)" if stats.truncated else ""
    if stats.skipped:
        note += " (malformed records skipped: " + ", ".join(f"{k} {t}" for t, k in stats.skipped.items()) + ")"
    print(f"chronos-replay: {stats.ticks} ticks, {len(stats.trials)} trials, "
          f"{sum(stats.rows.values())} rows on {len(stats.rows)} entities -> {where}{note}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
