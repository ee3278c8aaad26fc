"""chronos-server --listen tcp/0.0.0.0:7447 --participants 5 --synthetic 5 --avatar ca --duration 30

The session server: embeds a Zenoh router (``--listen``, default tcp/0.0.0.0:7447; or joins an
existing router with ``--connect``), runs the 40 Hz coordinator (Algorithm 1 per participant, the
avatar, one view per participant per tick) and either

- a *protocol* (``--protocol five_conditions.yaml``, recorded to ``--record DIR``, resumable with
  ``--resume REC``; see chronos_py.protocol), or
- a *free session*: a one-trial protocol run by the same session machine (chronos_py.protocol.free):
  waiting -> countdown -> trial (ring graph unless ``--graph``; avatar from
  ``--avatar ca|naive|fixed|none``) for ``--duration`` seconds (until Ctrl-C without it) ->
  optional questionnaire -> end.

``--synthetic N`` (or ``1-5``) also starts that many synthetic humans (chronos-synth) in a child
process connected to this server, and gives them this session's id. The first line on stdout is
``LISTENING <endpoint>`` with the real port (``:0`` picks a free one), the second
``SESSION <id>``: the key prefix ``chronos/<id>/`` (the session's own generated id unless
``--session`` chooses one), which clients find on the router by themselves.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

log = logging.getLogger("chronos.server")


def build_parser() -> argparse.ArgumentParser:
    from chronos_py.policy import DEFAULT_CA_POLICY
    from chronos_py.wire.zconfig import add_zenoh_args

    p = argparse.ArgumentParser(prog="chronos-server", description=__doc__.split("\n", 2)[2].strip(),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--session", default=None, metavar="ID",
                   help="session id: the key prefix chronos/<ID>/ of every message, printed as "
                        "'SESSION <ID>' and recorded (default: the session's own generated id, so "
                        "that sessions on one network or router never share keys; clients find it "
                        "on the router)")
    g = p.add_argument_group("protocol (chronos_py.protocol)")
    g.add_argument("--protocol", default=None, help="protocol YAML (bundled name or path)")
    g.add_argument("--record", default=None, metavar="DIR", help="recording folder (default recordings/ "
                                                                 "with --protocol, the resumed "
                                                                 "recording's folder with --resume; "
                                                                 "none otherwise)")
    g.add_argument("--resume", default=None, metavar="RECORDING", help="resume the session of RECORDING")
    g.add_argument("--seed", type=int, default=None, help="schedule / slot seed")
    f = p.add_argument_group("free session (without --protocol)")
    f.add_argument("--participants", default="5", help="roster: N (=1..N), 1-5 or 1,3,4 (default 5)")
    f.add_argument("--graph", default="ring", choices=("ring", "complete", "star", "path", "solo", "custom"),
                   help="who sees whom: ring (default), complete, star, path, solo (nobody), or custom "
                        "(--edges)")
    f.add_argument("--edges", default=None, help="custom graph edges by participant id, e.g. 1-2,2-3 "
                                                 "(i-j: i sees j, and j sees i unless --directed)")
    f.add_argument("--directed", action="store_true", help="directed graph")
    f.add_argument("--avatar", default="none", choices=("ca", "naive", "fixed", "none"),
                   help="the virtual player: ca (a trained policy, --policy), naive, fixed (constant "
                        "frequency, --fixed-omega) or none (default)")
    f.add_argument("--policy", default=DEFAULT_CA_POLICY,
                   help="CA policy (bundled name or path; default %(default)s, the default CA, docs/policies.md)")
    f.add_argument("--fixed-omega", type=float, default=4.0, help="fixed avatar frequency, rad/s")
    f.add_argument("--avatar-coupling", type=float, default=1.25, help="avatar coupling c (c / neighbours)")
    f.add_argument("--duration", type=float, default=None, help="trial length, s (default: until Ctrl-C)")
    f.add_argument("--countdown", type=float, default=3.0, help="countdown, s (default 3)")
    f.add_argument("--wait-timeout", type=float, default=60.0,
                   help="start anyway after S seconds of waiting for the roster (default 60)")
    f.add_argument("--questionnaire", action="store_true", help="ask the avatar question after the trial")
    f.add_argument("--questionnaire-timeout", type=float, default=10.0, metavar="S",
                   help="seconds each participant has to answer the questionnaire (default 10)")
    s = p.add_argument_group("synthetic humans")
    s.add_argument("--synthetic", default=None, metavar="N|IDS",
                   help="start synthetic humans: N (=1..N) or ids like 1-2")
    s.add_argument("--synthetic-profile", default=None, metavar="NAME|PATH",
                   help="the synthetic humans' participant profile (bundled name in participants/, or a "
                        "YAML path; default: chronos-synth's built-in humans)")
    s.add_argument("--synthetic-seed", type=int, default=0,
                   help="seed of the synthetic humans' random draws (default 0)")
    s.add_argument("--synthetic-cfg", action="append", default=[], metavar="KEY:VALUE",
                   help="a zenoh config entry for the synthetic humans only, e.g. their client "
                        "certificate for mutual TLS (repeatable; the server's own transport/ and connect/ "
                        "--cfg entries, --max-message-size and --tls-ca are passed on to them as well)")
    t = p.add_argument_group("coordinator")
    t.add_argument("--tick-hz", type=float, default=40.0,
                   help="coordinator rate: ticks (one view per participant each) per second (default 40)")
    t.add_argument("--realtime", action="store_true",
                   help="run the tick thread (and, below it, the hand-sample ingest thread) with "
                        "SCHED_FIFO (Linux, root/CAP_SYS_NICE) and lower the GIL switch interval to "
                        "0.25 ms: less jitter")
    t.add_argument("--post-view-pause-ms", type=float, default=1.0,
                   help="the tick thread sleeps this long after its last view, so that Zenoh's threads "
                        "have the cores to send the views before the tick's other work (0: no pause)")
    t.add_argument("--prepare-lead-ms", type=float, default=1.0,
                   help="prepare each tick's views this long before its deadline (at least); the "
                        "tick then re-formats only those with samples that arrived since (0: all "
                        "at the deadline)")
    t.add_argument("--avatar-integration", choices=("policy", "tick"), default="policy",
                   help="policy: substeps at the policy's dt (default); tick: one step per tick")
    t.add_argument("--rerun", action="store_true", help="stream a live Rerun view (spawns a viewer)")
    t.add_argument("--rerun-connect", default=None, metavar="URL", help="stream to a running Rerun viewer")
    t.add_argument("--rerun-save", default=None, metavar="PATH", help="write the live view to an .rrd file")
    ls = p.add_argument_group("Lab Streaming Layer (docs/lsl.md)")
    ls.add_argument("--lsl", action="store_true",
                    help="publish the hand positions, the avatar, the phase estimates and the trial "
                         "markers as LSL streams, stamped on LSL's clock (pylsl: the lsl extra)")
    ls.add_argument("--lsl-resync", type=float, default=10.0, metavar="S",
                    help="re-measure the server clock -> LSL clock offset every S seconds "
                         "(default 10; each measurement is recorded on /lsl_clock)")
    p.add_argument("--secrets", default=None, metavar="FILE",
                   help="accounts for Zenoh user/password authentication and the router's per-participant "
                        "access control (or $CHRONOS_SECRETS; docs/security.md); passwords are never "
                        "taken from the command line. Without it the server runs UNAUTHENTICATED")
    p.add_argument("--zenoh-log", default=None, metavar="FILTER",
                   help="route Zenoh's own log into this server's log with this filter (RUST_LOG syntax; "
                        "'security' = warnings, failed logins and ACL denials, the default with --secrets; "
                        "'logins' = without the ACL's per-message lines, for large sessions; "
                        "'off' = not at all, the default without)")
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level (default: warnings only)")
    from chronos_py.console.cli import add_console_args
    add_console_args(p)
    from chronos_py.console.web_cli import add_web_args
    add_web_args(p)
    add_zenoh_args(p, default_mode="router", default_listen=("tcp/0.0.0.0:7447",))
    from chronos_py.security.tls import add_tls_args
    add_tls_args(p, "server")
    return p


def _rejections_line(coord) -> str | None:
    """The session's refused inputs by kind and what the recording kept of them (None: none)."""
    by_kind = coord.stats()["rejected"]
    total = sum(by_kind.values())
    if not total:
        return None
    book = coord.rejection_book
    kinds = ", ".join(f"{k} {n}" for k, n in sorted(by_kind.items(), key=lambda kv: -kv[1]))
    return (f"rejected inputs: {total} ({kinds}); {book.recorded_in_full} recorded in full on /rejected, "
            f"{book.summarized} counted on /rejected_counts")


