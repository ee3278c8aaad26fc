"""Secrets file: the Zenoh user/password accounts of a session, never given on the command line.

A secrets file is YAML (keep it mode 0600, outside the repository)::

    # chronos secrets, one file per lab installation
    server:                 # the embedded router's own account (used when it connects to a mesh)
      user: chronos-server
      password: "long random string"
    participants:           # participant number -> account; each may act only as that participant
      1: {user: p1, password: "..."}
      2: {user: p2, password: "..."}
    multi:                  # optional: one account acting for several participants
      - {user: synth, password: "...", participants: [1, 2, 3, 4, 5]}
    console:                # optional: the web console's access token (else a fresh one per run)
      token: "long random string"

An account may also name ``cert_common_name``: with TLS client certificates (mutual TLS) the
router then accepts that account only over a link whose client certificate has that common name
(docs/security.md, "TLS").

The server reads the whole file (``chronos-server --secrets FILE`` or the ``CHRONOS_SECRETS``
environment variable); a participant's machine only needs its own entry (the same format with a
single participant, or a file holding just ``user:`` and ``password:``). User names and
passwords may not contain ``:`` or line breaks (Zenoh's dictionary file is ``user:password`` per
line) and user names must be unique. Errors name the file, the field and the reason.
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path
from typing import Annotated

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = ["Account", "MultiAccount", "ConsoleAccess", "Secrets", "SecretsError", "load_secrets", "load_credentials",
           "SECRETS_ENV", "generate_secrets"]

SECRETS_ENV = "CHRONOS_SECRETS"

_Str = Annotated[str, Field(min_length=1, max_length=256)]


class SecretsError(ValueError):
    """A secrets file that cannot be used; the message names the file, the field and the reason."""


class Account(BaseModel):
    """One Zenoh user/password pair."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    user: _Str
    password: _Str = Field(repr=False)
    cert_common_name: _Str | None = Field(default=None, description="the common name its TLS client "
                                          "certificate must have (mutual TLS only)")

    @field_validator("user", "password")
    @classmethod
    def _no_separator(cls, v: str) -> str:
        if ":" in v or "\n" in v or "\r" in v:
            raise ValueError("must not contain ':' or a line break")
        return v

    @field_validator("password")
    @classmethod
    def _long_enough(cls, v: str) -> str:
        if len(v) < 8:
            raise ValueError("must be at least 8 characters")
        return v


class MultiAccount(Account):
    """An account allowed to act for several participants (e.g. a synthetic-humans host)."""

    participants: list[Annotated[int, Field(ge=1, le=9999)]] = Field(min_length=1)


class ConsoleAccess(BaseModel):
    """The experimenter's web console token (url-safe characters, at least 24)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    token: str = Field(min_length=24, max_length=256, pattern=r"^[A-Za-z0-9_\-]+$", repr=False)


class Secrets(BaseModel):
    """The accounts of a session (see the module docstring for the file format)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    server: Account | None = None
    participants: dict[Annotated[int, Field(ge=1, le=9999)], Account] = Field(default_factory=dict)
    multi: list[MultiAccount] = Field(default_factory=list)
    console: ConsoleAccess | None = None

    @model_validator(mode="after")
    def _unique_users(self) -> "Secrets":
        seen: dict[str, str] = {}
        entries = ([("server", self.server)] if self.server else []) + \
            [(f"participants.{p}", a) for p, a in self.participants.items()] + \
            [(f"multi.{i}", a) for i, a in enumerate(self.multi)]
        for where, acc in entries:
            if acc.user in seen:
                raise ValueError(f"user {acc.user!r} appears twice ({seen[acc.user]} and {where})")
            seen[acc.user] = where
        return self

    # ------------------------------------------------------------------ views
    def accounts(self) -> dict[str, list[int]]:
        """User name -> the participant ids it may act as (the server's account maps to [])."""
        out: dict[str, list[int]] = {}
        if self.server:
            out[self.server.user] = []
        for pid, acc in sorted(self.participants.items()):
            out[acc.user] = [pid]
        for acc in self.multi:
            out[acc.user] = sorted(set(acc.participants))
        return out

    def common_names(self) -> dict[str, str]:
        """User name -> the TLS client certificate common name bound to it (accounts that name one)."""
        return {a.user: a.cert_common_name for a in self.all_accounts() if a.cert_common_name}

    def all_accounts(self) -> list[Account]:
        return ([self.server] if self.server else []) + \
            [self.participants[p] for p in sorted(self.participants)] + list(self.multi)

    def for_participant(self, pid: int) -> Account:
        """The account a client acting as participant ``pid`` logs in with."""
        if pid in self.participants:
            return self.participants[pid]
        for acc in self.multi:
            if pid in acc.participants:
                return acc
        raise SecretsError(f"no account for participant {pid} in the secrets file "
                           f"(participants: {sorted(self.participants) or 'none'})")

    def for_participants(self, pids: list[int]) -> Account:
        """One account allowed to act as every pid in ``pids`` (a single participant's own
        account when ``pids`` has one element, else a ``multi`` account covering them all)."""
        if len(pids) == 1:
            return self.for_participant(pids[0])
        want = set(pids)
        for acc in self.multi:
            if want <= set(acc.participants):
                return acc
        raise SecretsError(f"no 'multi' account in the secrets file covers participants {sorted(want)}")

    def dictionary_text(self, include_server: bool = True) -> str:
        """Zenoh's usrpwd dictionary file content: ``user:password`` per line (the server's own
        account only with ``include_server``)."""
        return "".join(f"{a.user}:{a.password}\n" for a in self.all_accounts()
                       if include_server or a is not self.server)


