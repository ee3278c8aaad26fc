"""Recover a recording whose writer was killed (no footer/summary) into a valid, finished MCAP.

    from chronos_py.recording.recover import recover
    report = recover("broken.mcap", "fixed.mcap")

Everything up to the last complete chunk is kept, in file order: the header, schemas, channels,
metadata and messages (log time, publish time and sequence unchanged). Since
:class:`~chronos_py.recording.writer.Recorder` flushes every 0.5 s, that is everything up to at most
0.5 s (plus the time to write one chunk) before the kill. A metadata record ``recovery`` says what
was recovered, from which file and why the source ended. A finished file is copied the same way
(its summary is rebuilt), so recovering is always safe.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from .reader import iter_records


@dataclass
class RecoveryReport:
    source: str
    destination: str
    source_complete: bool
    truncated: bool
    reason: str | None
    messages: int
    channels: int
    metadata: int
    chunks: int
    last_log_time_ns: int | None

    def render(self) -> str:
        state = ("finished file (rewritten)" if self.source_complete
                 else f"unfinished file, read up to the last complete chunk ({self.reason})")
        return (f"{self.source}: {state}\n"
                f"  recovered {self.messages} messages on {self.channels} channels, "
                f"{self.metadata} metadata records, from {self.chunks} chunks -> {self.destination}")


def recover(source: str | Path, destination: str | Path, overwrite: bool = False) -> RecoveryReport:
    """Rewrite the readable part of ``source`` into a finished MCAP file ``destination``."""
    source, destination = Path(source), Path(destination)
    if source.resolve() == destination.resolve():
        raise ValueError("destination must differ from source")
    if destination.exists() and not overwrite:
        raise FileExistsError(f"{destination} exists (pass overwrite=True / --force)")
    tmp = destination.with_name(destination.name + ".partial")
    try:
        report = _copy(source, destination, tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(destination)
    return report


def _copy(source: Path, destination: Path, tmp: Path) -> RecoveryReport:
    from chronos_py.security.files import create_data_file

    stats: dict = {}
    n_msg = n_meta = 0
    last_t: int | None = None
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    with open(source, "rb", buffering=1 << 20) as src, create_data_file(tmp, exclusive=False) as dst:
        writer = Writer(dst, compression=CompressionType.ZSTD)
        started = False
        for rec in iter_records(src, stats):
            if isinstance(rec, Header):
                writer.start(profile=rec.profile, library=rec.library or "chronos-py")
                started = True
                continue
            if not started:
                writer.start(library="chronos-py")
                started = True
            if isinstance(rec, Schema):
                if rec.id not in schema_map:
                    schema_map[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                if rec.id not in channel_map:
                    channel_map[rec.id] = writer.register_channel(
                        rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0),
                        dict(rec.metadata))
            elif isinstance(rec, Message):
                cid = channel_map.get(rec.channel_id)
                if cid is None:
                    continue  # a message whose channel record was lost: cannot be typed
                writer.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                n_msg += 1
                last_t = rec.log_time if last_t is None else max(last_t, rec.log_time)
            elif isinstance(rec, Metadata):
                if rec.name == "recovery":
                    continue
                writer.add_metadata(rec.name, dict(rec.metadata))
                n_meta += 1
        if not started:
            raise ValueError(f"{source}: not an MCAP file (no header could be read: "
                             f"{stats.get('reason')})")
        report = RecoveryReport(str(source), str(destination), bool(stats.get("complete")) and not stats.get("truncated"),
                                bool(stats.get("truncated")), stats.get("reason"), n_msg,
                                len(channel_map), n_meta, int(stats.get("chunks", 0)), last_t)
        writer.add_metadata("recovery", {
            "source": source.name, "recovered_at_ns": str(time.time_ns()),
            "json": json.dumps(asdict(report), default=str)})
        writer.finish()
    return report
