"""Helpers for the deployment tests: real Zenoh sessions on loopback (multicast scouting off)."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable

import zenoh

from chronos_py.wire.zconfig import free_tcp_port


def router_config(port: int | None = None) -> tuple[zenoh.Config, str]:
    port = port or free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("listen/endpoints", json.dumps([ep]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg, ep


def client_config(ep: str, wait_ms: int = 0) -> zenoh.Config:
    """A client config; ``wait_ms`` > 0 keeps retrying the first connection that long (for a
    router in another process that may not accept yet)."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([ep]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if wait_ms:
        cfg.insert_json5("connect/timeout_ms", str(int(wait_ms)))
        cfg.insert_json5("connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}")
    return cfg


class Collector:
    """A thread-safe list of received key expressions (+ payloads) with a wait helper."""

    def __init__(self):
        self.items: list[tuple[str, bytes]] = []
        self.kinds: list[str] = []
        self._cv = threading.Condition()

    def __call__(self, sample) -> None:
        with self._cv:
            self.items.append((str(sample.key_expr), bytes(sample.payload.to_bytes())))
            self.kinds.append(str(sample.kind).rsplit(".", 1)[-1])
            self._cv.notify_all()

    def keys(self) -> list[str]:
        with self._cv:
            return [k for k, _ in self.items]

    def payloads(self) -> list[bytes]:
        with self._cv:
            return [p for _, p in self.items]

    def wait_for(self, pred: Callable[[list[tuple[str, bytes]]], bool], timeout: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout
        with self._cv:
            while not pred(self.items):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
            return True


# ----------------------------------------------------------------------------- CLI processes
import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent


def cli_env() -> dict:
    return dict(os.environ, PYTHONUNBUFFERED="1")


def start_server(args: list[str], prefix: list[str] = (), **kw) -> tuple[subprocess.Popen, str]:
    """Start ``chronos-server args`` (optionally under ``prefix``, e.g. ``ip netns exec NS``) and
    return (process, the endpoint it printed on its first line ``LISTENING <endpoint>``)."""
    kw.setdefault("stdout", subprocess.PIPE)
    kw.setdefault("stderr", subprocess.PIPE)
    p = subprocess.Popen([*prefix, str(BIN / "chronos-server"), *args], text=True, env=cli_env(),
                         start_new_session=True, **kw)
    line = p.stdout.readline()
    if not line.startswith("LISTENING"):
        p.kill()
        raise AssertionError(f"server did not start: {line!r} {p.stderr.read()}")
    return p, line.split()[1]


def start_synth(pid: int, endpoint: str, extra: list[str] = (), prefix: list[str] = (), **kw) -> subprocess.Popen:
    """One synthetic human (``--participants pid-pid``) in its own process."""
    kw.setdefault("stdout", subprocess.DEVNULL)
    kw.setdefault("stderr", subprocess.PIPE)
    # the server prints LISTENING once its router is open; keep a connect timeout all the same
    wait = ["--cfg", "connect/timeout_ms:30000"]
    if not any("connect/retry" in str(a) for a in extra):
        wait += ["--cfg", "connect/retry:{period_init_ms:100,period_max_ms:500,period_increase_factor:2}"]
    return subprocess.Popen([*prefix, str(BIN / "chronos-synth"), "--participants", f"{pid}-{pid}",
                             "--seed", "5", "--connect", endpoint, "--no-multicast-scouting", *wait, *extra],
                            text=True, env=cli_env(), start_new_session=True, **kw)


def stop_all(procs) -> None:
    import signal

    for p in procs:
        if p is not None and p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    for p in procs:
        if p is not None:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass


def read_recording(path: Path) -> dict:
    """``{topic: [RecordedMessage]}`` with plain-dict messages."""
    from chronos_py.recording.reader import RecordingReader

    return RecordingReader(path, typed=False).by_topic()


def wait_for_state(rec_dir: Path, state: str, server: subprocess.Popen, timeout: float = 60.0) -> int:
    """Wait until a recording in ``rec_dir`` shows ``state`` on /control; its server time (ns)."""
    import time

    from chronos_py.recording.reader import RecordingReader

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise AssertionError(f"server exited ({server.returncode}) before state {state!r}: "
                                 f"{server.stderr.read() if server.stderr else ''}")
        for f in rec_dir.glob("*.mcap"):
            try:
                for m in RecordingReader(f, typed=False).messages(["/control"]):
                    if m.message["state"] == state:
                        return m.message["server_time_ns"]
            except Exception:  # noqa: BLE001 - a file being written: try again
                pass
        time.sleep(0.2)
    raise AssertionError(f"state {state!r} not reached")
