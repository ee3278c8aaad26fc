"""Read a chronos-py MCAP recording as a stream: typed messages per topic, metadata.

    from chronos_py.recording import RecordingReader
    rec = RecordingReader("recordings/session-….mcap")   # a path or a binary stream (BytesIO)
    rec.metadata["protocol"]["name"]                      # dict[name, dict[str, str]]
    rec.metadata_json("schedule")                         # a metadata value parsed as JSON
    for m in rec.messages(topics=["/trial"]):             # RecordedMessage, in file order
        m.topic, m.log_time_ns, m.publish_time_ns, m.message   # message: pydantic model or dict

The reader never seeks: it reads records in file order with the non-seeking mcap stream reader,
so it also reads a file whose writer was killed (no footer, summary or index) up to its last
complete chunk; ``truncated`` then says so and ``truncation_reason`` why.

Typing: each channel's schema name is the dotted class path of the model that wrote it
(``chronos_py.…``). With ``typed=True`` (default) messages are validated into that model when it
is importable (or passed in ``models``); a null where the model wants a float (files written
before the recorder refused non-finite numbers) reads back as NaN; when it is not (another version, a lab's own model) or a message fails validation,
the plain dict is returned and the failure counted in ``decode_errors`` — nothing is dropped.
"""

from __future__ import annotations

import importlib
import json
import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from struct import error as struct_error
from typing import IO, Any, Iterable, Iterator

