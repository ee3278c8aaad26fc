"""MCAP session writer: JSON messages on JSON-schema channels, flushed on a timer (crash-safe).

    from chronos_py.recording import Recorder
    with Recorder("recordings/s.mcap", session_id="20261212T105000-ab12cd") as rec:
        rec.add_metadata("protocol", {"yaml": text})
        rec.write("/trial", event)                     # any pydantic model instance
        rec("/tick", tick_record, log_time_ns)         # same, as a sink callable

Every topic gets one channel the first time it is written; its schema is the message model's
``model_json_schema()`` (encoding ``jsonschema``), named by the model's dotted class path, and its
messages are the model's JSON (encoding ``json``), so Foxglove opens the file as is.

Crash safety: the mcap library buffers a whole chunk (1 MiB by default) in memory, so a killed
writer would leave nothing. A background thread calls ``Writer.flush()`` every ``flush_interval_s``
(0.5 s by default): each flush closes the chunk in progress and writes it out, so after ``kill -9``
the file holds every message up to at most ``flush_interval_s`` before the kill, readable by the
non-seeking reader (:func:`chronos_py.recording.recover.recover` rewrites it into a finished file).

Times: ``log_time_ns`` is the wall clock (Unix epoch, ns) when the message was recorded (default
``time.time_ns()``); ``publish_time_ns`` is when the message was made by its sender if known
(client time of a hand sample, tick time of a view), else equal to ``log_time_ns``.

Thread safety: all methods take one re-entrant lock; writing from Zenoh callbacks, the tick thread
and the runner at once is fine. A message that cannot be serialized is counted in
``errors`` and reported once per topic; it never stops the recording.

Schemas hold: JSON has no NaN or infinity, and pydantic would write them as ``null`` where the
channel's schema says ``number``. A message carrying a non-finite number is refused (counted in
``errors`` and ``non_finite``, logged once per topic with the field) instead; a model says where a
value may be absent (``float | None``). Models whose config sets ``ser_json_inf_nan="constants"``
(every chronos_py wire and record model) are checked with one byte search of their JSON; others
by walking their fields.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import Counter
from pathlib import Path
from typing import IO, Mapping

from mcap.writer import CompressionType, Writer
from pydantic import BaseModel

log = logging.getLogger(__name__)

#: MCAP profile written in the header (not a well-known profile: JSON messages of chronos-py).
PROFILE = ""
LIBRARY = "chronos-py"
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"


def schema_name(model: type[BaseModel]) -> str:
    """The MCAP schema name of a model class: its dotted path ``package.module.Class``."""
    return f"{model.__module__}.{model.__qualname__}"


def _non_finite_path(obj: object, path: str = "") -> str | None:
    """The path (``"r_net"``, ``"x[3]"``) of the first non-finite float in ``obj``, or None."""
    if isinstance(obj, float):
        return None if math.isfinite(obj) else (path or "<message>")
    if isinstance(obj, dict):
        for k, v in obj.items():
            p = _non_finite_path(v, f"{path}.{k}" if path else str(k))
            if p is not None:
                return p
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            p = _non_finite_path(v, f"{path}[{i}]")
            if p is not None:
                return p
    return None


def non_finite_field(message: BaseModel, data: bytes) -> str | None:
    """The field of ``message`` (serialized as ``data``) holding NaN or infinity, or None."""
    if message.model_config.get("ser_json_inf_nan") == "constants":
        # one-byte searches first (memchr; most records hold no capital letter at all)
        if (b"N" not in data or b"NaN" not in data) and (b"I" not in data or b"Infinity" not in data):
            return None
        return _non_finite_path(json.loads(data))  # the tokens may also be text inside a string
    return _non_finite_path(message.model_dump())


def metadata_value(value: object) -> str:
    """A metadata value as MCAP stores it (str); non-strings are JSON-encoded."""
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)


class Recorder:
    """Thread-safe MCAP writer for one session file (a context manager).

    Parameters
    ----------
    output: a path (the file is created, parents too) or a binary stream (left open on close).
    session_id: written into the header metadata record ``session``.
    flush_interval_s: period of the background flush (s); <= 0 disables the thread (then call
        :meth:`flush` yourself).
    chunk_size: bytes after which the mcap library closes a chunk by itself.
    compression: ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
    file_mode: permission bits of a created file (default ``$CHRONOS_FILE_MODE`` or 0640,
        :func:`chronos_py.security.files.data_file_mode`).
    """

    def __init__(self, output: str | Path | IO[bytes], session_id: str = "", *,
                 flush_interval_s: float = 0.5, chunk_size: int = 256 * 1024,
                 compression: str = "zstd", file_mode: int | None = None):
        self.session_id = session_id
        self.path: Path | None = None
        if isinstance(output, (str, Path)):
            self.path = Path(output)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            from chronos_py.security.files import create_data_file
            self._stream: IO[bytes] = create_data_file(self.path, file_mode)
            self._owns_stream = True
        else:
            self._stream = output
            self._owns_stream = False
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[compression]
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=comp)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._lock = threading.RLock()
        self._channels: dict[str, int] = {}
        self._channel_model: dict[str, type[BaseModel]] = {}
        self._schemas: dict[type[BaseModel], int] = {}
        self._sequence: Counter[str] = Counter()
        self.counts: Counter[str] = Counter()
        self.errors: Counter[str] = Counter()
        self.non_finite: Counter[str] = Counter()
        self.flushes = 0
        self.closed = False
        self._stop = threading.Event()
        self._flusher: threading.Thread | None = None
        if session_id:
            self.add_metadata("session", {"session_id": session_id})
        if flush_interval_s > 0:
            self._flusher = threading.Thread(target=self._flush_loop, args=(flush_interval_s,),
                                             name="mcap-flush", daemon=True)
            self._flusher.start()

    # -- context manager ------------------------------------------------------------------
    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- writing --------------------------------------------------------------------------
    def _channel_for(self, topic: str, model: type[BaseModel]) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            if self._channel_model[topic] is not model:
                raise TypeError(f"topic {topic!r} carries {schema_name(self._channel_model[topic])}, "
                                f"not {schema_name(model)}")
            return cid
        sid = self._schemas.get(model)
        if sid is None:
            schema = json.dumps(model.model_json_schema(), sort_keys=True).encode()
            sid = self._writer.register_schema(schema_name(model), SCHEMA_ENCODING, schema)
            self._schemas[model] = sid
        cid = self._writer.register_channel(topic, MESSAGE_ENCODING, sid)
        self._channels[topic] = cid
        self._channel_model[topic] = model
        return cid

    def write(self, topic: str, message: BaseModel, log_time_ns: int | None = None,
              publish_time_ns: int | None = None) -> bool:
        """Record ``message`` on ``topic``; returns False (and counts the error) if it failed."""
        if log_time_ns is None:
            log_time_ns = time.time_ns()
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
        try:
            data = message.model_dump_json().encode()
            bad = non_finite_field(message, data)
        except Exception as exc:  # noqa: BLE001 - a bad message must not stop the recording
            self._error(topic, exc)
            return False
        if bad is not None:
            self.non_finite[topic] += 1
            self._error(topic, ValueError(
                f"{type(message).__name__}.{bad} is not finite: JSON cannot hold it and the channel's "
                f"schema has no null there (the model must type it 'float | None' and the writer pass "
                f"None); the message is not written"))
            return False
        with self._lock:
            if self.closed:
                self._error(topic, RuntimeError("recorder is closed"))
                return False
            try:
                cid = self._channel_for(topic, type(message))
                seq = self._sequence[topic]
                self._sequence[topic] = seq + 1
                self._writer.add_message(cid, int(log_time_ns), data, int(publish_time_ns),
                                         sequence=seq & 0xFFFFFFFF)
            except Exception as exc:  # noqa: BLE001
                self._error(topic, exc)
                return False
            self.counts[topic] += 1
        return True

    __call__ = write

    def _error(self, topic: str, exc: BaseException) -> None:
        if not self.errors[topic]:
            log.error("recording: cannot write a message on %s: %s (further errors on this topic "
                      "are only counted)", topic, exc)
        self.errors[topic] += 1

    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """Write a metadata record ``name``: values are str, others JSON-encoded."""
        with self._lock:
            self._writer.add_metadata(name, {str(k): metadata_value(v) for k, v in data.items()})
            # metadata records are written straight to the stream; push them to the OS now.
            self._stream.flush()

    # -- flushing and closing -------------------------------------------------------------
    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS (no fsync)."""
        with self._lock:
            if not self.closed:
                self._writer.flush()
                self.flushes += 1

    def _flush_loop(self, interval: float) -> None:
        while not self._stop.wait(interval):
            try:
                self.flush()
            except Exception as exc:  # noqa: BLE001 - e.g. disk full: say so, keep trying
                self._error("<flush>", exc)

    def close(self) -> None:
        """Finish the file (summary, indexes, footer). Idempotent."""
        self._stop.set()
        if self._flusher is not None and self._flusher is not threading.current_thread():
            self._flusher.join(timeout=5)
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.finish()
                self._stream.flush()
            finally:
                if self._owns_stream:
                    self._stream.close()

    @property
    def topics(self) -> list[str]:
        with self._lock:
            return list(self._channels)


class Tee:
    """A sink that forwards ``(topic, message, log_time_ns)`` to several sinks (e.g. recorder + live
    view). A failing secondary sink is counted in ``errors`` and never disturbs the others."""

    def __init__(self, *sinks):
        self.sinks = [s for s in sinks if s is not None]
        self.errors: Counter[int] = Counter()

    def __call__(self, topic: str, message: BaseModel, log_time_ns: int | None = None,
                 publish_time_ns: int | None = None) -> None:
        for i, sink in enumerate(self.sinks):
            try:
                if isinstance(sink, Recorder):
                    sink.write(topic, message, log_time_ns, publish_time_ns)
                else:
                    sink(topic, message, log_time_ns)
            except Exception as exc:  # noqa: BLE001
                if not self.errors[i]:
                    log.error("sink %r failed: %s (further failures only counted)", sink, exc)
                self.errors[i] += 1

    write = __call__
