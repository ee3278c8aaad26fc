"""chronos-synth --participants 1-5 --profile alderisio2017_group1 --connect tcp/127.0.0.1:7447

Synthetic humans for headless sessions: each subscribes to its own view, estimates the phases of
the balls it sees (Algorithm 1) after a visuomotor reaction delay, integrates its own Kuramoto
dynamics (natural frequency with per-step jitter, coupling) and publishes its hand position at
40 Hz with asymmetric amplitudes and motor noise (see chronos_py.clients.synth). Without
--profile a built-in default is used. Without --session they join the one session live on the
router (listing the ids and stopping when several are). Ends on the session's "end" event, after
--duration seconds, or on Ctrl-C.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys


def build_parser() -> argparse.ArgumentParser:
    from chronos_py.wire.zconfig import add_zenoh_args

    p = argparse.ArgumentParser(prog="chronos-synth", description=__doc__.split("\n\n")[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--participants", default="1-5", help="ids: N (=1..N), 1-5, or 1,3,4 (default 1-5)")
    p.add_argument("--profile", default=None, help="participant profile (bundled name or YAML path)")
    p.add_argument("--session", default=None,
                   help="session id, the key prefix the server printed (default: the one session live "
                        "on the router; when several are live they are listed and this is required; with "
                        "--secrets the router shows each account its own "
                        "session only, docs/security.md)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.add_argument("--no-exit-on-end", action="store_true", help="keep running after the 'end' event")
    p.add_argument("--rate", type=float, default=40.0, help="publish rate, Hz (default 40)")
    p.add_argument("--align-lead-ms", type=float, default=None, metavar="MS",
                   help="phase-lock publishing to MS ms before the server's tick (shorter wait)")
    p.add_argument("--secrets", default=None, metavar="FILE",
                   help="account(s) when the server requires authentication (or $CHRONOS_SECRETS): a "
                        "file with user + password, or a secrets file with an account covering these "
                        "participants; passwords never on the command line")
    p.add_argument("--parent-pid", type=int, default=None, metavar="PID",
                   help="end when process PID ends, even if it is killed (chronos-server --synthetic "
                        "sets it to its own pid)")
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level (default: warnings only)")
    add_zenoh_args(p, default_mode="client", default_connect=("tcp/127.0.0.1:7447",))
    from chronos_py.security.tls import add_tls_args
    add_tls_args(p, "client")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the program; returns its exit code. As the program itself (``argv`` None) the process
    ends there once everything is closed (:func:`chronos_py.cli.lifecycle.end_process`)."""
    rc = _main(argv)
    if argv is None:
        from chronos_py.cli.lifecycle import end_process
        end_process(rc)
    return rc


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s chronos-synth %(levelname)s %(message)s")
    from chronos_py.clients.synth import SynthRunner
    from chronos_py.clients.synth_model import default_humans, humans_from_profile
    from chronos_py.server.trial import parse_participants
    from chronos_py.wire.zconfig import config_from_args

    try:
        pids = parse_participants(args.participants)
        if args.session is not None:
            from chronos_py.wire import keys
            keys.check_session(args.session)
        if args.profile:
            from chronos_py.profiles import ProfileError, load_profile
            try:
                profile = load_profile(args.profile)
            except ProfileError as e:
                print(f"chronos-synth: {e}", file=sys.stderr)
                return 2
            humans = humans_from_profile(profile, pids, args.seed)
        else:
            humans = default_humans(pids, args.seed)
        cfg, _, connect = config_from_args(args)
        from chronos_py.security.tls import apply_tls
        cfg = apply_tls(cfg, args)
        from chronos_py.security import (apply_client_auth, load_credentials, refuse_secrets_in_cfg,
                                         resolve_secrets_path)
        refuse_secrets_in_cfg(args.cfg)
        secrets_path = resolve_secrets_path(args.secrets)
        if secrets_path is not None:     # SecretsError is a ValueError
            cfg = apply_client_auth(cfg, load_credentials(secrets_path, list(pids)))
    except ValueError as e:
        print(f"chronos-synth: {e}", file=sys.stderr)
        return 2
    runner = SynthRunner(humans, cfg, session=args.session, seed=args.seed, rate_hz=args.rate,
                         duration_s=args.duration, exit_on_end=not args.no_exit_on_end,
                         align_lead_ms=args.align_lead_ms)

    def _stop(*_):
        runner.stop_event.set()

    if args.parent_pid is not None:
        from chronos_py.cli.lifecycle import die_with_parent
        die_with_parent(args.parent_pid, runner.stop_event.set)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    from chronos_py.wire.discovery import NoSession, SeveralSessions
    try:
        with runner:
            sent = runner.run()
    except (NoSession, SeveralSessions) as e:
        print(f"chronos-synth: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 - e.g. cannot connect
        print(f"chronos-synth: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    logging.getLogger("chronos.synth").info("participants %s sent %d samples, received %d views",
                                            pids, sent, runner.views_received)
    return 0


if __name__ == "__main__":
    sys.exit(main())
