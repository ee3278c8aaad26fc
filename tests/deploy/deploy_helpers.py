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


def client_config(ep: str) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([ep]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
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
