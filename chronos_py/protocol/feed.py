"""What the session machine learns from the coordinator's own records: a recording sink that
sits in front of the session's recorder (or stands alone when nothing is recorded).

The coordinator hands every record to its sink from one thread; :class:`CoordinatorFeed`
passes each on unchanged and keeps what the session needs: the ``/phases`` rows of the running
trial (:class:`~chronos_py.protocol.phaselog.PhaseLog`), refused admissions, and the first input
of each kind the coordinator rejected from each participant, as
:class:`~chronos_py.protocol.commands.Notice` items the driver drains into the machine.
"""

from __future__ import annotations

import threading

from chronos_py.wire import keys

from .commands import Notice
from .phaselog import PhaseLog


class CoordinatorFeed:
    """A sink callable ``(topic, message, log_time_ns)`` for ``Coordinator(sink=...)``."""

    def __init__(self, sink=None):
        self.sink = sink
        self.phase_log = PhaseLog()
        self._lock = threading.Lock()
        self._notices: list[Notice] = []
        self._rejected_seen: set[tuple[int | None, str]] = set()

    def __call__(self, topic: str, message, log_time_ns: int | None = None):
        if topic == keys.TOPIC_PHASES:
            self.phase_log.add(message)
        elif topic == keys.TOPIC_ADMISSION and message.status != "accepted":
            self._notice(Notice(message.server_time_ns, "refused",
                                message.participant, f"p{message.participant} refused: {message.status}"
                                + (f" ({message.message})" if message.message else "")))
        elif topic == keys.TOPIC_REJECTED:
            try:
                pid = keys.participant_of(message.key)
            except ValueError:
                pid = None
            if (pid, message.kind) not in self._rejected_seen:
                self._rejected_seen.add((pid, message.kind))
                who = f"p{pid}" if pid is not None else message.key
                self._notice(Notice(message.server_time_ns, "rejected", pid,
                                    f"{who}: input rejected ({message.kind}: {message.detail})"))
        if self.sink is not None:
            return self.sink(topic, message, log_time_ns)
        return True

    def _notice(self, notice: Notice) -> None:
        with self._lock:
            self._notices.append(notice)

    def take_notices(self) -> list[Notice]:
        with self._lock:
            out, self._notices = self._notices, []
        return out
