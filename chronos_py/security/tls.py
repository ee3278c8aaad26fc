"""TLS for chronos processes: certificate flags, their Zenoh config entries, and the security mode.

Zenoh encrypts a link when its endpoint is ``tls/HOST:PORT`` (or ``quic/``); the certificates come
from ``transport/link/tls/*`` config entries. These flags set them (a ``--cfg`` entry for the
same key wins, as ``--cfg`` always does):

=====================  ======================================================================
server                 ``--tls-cert FILE --tls-key FILE`` (its certificate and private key),
                       ``--tls-ca FILE`` (the lab CA; with ``--tls-client-certs`` every client
                       must present a certificate it signed: mutual TLS)
client / synth         ``--tls-ca FILE`` (the CA that signed the server's certificate; without it
                       the server is not trusted and the connection is refused),
                       ``--tls-cert FILE --tls-key FILE`` (its own certificate, for mutual TLS)
=====================  ======================================================================

:func:`security_mode` describes a session (authenticated, TLS, mutual TLS, ACL) for the
recording's metadata and the end summary. See docs/security.md ("TLS").
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

__all__ = ["add_tls_args", "apply_tls", "tls_child_args", "is_tls_endpoint", "security_mode", "describe_mode"]

_TLS = "transport/link/tls/"


def add_tls_args(parser: argparse.ArgumentParser, role: str) -> None:
    """The TLS flags of ``role`` ("server" or "client")."""
    g = parser.add_argument_group("TLS (with tls/HOST:PORT endpoints; docs/security.md)")
    if role == "server":
        g.add_argument("--tls-cert", default=None, metavar="FILE", help="the server's certificate (PEM)")
        g.add_argument("--tls-key", default=None, metavar="FILE", help="the server certificate's private key (PEM)")
        g.add_argument("--tls-ca", default=None, metavar="FILE",
                       help="the lab CA (PEM): verifies client certificates with --tls-client-certs, and is "
                            "handed to the synthetic humans of --synthetic to verify this server")
        g.add_argument("--tls-client-certs", action="store_true",
                       help="mutual TLS: refuse a client without a certificate signed by --tls-ca")
    else:
        g.add_argument("--tls-ca", default=None, metavar="FILE",
                       help="the CA (PEM) that signed the server's certificate")
        g.add_argument("--tls-cert", default=None, metavar="FILE", help="this client's certificate (mutual TLS)")
        g.add_argument("--tls-key", default=None, metavar="FILE", help="its private key (PEM)")
    parser.set_defaults(_tls_role=role)


def _file(flag: str, value: str | None) -> str | None:
    if value is None:
        return None
    p = Path(value)
    if not p.is_file():
        raise ValueError(f"{flag} {value!r}: no such file")
    return str(p.resolve())


def _check(args) -> dict[str, str | None]:
    role = getattr(args, "_tls_role", "client")
    files = {"ca": _file("--tls-ca", args.tls_ca), "cert": _file("--tls-cert", args.tls_cert),
             "key": _file("--tls-key", args.tls_key)}
    if (files["cert"] is None) != (files["key"] is None):
        raise ValueError("--tls-cert and --tls-key go together")
    if role == "server" and getattr(args, "tls_client_certs", False) and files["ca"] is None:
        raise ValueError("--tls-client-certs needs --tls-ca (the CA that signs the client certificates)")
    return files


def apply_tls(cfg, args) -> object:
    """Insert the ``transport/link/tls/*`` entries of the TLS flags into ``cfg`` (a zenoh.Config),
    unless a ``--cfg`` entry sets that key; ValueError for a missing file or an incomplete pair."""
    files = _check(args)
    role = getattr(args, "_tls_role", "client")
    given = {e.split(":", 1)[0].strip().strip("/") for e in (getattr(args, "cfg", None) or [])}
    entries: dict[str, object] = {}
    if files["ca"]:
        entries["root_ca_certificate"] = files["ca"]
    if role == "server":
        if files["cert"]:
            entries["listen_certificate"] = files["cert"]
            entries["listen_private_key"] = files["key"]
        if getattr(args, "tls_client_certs", False):
            entries["enable_mtls"] = True
    elif files["cert"]:
        entries["connect_certificate"] = files["cert"]
        entries["connect_private_key"] = files["key"]
        entries["enable_mtls"] = True
    for k, v in entries.items():
        if _TLS + k not in given:
            cfg.insert_json5(_TLS + k, json.dumps(v))
    return cfg


def tls_child_args(args) -> list[str]:
    """The flags a synthetic human started by the server needs to verify it (its CA)."""
    return ["--tls-ca", str(Path(args.tls_ca).resolve())] if getattr(args, "tls_ca", None) else []


def is_tls_endpoint(endpoint: str) -> bool:
    return endpoint.split("/", 1)[0].lower() in ("tls", "quic")


def _cfg_get(cfg, key: str):
    try:
        return json.loads(cfg.get_json(key))
    except Exception:  # noqa: BLE001 - zenoh raises ZError for an unknown key
        return None


def security_mode(cfg, listen: Sequence[str], connect: Sequence[str], authenticated: bool,
                  acl: bool) -> dict[str, str]:
    """What protects the session, as strings (recording metadata ``security``, the summary).

    ``tls``: "all" when every endpoint the server listens on (or, joining a router, connects
    to) is TLS, "some" when only part of them, "none" otherwise."""
    eps = list(listen) or list(connect)
    n_tls = sum(is_tls_endpoint(e) for e in eps)
    tls = "all" if eps and n_tls == len(eps) else ("some" if n_tls else "none")
    mtls = bool(_cfg_get(cfg, _TLS + "enable_mtls")) and n_tls > 0
    return {"authenticated": str(bool(authenticated)).lower(), "tls": tls,
            "client_certificates": str(mtls).lower(), "acl": str(bool(acl)).lower(),
            "endpoints": ",".join(eps)}


def describe_mode(mode: dict[str, str]) -> str:
    """One line for the terminal: ``security: authenticated, TLS (client certificates), ACL on``."""
    parts = ["authenticated" if mode["authenticated"] == "true" else "UNAUTHENTICATED"]
    tls = {"all": "TLS", "some": "TLS on some endpoints only", "none": "no TLS"}[mode["tls"]]
    if mode["client_certificates"] == "true":
        tls += " (client certificates required)"
    parts.append(tls)
    parts.append("ACL on" if mode["acl"] == "true" else "no ACL")
    return "security: " + ", ".join(parts)
