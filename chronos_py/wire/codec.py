"""Encode / decode wire messages (JSON bytes) with errors that say what and where.

``decode(payload, Model, where=key)`` raises :class:`WireError` whose ``kind`` classifies the fault
(for counting and once-per-kind logging) and whose message names the key, the field and the reason.
"""

from __future__ import annotations

from typing import TypeVar

import pydantic_core
from pydantic import BaseModel, ValidationError

from .messages import PROTOCOL_VERSION

M = TypeVar("M", bound=BaseModel)

#: Fault kinds of :class:`WireError` (decode-level; the server adds its own, e.g. "replayed_seq").
DECODE_KINDS = ("malformed_json", "wrong_version", "non_finite", "out_of_range", "invalid")
MAX_PAYLOAD_BYTES = 64 * 1024


class WireError(ValueError):
    """A rejected payload. ``kind`` in :data:`DECODE_KINDS` (or a server-level kind)."""

    def __init__(self, kind: str, where: str, detail: str):
        self.kind, self.where, self.detail = kind, where, detail
        super().__init__(f"{kind} on {where}: {detail}")


def encode(message: BaseModel) -> bytes:
    """The message as compact JSON bytes."""
    return message.model_dump_json().encode("utf-8")


def _classify(err: ValidationError) -> str:
    types = [e["type"] for e in err.errors()]
    locs = [e["loc"] for e in err.errors()]
    if "json_invalid" in types or "json_type" in types:
        return "malformed_json"
    if any(loc == ("v",) for loc in locs):
        return "wrong_version"
    if "finite_number" in types:
        return "non_finite"
    if all(t in ("greater_than_equal", "less_than_equal", "greater_than", "less_than")
           for t in types):
        return "out_of_range"
    return "invalid"


def _describe(err: ValidationError) -> str:
    parts = []
    for e in err.errors()[:4]:
        loc = ".".join(str(x) for x in e["loc"]) or "<payload>"
        parts.append(f"field {loc!r}: {e['msg']}")
    more = len(err.errors()) - 4
    return "; ".join(parts) + (f" (+{more} more)" if more > 0 else "")


def decode(payload: bytes | bytearray | memoryview | str, model: type[M], where: str = "?") -> M:
    """Parse and validate ``payload`` as ``model``; raise :class:`WireError` on any fault."""
    if isinstance(payload, (bytearray, memoryview)):
        payload = bytes(payload)
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise WireError("invalid", where, f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    try:
        return model.model_validate_json(payload)
    except ValidationError as err:
        kind = _classify(err)
        detail = _describe(err)
        if kind == "wrong_version":
            detail += f" (this server speaks v={PROTOCOL_VERSION})"
        raise WireError(kind, where, f"{model.__name__}: {detail}") from None


def json_floats(xs: list[float]) -> list[bytes]:
    """Each float as the bytes the wire models write for it (pydantic's own serializer, one call).

    Python's ``repr`` differs for small magnitudes (``1e-05`` where the models write ``0.00001``),
    so fast hand-built payloads take their numbers from here.
    """
    return pydantic_core.to_json(xs)[1:-1].split(b",") if xs else []


def hand_payload(participant: int, seq: int, client_time_ns: int, x_json: bytes, device: str = "other",
                 instance: int | None = None) -> bytes:
    """``encode(HandSample(...))`` without the model (``x_json`` from :func:`json_floats`); the
    caller guarantees valid fields (tested byte-identical against the model)."""
    inst = b"null" if instance is None else b"%d" % instance
    return (b'{"v":1,"participant":%d,"seq":%d,"client_time_ns":%d,"x":%s,"device":"%s","instance":%s}'
            % (participant, seq, client_time_ns, x_json, device.encode(), inst))
