"""chronos-client --participant 3 --connect tcp/192.168.1.10:7447

The participant's screen: the own ball (blue) follows the input device with no network delay, the
balls of the participant's view (orange) move as the server routes them, one per row in slot
order; the trial state (waiting, countdown, trial, rest, end), the questionnaire after each trial
(click the ball you think was the virtual player, or "none") and the connection status are shown.
Hand positions are published at exactly 40 Hz on a thread of their own, whatever the frame rate.

Input: ``--input mouse`` (default), ``keyboard`` (left/right arrows), ``file:PATH`` (a recorded
CSV ``time_ns,x``, e.g. written with ``--save-input``), ``leap`` (Ultraleap's Python bindings).
``--check`` tests the device and exits (a Leap without its bindings or tracking service says so).
Keys: F11 toggles fullscreen, Ctrl+Q quits. Exit codes: 0 session over / window closed,
2 bad arguments or input device unavailable, 3 the server rejected this participant number.
Installs with the ``client`` extra only (no torch).
"""

from __future__ import annotations

import argparse
import secrets
import sys

from chronos_py.wire import keys

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def build_parser() -> argparse.ArgumentParser:
    from chronos_py.wire.zconfig import add_zenoh_args

    p = argparse.ArgumentParser(prog="chronos-client", description=__doc__.split("\n\n")[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--participant", "-p", type=int, default=None, metavar="N",
                   help="this computer's participant number (1, 2, ...), as given by the experimenter "
                        "(required, except with --check)")
    p.add_argument("--check", action="store_true",
                   help="test the input device (--input) and exit: 0 when it works, 2 with what is "
                        "wrong (no window, no network)")
    p.add_argument("--session", default=None, metavar="ID",
                   help="session id, the key prefix the server printed (default: the one session live "
                        "on the server's router; when several are live the client lists them and this "
                        "is required; with --secrets the router shows each account its own "
                        "session only, docs/security.md)")
    p.add_argument("--input", default="mouse", metavar="DEVICE",
                   help="mouse (default), keyboard, file:PATH (recorded CSV time_ns,x) or leap")
    p.add_argument("--keyboard-speed", type=float, default=15.0, metavar="UNITS_PER_S",
                   help="keyboard ball speed, screen units per second (track = 10 units; default 15)")
    p.add_argument("--leap-range", default="-150,150", metavar="LO,HI",
                   help="Leap Motion fingertip x range in mm mapped to the track's ends (default -150,150)")
    p.add_argument("--leap-hand", choices=("any", "left", "right"), default="any",
                   help="which hand the Leap Motion follows: any (the first it sees; default), left or right")
    p.add_argument("--fullscreen", action="store_true", help="open fullscreen (F11 toggles)")
    p.add_argument("--size", default="1024x640", metavar="WxH", help="window size in pixels (default 1024x640)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of the drawing (default: the display's refresh rate); "
                        "the 40 Hz publishing does not depend on it")
    p.add_argument("--align-lead-ms", type=float, default=3.0, metavar="MS",
                   help="publish this long before the server's tick, phase-locked to the views' arrival "
                        "(cuts the wait for the tick from 0-25 ms to about this; default 3)")
    p.add_argument("--no-align", action="store_true", help="free-running 40 Hz, not locked to the server's tick")
    p.add_argument("--save-input", default=None, metavar="FILE",
                   help="also write the published positions to FILE (a file usable with --input file:FILE)")
    p.add_argument("--screenshots", default=None, metavar="DIR",
                   help="save one PNG (+ JSON of what was drawn) of each screen the first time it is shown")
    p.add_argument("--max-seconds", type=float, default=None, help="quit after this many seconds")
    p.add_argument("--linger", type=float, default=5.0, metavar="S",
                   help="seconds the end screen stays before the client quits (default 5)")
    p.add_argument("--stay", action="store_true", help="keep the window open when the session is over")
    p.add_argument("--secrets", default=None, metavar="FILE",
                   help="this participant's account (user + password) when the server requires one; "
                        "or $CHRONOS_SECRETS; passwords never on the command line")
    p.add_argument("--instance", type=int, default=None,
                   help="this client's instance id (default: random; tells two clients with one number apart)")
    add_zenoh_args(p, default_mode="client", default_connect=(DEFAULT_ENDPOINT,))
    from chronos_py.security.tls import add_tls_args
    add_tls_args(p, "client")
    return p


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size {text!r}: expected WxH, e.g. 1024x640") from None
    if w < 320 or h < 240:
        raise ValueError(f"--size {text!r}: at least 320x240")
    return w, h


#: How long ``--check`` waits for the Leap service's first tracking frame.
LEAP_WAIT_S = 3.0


def check_device(spec: str, leap_range: str = "-150,150", leap_hand: str = "any",
                 keyboard_speed: float = 15.0, out=None, leap_wait_s: float = LEAP_WAIT_S) -> int:
    """``--check``: open the input device as a session would, say whether it works (exit code)."""
    import time

    from chronos_py.clients.gui.input_devices import (InputDeviceUnavailable, make_device,
                                                      read_input_file)

    out = out or sys.stdout

    def say(ok: bool, msg: str) -> int:
        print(f"chronos-client --check: input {spec}: {'OK' if ok else 'NOT USABLE'}: {msg}",
              file=out if ok else sys.stderr, flush=True)
        return 0 if ok else 2

    kind, _, arg = spec.partition(":")
    try:
        lo, hi = (float(v) for v in leap_range.split(","))
    except ValueError:
        return say(False, f"--leap-range {leap_range!r}: expected LO,HI in mm, e.g. -150,150")
    if kind in ("mouse", "keyboard"):
        import os
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as err:
            return say(False, f"pygame is not installed ({err}); pip install chronos-py[client]")
        try:
            pygame.display.init()
            surface = pygame.display.set_mode((320, 240))
            driver = pygame.display.get_driver()
            surface.fill((0, 0, 0))
        except pygame.error as err:
            return say(False, f"no display to open a window on ({err}); a participant PC needs "
                              "a desktop session (DISPLAY / WAYLAND_DISPLAY)")
        finally:
            pygame.display.quit()
        what = "the pointer moves" if kind == "mouse" else "the left/right arrow keys move"
        note = (f"; display driver {driver} draws nowhere visible (no desktop session?)"
                if driver in ("dummy", "offscreen") else f", display driver {driver}")
        return say(True, f"pygame {pygame.version.ver}{note}; {what} the ball")
    try:
        device = make_device(spec, keyboard_speed=keyboard_speed, leap_range_mm=(lo, hi),
                             leap_hand=leap_hand)
    except (InputDeviceUnavailable, ValueError) as err:
        return say(False, str(err))
    try:
        if kind == "file":
            ts, xs = read_input_file(arg)
            return say(True, f"{len(ts)} samples over {(ts[-1] - ts[0]) / 1e9:.3g} s, "
                             f"x in [{min(xs):.3g}, {max(xs):.3g}]")
        t_end = time.monotonic() + leap_wait_s
        while time.monotonic() < t_end and not getattr(device, "frames", 0):
            time.sleep(0.05)
        frames = getattr(device, "frames", 0)
        if not frames:
            return say(False, f"connected to the Leap bindings, but no tracking frame in "
                              f"{leap_wait_s:g} s: is the Ultraleap tracking service running, and "
                              "the device plugged in?")
        time.sleep(0.5)
        hand = "a hand is tracked" if device.tracking else "no hand over the device right now"
        return say(True, f"{device.frames} tracking frames from the Ultraleap service; {hand}")
    finally:
        device.close()


def main(argv: list[str] | None = None) -> int:
    """Run the program; returns its exit code. As the program itself (``argv`` None) the process
    ends there once everything is closed (:func:`chronos_py.cli.lifecycle.end_process`)."""
    rc = _main(argv)
    if argv is None:
        from chronos_py.cli.lifecycle import end_process
        end_process(rc)
    return rc


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.check:
        return check_device(args.input, args.leap_range, args.leap_hand, args.keyboard_speed)
    if args.participant is None:
        parser.error("the following arguments are required: --participant/-p")
    from chronos_py.wire.zconfig import config_from_args

    from chronos_py.clients.gui.app import ParticipantApp
    from chronos_py.clients.gui.input_devices import InputDeviceUnavailable, make_device
    from chronos_py.clients.gui.link import ParticipantLink
    from chronos_py.clients.gui.screen import Layout

    def fail(msg: str) -> int:
        print(f"chronos-client: {msg}", file=sys.stderr)
        return 2

    try:
        keys.presence(args.session or keys.DEFAULT_SESSION, args.participant)
    except ValueError as err:
        return fail(str(err))
    try:
        size = _parse_size(args.size)
        lo, hi = (float(v) for v in args.leap_range.split(","))
    except ValueError as err:
        if "--size" in str(err):
            return fail(str(err))
        return fail(f"--leap-range {args.leap_range!r}: expected LO,HI in mm, e.g. -150,150")
    try:
        from chronos_py.security import (apply_client_auth, load_credentials, refuse_secrets_in_cfg,
                                         resolve_secrets_path)

        refuse_secrets_in_cfg(args.cfg)
        secrets_path = resolve_secrets_path(args.secrets)
        account = load_credentials(secrets_path, [args.participant]) if secrets_path else None
        from chronos_py.security.tls import apply_tls
        apply_tls(config_from_args(args)[0], args)  # validate the zenoh and TLS flags once, before a window
    except ValueError as err:  # SecretsError is a ValueError
        return fail(str(err))

    def zenoh_config():
        return apply_client_auth(apply_tls(config_from_args(args)[0], args), account)

    try:
        device = make_device(args.input, track_px=Layout(*size).track_px, keyboard_speed=args.keyboard_speed,
                             leap_range_mm=(lo, hi), leap_hand=args.leap_hand)
    except (InputDeviceUnavailable, ValueError) as err:
        return fail(str(err))
    instance = args.instance or (secrets.randbelow(2**53 - 2) + 1)
    endpoints = ", ".join(args.connect or [DEFAULT_ENDPOINT])

    def link_factory(model):
        return ParticipantLink(model, args.participant, args.session, zenoh_config,
                               instance=instance, device=device.kind,
                               log=lambda m: print(m, flush=True))

    print(f"chronos-client: participant {args.participant}, input {args.input}, server {endpoints}", flush=True)
    app = ParticipantApp(args.participant, device, link_factory, endpoint=endpoints, size=size,
                         fullscreen=args.fullscreen, fps=args.fps,
                         exit_after_end_s=None if args.stay else max(0.0, args.linger), max_seconds=args.max_seconds,
                         screenshot_dir=args.screenshots, save_input=args.save_input,
                         align_lead_ms=None if args.no_align else args.align_lead_ms,
                         log=lambda m: print(m, flush=True))
    try:
        with app:
            code = app.run()
            pub, link = app.publisher, app.link
            print(f"chronos-client: published {pub.sent} samples at {app.rate_hz:g} Hz "
                  f"({pub.missed} deadlines missed, {link.hand_dropped} dropped while disconnected, "
                  f"{sum(link.bad_messages.values())} bad messages from the server)", flush=True)
    except KeyboardInterrupt:
        code = 0
    return code


if __name__ == "__main__":
    sys.exit(main())
