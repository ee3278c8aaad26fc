"""Every Zenoh key expression of the protocol, namespaced by session id.

=====================================  ==============  ==================================
key expression                         direction       payload
=====================================  ==============  ==================================
chronos/<session>/hand/<pid>           client->server  HandSample, 40 Hz
chronos/<session>/view/<pid>           server->client  View, 40 Hz
chronos/<session>/control              server->all     ControlEvent, on change + 1 Hz
chronos/<session>/prompt/<pid>         server->client  QuestionnairePrompt
chronos/<session>/answer/<pid>         client->server  QuestionnaireAnswer
chronos/<session>/ack/<pid>            server->client  AnswerAck
chronos/<session>/presence/<pid>       client          liveliness token (no payload)
chronos/<session>/clock/ping/<pid>     server->client  ClockPing, ~2 Hz
chronos/<session>/clock/pong/<pid>     client->server  ClockPong
chronos/<session>/status/<pid>         server->client  Admission, on join + 1 Hz
chronos/<session>/server               server          liveliness token (no payload)
=====================================  ==============  ==================================

``<pid>`` is the participant number in decimal (1, 2, ...). ``<session>`` is the session id
(letters, digits, ``-``, ``_``): by default the server's own generated id (the one it prints and
records), so that two sessions never share keys; ``chronos-server --session ID`` chooses it.

A client that is not told the id finds the sessions live on its router with a liveliness query
on :data:`SERVERS_ALL` (``chronos/*/server``): one reply per live session's server token, whose
key names the session (:func:`session_of`).
"""

from __future__ import annotations

import re

PREFIX = "chronos"
DEFAULT_SESSION = "default"
_SESSION_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_PID_RE = re.compile(r"^[1-9][0-9]{0,3}$")


def check_session(session: str) -> str:
    """Return ``session`` if it is a valid session id, else raise ValueError."""
    if not isinstance(session, str) or not _SESSION_RE.match(session):
        raise ValueError(f"session id {session!r} must be 1-64 characters of A-Z a-z 0-9 _ -")
    return session


def _base(session: str) -> str:
    return f"{PREFIX}/{check_session(session)}"


def _pid(pid: int | str) -> str:
    if pid == "*":
        return "*"
    p = int(pid)
    if not 1 <= p <= 9999:
        raise ValueError(f"participant id {pid!r} outside 1..9999")
    return str(p)


def session_all(session: str) -> str:
    return f"{_base(session)}/**"


def hand(session: str, pid: int | str) -> str:
    return f"{_base(session)}/hand/{_pid(pid)}"


def view(session: str, pid: int | str) -> str:
    return f"{_base(session)}/view/{_pid(pid)}"


def control(session: str) -> str:
    return f"{_base(session)}/control"


def prompt(session: str, pid: int | str) -> str:
    return f"{_base(session)}/prompt/{_pid(pid)}"


def answer(session: str, pid: int | str) -> str:
    return f"{_base(session)}/answer/{_pid(pid)}"


def ack(session: str, pid: int | str) -> str:
    return f"{_base(session)}/ack/{_pid(pid)}"


def presence(session: str, pid: int | str) -> str:
    return f"{_base(session)}/presence/{_pid(pid)}"


def clock_ping(session: str, pid: int | str) -> str:
    return f"{_base(session)}/clock/ping/{_pid(pid)}"


def clock_pong(session: str, pid: int | str) -> str:
    return f"{_base(session)}/clock/pong/{_pid(pid)}"


def status(session: str, pid: int | str) -> str:
    return f"{_base(session)}/status/{_pid(pid)}"


def server_presence(session: str) -> str:
    return f"{_base(session)}/server"


#: every live session's server token (a liveliness query here lists the live sessions)
SERVERS_ALL = f"{PREFIX}/*/server"


def session_of(key: str) -> str:
    """The session id of a server token's key (``chronos/<session>/server``); ValueError if none."""
    parts = str(key).split("/")
    if len(parts) != 3 or parts[0] != PREFIX or parts[2] != "server":
        raise ValueError(f"key {key!r} is not a session's server token ({PREFIX}/<session>/server)")
    return check_session(parts[1])


def hand_all(session: str) -> str:
    return hand(session, "*")


def answer_all(session: str) -> str:
    return answer(session, "*")


def presence_all(session: str) -> str:
    return presence(session, "*")


def clock_pong_all(session: str) -> str:
    return clock_pong(session, "*")


def participant_of(key: str) -> int:
    """The participant id that ends ``key`` (e.g. ``chronos/s/hand/3`` -> 3); ValueError if none.

    A key with a wildcard (``chronos/*/hand/3``, ``chronos/**``) is refused: Zenoh delivers a put
    on such an expression to every matching subscriber, i.e. to every session's server, so it is
    never one participant's key of one session."""
    if "*" in str(key):
        raise ValueError(f"key {key!r} is a wildcard expression, not one participant's key of one session")
    last = str(key).rsplit("/", 1)[-1]
    if not _PID_RE.match(last):
        raise ValueError(f"key {key!r} does not end in a participant id (1..9999)")
    return int(last)


#: Benchmarks only: raw Zenoh messages through the session's router (not part of the protocol).
BENCH_RAW = "chronos-bench/raw"

#: Recording topics (MCAP channels) for server-side streams, named like the wire keys.
TOPIC_HAND = "/hand"
TOPIC_VIEW = "/view"
TOPIC_CONTROL = "/control"
TOPIC_PROMPT = "/prompt"
TOPIC_ANSWER = "/answer"
TOPIC_ACK = "/ack"
TOPIC_PRESENCE = "/presence"
TOPIC_LATENCY = "/latency"
TOPIC_PHASES = "/phases"
TOPIC_AVATAR = "/avatar"
TOPIC_SLOTS = "/slots"
TOPIC_TRIAL = "/trial_config"
TOPIC_REJECTED = "/rejected"
TOPIC_REJECTED_COUNTS = "/rejected_counts"
TOPIC_TICK = "/tick_stats"
TOPIC_ADMISSION = "/admission"
