"""An emulated internet at the IP level: a network namespace joined to this one by a delay line.

``NetnsDelayLine`` makes a namespace and two TUN devices, one here (``host_addr``) and one in the
namespace (``ns_addr``), a point-to-point link of link-local addresses that never leave this
machine. A forwarder process (this file run as a script) reads every IP packet from one device and
writes it to the other after a one-way delay drawn per packet from ``low_ms``..``high_ms``
(seeded), never before a packet that entered earlier in the same direction (a jittery path that
does not reorder). So a browser started in the namespace talks to a server here over real kernel
TCP whose every segment and acknowledgement is delayed, as ``tc qdisc add ... netem delay`` would
do; the machines this runs on have no ``sch_netem``, so the delay is made in user space at the
packet level.

Needs root, iproute2 and /dev/net/tun; :func:`unavailable_reason` says why not, for
``pytest.skip``.
"""

from __future__ import annotations

import ctypes
import fcntl
import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "deploy"))
import netns as _netns  # noqa: E402 - the deployment tests' namespaces: the same naming and clean-up
from netns import _ip  # noqa: E402

HOST_ADDR, NS_ADDR = "169.254.78.1", "169.254.78.2"

_TUNSETIFF = 0x400454CA
_IFF_TUN, _IFF_NO_PI = 0x0001, 0x1000
_CLONE_NEWNET = 0x40000000


def unavailable_reason() -> str | None:
    """None if the delay line can be made here, else a sentence saying why not."""
    why = _netns.unavailable_reason()
    if why is None and not os.path.exists("/dev/net/tun"):
        why = "no /dev/net/tun (the kernel's TUN driver)"
    return why


class NetnsDelayLine:
    """The namespace ``name`` reached from here at ``ns_addr`` (and reaching here at
    ``host_addr``) over a link delaying each packet by ``low_ms``..``high_ms`` one way. A context
    manager; ``delays_ms`` (after exit) holds every delay drawn, both directions."""

    def __init__(self, *, low_ms: float = 25.0, high_ms: float = 75.0, seed: int = 0):
        if not 0 <= low_ms <= high_ms:
            raise ValueError("need 0 <= low_ms <= high_ms")
        self.low_ms, self.high_ms, self.seed = float(low_ms), float(high_ms), int(seed)
        tag = f"{_netns.PREFIX}{os.getpid()}"
        self.name = f"{tag}d"  # removed by netns.py's clean-up if this process dies with it
        self.host_if, self.ns_if = f"{tag}h"[-15:], f"{tag}n"[-15:]
        self.host_addr, self.ns_addr = HOST_ADDR, NS_ADDR
        self.delays_ms: list[float] = []
        self.packets = 0
        self._fwd: subprocess.Popen | None = None
        self._made = False

    def __enter__(self) -> "NetnsDelayLine":
        _netns._cleanup_stale()
        try:
            _ip("netns", "add", self.name)
            self._made = True
            _ip("-n", self.name, "link", "set", "lo", "up")
            self._fwd = subprocess.Popen(
                [sys.executable, __file__, self.host_if, self.name, self.ns_if, str(self.low_ms),
                 str(self.high_ms), str(self.seed)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            line = self._fwd.stdout.readline()
            if line.strip() != "READY":
                raise RuntimeError(f"the delay line's forwarder did not start: {line!r} "
                                   f"{self._fwd.stderr.read()[-2000:]}")
            _ip("addr", "add", self.host_addr, "peer", self.ns_addr, "dev", self.host_if)
            _ip("link", "set", self.host_if, "up")
            _ip("-n", self.name, "addr", "add", self.ns_addr, "peer", self.host_addr, "dev", self.ns_if)
            _ip("-n", self.name, "link", "set", self.ns_if, "up")
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._fwd is not None:
            try:
                out, _err = self._fwd.communicate(input="", timeout=10)  # stdin closed: report and end
                rep = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
                self.delays_ms, self.packets = rep.get("delays_ms", []), int(rep.get("packets", 0))
            except (subprocess.TimeoutExpired, ValueError):
                self._fwd.kill()
                self._fwd.wait(5)
            self._fwd = None  # its TUN devices went with it
        if self._made:
            _ip("netns", "del", self.name, check=False)
            self._made = False

    def wrapper(self, program: str, where: Path) -> Path:
        """An executable at ``where`` that runs ``program`` (with its arguments) in the namespace,
        for tools that take a program's path (Playwright's ``executable_path``)."""
        where.write_text(f'#!/bin/sh\nexec ip netns exec {self.name} {program} "$@"\n')
        where.chmod(0o755)
        return where


# ---------------------------------------------------------------------------- the forwarder
def _open_tun(name: str) -> int:
    fd = os.open("/dev/net/tun", os.O_RDWR)
    fcntl.ioctl(fd, _TUNSETIFF, struct.pack("16sH", name.encode(), _IFF_TUN | _IFF_NO_PI))
    return fd


class _Direction:
    """Packets from ``src`` to ``dst``, each released at max(arrival + delay, the previous release)."""

    def __init__(self, src: int, dst: int, low_s: float, high_s: float, rng, log: list):
        self.src, self.dst, self.low, self.high, self.rng, self.log = src, dst, low_s, high_s, rng, log
        self.q: deque = deque()
        self.cv = threading.Condition()
        self.last = 0.0

    def read(self) -> None:
        while True:
            try:
                pkt = os.read(self.src, 65536)
            except OSError:
                return
            d = float(self.rng.uniform(self.low, self.high))
            with self.cv:
                self.last = max(self.last, time.monotonic() + d)
                self.q.append((self.last, pkt))
                self.log.append(round(d * 1e3, 3))
                self.cv.notify()

    def write(self) -> None:
        while True:
            with self.cv:
                while not self.q:
                    self.cv.wait()
                at, pkt = self.q[0]
                wait = at - time.monotonic()
                if wait > 0:
                    self.cv.wait(wait)  # an earlier packet cannot arrive: the queue is in release order
                    continue
                self.q.popleft()
            try:
                os.write(self.dst, pkt)
            except OSError:
                pass  # the device is down for a moment: the packet is lost, as on a real link


def _forward(host_if: str, ns: str, ns_if: str, low_ms: float, high_ms: float, seed: int) -> int:
    import numpy as np

    host = _open_tun(host_if)
    libc = ctypes.CDLL(None, use_errno=True)
    nsfd = os.open(f"/var/run/netns/{ns}", os.O_RDONLY)
    if libc.setns(nsfd, _CLONE_NEWNET) != 0:
        print(f"setns into {ns}: {os.strerror(ctypes.get_errno())}", file=sys.stderr, flush=True)
        return 1
    remote = _open_tun(ns_if)
    log: list = []
    r_out, r_in = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    for d in (_Direction(host, remote, low_ms / 1e3, high_ms / 1e3, r_out, log),
              _Direction(remote, host, low_ms / 1e3, high_ms / 1e3, r_in, log)):
        threading.Thread(target=d.read, daemon=True).start()
        threading.Thread(target=d.write, daemon=True).start()
    print("READY", flush=True)
    sys.stdin.read()  # until the parent closes it
    print(json.dumps({"packets": len(log), "delays_ms": list(log)}), flush=True)
    os._exit(0)  # the reader threads are blocked in read(): do not wait for them


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(_forward(sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), float(sys.argv[5]),
                      int(sys.argv[6])))
