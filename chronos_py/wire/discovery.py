"""Finding the live session on a router without being told its id.

Every server holds the liveliness token ``chronos/<session>/server`` while it runs
(:func:`chronos_py.wire.keys.server_presence`). A liveliness query on
:data:`~chronos_py.wire.keys.SERVERS_ALL` (``chronos/*/server``) is answered by Zenoh itself, with
one reply per live token anywhere on the router mesh, so a client lists the live sessions with
no server-side code and no extra key. :func:`find_session` returns the one live session, waits
while there is none (the server is not up yet), and raises :class:`SeveralSessions` (listing
them) when more than one is live: the client must then be told which one (``--session``).

Under access control (``chronos-server --secrets``) the router lets each participant account send
this query and returns it only this session's server token (:mod:`chronos_py.security.acl`), so
discovery works and shows no other session. A client the router's ACL does not let in (e.g. the
right password with another participant's client certificate) gets no reply at all; with
``secured=True`` :class:`NoSession` then says so in one line and names ``--session ID``.
"""

from __future__ import annotations

import json
import threading
import time

from . import keys

__all__ = ["NoSession", "SeveralSessions", "find_session", "has_account", "live_sessions",
           "no_session_message"]


class NoSession(LookupError):
    """No session is live on the router (yet)."""


class SeveralSessions(LookupError):
    """More than one session is live on the router; ``sessions`` lists their ids."""

    def __init__(self, sessions: list[str]):
        self.sessions = list(sessions)
        super().__init__(f"{len(self.sessions)} sessions are live on this router: "
                         f"{', '.join(self.sessions)}; choose one with --session ID")


def has_account(cfg) -> bool:
    """Whether the zenoh config ``cfg`` logs in with a user name (the router then applies its ACL)."""
    try:
        return json.loads(cfg.get_json("transport/auth/usrpwd/user")) not in (None, "")
    except Exception:  # noqa: BLE001 - a config without the key, or not a zenoh.Config
        return False


def no_session_message(secured: bool) -> str:
    """The one line a client prints while no session answers its discovery query."""
    if secured:
        return ("no session answered on this router under access control: a session answers only "
                "the accounts (and client certificates) it lets in; check --secrets (and --tls-cert/"
                "--tls-key) or name the session with --session ID")
    return f"no session is live on this router (no server token {keys.SERVERS_ALL} answered)"


def live_sessions(z, timeout_s: float = 1.0) -> list[str]:
    """The ids of the sessions whose server token is live on ``z``'s router mesh (sorted)."""
    found = set()
    for reply in z.liveliness().get(keys.SERVERS_ALL, timeout=timeout_s):
        ok = reply.ok
        if ok is None:
            continue
        try:
            found.add(keys.session_of(str(ok.key_expr)))
        except ValueError:
            continue  # a token under the pattern that is not a valid session id: not a session
    return sorted(found)


def find_session(z, wait_s: float = 0.0, poll_s: float = 0.5, timeout_s: float = 1.0,
                 stop: threading.Event | None = None, secured: bool = False) -> str:
    """The id of the one session live on ``z``'s router; waits up to ``wait_s`` for one to appear.

    The router answers from its table of the whole mesh's tokens, so one query sees every
    session live on the mesh. Raises :class:`SeveralSessions` as soon as more than one is live,
    :class:`NoSession` when none appeared within ``wait_s`` (or ``stop`` was set); ``secured``
    (the client logs in, :func:`has_account`) words that error for access control.
    """
    deadline = time.monotonic() + max(0.0, wait_s)
    while True:
        sessions = live_sessions(z, timeout_s)
        if len(sessions) == 1:
            return sessions[0]
        if len(sessions) > 1:
            raise SeveralSessions(sessions)
        left = deadline - time.monotonic()
        if left <= 0 or (stop is not None and stop.is_set()):
            raise NoSession(no_session_message(secured))
        if stop is not None:
            if stop.wait(min(poll_s, left)):
                raise NoSession("stopped while waiting for a session")
        else:
            time.sleep(min(poll_s, left))
