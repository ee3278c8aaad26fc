"""Zenoh's own log in the server's log: failed logins and ACL denials as the router reports them.

eclipse-zenoh 1.x for Python starts Zenoh's (Rust) log with ``zenoh.init_log_from_env_or(filter)``
(``RUST_LOG`` wins when set) and prints it on the process's standard output; it offers no way to
hand it to Python's ``logging``. :class:`ZenohLogBridge` therefore points file descriptor 1 at a
pipe before Zenoh's log starts, keeps ``sys.stdout`` on the original output, and a reader thread
turns each line of Zenoh's into a Python log record on ``zenoh.<target>`` at its own level. Two
kinds of line become security events, logged as WARNING on ``chronos.security`` and counted:

* ``auth_failed``: the router refused a login (Zenoh reports it at DEBUG on
  ``zenoh_transport::unicast::establishment::accept``: "UsrPwd extension - Recv OpenSyn. Invalid
  password." / "Invalid user."; the line names no address or user);
* ``acl_denied``: the ACL dropped a message (Zenoh reports it at TRACE on
  ``zenoh::net::routing::interceptor::access_control``: "<zid> on ...+Username(p1)+... is
  unauthorized to Put (ingress) on chronos/s/hand/2").

Zenoh writes one TRACE line for every message the ACL checks, allowed or not, so the default filter
(:data:`SECURITY_FILTER`) asks for TRACE from the ACL only; the reader drops the allowed ones at
once. The first :data:`FULL_EVENTS` events of one kind per (user, action, key) are logged in full,
then counted and summed up every :data:`SUMMARY_EVERY_S` seconds, so a flood of denied messages
costs the log a fixed amount. Lines that are not Zenoh's (a child process writing to the inherited
standard output) pass through to the real output unchanged.
"""

from __future__ import annotations

import logging
import os
import re
import sys
import threading
import time
from collections import Counter
from typing import TextIO

__all__ = ["ZenohLogBridge", "SECURITY_FILTER", "parse_line", "SecurityEvents"]

#: Zenoh's warnings and errors, the router's login checks and the ACL's decisions
SECURITY_FILTER = ("warn,zenoh_transport::unicast::establishment::accept=debug,"
                   "zenoh::net::routing::interceptor::access_control=trace")
#: Zenoh's warnings and errors and the router's login checks, without the ACL's per-message lines
#: (no ACL denials then, and none of their cost)
LOGINS_FILTER = "warn,zenoh_transport::unicast::establishment::accept=debug"
#: the named filters of ``chronos-server --zenoh-log``
PRESETS = {"security": SECURITY_FILTER, "logins": LOGINS_FILTER}
FULL_EVENTS = 5
SUMMARY_EVERY_S = 10.0

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LINE = re.compile(r"^\S+\s+(TRACE|DEBUG|INFO|WARN|ERROR)\s+(?:(\S+)\s+)?ThreadId\(\d+\)\s+([\w:]+):\s?(.*)$")
_LEVELS = {"TRACE": 5, "DEBUG": logging.DEBUG, "INFO": logging.INFO, "WARN": logging.WARNING,
           "ERROR": logging.ERROR}
_DENIED = re.compile(r"^(\S+) on (\S+) is unauthorized to (.+?) \((ingress|egress)\) on (\S+)")
_CACHING = re.compile(r"caching permissions for `([^`]+)`")
_USER = re.compile(r"Username\(([^)]*)\)")
_CN = re.compile(r"CertCommonName\(([^)]*)\)")
_ACL_TARGET = "zenoh::net::routing::interceptor::access_control"
_ACCEPT_TARGET = "zenoh_transport::unicast::establishment::accept"

sec_log = logging.getLogger("chronos.security")


def parse_line(line: str) -> tuple[str, str | None, str, str] | None:
    """(level, thread name, target, message) of one line of Zenoh's log, or None if it is not one."""
    m = _LINE.match(_ANSI.sub("", line.rstrip("\n")))
    return (m.group(1), m.group(2), m.group(3), m.group(4)) if m else None


