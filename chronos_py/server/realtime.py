"""Real-time tuning of the coordinator's threads: SCHED_FIFO, the GIL switch interval, the
garbage collector, and the quiet window.

Quiet window: from the tick's start (and from the start of each early preparation of its views)
until its last view is handed to Zenoh, the ingest and sink threads hold still, so the tick
thread does not compete for the GIL while it computes and publishes. Every Zenoh ``put``
releases the GIL; a hand-sample validation taking it there would delay the next view. A
real-time ingest thread waits on the window's lock (nothing ordinary preempts it while it holds
the lock for an instant); ordinary-priority threads must never hold a lock the tick needs (one
preempted while holding it would stall the real-time tick), so they poll the window's flag.
"""

from __future__ import annotations

import gc
import logging
import os
import sys
import threading
import time

log = logging.getLogger("chronos.server")

TICK_PRIORITY = 10  # SCHED_FIFO priority of the tick thread
INGEST_PRIORITY = 5  # below the tick: it must not be preempted while it holds the GIL the tick waits for
REALTIME_SWITCH_INTERVAL_S = 0.00025  # the interpreter's GIL switch interval with realtime=True
INGEST_POLL_S = 0.0002  # how often an ordinary ingest thread looks whether the window closed
SINK_POLL_S = 0.0005  # the same for the sink thread


def freeze_long_lived_objects() -> None:
    """Collect, then move every object alive now out of the garbage collector's scans
    (``gc.freeze``). A full (generation 2) collection scans every tracked object, which with
    torch loaded takes several ticks; after this only the objects created later are scanned."""
    gc.collect()
    gc.freeze()


def use_fifo(priority: int) -> None:
    """Run the calling thread SCHED_FIFO at ``priority`` (Linux; needs CAP_SYS_NICE). Raises
    ``OSError`` (or ``AttributeError`` off Linux) when the system refuses."""
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))


def try_fifo(priority: int) -> bool:
    """:func:`use_fifo`, True when it worked."""
    try:
        use_fifo(priority)
        return True
    except (AttributeError, PermissionError, OSError):
        return False


def use_fifo_for_tick() -> None:
    """SCHED_FIFO for the tick thread, logged either way."""
    try:
        use_fifo(TICK_PRIORITY)
        log.info("tick thread runs SCHED_FIFO priority %d", TICK_PRIORITY)
    except (AttributeError, PermissionError, OSError) as e:
        log.warning("cannot use real-time scheduling for the tick (%s); running normally", e)


class SwitchInterval:
    """Lowers the interpreter's GIL switch interval while real-time threads run: a thread
    waiting for the GIL gets it after at most the switch interval (5 ms by default), and the
    real-time tick thread must not wait that long behind the ingest. :meth:`restore` undoes it."""

    def __init__(self):
        self._old: float | None = None

    def lower(self) -> None:
        if self._old is None:
            self._old = sys.getswitchinterval()
            sys.setswitchinterval(min(self._old, REALTIME_SWITCH_INTERVAL_S))

    def restore(self) -> None:
        if self._old is not None:
            sys.setswitchinterval(self._old)
            self._old = None


class QuietWindow:
    """The tick's quiet window (see the module docstring). Disabled, every call is a no-op."""

    def __init__(self, enabled: bool = True):
        self.enabled = bool(enabled)
        self.held = False  # read by the ordinary threads that poll
        self._lock = threading.Lock()

    def hold(self) -> None:
        """Called by the tick thread when the window opens."""
        if self.enabled:
            self._lock.acquire()
            self.held = True

    def release(self) -> None:
        """Called by the tick thread when its last view is out (idempotent)."""
        if self.held:
            self.held = False
            self._lock.release()

    def wait_realtime(self) -> None:
        """A real-time thread: wait until the window is not held."""
        with self._lock:
            pass

    def wait_polling(self, interval_s: float) -> None:
        """An ordinary thread: poll until the window is not held."""
        while self.held:
            time.sleep(interval_s)

    def is_held(self) -> bool:
        return self.held
