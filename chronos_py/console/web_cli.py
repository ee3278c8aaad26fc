"""chronos-server's browser-participant options (``--web``, ``--web-url``) and their start.

``--web`` adds the participant pages to the console's server (same host and port; it needs the
console) and prints one ``PARTICIPANT <pid> <url>`` line per participant after the ``CONSOLE``
line; the console shows the same links. The pages' WebSockets and their bridge run in a child
process (:mod:`chronos_py.console.pages`), which gets each page's connection from the console's
server; over uvicorn's own TLS (``--web-tls-cert``) they run in the server's process. The bridge
joins the server's router as a Zenoh client; with ``--secrets`` it logs in with the account acting
for the whole roster (a ``multi`` account) and the link tokens are derived from the participants'
accounts.
"""

from __future__ import annotations

import argparse
import sys

from chronos_py.console.bridge import Bridge
from chronos_py.console.participant import Links, ParticipantWeb


def add_web_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("browser participants (docs/online.md)")
    g.add_argument("--web", action="store_true",
                   help="serve the participant pages /p/<pid> on the console's address and print a "
                        "link per participant")
    g.add_argument("--web-url", default=None, metavar="URL",
                   help="the address participants use in the printed links (e.g. https://study.example.org "
                        "behind a TLS reverse proxy; default the console's own address)")
    g.add_argument("--web-tls-cert", default=None, metavar="PEM",
                   help="serve the console and the pages over https / wss with this certificate "
                        "(uvicorn's TLS; with --web-tls-key)")
    g.add_argument("--web-tls-key", default=None, metavar="PEM", help="the certificate's private key")


def check_web_args(args) -> None:
    if getattr(args, "web", False) and args.no_console:
        raise ValueError("--web serves the participant pages on the console's server: drop --no-console")
    if getattr(args, "web_url", None) and not args.web:
        raise ValueError("--web-url needs --web")
    if bool(getattr(args, "web_tls_cert", None)) != bool(getattr(args, "web_tls_key", None)):
        raise ValueError("--web-tls-cert and --web-tls-key go together")
    for f in (getattr(args, "web_tls_cert", None), getattr(args, "web_tls_key", None)):
        if f:
            try:
                open(f, "rb").close()
            except OSError as e:
                raise ValueError(f"TLS file {f}: {e.strerror}") from None


def open_web(args, *, session: str, roster, endpoint: str, now_ns, secrets=None,
             expired=lambda: False) -> ParticipantWeb | None:
    """The participant side (links + bridge, opened) for ``--web``; None without it."""
    if not getattr(args, "web", False):
        return None
    from chronos_py.security import apply_client_auth
    from chronos_py.wire.zconfig import make_config

    account = None
    if secrets is not None and secrets.participants:
        try:
            account = secrets.for_participants(sorted(roster))
        except ValueError as e:
            raise ValueError(f"--web logs the bridge in with one account acting for the whole roster: {e} "
                             "(python -m chronos_py.security generate --with-synth writes one)") from None

    def config():
        return apply_client_auth(make_config("client", connect=[endpoint], multicast_scouting=False), account)

    links = Links(roster, session, secrets if secrets is not None and secrets.participants else None,
                  base_url=args.web_url or "")
    if getattr(args, "web_tls_cert", None):  # the TLS session lives in this process: so do the pages
        bridge = Bridge(session, config, now_ns).open()
    else:
        from chronos_py.console.handoff import PagesProcess
        bridge = PagesProcess(session=session, endpoint=endpoint, tokens=links.tokens, now_ns=now_ns,
                              account=account, expired=expired).open()
    return ParticipantWeb(links, bridge, expired=expired)


def console_kw(web: ParticipantWeb | None, args=None) -> dict:
    """Keywords for the console's server: the pages' routes and room for their connections, and
    uvicorn's TLS with --web-tls-cert / --web-tls-key."""
    kw = {"tls": (args.web_tls_cert, args.web_tls_key)} if args is not None and getattr(args, "web_tls_cert", None) else {}
    if web is None:
        return kw
    # no per-message deflate: compressing 40 small frames a second per page costs more CPU than
    # the bandwidth it saves
    handoff = getattr(web.bridge, "handoff", None)
    return {**kw, "routes": web.routes(), "max_connections": 64 + 2 * len(web.links.roster), "ws_deflate": False,
            **({"ws_handoff": handoff} if handoff is not None else {})}


def announce(web: ParticipantWeb | None, console, stream=None) -> None:
    """Hand the links to the console and print them."""
    if web is None or console is None:
        return
    stream = stream or sys.stdout
    console.hub.links = {pid: web.links.path(pid) for pid in web.links.roster}
    console.hub.web_info = web.info
    base = console.url.split("/?")[0]
    for pid in web.links.roster:
        print(f"PARTICIPANT {pid} {web.links.url(pid, base)}", file=stream, flush=True)
