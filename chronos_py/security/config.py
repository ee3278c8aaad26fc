"""Apply authentication + access control to a zenoh config (router side and client side).

Router side (the coordinator's embedded router)::

    with RouterSecurity.from_args(args.secrets, session) as sec:   # None -> unauthenticated
        sec.announce(sys.stderr)          # one line when secured, a loud banner when not
        cfg = sec.apply(cfg)              # usrpwd dictionary + access_control
        session = zenoh.open(cfg)

Client side (participant GUI, synthetic humans)::

    cfg = apply_client_auth(cfg, load_credentials(path, [pid]))

Passwords come only from a secrets file (``--secrets FILE`` or ``$CHRONOS_SECRETS``), never from
the command line: :func:`refuse_secrets_in_cfg` rejects ``--cfg transport/auth/...`` entries.
The dictionary file Zenoh needs is written to a private temporary folder (mode 0700, file 0600,
:mod:`chronos_py.security.files`), removed as soon as the router has read it
(:meth:`RouterSecurity.router_opened`) and again on every exit path (:meth:`RouterSecurity.close`,
also at interpreter exit); a folder a killed server left behind is removed at the next start. The
embedded router gets only the accounts that may log in to it: the server's own account (and its
password) only when the router also connects out to another router.
"""

from __future__ import annotations

import atexit
import json
import logging
import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from chronos_py.security.acl import build_router_acl
from chronos_py.security.files import make_auth_dir, remove_stale_auth_dirs
from chronos_py.security.secrets import SECRETS_ENV, Account, Secrets, SecretsError, load_secrets

__all__ = ["RouterSecurity", "apply_client_auth", "refuse_secrets_in_cfg", "resolve_secrets_path",
           "UNAUTHENTICATED_BANNER"]

UNAUTHENTICATED_BANNER = """\
##############################################################################
##  WARNING: UNAUTHENTICATED MODE - NO ACCESS CONTROL                     ##
##  Any machine that reaches this server's port can join the session,     ##
##  publish as any participant and read every view.                       ##
##  Use this only on a closed lab network.                                ##
##  To require passwords and per-participant access control, give a       ##
##  secrets file: --secrets FILE (or CHRONOS_SECRETS=FILE);               ##
##  see docs/security.md.                                                 ##
##############################################################################"""


def resolve_secrets_path(flag_value: str | os.PathLike | None) -> Path | None:
    """The secrets file to use: the flag's value, else ``$CHRONOS_SECRETS``, else None."""
    if flag_value:
        return Path(flag_value)
    env = os.environ.get(SECRETS_ENV)
    return Path(env) if env else None


def refuse_secrets_in_cfg(entries: Sequence[str]) -> None:
    """ValueError when a ``--cfg KEY:VALUE`` entry sets authentication (secrets stay off the
    command line, where every user of the machine can read them in the process list)."""
    for e in entries:
        key = e.split(":", 1)[0].strip().strip("/")
        if key.startswith("transport/auth") or key.startswith("access_control"):
            raise ValueError(f"--cfg {key}: authentication and access control are not accepted on "
                             f"the command line; put the accounts in a secrets file (--secrets FILE)")


class RouterSecurity:
    """Authentication + ACL for the embedded router, or explicit unauthenticated mode.

    ``secrets=None`` is the unauthenticated mode (for a closed lab network): :meth:`apply`
    leaves the config open and :meth:`announce` prints :data:`UNAUTHENTICATED_BANNER`.
    """

    def __init__(self, secrets: Secrets | None, session: str, *, source: str | None = None,
                 tmp_root: str | os.PathLike | None = None):
        self.secrets = secrets
        self.session = session
        self.source = source
        self.tmp_root = tmp_root
        self.connects_out = False
        self._tmp: Path | None = None

    @classmethod
    def from_args(cls, secrets_flag: str | os.PathLike | None, session: str,
                  stream: TextIO | None = None) -> "RouterSecurity":
        path = resolve_secrets_path(secrets_flag)
        if path is None:
            return cls(None, session)
        return cls(load_secrets(path, stream=stream), session, source=str(path))

    @property
    def authenticated(self) -> bool:
        return self.secrets is not None

    def __enter__(self) -> "RouterSecurity":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Remove the password folder (idempotent; also registered to run at interpreter exit)."""
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None
            atexit.unregister(self.close)

    def router_opened(self) -> None:
        """The router has read its dictionary (Zenoh reads it when the session opens): the clear-text
        file is not needed any more."""
        self.close()

    @property
    def auth_dir(self) -> Path | None:
        """The private folder holding the dictionary while it exists (None otherwise)."""
        return self._tmp

    def _server_user(self) -> str | None:
        if self.connects_out and self.secrets is not None and self.secrets.server is not None:
            return self.secrets.server.user
        return None

    def acl(self) -> dict:
        if self.secrets is None:
            raise SecretsError("no secrets: unauthenticated mode has no ACL")
        accounts = self.secrets.accounts()
        if self.secrets.server is not None and not self.connects_out:
            accounts.pop(self.secrets.server.user, None)
        return build_router_acl(self.session, accounts, server_user=self._server_user(),
                                common_names=self.secrets.common_names())

    def apply(self, cfg, *, connects_out: bool = False):
        """Insert ``transport/auth/usrpwd`` and ``access_control`` into ``cfg`` (a zenoh.Config);
        first remove password folders that killed servers left behind (also when unauthenticated).

        ``connects_out``: the router also connects to another router (a mesh), so it logs in with
        the server's own account; otherwise that account is left out of the router's config."""
        for stale in remove_stale_auth_dirs(self.tmp_root):
            logging.getLogger("chronos.security").warning(
                "removed the password folder %s that a stopped server left behind", stale)
        if self.secrets is None:
            return cfg
        if not self.secrets.participants and not self.secrets.multi:
            raise SecretsError(f"secrets file {self.source!r}: no participant accounts")
        self.connects_out = bool(connects_out)
        if self._tmp is None:
            self._tmp = make_auth_dir(self.tmp_root)
            atexit.register(self.close)
        dict_file = self._tmp / "usrpwd.txt"
        fd = os.open(dict_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(self.secrets.dictionary_text(include_server=self.connects_out))
        usrpwd: dict = {"dictionary_file": str(dict_file)}
        if self.connects_out and self.secrets.server is not None:
            usrpwd.update(user=self.secrets.server.user, password=self.secrets.server.password)
        cfg.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
        cfg.insert_json5("access_control", json.dumps(self.acl()))
        return cfg

    def describe(self) -> str:
        if self.secrets is None:
            return "unauthenticated"
        n, m = len(self.secrets.participants), len(self.secrets.multi)
        return (f"authenticated: {n} participant account(s)" + (f" + {m} multi-participant" if m else "")
                + f" from {self.source or 'secrets'}, access control on (default deny)")

    def announce(self, stream: TextIO | None = None) -> None:
        """Say on start which mode runs: a loud banner when unauthenticated."""
        stream = stream or sys.stderr
        if self.secrets is None:
            print(UNAUTHENTICATED_BANNER, file=stream, flush=True)
        else:
            print(f"security: {self.describe()}", file=stream, flush=True)


def apply_client_auth(cfg, account: Account | None):
    """Insert the client's user/password into ``cfg`` (no-op for ``None``: unauthenticated)."""
    if account is not None:
        cfg.insert_json5("transport/auth/usrpwd",
                         json.dumps({"user": account.user, "password": account.password}))
    return cfg