def _where(loc: tuple) -> str:
    return ".".join(str(x) for x in loc) or "(top level)"


def _read_yaml(path: Path) -> object:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SecretsError(f"secrets file {str(path)!r}: not found") from None
    except OSError as e:
        raise SecretsError(f"secrets file {str(path)!r}: cannot be read ({e.strerror})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise SecretsError(f"secrets file {str(path)!r}: not valid YAML ({e})") from None


def _warn_if_readable(path: Path, stream) -> bool:
    """Warn (once, on ``stream``) when the file is readable by group or others; True if it is."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    if mode & (stat.S_IRGRP | stat.S_IROTH):
        print(f"WARNING: secrets file {str(path)!r} is readable by other users "
              f"(mode {stat.S_IMODE(mode):o}); chmod 600 it", file=stream)
        return True
    return False


def load_secrets(path: str | os.PathLike, *, stream=None) -> Secrets:
    """Read and validate a server's secrets file; :class:`SecretsError` on any problem."""
    path = Path(path)
    data = _read_yaml(path)
    if not isinstance(data, dict):
        raise SecretsError(f"secrets file {str(path)!r}: expected a mapping with 'participants' "
                           f"(and optionally 'server', 'multi'), got {type(data).__name__}")
    try:
        secrets = Secrets.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        raise SecretsError(f"secrets file {str(path)!r}: field {_where(err['loc'])}: {err['msg']}"
                           + (f" (and {e.error_count() - 1} more errors)" if e.error_count() > 1 else "")) from None
    _warn_if_readable(path, stream or sys.stderr)
    return secrets


def load_credentials(path: str | os.PathLike, participants: list[int] | None = None, *,
                     stream=None) -> Account:
    """The account a client logs in with: from a file holding only ``user`` + ``password``, or
    from a full secrets file (then ``participants`` picks the entry)."""
    path = Path(path)
    data = _read_yaml(path)
    if isinstance(data, dict) and set(data) <= {"user", "password"}:
        try:
            acc = Account.model_validate(data)
        except ValidationError as e:
            err = e.errors()[0]
            raise SecretsError(f"secrets file {str(path)!r}: field {_where(err['loc'])}: {err['msg']}") from None
        _warn_if_readable(path, stream or sys.stderr)
        return acc
    secrets = load_secrets(path, stream=stream)
    if not participants:
        raise SecretsError(f"secrets file {str(path)!r} holds several accounts: say which participant(s)")
    try:
        return secrets.for_participants(list(participants))
    except SecretsError as e:
        raise SecretsError(f"secrets file {str(path)!r}: {e}") from None


def generate_secrets(pids: list[int], *, rng_bytes=os.urandom, multi_user: str | None = None) -> Secrets:
    """A fresh secrets set: ``p<N>`` accounts for ``pids`` (+, only when ``multi_user`` names it, a
    ``multi`` account that may act as every one of them: the synthetic-humans host's), passwords
    of 24 random url-safe characters from ``rng_bytes``, and a console token of 32."""
    import base64

    def pw() -> str:
        return base64.urlsafe_b64encode(rng_bytes(18)).decode("ascii")

    parts = {p: Account(user=f"p{p}", password=pw()) for p in pids}
    multi = [MultiAccount(user=multi_user, password=pw(), participants=sorted(pids))] if multi_user else []
    token = base64.urlsafe_b64encode(rng_bytes(24)).decode("ascii")
    return Secrets(server=Account(user="chronos-server", password=pw()), participants=parts, multi=multi,
                   console=ConsoleAccess(token=token))