def _zenoh_log(args, authenticated: bool):
    """Start routing Zenoh's log into ours (chronos_py.security.zlog) when asked or authenticated."""
    from chronos_py.security.zlog import PRESETS, ZenohLogBridge

    choice = args.zenoh_log or ("security" if authenticated else "off")
    if choice == "off":
        return None
    bridge = ZenohLogBridge(PRESETS.get(choice, choice))
    return bridge if bridge.start() else None


def _child_cfg(args) -> list[str]:
    """The --cfg entries a synthetic human started by the server gets: the server's own transport
    and connection settings (TLS, lease, retry, ...) but not its endpoints or mode, then
    --synthetic-cfg (which wins)."""
    out = []
    for e in args.cfg:
        key = e.split(":", 1)[0].strip().strip("/")
        if key.startswith("transport/") or (key.startswith("connect/") and key != "connect/endpoints"):
            out += ["--cfg", e]
    for e in args.synthetic_cfg:
        out += ["--cfg", e]
    return out


def _spawn_synth(pids: str, endpoint: str, session: str, args) -> subprocess.Popen:
    # --parent-pid: they end with this process even when it is killed (chronos_py.cli.lifecycle;
    # PR_SET_PDEATHSIG follows the spawning thread, the main thread here)
    cmd = [sys.executable, "-m", "chronos_py.cli.synth", "--participants", pids, "--connect", endpoint,
           "--session", session, "--seed", str(args.synthetic_seed), "--no-multicast-scouting",
           "--parent-pid", str(os.getpid())]
    if args.synthetic_profile:
        cmd += ["--profile", args.synthetic_profile]
    if args.verbose:
        cmd.append("-v")
    if getattr(args, "_secrets_source", None):   # the same secrets file (a 'multi' account covers them)
        cmd += ["--secrets", args._secrets_source]
    if getattr(args, "max_message_size", None) is not None:
        cmd += ["--max-message-size", str(args.max_message_size)]
    from chronos_py.security.tls import tls_child_args
    cmd += tls_child_args(args) + _child_cfg(args)
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=sys.stdout, stderr=sys.stderr)