class SecurityEvents:
    """Turns Zenoh log lines into security events, bounded: the first :data:`FULL_EVENTS` per
    (kind, user, action, key) in full, the rest counted and summed up periodically."""

    def __init__(self, log: logging.Logger = sec_log, full: int = FULL_EVENTS,
                 summary_every_s: float = SUMMARY_EVERY_S, clock=time.monotonic):
        self.log, self.full, self.every, self.clock = log, int(full), float(summary_every_s), clock
        self.counts: Counter = Counter()  # kind -> events
        self._per_key: Counter = Counter()
        self._unlogged: Counter = Counter()  # key -> events counted but not logged since the last summary
        self._last_summary = clock()
        # per Zenoh thread: (key being cached, (action, flow) pairs listed for it)
        self._caching: dict[str | None, tuple[str, set]] = {}
        self._lock = threading.Lock()

    def feed(self, level: str, thread: str | None, target: str, msg: str) -> bool:
        """Handle one parsed line; True if it was a security line (event or ACL bookkeeping)."""
        if target == _ACL_TARGET:
            if " is authorized to " in msg:
                return True
            c = _CACHING.search(msg)
            if c:
                self._caching[thread] = (c.group(1), set())
                return True
            d = _DENIED.match(msg)
            if not d:
                return False
            key, action = d.group(5), (d.group(3), d.group(4))
            cached = self._caching.get(thread)
            if cached is not None and cached[0] == key and action not in cached[1]:
                cached[1].add(action)  # Zenoh listing what the account may not do on a new key
                return True
            self._caching.pop(thread, None)
            ident = d.group(2)
            user = (_USER.search(ident) or _CN.search(ident))
            self._event("acl_denied", (user.group(1) if user else "?", f"{action[0]} ({action[1]})", key),
                        lambda: f"ACL denied: {user.group(1) if user else 'an unauthenticated session'} "
                                f"may not {action[0]} ({action[1]}) on {key} (zenoh session {d.group(1)})")
            return True
        if target == _ACCEPT_TARGET and "UsrPwd" in msg and "Invalid" in msg:
            reason = msg.split("Invalid", 1)[1].split(".", 1)[0].strip() or "credentials"
            self._event("auth_failed", ("login", reason, ""),
                        lambda: f"authentication failed: the router refused a login (invalid {reason})")
            return True
        return False

    def _event(self, kind: str, key: tuple, text) -> None:
        with self._lock:
            self.counts[kind] += 1
            k = (kind, *key)
            self._per_key[k] += 1
            if self._per_key[k] <= self.full:
                self.log.warning(text() + ("" if self._per_key[k] < self.full
                                           else "  [further ones counted, summed up every "
                                                f"{self.every:g} s]"))
            else:
                self._unlogged[k] += 1
            self.summarize()

    def summarize(self, force: bool = False) -> None:
        """Log the events counted but not logged since the last summary (every ``summary_every_s``)."""
        now = self.clock()
        if not self._unlogged or (not force and now - self._last_summary < self.every):
            return
        for (kind, *key), n in sorted(self._unlogged.items()):
            self.log.warning("%s: %d more for %s in the last %.0f s", kind, n, " ".join(map(str, key)),
                             now - self._last_summary)
        self._unlogged.clear()
        self._last_summary = now


class ZenohLogBridge:
    """Route Zenoh's log (its standard output) into Python logging; a context manager.

    ``zenoh_filter``: Zenoh's log filter (``RUST_LOG`` syntax; the ``RUST_LOG`` variable wins).
    Start it before the first Zenoh session opens. Zenoh's log stays routed for the rest of the
    process (its logger is global); :meth:`close` sums up the counted events.
    """

    _started = False

    def __init__(self, zenoh_filter: str = SECURITY_FILTER, events: SecurityEvents | None = None):
        self.filter = zenoh_filter
        self.events = events or SecurityEvents()
        self.lines: Counter = Counter()  # level -> Zenoh lines routed
        self._out: TextIO | None = None
        self._thread: threading.Thread | None = None

    @property
    def counts(self) -> Counter:
        return self.events.counts

    def __enter__(self) -> "ZenohLogBridge":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> bool:
        """Redirect and start Zenoh's log; False (and nothing changed) where that is not possible."""
        if ZenohLogBridge._started or not hasattr(os, "pipe"):
            return False
        import zenoh

        sys.stdout.flush()
        saved = os.dup(1)
        r, w = os.pipe()
        os.dup2(w, 1)
        os.close(w)
        self._out = os.fdopen(saved, "w", buffering=1, encoding=sys.stdout.encoding or "utf-8",
                              errors="replace")
        sys.stdout = self._out
        self._thread = threading.Thread(target=self._read, args=(r,), name="chronos-zenoh-log", daemon=True)
        self._thread.start()
        try:
            zenoh.init_log_from_env_or(self.filter)
        except Exception as e:  # noqa: BLE001 - a logger already installed: keep it
            sec_log.debug("zenoh log already initialized: %s", e)
        ZenohLogBridge._started = True
        return True

    def _read(self, fd: int) -> None:
        with os.fdopen(fd, "r", encoding="utf-8", errors="replace") as f:
            for line in f:
                try:
                    self._route(line)
                except Exception:  # noqa: BLE001 - never stop draining Zenoh's output
                    pass

    def _route(self, line: str) -> None:
        parsed = parse_line(line)
        if parsed is None:
            out = self._out
            if out is not None:
                out.write(line)
            return
        level, thread, target, msg = parsed
        self.lines[level] += 1
        if self.events.feed(level, thread, target, msg):
            return
        lvl = _LEVELS[level]
        logger = logging.getLogger("zenoh." + target.replace("::", "."))
        if logger.isEnabledFor(lvl):
            logger.log(lvl, "%s", msg)

    def close(self) -> None:
        self.events.summarize(force=True)

    def summary(self) -> str:
        c = self.counts
        return (f"security events: {c['auth_failed']} failed login(s), {c['acl_denied']} message(s) "
                f"denied by the ACL")
