"""A TCP proxy that delays each direction by a random 25-75 ms (seeded), keeping the byte order
as TCP over a jittery path does: an emulated internet between a browser and the server, in user
space (no root, no kernel netem)."""

from __future__ import annotations

import asyncio
import socket
import threading

import numpy as np


class DelayProxy:
    """Listen on 127.0.0.1:``port`` (0: a free one), forward to ``target`` with a one-way delay
    drawn per chunk from ``low_ms``..``high_ms`` (never delivering a chunk before an earlier one).
    A context manager; ``delays_ms`` holds every delay drawn."""

    def __init__(self, target: tuple[str, int], *, low_ms: float = 25.0, high_ms: float = 75.0, seed: int = 0):
        self.target, self.low, self.high = target, low_ms / 1e3, high_ms / 1e3
        self.rng = np.random.default_rng(seed)
        self.delays_ms: list[float] = []
        self.port = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()

    async def _pipe(self, reader, writer) -> None:
        loop = asyncio.get_running_loop()
        q: asyncio.Queue = asyncio.Queue()
        last = [0.0]

        async def deliver():
            while True:
                at, data = await q.get()
                if data is None:
                    break
                await asyncio.sleep(max(0.0, at - loop.time()))
                writer.write(data)
                await writer.drain()
            writer.close()

        task = asyncio.ensure_future(deliver())
        try:
            while data := await reader.read(65536):
                d = float(self.rng.uniform(self.low, self.high))
                self.delays_ms.append(d * 1e3)
                last[0] = max(last[0], loop.time() + d)
                q.put_nowait((last[0], data))
        except (ConnectionError, OSError):
            pass
        q.put_nowait((0.0, None))
        await asyncio.gather(task, return_exceptions=True)

    async def _client(self, r1, w1) -> None:
        try:
            r2, w2 = await asyncio.open_connection(*self.target)
        except OSError:
            w1.close()
            return
        await asyncio.gather(self._pipe(r1, w2), self._pipe(r2, w1), return_exceptions=True)

    def _run(self) -> None:
        async def main():
            self._loop = asyncio.get_running_loop()
            sock = socket.socket()
            sock.bind(("127.0.0.1", self.port))
            server = await asyncio.start_server(self._client, sock=sock)
            self.port = sock.getsockname()[1]
            self._stop = asyncio.Event()
            self._ready.set()
            async with server:
                await self._stop.wait()

        asyncio.run(main())

    def __enter__(self) -> "DelayProxy":
        self._thread = threading.Thread(target=self._run, name="delay-proxy", daemon=True)
        self._thread.start()
        self._ready.wait(10)
        return self

    def __exit__(self, *exc) -> None:
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(5)