def _live_sink(args, base):
    """Tee the recorder with a live Rerun view (LiveRerunSink) when --rerun, --rerun-connect or
    --rerun-save is given."""
    if not (args.rerun or args.rerun_connect or args.rerun_save):
        return base, None
    from chronos_py.recording.writer import Tee
    from chronos_py.replay.live import LiveRerunSink

    live = LiveRerunSink(spawn=bool(args.rerun), connect=args.rerun_connect, save=args.rerun_save)
    live.__enter__()
    return Tee(base, live), live


def _print_integration_notes(policies: dict, tick_dt: float, integration: str) -> None:
    """Once per session: how the avatar's policies are stepped, one line per distinct case."""
    from chronos_py.server.avatar import integration_note

    by_dt: dict[float, list[str]] = {}
    for name, pol in policies.items():
        dt = getattr(pol, "dt", None)
        if dt is not None:
            by_dt.setdefault(float(dt), []).append(Path(str(name)).name)
    for dt, names in by_dt.items():
        what = (f"the avatar's policy {names[0]}" if len(names) == 1
                else f"the avatar's policies {', '.join(names)}")
        note = integration_note(dt, tick_dt, integration, what)
        if note:
            print(f"chronos-server: note: {note[0].upper()}{note[1:]}.", flush=True)


def _free_plan(args, roster: list[int], session: str):
    """The free session's flags as a one-trial protocol plan (chronos_py.protocol.free); its
    recording path is set once the recorder exists."""
    from chronos_py.protocol.free import free_session_plan
    from chronos_py.server.trial import parse_edges

    return free_session_plan(
        roster, session=session, recording_path=None,
        graph=args.graph, directed=args.directed,
        adjacency=parse_edges(args.edges, roster, args.directed) if args.graph == "custom" else None,
        avatar=args.avatar, policy=args.policy, fixed_omega=args.fixed_omega,
        coupling=args.avatar_coupling, duration_s=args.duration, countdown_s=args.countdown,
        wait_timeout_s=args.wait_timeout, questionnaire=args.questionnaire,
        questionnaire_timeout_s=args.questionnaire_timeout, seed=args.seed)


