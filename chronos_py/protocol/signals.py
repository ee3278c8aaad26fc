"""SIGINT/SIGTERM -> a stop event, so loops end through their ``finally`` and files are finished.

    with stop_on_signals() as stop:       # main thread only
        while not stop.is_set(): ...

The first signal sets the event (the runner aborts the trial, records it and returns; the
recorder is closed by its ``with``). A second signal raises KeyboardInterrupt at once. The
previous handlers are restored on exit.
"""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager
from typing import Iterator


@contextmanager
def stop_on_signals(signals=(signal.SIGINT, signal.SIGTERM), announce: bool = True
                    ) -> Iterator[threading.Event]:
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop  # signals can only be handled in the main thread
        return

    def handler(signum, frame):
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()
        if announce:
            print(f"\nchronos: {signal.Signals(signum).name} received: stopping (again to force)",
                  file=sys.stderr, flush=True)

    old = {s: signal.signal(s, handler) for s in signals}
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)
