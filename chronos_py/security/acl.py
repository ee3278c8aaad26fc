"""Zenoh access control for the embedded router: who may publish and read which key.

The router authenticates every connecting Zenoh session by user name and password
(``transport/auth/usrpwd``, checked against a dictionary file written from the secrets file) and
applies an ACL (``access_control``, default *deny*) whose subjects are those user names. A
participant account for participant N may, through the router, only

* publish (``put``) its own ``hand/N``, ``answer/N`` and ``clock/pong/N``;
* subscribe to and receive its own ``view/N``, ``prompt/N``, ``ack/N``, ``clock/ping/N``,
  ``status/N`` and the session's ``control`` key;
* declare its own liveliness token ``presence/N``, and watch/query the liveliness of
  ``presence/N`` and the server's token ``server``; query ``chronos/*/server`` (finding the session
  without its id), answered with this session's token only.

Everything else (publishing as another participant, publishing a view or a control event,
subscribing to another participant's view or to a wildcard such as ``chronos/<s>/**``) is
dropped by the router. The server's own account (used only when the coordinator joins an
external router instead of embedding one) may do everything under ``chronos/<session>/**``.

Key expressions come from :mod:`chronos_py.wire.keys`. Zenoh matches a message only if its key
is included in a rule's key expression, so every rule here names exact keys (fast to match).
Verified with eclipse-zenoh 1.10.2 (tests/deploy/test_acl.py).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from chronos_py.wire import keys

__all__ = ["participant_rules", "server_rules", "build_router_acl"]


def _keys_in(session: str, pid: int) -> list[str]:
    """What participant ``pid`` publishes (router ingress ``put``)."""
    return [keys.hand(session, pid), keys.answer(session, pid), keys.clock_pong(session, pid)]


def _wild_in(session: str) -> list[str]:
    """The server's wildcard subscriptions on what participants publish (told to each client so
    that its publishers know a subscriber matches; zenoh 1.x publishers drop samples otherwise)."""
    return [keys.hand_all(session), keys.answer_all(session), keys.clock_pong_all(session)]


def _keys_out(session: str, pid: int) -> list[str]:
    """What participant ``pid`` receives (its subscriptions: ingress declare, egress ``put``)."""
    return [keys.view(session, pid), keys.prompt(session, pid), keys.ack(session, pid),
            keys.clock_ping(session, pid), keys.status(session, pid), keys.control(session)]


def _liveliness(session: str, pid: int) -> list[str]:
    return [keys.presence(session, pid), keys.server_presence(session)]


def participant_rules(session: str, pids: Iterable[int], rule_prefix: str) -> list[dict[str, Any]]:
    """The allow rules (zenoh ``access_control.rules`` entries) of an account acting for ``pids``."""
    pids = sorted(set(int(p) for p in pids))
    k_in = [k for p in pids for k in _keys_in(session, p)]
    k_out = list(dict.fromkeys(k for p in pids for k in _keys_out(session, p)))
    k_tok = [keys.presence(session, p) for p in pids]
    k_live = list(dict.fromkeys(k for p in pids for k in _liveliness(session, p)))
    return [
        {"id": f"{rule_prefix}:publish", "permission": "allow", "flows": ["ingress"],
         "messages": ["put"], "key_exprs": k_in},
        {"id": f"{rule_prefix}:publish-match", "permission": "allow", "flows": ["egress"],
         "messages": ["declare_subscriber"], "key_exprs": k_in + _wild_in(session)},
        {"id": f"{rule_prefix}:subscribe", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber"], "key_exprs": k_out},
        {"id": f"{rule_prefix}:receive", "permission": "allow", "flows": ["egress"],
         "messages": ["put"], "key_exprs": k_out},
        {"id": f"{rule_prefix}:presence", "permission": "allow", "flows": ["ingress"],
         "messages": ["liveliness_token"], "key_exprs": k_tok},
        {"id": f"{rule_prefix}:watch", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_liveliness_subscriber", "liveliness_query"], "key_exprs": k_live},
        # finding the session without its id: the query may name every server token, the
        # replies (watch-out) only this session's
        {"id": f"{rule_prefix}:discover", "permission": "allow", "flows": ["ingress"],
         "messages": ["liveliness_query"], "key_exprs": [keys.SERVERS_ALL]},
        {"id": f"{rule_prefix}:watch-out", "permission": "allow", "flows": ["egress"],
         "messages": ["liveliness_token", "reply"], "key_exprs": k_live},
    ]


def server_rules(session: str, rule_prefix: str = "server") -> list[dict[str, Any]]:
    """Everything under ``chronos/<session>/**``, both ways (the coordinator's own account)."""
    return [{"id": f"{rule_prefix}:all", "permission": "allow", "flows": ["ingress", "egress"],
             "messages": ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                          "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
             "key_exprs": [keys.session_all(session)]}]


def _subject(sid: str, user: str, common_names: Mapping[str, str]) -> dict[str, Any]:
    """A subject matching ``user``; bound also to a TLS client certificate common name when the
    account names one (Zenoh matches a subject only when every attribute it lists matches)."""
    subject: dict[str, Any] = {"id": sid, "usernames": [user]}
    if user in common_names:
        subject["cert_common_names"] = [common_names[user]]
    return subject


def build_router_acl(session: str, accounts: Mapping[str, Iterable[int]],
                     server_user: str | None = None,
                     common_names: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The ``access_control`` section of the embedded router's zenoh config.

    ``accounts`` maps a user name to the participant ids it may act for (e.g. from
    :meth:`chronos_py.security.secrets.Secrets.accounts`); ``server_user`` (if any) gets
    :func:`server_rules`; ``common_names`` binds user names to TLS client certificate common names
    (:func:`_subject`). Default permission is *deny*.
    """
    common_names = dict(common_names or {})
    keys.check_session(session)
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for i, (user, pids) in enumerate(sorted(accounts.items())):
        pids = list(pids)
        if user == server_user:
            continue
        if not pids:
            continue
        prefix = f"u{i}"
        r = participant_rules(session, pids, prefix)
        rules += r
        subjects.append(_subject(f"{prefix}:subject", user, common_names))
        policies.append({"id": f"{prefix}:policy", "rules": [x["id"] for x in r],
                         "subjects": [f"{prefix}:subject"]})
    if server_user is not None:
        r = server_rules(session)
        rules += r
        subjects.append(_subject("server:subject", server_user, common_names))
        policies.append({"id": "server:policy", "rules": [x["id"] for x in r],
                         "subjects": ["server:subject"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}