def _free_summary_line(summary, coord) -> str:
    """The free session's closing line: the trial's order parameters and the tick statistics."""
    stopped = [o for o in summary.outcomes if o.status == "stopped"]
    r_net, r_tot = (stopped[-1].r_net, stopped[-1].r_tot) if stopped else (None, None)
    nan = float("nan")
    st = coord.stats()
    answers = sum(a.answered for a in summary.answers)
    return (f"<r_net>={r_net if r_net is not None else nan:.4f} "
            f"<r_tot>={r_tot if r_tot is not None else nan:.4f} ticks={st['ticks']} "
            f"missed_deadlines={st['missed_deadlines']} late_p99_ms={st['late_p99_ns'] / 1e6:.3f} "
            f"proc_p50_ms={st['proc_p50_ns'] / 1e6:.3f} proc_p99_ms={st['proc_p99_ns'] / 1e6:.3f} "
            f"wait_p50_ms={st['wait_p50_ns'] / 1e6:.3f} wait_p99_ms={st['wait_p99_ns'] / 1e6:.3f} "
            f"accepted={st['accepted']} "
            f"rejected={sum(st['rejected'].values())} answers={answers}")


def main(argv: list[str] | None = None) -> int:
    """Run chronos-server; returns its exit code. As the program itself (``argv`` None: the
    console script or ``python -m``) the process ends there, see
    :func:`chronos_py.cli.lifecycle.end_process`."""
    rc = _main(argv)
    if argv is None:
        from chronos_py.cli.lifecycle import end_process
        end_process(rc)
    return rc


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s chronos-server %(levelname)s %(message)s")
    from chronos_py.server import Coordinator
    from chronos_py.server.trial import parse_participants
    from chronos_py.wire import keys
    from chronos_py.wire.zconfig import config_from_args, loopback_endpoint

    try:
        cfg, listen, connect = config_from_args(args)
        from chronos_py.security.tls import apply_tls
        cfg = apply_tls(cfg, args)
        for e in args.synthetic_cfg:
            if ":" not in e:
                raise ValueError(f"--synthetic-cfg {e!r}: expected KEY:VALUE")
        roster = parse_participants(args.participants)
        if args.graph == "custom":
            from chronos_py.server.trial import parse_edges
            parse_edges(args.edges or "", roster, args.directed)  # fail early, before the network
        synth_ids = None
        if args.synthetic:
            synth_ids = parse_participants(args.synthetic)
        if args.session is not None:
            keys.check_session(args.session)
        from chronos_py.console.cli import check_console_args, open_console
        check_console_args(args)
        if args.lsl:
            from chronos_py.lsl import LslUnavailable, require_pylsl
            try:
                require_pylsl()
            except LslUnavailable as e:
                raise ValueError(str(e)) from None
        from chronos_py.console.web_cli import check_web_args
        check_web_args(args)
    except ValueError as e:
        print(f"chronos-server: {e}", file=sys.stderr)
        return 2

    plan = None
    if args.protocol or args.resume:
        try:
            from chronos_py.protocol.session import prepare_session
        except ImportError as e:
            print(f"chronos-server: the protocol runner is not available: {e}", file=sys.stderr)
            return 2
        try:
            plan = prepare_session(args.protocol, args.record, args.resume, args.seed,
                                   session=args.session)
        except Exception as e:  # noqa: BLE001 - ProtocolError / ResumeError carry the message
            print(f"chronos-server: {e}", file=sys.stderr)
            return 2
        session = plan.wire_session  # the key namespace; plan.session_id names the recording
        ids = plan.protocol.ids
        roster = list(ids() if callable(ids) else ids)
        if args.synthetic and args.synthetic.isdigit():
            synth_ids = roster[: int(args.synthetic)]
    else:
        from chronos_py.protocol.session import new_session_id
        session = args.session or new_session_id()  # unique by default: no two sessions share keys
        try:
            free_plan = _free_plan(args, roster, session)
        except ValueError as e:
            print(f"chronos-server: {e}", file=sys.stderr)
            return 2

    from chronos_py.cli.lifecycle import address_in_use_error, in_use_message, listen_in_use
    from chronos_py.console.server import ConsoleBindError
    taken = listen_in_use(listen)
    if taken:  # before anything is opened or written
        print(f"chronos-server: {in_use_message(taken)}", file=sys.stderr)
        return 2

    # access control: usrpwd + ACL on the embedded router, or the server's own account
    # when joining an external router; unauthenticated (with a loud banner) without a secrets file
    from chronos_py.security import RouterSecurity, apply_client_auth, refuse_secrets_in_cfg
    try:
        refuse_secrets_in_cfg(args.cfg)
        security = RouterSecurity.from_args(args.secrets, session)
        if listen:
            cfg = security.apply(cfg, connects_out=bool(connect))
        elif security.secrets is not None and security.secrets.server is not None:
            cfg = apply_client_auth(cfg, security.secrets.server)
    except ValueError as e:
        print(f"chronos-server: {e}", file=sys.stderr)
        return 2
    args._secrets_source = security.source
    if synth_ids and security.secrets is not None:
        try:  # the synthetic humans log in with one account covering all of them
            security.secrets.for_participants(list(synth_ids))
        except ValueError as e:
            print(f"chronos-server: --synthetic {args.synthetic}: {e} (make the secrets file with "
                  f"python -m chronos_py.security generate --with-synth)", file=sys.stderr)
            return 2
    from chronos_py.security.tls import describe_mode, security_mode
    mode = security_mode(cfg, listen, connect, authenticated=security.authenticated,
                         acl=bool(listen) and security.authenticated)
    if listen:
        security.announce(sys.stderr)
    print(describe_mode(mode), file=sys.stderr, flush=True)
    zlog = _zenoh_log(args, security.authenticated)

    endpoint = loopback_endpoint(listen[0]) if listen else (connect[0] if connect else None)
    stop = threading.Event()

    def _on_signal(signum, _frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    synth = None
    console = None
    web = None
    recorder = None
    live = None
    lsl = None
    started = False  # the session ran: its recording is kept whatever happens next
    rc = 0
    try:
        if plan is not None:
            recorder = plan.open_recorder({**_policy_metadata_for(args, session, listen, connect),
                                           "security": mode})
        elif args.record:
            from chronos_py.recording.writer import Recorder
            # a generated id already names the time; a chosen one gets it appended
            name = session if args.session is None else f"{session}-{time.strftime('%Y%m%d-%H%M%S')}"
            rec_path = Path(args.record) / f"{name}.mcap"
            recorder = Recorder(rec_path, session_id=session)
            recorder.add_metadata("security", mode)
            free_plan.recording_path = recorder.path
        sink, live = _live_sink(args, recorder)
        if args.lsl:
            from chronos_py.lsl import LslOutlet
            from chronos_py.recording.writer import Tee
            lsl = LslOutlet(plan.session_id if plan is not None else session, roster,
                            tick_hz=args.tick_hz, resync_s=args.lsl_resync,
                            record=recorder.write if recorder is not None else None)
            sink = Tee(sink, lsl)
        from chronos_py.protocol.feed import CoordinatorFeed
        feed = CoordinatorFeed(sink)  # the session machine's view of the coordinator's records
        coord = Coordinator(session=session, zenoh_config=cfg, sink=feed, roster=set(roster),
                            tick_hz=args.tick_hz, avatar_integration=args.avatar_integration,
                            realtime=args.realtime, prepare_lead_ms=args.prepare_lead_ms,
                            post_view_pause_ms=args.post_view_pause_ms)
        if plan is None and args.avatar == "ca":
            policies = {args.policy: coord.preload_policy(args.policy)}  # before the tick runs:
        elif plan is not None:                                           # torch holds the GIL
            policies = {plan.policies[n]["file"]: coord.preload_policy(plan.policy_path(n))
                        for n in plan.policies}
        else:
            policies = {}
        _print_integration_notes(policies, 1.0 / args.tick_hz, args.avatar_integration)
        if lsl is not None:
            lsl.start(coord.now_ns)
        with coord:
            security.router_opened()  # the router has read its password dictionary: delete it
            # Announced once the session (and the embedded router) is open, so a process that
            # reads this line can connect at once.
            if listen:
                print(f"LISTENING {listen[0]}", flush=True)
            else:
                print(f"CONNECTED {', '.join(connect)}", flush=True)
            # the key prefix chronos/<id>/ (clients find it on the router; --session ID to choose)
            print(f"SESSION {session}", flush=True)
            if plan is None and recorder is not None:
                print(f"recording to {recorder.path}", flush=True)
            if lsl is not None:
                print(f"lsl: streams {', '.join(lsl.source_ids)}; LSL clock (s) = server clock "
                      f"(ns) / 1e9 {lsl.mapping.offset_s:+.6f}", flush=True)
            if synth_ids:
                time.sleep(0.2)  # the router is listening once the session is open
                # one id as a range: a bare number N means participants 1..N to chronos-synth
                synth = _spawn_synth(",".join(f"{p}-{p}" for p in synth_ids), endpoint, session, args)
            from chronos_py.protocol.runner import SessionRun
            machine_sink = recorder  # the session machine's records: also LSL markers
            if lsl is not None:
                from chronos_py.recording.writer import Tee
                machine_sink = Tee(recorder, lsl)
            if plan is not None:
                run = SessionRun(coord, plan, machine_sink, feed)
            else:
                run = SessionRun(coord, free_plan, machine_sink, feed,
                                 progress_every_s=5.0, linger_s=0.3, stop_completes_trial=True,
                                 open_ended_trials=args.duration is None, announce=False)
            # run.desk is the session's OperatorDesk (chronos_py.protocol.operator): the
            # experimenter's controls, participant information and status, from any thread
            from chronos_py.console import web_cli
            web = web_cli.open_web(args, session=session, roster=roster, endpoint=endpoint,
                                   now_ns=coord.now_ns, secrets=security.secrets,
                                   expired=lambda: run.desk.status().state in ("finished", "aborted"))
            console = open_console(args, coord, run.desk, security.secrets, **web_cli.console_kw(web, args))
            web_cli.announce(web, console)
            started = True
            summary = run.run(stop)
            if plan is not None:
                print(summary.render(), flush=True)
                rc = int(summary.exit_code)
            else:
                print(_free_summary_line(summary, coord), flush=True)
            line = _rejections_line(coord)
            if line:
                print(line, flush=True)
            print(describe_mode(mode), flush=True)
            if zlog is not None:
                zlog.close()
                print(zlog.summary(), flush=True)
    except KeyboardInterrupt:
        rc = 130
    except Exception as e:  # noqa: BLE001 - a clear one-line error, then clean up
        if args.verbose:
            log.exception("fatal")
        if isinstance(e, ConsoleBindError):
            print(f"chronos-server: {e.strerror}", file=sys.stderr)
            rc = 2
        elif not started and listen and address_in_use_error(e):  # taken since the check above
            print(f"chronos-server: {in_use_message(', '.join(listen))}", file=sys.stderr)
            rc = 2
        else:
            print(f"chronos-server: {type(e).__name__}: {e}", file=sys.stderr)
            rc = 2 if type(e).__name__ == "PolicyError" else 1  # a bad --policy is a usage error
    finally:
        if console is not None:
            console.close()
        if web is not None:
            web.bridge.close()
        if synth is not None:
            try:
                synth.wait(5)
            except subprocess.TimeoutExpired:
                synth.terminate()
                try:
                    synth.wait(5)
                except subprocess.TimeoutExpired:
                    synth.kill()
        if live is not None:
            live.__exit__(None, None, None)
        if lsl is not None:
            lsl.close()  # its last clock measurement goes into the recording
        if recorder is not None:
            recorder.close()
            if not started and recorder.path is not None:
                # a failed start leaves no stub that would count as a session
                recorder.path.unlink(missing_ok=True)
            elif recorder.path is not None:
                print(f"recording: {recorder.path}", flush=True)
        for s, h in old.items():
            signal.signal(s, h)
        security.close()
    return rc


def _policy_metadata_for(args, session: str, listen: list[str], connect: list[str]) -> dict:
    return {"server": {"tick_hz": str(args.tick_hz), "tick_dt_s": str(1.0 / args.tick_hz),
                       "avatar_integration": args.avatar_integration,
                       "listen": ",".join(listen), "connect": ",".join(connect),
                       "wire_session": session, "realtime": str(bool(args.realtime))}}


if __name__ == "__main__":
    sys.exit(main())
