"""Zenoh configuration from Zenoh's standard command-line flags.

The flags are those of the Zenoh examples and ``zenohd``: ``-m/--mode``, ``-e/--connect``,
``-l/--listen``, ``-c/--config FILE``, ``--cfg KEY:VALUE`` (JSON5 value), and
``--no-multicast-scouting``. :func:`free_tcp_port` resolves ``tcp/HOST:0`` to a real free port
(Zenoh does not report the port it bound), so the caller can pass the real endpoint on.
"""

from __future__ import annotations

import argparse
import json
import re
import socket
from typing import Sequence

import zenoh


def add_zenoh_args(parser: argparse.ArgumentParser, default_mode: str = "client",
                   default_listen: Sequence[str] = (), default_connect: Sequence[str] = ()) -> None:
    g = parser.add_argument_group("zenoh (standard flags)")
    g.add_argument("-m", "--mode", choices=("router", "peer", "client"), default=None,
                   help=f"zenoh session mode (default {default_mode}; 'client' when only --connect "
                        "is given, i.e. joining an existing router instead of embedding one)")
    g.add_argument("-e", "--connect", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable)"
                        + (f"; default {', '.join(default_connect)}" if default_connect else ""))
    g.add_argument("-l", "--listen", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable; port 0 = pick a "
                        "free port)" + (f"; default {', '.join(default_listen)}" if default_listen else ""))
    g.add_argument("-c", "--config", default=None, metavar="FILE", help="zenoh JSON5 config file")
    g.add_argument("--cfg", action="append", default=[], metavar="KEY:VALUE",
                   help="zenoh config entry, e.g. --cfg 'transport/shared_memory/enabled:false'")
    g.add_argument("--no-multicast-scouting", action="store_true",
                   help="disable multicast scouting (use explicit endpoints)")
    parser.set_defaults(_zenoh_default_mode=default_mode, _zenoh_default_listen=list(default_listen),
                        _zenoh_default_connect=list(default_connect))


def free_tcp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


_PORT0 = re.compile(r"^(tcp|udp)/(.+):0$")


def resolve_port0(endpoints: Sequence[str]) -> list[str]:
    """Replace ``tcp/HOST:0`` by ``tcp/HOST:<a free port>``."""
    out = []
    for ep in endpoints:
        m = _PORT0.match(ep)
        if m:
            host = m.group(2).strip("[]")
            bind = "0.0.0.0" if host in ("0.0.0.0", "*") else host
            out.append(f"{m.group(1)}/{m.group(2)}:{free_tcp_port(bind)}")
        else:
            out.append(ep)
    return out


def make_config(mode: str = "client", listen: Sequence[str] = (), connect: Sequence[str] = (),
                config_file: str | None = None, entries: Sequence[str] = (),
                multicast_scouting: bool = True) -> zenoh.Config:
    """Build a ``zenoh.Config``; ``entries`` are ``KEY:VALUE`` strings (JSON5 values)."""
    cfg = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if not multicast_scouting:
        cfg.insert_json5("scouting/multicast/enabled", "false")
    for e in entries:
        if ":" not in e:
            raise ValueError(f"--cfg {e!r}: expected KEY:VALUE")
        k, v = e.split(":", 1)
        try:
            cfg.insert_json5(k, v)
        except Exception as err:  # zenoh raises ZError
            raise ValueError(f"--cfg {e!r}: {err}") from None
    return cfg


def config_from_args(args: argparse.Namespace) -> tuple[zenoh.Config, list[str], list[str]]:
    """(config, resolved listen endpoints, connect endpoints) from :func:`add_zenoh_args` flags.

    When ``--connect`` is given and ``--listen`` is not, nothing is listened on (the session
    joins an existing router instead of embedding one).
    """
    connect = list(args.connect or (getattr(args, "_zenoh_default_connect", []) if not args.listen else []))
    if args.listen:
        listen = list(args.listen)
    elif args.connect:
        listen = []
    else:
        listen = list(getattr(args, "_zenoh_default_listen", []))
    listen = resolve_port0(listen)
    mode = args.mode
    if mode is None:
        mode = getattr(args, "_zenoh_default_mode", "client")
        if mode == "router" and args.connect and not args.listen:
            mode = "client"  # join the existing router mesh; do not open a router of our own
    args.mode = mode
    cfg = make_config(mode, listen, connect, args.config, args.cfg,
                      multicast_scouting=not args.no_multicast_scouting)
    return cfg, listen, connect


def loopback_endpoint(listen_endpoint: str) -> str:
    """An endpoint a local process can connect to for a listen endpoint (0.0.0.0 -> 127.0.0.1)."""
    return re.sub(r"^(tcp|udp)/(0\.0\.0\.0|\*|\[::\])", r"\1/127.0.0.1", listen_endpoint)
