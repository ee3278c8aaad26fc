"""The records queue: every record goes to ``sink(topic, message, log_time_ns)`` from one thread,
so a slow recorder never holds the tick."""

from __future__ import annotations

import logging
import queue
import threading
import time
from typing import Callable

from chronos_py.wire.messages import View

from .realtime import SINK_POLL_S

log = logging.getLogger("chronos.server")

Sink = Callable[[str, object, int], None]


class SinkPump:
    """Hands records to the sink from its own thread; a record's message may be a callable that
    builds it (called in the sink thread). ``quiet()``: True while the tick is in its quiet
    window; the pump then polls (it never takes a lock the tick needs)."""

    def __init__(self, sink: Sink | None, quiet: Callable[[], bool] | None = None):
        self.sink = sink
        self.quiet = quiet
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.errors = 0
        self._defer_ident: int | None = None
        self._deferred: list = []
        self._thread = None
        if sink is not None:
            self._thread = threading.Thread(target=self._run, name="chronos-sink", daemon=True)
            self._thread.start()

    @property
    def enabled(self) -> bool:
        return self.sink is not None

    def defer_from_this_thread(self) -> None:
        """Records put from the calling thread wait for :meth:`flush` (the tick's records then go
        as one queue item per tick)."""
        self._defer_ident = threading.get_ident()

    def put(self, topic: str, msg, t_ns: int) -> None:
        if self.sink is not None:
            if self._defer_ident == threading.get_ident():
                self._deferred.append((topic, msg, t_ns))
            else:
                self._queue.put((topic, msg, t_ns))

    def flush(self) -> None:
        """Queue the deferred records (call from the deferring thread) as one item."""
        if self._deferred:
            items, self._deferred = self._deferred, []
            self._queue.put(items)

    def backlog(self) -> int:
        return self._queue.qsize()

    def _run(self) -> None:
        quiet = self.quiet
        while True:
            item = self._queue.get()
            if item is None:
                return
            for topic, msg, t in (item if isinstance(item, list) else (item,)):
                if quiet is not None:
                    while quiet():
                        time.sleep(SINK_POLL_S)
                try:
                    if callable(msg) and not hasattr(msg, "model_dump"):
                        msg = msg()
                    self.sink(topic, msg, t)
                except Exception:  # noqa: BLE001 - a recorder fault must not stop the session
                    self.errors += 1
                    if self.errors == 1:
                        log.exception("recording sink failed on %s (further failures counted)", topic)

    def close(self, timeout: float = 10.0) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout)


def lazy_view_record(payload: bytes):
    """The View record, parsed from the bytes sent, in the sink thread (not the tick's)."""
    def build():
        return View.model_validate_json(payload)
    return build