from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from pydantic import BaseModel, ValidationError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RecordedMessage:
    """One recorded message: ``message`` is a model instance when typed, else a dict."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    message: Any
    schema_name: str


def _import_model(name: str) -> type[BaseModel] | None:
    if not name.startswith("chronos_py."):
        return None
    module, _, cls = name.rpartition(".")
    try:
        obj = getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError):
        return None
    return obj if isinstance(obj, type) and issubclass(obj, BaseModel) else None


def iter_records(stream: IO[bytes], stats: dict) -> Iterator[object]:
    """MCAP records of ``stream`` in file order (chunks broken up, CRCs checked).

    Stops quietly at the first incomplete or corrupt record (a killed writer), setting
    ``stats["truncated"] = True`` and ``stats["reason"]``; ``stats["complete"]`` is True when the
    footer was reached.
    """
    reader = StreamReader(stream, emit_chunks=True, validate_crcs=False)
    records = reader.records
    stats.setdefault("truncated", False)
    stats.setdefault("complete", False)
    stats.setdefault("chunks", 0)
    while True:
        try:
            record = next(records)
        except StopIteration:
            stats["complete"] = True
            return
        except (McapError, ValueError, EOFError, OSError, struct_error) as exc:  # killed writer
            stats["truncated"] = True
            stats["reason"] = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            return
        if isinstance(record, Chunk):
            try:
                if len(record.data) == 0 and record.uncompressed_size:
                    raise ValueError("empty chunk data")
                inner = breakup_chunk(record, validate_crc=True)
            except Exception as exc:  # noqa: BLE001 - a partly written last chunk
                stats["truncated"] = True
                stats["reason"] = f"incomplete chunk: {type(exc).__name__}: {exc}"
                return
            stats["chunks"] += 1
            yield from inner
        else:
            yield record
            if isinstance(record, Footer):
                try:  # the generator reads the closing magic after the footer
                    next(records, None)
                except (McapError, ValueError, EOFError, OSError, struct_error) as exc:
                    stats["truncated"] = True
                    stats["reason"] = f"footer without closing magic ({type(exc).__name__})"
                    return
                stats["complete"] = True
                return


class RecordingReader:
    """Stream reader of one recording (a path or a binary stream; a stream must be seekable to be
    iterated more than once)."""

    def __init__(self, source: str | Path | IO[bytes], typed: bool = True,
                 models: Iterable[type[BaseModel]] = ()):
        self.source = source
        self.typed = typed
        self.decode_errors: Counter[str] = Counter()
        # extra models (e.g. a lab's own, outside chronos_py) by schema name
        self._models: dict[str, type[BaseModel] | None] = {
            f"{m.__module__}.{m.__qualname__}": m for m in models}
        # One pass for metadata, channels and counts (messages are not decoded here).
        self.metadata: dict[str, dict[str, str]] = {}
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.message_counts: Counter[str] = Counter()
        self.first_log_time_ns: int | None = None
        self.last_log_time_ns: int | None = None
        self._stats: dict = {}
        for record in self._records(self._stats):
            if isinstance(record, Message):
                ch = self.channels.get(record.channel_id)
                self.message_counts[ch.topic if ch else f"<channel {record.channel_id}>"] += 1
                t = record.log_time
                self.first_log_time_ns = t if self.first_log_time_ns is None else min(t, self.first_log_time_ns)
                self.last_log_time_ns = t if self.last_log_time_ns is None else max(t, self.last_log_time_ns)
            elif isinstance(record, Metadata):
                self.metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Channel):
                self.channels[record.id] = record
            elif isinstance(record, Schema):
                self.schemas[record.id] = record
        self.truncated: bool = bool(self._stats.get("truncated"))
        self.truncation_reason: str | None = self._stats.get("reason")

    # -- raw access -----------------------------------------------------------------------
    def _records(self, stats: dict) -> Iterator[object]:
        if isinstance(self.source, (str, Path)):
            with open(self.source, "rb", buffering=1 << 20) as f:
                yield from iter_records(f, stats)
        else:
            if self.source.seekable():
                self.source.seek(0)
            yield from iter_records(self.source, stats)

    # -- queries --------------------------------------------------------------------------
    @property
    def topics(self) -> list[str]:
        return sorted({c.topic for c in self.channels.values()})

    @property
    def session_id(self) -> str | None:
        return self.metadata.get("session", {}).get("session_id")

    def metadata_json(self, name: str, key: str = "json") -> Any:
        """The metadata record ``name``'s value ``key`` parsed as JSON (KeyError if absent)."""
        return json.loads(self.metadata[name][key])

    def schema_json(self, topic: str) -> dict:
        """The JSON schema of ``topic``'s channel."""
        for ch in self.channels.values():
            if ch.topic == topic:
                return json.loads(self.schemas[ch.schema_id].data)
        raise KeyError(topic)

    def model_for(self, schema: str) -> type[BaseModel] | None:
        if schema not in self._models:
            self._models[schema] = _import_model(schema)
        return self._models[schema]

    def messages(self, topics: Iterable[str] | None = None, typed: bool | None = None
                 ) -> Iterator[RecordedMessage]:
        """Messages in file order (write order), optionally only on ``topics``."""
        want = set(topics) if topics is not None else None
        typed = self.typed if typed is None else typed
        channels: dict[int, Channel] = {}
        schemas: dict[int, Schema] = {}
        for record in self._records({}):
            if isinstance(record, Message):
                ch = channels.get(record.channel_id)
                if ch is None or (want is not None and ch.topic not in want):
                    continue
                sname = schemas[ch.schema_id].name if ch.schema_id in schemas else ""
                yield RecordedMessage(ch.topic, record.log_time, record.publish_time,
                                      record.sequence, self._decode(ch.topic, sname, record.data, typed),
                                      sname)
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, DataEnd):
                continue

    def _decode(self, topic: str, schema: str, data: bytes, typed: bool) -> Any:
        model = self.model_for(schema) if typed else None
        if model is not None:
            try:
                return model.model_validate_json(data)
            except ValidationError as exc:
                fixed = _nan_for_null(model, data, exc)
                if fixed is not None:
                    return fixed
                if not self.decode_errors[topic]:
                    log.warning("recording: a message on %s does not validate as %s (kept as dict): %s",
                                topic, schema, exc.errors()[0])
                self.decode_errors[topic] += 1
        try:
            return json.loads(data)
        except ValueError:
            self.decode_errors[topic] += 1
            return {"_undecodable": data.decode("utf-8", "replace")}

    def by_topic(self, topics: Iterable[str] | None = None, typed: bool | None = None
                 ) -> dict[str, list[RecordedMessage]]:
        """All messages grouped by topic (one pass)."""
        out: dict[str, list[RecordedMessage]] = {}
        for m in self.messages(topics, typed):
            out.setdefault(m.topic, []).append(m)
        return out


def _nan_for_null(model: type[BaseModel], data: bytes, exc: ValidationError) -> BaseModel | None:
    """JSON has no NaN/inf: pydantic writes them as null. Put NaN back where a float was expected
    and got null, and validate again (None if that does not make it valid)."""
    errs = exc.errors()
    if not all(e["type"] == "float_type" and e.get("input", 0) is None for e in errs):
        return None
    try:
        obj = json.loads(data)
        for e in errs:
            *parents, last = e["loc"]
            node = obj
            for k in parents:
                node = node[k]
            node[last] = float("nan")
        return model.model_validate(obj)
    except (ValueError, KeyError, IndexError, TypeError, ValidationError):
        return None


def iter_messages(source: str | Path | IO[bytes], topics: Iterable[str] | None = None,
                  typed: bool = True) -> Iterator[tuple[str, int, Any]]:
    """``(topic, log_time_ns, message)`` for every message of a recording, in file order."""
    for m in RecordingReader(source, typed=typed).messages(topics):
        yield m.topic, m.log_time_ns, m.message


def read_metadata(source: str | Path | IO[bytes]) -> dict[str, dict[str, str]]:
    """All metadata records of a recording: ``{name: {key: value}}``."""
    return RecordingReader(source, typed=False).metadata
