"""A fast non-seeking scan of an MCAP file for the exporter: messages of the wanted channels only.

The mcap library builds a Python record object for every message, and the stream reader parses
every message index, before the caller can look at the channel; on a session recording half of
the messages are views nobody exports. This scan reads the file record by record with
``struct.unpack_from`` over each decompressed chunk, checks the chunk's CRC, and hands over only
the messages whose channel ``want(channel)`` accepted (with their times and sequence); schemas,
channels and metadata are parsed by the mcap library's own record readers. Like
:func:`chronos_py.recording.reader.iter_records` it stops quietly at the first incomplete or
corrupt record (the file of a killed writer) and says so in ``stats``.
"""

from __future__ import annotations

import struct
import zlib
from io import BytesIO
from typing import IO, Callable, Iterator

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Metadata, Schema

from .files import MCAP_MAGIC

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_METADATA, OP_DATA_END = 0x0C, 0x0F
_OPLEN = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQII")  # start, end, uncompressed size, uncompressed crc, compression length


class _Cut(Exception):
    """The file ends inside a record."""


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "zstd":
        import zstandard
        return zstandard.decompress(data, size)
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    if compression == "":
        return data
    raise ValueError(f"unsupported chunk compression {compression!r}")


def _record(op: int, body: bytes):
    stream = ReadDataStream(BytesIO(body))
    return {OP_SCHEMA: Schema.read, OP_CHANNEL: Channel.read, OP_METADATA: Metadata.read}[op](stream)


def scan(f: IO[bytes], want: Callable[[Channel], bool], stats: dict) -> Iterator[tuple]:
    """Yield ``("channel", Channel)``, ``("schema", Schema)``, ``("metadata", Metadata)`` and
    ``("message", channel_id, sequence, log_time, publish_time, data)`` (wanted channels only), in
    file order. ``stats``: ``truncated``, ``reason``, ``complete``, ``chunks``, ``messages``
    (every message seen, per channel id, wanted or not)."""
    stats.update(truncated=False, complete=False, chunks=0, reason=None)
    seen: dict[int, int] = stats.setdefault("messages", {})
    wanted: set[int] = set()

    def read(n: int) -> bytes:
        b = f.read(n)
        if len(b) != n:
            raise _Cut(f"the file ends inside a record ({len(b)} of {n} bytes)")
        return b

    def on_record(op: int, body: bytes):
        rec = _record(op, body)
        if op == OP_CHANNEL and want(rec):
            wanted.add(rec.id)
        return rec

    try:
        if read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise ValueError("not an MCAP file")
        while True:
            head = f.read(_OPLEN.size)
            if not head:
                raise _Cut("the file ends without a footer")
            if len(head) != _OPLEN.size:
                raise _Cut("the file ends inside a record header")
            op, length = _OPLEN.unpack(head)
            if op == OP_CHUNK:
                body = read(length)
                _s, _e, usize, ucrc, clen = _CHUNK.unpack_from(body, 0)
                pos = _CHUNK.size
                comp = body[pos:pos + clen].decode()
                pos += clen
                (rlen,) = struct.unpack_from("<Q", body, pos)
                pos += 8
                if pos + rlen > len(body) or (rlen == 0 and usize):
                    raise _Cut("incomplete chunk")
                try:
                    data = _decompress(comp, body[pos:pos + rlen], usize)
                except Exception as exc:  # noqa: BLE001 - zstd/lz4 errors are not ValueErrors
                    raise _Cut(f"a chunk cannot be decompressed ({type(exc).__name__}: {exc})") from None
                if ucrc and zlib.crc32(data) != ucrc:
                    raise _Cut("chunk CRC mismatch")
                stats["chunks"] += 1
                yield from _chunk_records(data, wanted, seen, on_record)
            elif op == OP_MESSAGE:
                body = read(length)
                cid, seq, lt, pt = _MSG.unpack_from(body, 0)
                seen[cid] = seen.get(cid, 0) + 1
                if cid in wanted:
                    yield ("message", cid, seq, lt, pt, body[_MSG.size:])
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                rec = on_record(op, read(length))
                yield ({OP_SCHEMA: "schema", OP_CHANNEL: "channel", OP_METADATA: "metadata"}[op], rec)
            elif op == OP_FOOTER:
                read(length)
                if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    raise _Cut("footer without closing magic")
                stats["complete"] = True
                return
            else:  # header, message indexes, chunk indexes, attachments, statistics, summary
                f.seek(length, 1) if f.seekable() else read(length)
    except (_Cut, ValueError, struct.error, OSError, EOFError) as exc:
        stats["truncated"] = True
        stats["reason"] = str(exc) or type(exc).__name__


def _chunk_records(data: bytes, wanted: set[int], seen: dict[int, int], on_record) -> Iterator[tuple]:
    pos, end = 0, len(data)
    unpack_head, unpack_msg = _OPLEN.unpack_from, _MSG.unpack_from
    hs, ms = _OPLEN.size, _MSG.size
    while pos < end:
        op, length = unpack_head(data, pos)
        pos += hs
        if op == OP_MESSAGE:
            cid, seq, lt, pt = unpack_msg(data, pos)
            seen[cid] = seen.get(cid, 0) + 1
            if cid in wanted:
                yield ("message", cid, seq, lt, pt, data[pos + ms:pos + length])
        elif op in (OP_SCHEMA, OP_CHANNEL):
            rec = on_record(op, data[pos:pos + length])
            yield ("schema" if op == OP_SCHEMA else "channel", rec)
        pos += length
        if pos > end:
            raise _Cut("a record runs past its chunk")
