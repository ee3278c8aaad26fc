"""chronos-server's console options (``--console HOST:PORT``, ``--no-console``) and its start.

On by default at 127.0.0.1:8080. When that default port is taken (another session on the same
computer), the next free one of 8081-8099 (else any free port) is used and said so; an address given with
``--console`` that cannot be bound is an error. The token is the secrets file's
``console.token`` when ``--secrets`` gives one, else a fresh random one.
"""

from __future__ import annotations

import argparse
import sys

from chronos_py.console.server import DEFAULT_HOST, DEFAULT_PORT, ConsoleServer, parse_hostport

FALLBACK_PORTS = (*range(DEFAULT_PORT + 1, DEFAULT_PORT + 20), 0)


def add_console_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("experimenter's console (docs/console.md)")
    g.add_argument("--console", default=None, metavar="HOST:PORT",
                   help=f"serve the web console here (default {DEFAULT_HOST}:{DEFAULT_PORT}; a "
                        "non-loopback address is announced with a warning)")
    g.add_argument("--no-console", action="store_true", help="no web console")


def check_console_args(args) -> tuple[str, int] | None:
    """(host, port) to serve on, or None with --no-console; ValueError on a bad address."""
    if args.no_console:
        if args.console:
            raise ValueError("--console and --no-console exclude each other")
        return None
    return parse_hostport(args.console) if args.console else (DEFAULT_HOST, DEFAULT_PORT)


def open_console(args, coord, desk=None, secrets=None, *, stream=None, err=None,
                 **server_kw) -> ConsoleServer | None:
    """Start the console over ``coord`` (and ``desk``), print its ``CONSOLE`` line on ``stream``
    (stdout) and a non-loopback warning on ``err`` (stderr); None with --no-console.
    ``secrets``: the loaded Secrets (its ``console.token``, if any); ``server_kw`` go to
    :class:`ConsoleServer` (e.g. the participant pages' ``routes``)."""
    where = check_console_args(args)
    if where is None:
        return None
    stream, err = stream or sys.stdout, err or sys.stderr
    token = secrets.console.token if secrets is not None and secrets.console is not None else None
    host, port = where
    ports = [port] if args.console else [port, *FALLBACK_PORTS]
    for i, p in enumerate(ports):
        console = ConsoleServer.for_session(coord, desk, host=host, port=p, token=token, **server_kw)
        try:
            console.start()
        except OSError:
            if i == len(ports) - 1:
                raise
            continue
        if i > 0:
            print(f"console: port {port} is in use; serving on {console.port}", file=err, flush=True)
        print(console.banner(), file=stream, flush=True)
        if console.warning():
            print(console.warning(), file=err, flush=True)
        return console
    return None
