"""A demo session's recording validates against its own schemas: every message of every channel
against its channel's JSON schema (the ``jsonschema`` library, as schema-driven MCAP tools read a
file), the file read with CRC validation on. The session is the real one: the README's demo
session (``demo_recording``, tests/conftest.py), chronos-server over Zenoh on loopback."""

from __future__ import annotations

import io
import json
import math
from collections import Counter
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from chronos_py.recording import Recorder, RecordingReader
from chronos_py.wire.records import PhaseEstimates


def validate_file(path: Path) -> tuple[Counter, Counter, dict]:
    """(messages per topic, invalid messages per topic, first error per topic), CRCs checked."""
    total, invalid, first = Counter(), Counter(), {}
    validators: dict[int, jsonschema.Draft202012Validator] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            assert schema is not None and schema.encoding == "jsonschema", channel.topic
            assert channel.message_encoding == "json", channel.topic
            v = validators.get(schema.id)
            if v is None:
                s = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(s)
                v = validators[schema.id] = jsonschema.Draft202012Validator(s)
            total[channel.topic] += 1
            # strict JSON: a NaN / Infinity token is not JSON at all
            obj = json.loads(message.data, parse_constant=lambda c: pytest.fail(f"{c} on {channel.topic}"))
            err = next(v.iter_errors(obj), None)
            if err is not None:
                invalid[channel.topic] += 1
                first.setdefault(channel.topic, f"{err.json_path}: {err.message[:200]}")
    return total, invalid, first


@pytest.mark.integration
def test_demo_recording_every_message_valid_against_its_channel_schema(demo_recording):
    total, invalid, first = validate_file(demo_recording)
    assert not invalid, first
    # the demo's channels, each with messages (/phases with null r_net among them)
    for topic in ("/hand", "/view", "/phases", "/avatar", "/control", "/state", "/trial", "/session",
                  "/questionnaire", "/prompt", "/answer", "/ack", "/admission", "/presence",
                  "/slots", "/trial_config", "/latency", "/tick_stats", "/solo_frequency"):
        assert total[topic] > 0, topic
    phases = [m.message for m in RecordingReader(demo_recording).messages(["/phases"])]
    undefined = [p for p in phases if p.r_net is None]  # before the first trial's set-up, after the end
    assert undefined and all(p.state in ("waiting", "end") and p.r_tot is None for p in undefined)
    assert all(p.r_net is not None and 0 <= p.r_net <= 1 for p in phases if p.state == "trial")
    with open(demo_recording, "rb") as f:  # the summary agrees with what was read
        assert make_reader(f, validate_crcs=True).get_summary().statistics.message_count == sum(total.values())
    print(f"{sum(total.values())} messages on {len(total)} channels, all valid")


def _phases(r_net: float | None) -> PhaseEstimates:
    return PhaseEstimates.model_construct(v=1, tick=3, server_time_ns=1, trial_index=None, state="waiting",
                                          participants=[1], x=[0.5], theta=[0.1], amp_pos=[1.0],
                                          amp_neg=[1.0], fresh=[True], r_net=r_net, r_tot=r_net)


def test_recorder_refuses_non_finite_instead_of_writing_null(caplog):
    """NaN where the schema says number is refused (counted, logged with the field), not written
    as null; None where the model allows it is written as null and validates."""
    buf = io.BytesIO()
    with Recorder(buf, flush_interval_s=0) as rec:
        assert rec.write("/phases", _phases(None))
        assert not rec.write("/phases", _phases(math.nan))
        assert not rec.write("/phases", _phases(math.inf))
        bad_x = _phases(0.5).model_copy(update={"x": [math.nan]})
        assert not rec.write("/phases", bad_x)
        assert rec.write("/phases", _phases(0.5))
    assert rec.counts["/phases"] == 2 and rec.non_finite["/phases"] == 3 and rec.errors["/phases"] == 3
    assert "PhaseEstimates.r_net is not finite" in caplog.text
    with io.BytesIO(buf.getvalue()) as f:
        reader = make_reader(f, validate_crcs=True)
        msgs = [(json.loads(s.data), json.loads(m.data)) for s, _, m in reader.iter_messages()]
    assert [m["r_net"] for _, m in msgs] == [None, 0.5]
    for schema, m in msgs:
        jsonschema.validate(m, schema)


def test_recorder_checks_foreign_models_too():
    """A model without the NaN-token serializer (a lab's own) is checked field by field."""
    from pydantic import BaseModel

    class Lab(BaseModel):
        values: list[float]

    buf = io.BytesIO()
    with Recorder(buf, flush_interval_s=0) as rec:
        assert rec.write("/lab", Lab(values=[1.0, 2.0]))
        assert not rec.write("/lab", Lab(values=[1.0, math.nan]))
    assert rec.non_finite["/lab"] == 1 and rec.counts["/lab"] == 1


def test_text_that_mentions_nan_is_written():
    """The tokens inside a string are text, not numbers."""
    from chronos_py.wire.records import RejectedInput

    buf = io.BytesIO()
    with Recorder(buf, flush_interval_s=0) as rec:
        assert rec.write("/rejected", RejectedInput(server_time_ns=1, key="k", kind="non_finite",
                                                     detail="x is NaN", payload='{"x":NaN,"y":Infinity}',
                                                     count=1))
    assert rec.counts["/rejected"] == 1 and not rec.errors
