"""A throw-away multi-host lab made of Linux network namespaces (for the deployment tests).

``NetnsLab(n)`` makes one "server" namespace and ``n`` "client" namespaces, each client joined to
the server by its own veth pair (a point-to-point link with a /30 of link-local addresses
169.254.77.0/24, which never leave this machine). Processes run inside a namespace with
``ip netns exec``. :meth:`cut` / :meth:`restore` take a client's link down / up on the server side
(like pulling its cable: no reset is sent, TCP just stops hearing). Everything is removed in
``__exit__`` (processes started through the lab are killed first), and namespaces left behind by
a killed earlier run (prefix ``chrt``, owner pid gone) are removed on entry.

Needs root and iproute2; :func:`unavailable_reason` says why not, for ``pytest.skip``.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
from collections.abc import Sequence

PREFIX = "chrt"
SUBNET = "169.254.77"


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=20)


def unavailable_reason() -> str | None:
    """None if namespaces can be made here, else a sentence saying why not."""
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add)"
    if shutil.which("ip") is None:
        return "iproute2 'ip' is not installed (apt-get install iproute2)"
    name = f"{PREFIX}probe{os.getpid()}"
    r = _ip("netns", "add", name, check=False)
    if r.returncode != 0:
        return f"cannot create a network namespace here: {r.stderr.strip()}"
    _ip("netns", "del", name, check=False)
    return None


def _cleanup_stale() -> None:
    r = _ip("netns", "list", check=False)
    for line in r.stdout.splitlines():
        name = line.split()[0] if line.split() else ""
        m = re.match(rf"^{PREFIX}(\d+)[scd]\d*$", name)  # d: tests/browser/netns_delay.py
        if m and not os.path.exists(f"/proc/{m.group(1)}"):
            _ip("netns", "del", name, check=False)


class NetnsLab:
    """Server namespace + ``n_clients`` client namespaces on point-to-point veth links."""

    def __init__(self, n_clients: int):
        if not 1 <= n_clients <= 60:
            raise ValueError("n_clients must be in 1..60")
        self.n = n_clients
        tag = f"{PREFIX}{os.getpid()}"
        self.server_ns = f"{tag}s"
        self.client_ns = [f"{tag}c{k}" for k in range(1, n_clients + 1)]
        self._made: list[str] = []
        self._procs: list[subprocess.Popen] = []

    # ------------------------------------------------------------------ addresses
    def server_addr(self, k: int) -> str:
        """The server's address on client ``k``'s link (k = 1..n)."""
        return f"{SUBNET}.{4 * k + 1}"

    def client_addr(self, k: int) -> str:
        return f"{SUBNET}.{4 * k + 2}"

    def server_if(self, k: int) -> str:
        return f"vs{k}"

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "NetnsLab":
        _cleanup_stale()
        try:
            for ns in [self.server_ns, *self.client_ns]:
                _ip("netns", "add", ns)
                self._made.append(ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            for k, ns in enumerate(self.client_ns, start=1):
                _ip("link", "add", "name", self.server_if(k), "netns", self.server_ns, "type", "veth",
                    "peer", "name", f"vc{k}", "netns", ns)
                _ip("-n", self.server_ns, "addr", "add", f"{self.server_addr(k)}/30", "dev", self.server_if(k))
                _ip("-n", ns, "addr", "add", f"{self.client_addr(k)}/30", "dev", f"vc{k}")
                _ip("-n", self.server_ns, "link", "set", self.server_if(k), "up")
                _ip("-n", ns, "link", "set", f"vc{k}", "up")
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for p in self._procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
        for p in self._procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
        for ns in reversed(self._made):
            _ip("netns", "del", ns, check=False)
        self._made.clear()

    # ------------------------------------------------------------------ processes and links
    def popen(self, ns: str, argv: Sequence[str], **kw) -> subprocess.Popen:
        """Start ``argv`` inside namespace ``ns`` (own process group; killed on close)."""
        kw.setdefault("start_new_session", True)
        p = subprocess.Popen(["ip", "netns", "exec", ns, *argv], **kw)
        self._procs.append(p)
        return p

    def run(self, ns: str, argv: Sequence[str], timeout: float = 30, **kw) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", ns, *argv], timeout=timeout, **kw)

    def cut(self, k: int) -> int:
        """Take client ``k``'s link down (server side); returns the time (monotonic ns)."""
        _ip("-n", self.server_ns, "link", "set", self.server_if(k), "down")
        return time.monotonic_ns()

    def restore(self, k: int) -> int:
        _ip("-n", self.server_ns, "link", "set", self.server_if(k), "up")
        return time.monotonic_ns()

    def link_up(self, k: int) -> bool:
        r = _ip("-n", self.server_ns, "-o", "link", "show", self.server_if(k))
        return "state UP" in r.stdout or ",UP" in r.stdout.split(">")[0]
