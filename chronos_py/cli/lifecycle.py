"""Start-up and shutdown helpers of the command-line tools.

- :func:`listen_in_use` tells, before Zenoh opens, which listen endpoint another program already
  holds, and :func:`address_in_use_error` recognises Zenoh's own error for it (a port taken in
  between), so the server can say so in one line;
- :func:`die_with_parent` makes a child process (the synthetic humans of ``chronos-server
  --synthetic``) end when its parent ends, even when the parent is killed with SIGKILL:
  ``PR_SET_PDEATHSIG`` on Linux, and on every platform a thread that watches the parent's pid.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import signal
import socket
import sys
import threading
import time
from typing import Callable, NoReturn, Sequence

log = logging.getLogger("chronos.lifecycle")

_TCP = ("tcp", "tls", "ws")
_UDP = ("udp", "quic")


def _split_endpoint(endpoint: str) -> tuple[str, str, int] | None:
    """(protocol, host, port) of ``proto/host:port[?metadata][#config]``; None if not such."""
    proto, sep, rest = endpoint.partition("/")
    if not sep:
        return None
    addr = rest.split("?", 1)[0].split("#", 1)[0]
    host, sep, port = addr.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return proto.lower(), host.strip("[]"), int(port)


def listen_in_use(endpoints: Sequence[str]) -> str | None:
    """The first of ``endpoints`` (tcp/tls/ws/udp/quic with a port) that cannot be bound because
    the address is in use, else None. Binds as a listener would (SO_REUSEADDR), so a port that
    only lingers after a closed connection is not reported."""
    for ep in endpoints:
        parts = _split_endpoint(ep)
        if parts is None or parts[2] == 0 or parts[0] not in _TCP + _UDP:
            continue
        proto, host, port = parts
        kind = socket.SOCK_STREAM if proto in _TCP else socket.SOCK_DGRAM
        try:
            infos = socket.getaddrinfo(host or None, port, type=kind, flags=socket.AI_PASSIVE)
        except socket.gaierror:
            continue  # Zenoh will say what is wrong with the address
        for family, type_, proto_no, _, addr in infos[:1]:
            with socket.socket(family, type_, proto_no) as s:
                if os.name != "nt":
                    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                try:
                    s.bind(addr)
                    if kind == socket.SOCK_STREAM:
                        s.listen(1)
                except OSError as exc:
                    if _is_in_use(exc):
                        return ep
    return None


def _is_in_use(exc: OSError) -> bool:
    import errno
    return exc.errno in (errno.EADDRINUSE, getattr(errno, "WSAEADDRINUSE", -1))


def address_in_use_error(exc: BaseException) -> bool:
    """Whether ``exc`` (e.g. Zenoh's ZError on open) says a listen address is in use."""
    text = str(exc)
    return "Address already in use" in text or "os error 98" in text or "WSAEADDRINUSE" in text \
        or (isinstance(exc, OSError) and _is_in_use(exc))


def in_use_message(endpoint: str) -> str:
    return (f"cannot listen on {endpoint}: the address is in use (another program, perhaps another "
            f"chronos-server, holds it); stop it or choose another --listen port")


# -- ending with the parent -------------------------------------------------------------------
PR_SET_PDEATHSIG = 1


def _set_pdeathsig(sig: int) -> bool:
    """Linux: ask the kernel to send ``sig`` to this process when its parent thread ends."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def die_with_parent(parent_pid: int, on_orphan: Callable[[], None], *, poll_s: float = 0.25,
                    grace_s: float = 3.0) -> threading.Thread:
    """End this process with process ``parent_pid``.

    Linux: ``PR_SET_PDEATHSIG`` delivers SIGTERM when the parent ends (the caller's SIGTERM
    handler stops cleanly). Everywhere: a daemon thread polls the parent pid; once it is gone
    (this process re-parented) it calls ``on_orphan`` (a clean stop) and, if the process still
    runs ``grace_s`` later, ends it with ``os._exit(1)``. Returns the watch thread."""
    parent_pid = int(parent_pid)
    _set_pdeathsig(signal.SIGTERM)

    def gone() -> bool:
        if os.getppid() != parent_pid:
            return True
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        return False

    def watch() -> None:
        while not gone():
            time.sleep(poll_s)
        log.warning("parent process %d ended: stopping", parent_pid)
        try:
            on_orphan()
        finally:
            time.sleep(grace_s)
            os._exit(1)

    t = threading.Thread(target=watch, name="parent-watch", daemon=True)
    t.start()
    return t


def end_process(rc: int) -> NoReturn:
    """End the process with ``rc`` once every resource of the session is closed.

    Zenoh's runtime threads are native (Rust) threads that outlive ``session.close()`` and cannot
    be joined, and a daemon thread may still be inside a Zenoh call (a subscriber's ``recv``) when
    its join times out. If the interpreter finalizes while such a thread re-enters Python, glibc
    aborts the forced unwind of that thread ("FATAL: exception not rethrown", exit -6) and the
    session's exit code is lost. Everything is closed by now (the program's ``finally`` blocks), so the
    streams are flushed and the process ends without finalizing the interpreter."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said there
            pass
    os._exit(rc)
