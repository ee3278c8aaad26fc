"""Zenoh configuration from Zenoh's standard command-line flags.

The flags are those of the Zenoh examples and ``zenohd``: ``-m/--mode``, ``-e/--connect``,
``-l/--listen``, ``-c/--config FILE``, ``--cfg KEY:VALUE`` (JSON5 value); and two chronos
defaults that differ from Zenoh's, for every chronos process (server, client, synthetic humans):

* **multicast scouting off** (``--multicast-scouting`` opts in): with it on, a process finds and
  joins any Zenoh router or peer on the LAN, so two sessions on one network would mix;
  chronos processes use explicit endpoints.
* **a maximum message size** of :data:`MAX_MESSAGE_SIZE` bytes (``--max-message-size``; Zenoh's
  own default is 1 GiB): a larger message is dropped by the receiving Zenoh transport before it
  is reassembled, so it costs at most this much memory and never reaches the application; the
  session goes on. The largest legitimate chronos message, a View of 1000 balls, fits well
  within it. The limit holds on every network link. Zenoh's shared memory (on by default, kept:
  the server's puts to local processes are faster with it) passes a large payload between two
  processes *of one host* as a reference the limit does not see; such a payload still meets the
  codec's own payload check (:data:`chronos_py.wire.codec.MAX_PAYLOAD_BYTES`). A server that hosts untrusted local
  processes turns it off: ``--cfg transport/shared_memory/enabled:false``.

A value set in the ``--config`` file wins over these defaults; an explicit flag and ``--cfg``
entries win over the file. :func:`free_tcp_port` resolves ``tcp/HOST:0`` to a real free port
(Zenoh does not report the port it bound), so the caller can pass the real endpoint on.
"""

from __future__ import annotations

import argparse
import json
import re
import socket
from typing import Sequence

import zenoh

from .codec import MAX_PAYLOAD_BYTES

#: default ``transport/link/rx/max_message_size`` (bytes): the codec's own payload limit
MAX_MESSAGE_SIZE = MAX_PAYLOAD_BYTES
_ZENOH_DEFAULT_MAX_MESSAGE_SIZE = 1 << 30
KEY_MULTICAST = "scouting/multicast/enabled"
KEY_MAX_MESSAGE_SIZE = "transport/link/rx/max_message_size"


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
    g.add_argument("--multicast-scouting", action="store_true",
                   help="turn Zenoh's multicast scouting on (off by default: with it on, this process "
                        "joins any Zenoh router on the LAN, and sessions on one network mix)")
    g.add_argument("--no-multicast-scouting", action="store_true",
                   help="multicast scouting off (the default; accepted for scripts that pass it)")
    g.add_argument("--max-message-size", type=_positive_int, default=None, metavar="BYTES",
                   help=f"largest Zenoh message this process accepts; larger ones are dropped by the "
                        f"transport before they reach the application (default {MAX_MESSAGE_SIZE})")
    parser.set_defaults(_zenoh_default_mode=default_mode, _zenoh_default_listen=list(default_listen),
                        _zenoh_default_connect=list(default_connect))


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of bytes") from None
    if v < 1024:
        raise argparse.ArgumentTypeError(f"{v} bytes is too small (at least 1024)")
    return v


def free_tcp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


_PORT0 = re.compile(r"^(tcp|udp|tls)/(.+):0$")


def resolve_port0(endpoints: Sequence[str]) -> list[str]:
    """Replace ``tcp/HOST:0`` (also ``udp/``, ``tls/``) by the same endpoint with a free port."""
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


def _get(cfg: zenoh.Config, key: str):
    try:
        return json.loads(cfg.get_json(key))
    except Exception:  # noqa: BLE001 - zenoh raises ZError for an unknown key
        return None


def make_config(mode: str = "client", listen: Sequence[str] = (), connect: Sequence[str] = (),
                config_file: str | None = None, entries: Sequence[str] = (),
                multicast_scouting: bool | None = None,
                max_message_size: int | None = None) -> zenoh.Config:
    """Build a ``zenoh.Config``; ``entries`` are ``KEY:VALUE`` strings (JSON5 values).

    ``multicast_scouting``: True/False sets it; None (default) turns it off unless
    ``config_file`` sets it. ``max_message_size``: bytes; None (default) is
    :data:`MAX_MESSAGE_SIZE` unless ``config_file`` sets another value.
    """
    cfg = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    if listen:
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if multicast_scouting is not None or _get(cfg, KEY_MULTICAST) is None:
        cfg.insert_json5(KEY_MULTICAST, json.dumps(bool(multicast_scouting)))
    if max_message_size is not None:
        cfg.insert_json5(KEY_MAX_MESSAGE_SIZE, str(int(max_message_size)))
    elif _get(cfg, KEY_MAX_MESSAGE_SIZE) in (None, _ZENOH_DEFAULT_MAX_MESSAGE_SIZE):
        cfg.insert_json5(KEY_MAX_MESSAGE_SIZE, str(MAX_MESSAGE_SIZE))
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
    if getattr(args, "multicast_scouting", False) and getattr(args, "no_multicast_scouting", False):
        raise ValueError("--multicast-scouting and --no-multicast-scouting contradict each other")
    cfg = make_config(mode, listen, connect, args.config, args.cfg,
                      multicast_scouting=True if getattr(args, "multicast_scouting", False) else None,
                      max_message_size=getattr(args, "max_message_size", None))
    return cfg, listen, connect


def loopback_endpoint(listen_endpoint: str) -> str:
    """An endpoint a local process can connect to for a listen endpoint (0.0.0.0 -> 127.0.0.1)."""
    return re.sub(r"^(tcp|udp|tls|quic)/(0\.0\.0\.0|\*|\[::\])", r"\1/127.0.0.1", listen_endpoint)
