"""Recorder -> MCAP -> RecordingReader round trips (real MCAP files, read back)."""

from __future__ import annotations

import io
import json
import math

import pytest
from mcap.reader import make_reader
from pydantic import BaseModel, ConfigDict

from chronos_py.recording import Recorder, RecordingReader, Tee, iter_messages, read_metadata, schema_name


class Sample(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    pid: int
    seq: int
    x: float


class Note(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    text: str


def _write(buf, n=50, flush_interval_s=0.0):
    with Recorder(buf, session_id="S1", flush_interval_s=flush_interval_s) as rec:
        rec.add_metadata("protocol", {"name": "demo", "json": {"trials": 6}})
        for i in range(n):
            rec.write("/hand", Sample(pid=i % 5, seq=i, x=math.sin(i)), log_time_ns=1_000 + i,
                      publish_time_ns=500 + i)
            if i % 10 == 0:
                rec("/note", Note(text=f"n{i}"), 2_000 + i)
    return rec


def test_round_trip_bytesio_typed_and_ordered():
    buf = io.BytesIO()
    rec = _write(buf)
    assert rec.counts == {"/hand": 50, "/note": 5}
    r = RecordingReader(io.BytesIO(buf.getvalue()), models=[Sample, Note])
    assert not r.truncated
    assert r.session_id == "S1"
    assert r.topics == ["/hand", "/note"]
    assert r.message_counts == {"/hand": 50, "/note": 5}
    assert r.metadata["protocol"]["name"] == "demo"
    assert r.metadata_json("protocol") == {"trials": 6}
    hands = [m for m in r.messages(["/hand"])]
    assert [m.message.seq for m in hands] == list(range(50))
    assert all(isinstance(m.message, Sample) for m in hands)
    assert hands[3].message == Sample(pid=3, seq=3, x=math.sin(3))
    assert hands[3].log_time_ns == 1003 and hands[3].publish_time_ns == 503
    assert [m.sequence for m in hands[:3]] == [0, 1, 2]
    assert r.first_log_time_ns == 1000 and r.last_log_time_ns == 2040
    # second iteration over the same stream works (seekable)
    assert sum(1 for _ in r.messages()) == 55


def test_untyped_and_unknown_models_are_dicts():
    buf = io.BytesIO()
    _write(buf, n=5)
    msgs = list(iter_messages(io.BytesIO(buf.getvalue())))  # test models not importable by name
    assert msgs[0][0] == "/hand" and msgs[0][2] == {"pid": 0, "seq": 0, "x": 0.0}


def test_schema_is_the_models_json_schema_and_file_opens_with_mcap_reader(tmp_path):
    path = tmp_path / "s.mcap"
    _write(path)
    with open(path, "rb") as f:
        reader = make_reader(f)  # the seeking reader: needs a valid summary/footer
        summary = reader.get_summary()
        assert summary.statistics.message_count == 55
        schemas = {s.name: s for s in summary.schemas.values()}
        s = schemas[schema_name(Sample)]
        assert s.encoding == "jsonschema"
        assert json.loads(s.data) == Sample.model_json_schema()
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        first = next(reader.iter_messages(topics=["/hand"]))
        assert json.loads(first[2].data) == {"pid": 0, "seq": 0, "x": 0.0}
    assert RecordingReader(path).schema_json("/note") == Note.model_json_schema()
    assert read_metadata(path)["session"] == {"session_id": "S1"}


def test_topic_model_mismatch_is_counted_not_raised():
    buf = io.BytesIO()
    with Recorder(buf, flush_interval_s=0) as rec:
        assert rec.write("/a", Note(text="x"))
        assert not rec.write("/a", Sample(pid=1, seq=1, x=0.0))
    assert rec.errors["/a"] == 1 and rec.counts["/a"] == 1
    assert RecordingReader(io.BytesIO(buf.getvalue())).message_counts == {"/a": 1}


def test_write_after_close_is_counted():
    buf = io.BytesIO()
    rec = _write(buf, n=1)
    assert not rec.write("/hand", Sample(pid=0, seq=9, x=0.0))
    assert rec.errors["/hand"] == 1
    rec.close()  # idempotent


def test_invalid_message_in_file_is_kept_as_dict():
    class Strict(BaseModel):
        model_config = ConfigDict(extra="forbid")
        pid: int

    buf = io.BytesIO()
    with Recorder(buf, flush_interval_s=0) as rec:
        rec.write("/s", Sample(pid=1, seq=2, x=3.0))  # recorded under Sample's schema name
    # read it with a different model registered under the same name: fails validation -> dict
    Strict.__module__, Strict.__qualname__ = Sample.__module__, Sample.__qualname__
    r = RecordingReader(io.BytesIO(buf.getvalue()), models=[Strict])
    (m,) = list(r.messages())
    assert m.message == {"pid": 1, "seq": 2, "x": 3.0}
    assert r.decode_errors["/s"] == 1


def test_periodic_flush_puts_chunks_on_disk_before_close(tmp_path):
    import time
    path = tmp_path / "live.mcap"
    rec = Recorder(path, session_id="L", flush_interval_s=0.05)
    try:
        for i in range(20):
            rec.write("/hand", Sample(pid=0, seq=i, x=0.1))
        f0 = rec.flushes  # a flush may have come in the middle of the writes: wait for the next
        deadline = time.monotonic() + 5
        while rec.flushes <= f0 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.02)
        r = RecordingReader(path, models=[Sample])  # read while the writer is still open
        assert r.truncated and r.truncation_reason  # no footer yet
        assert r.message_counts["/hand"] == 20
        assert r.session_id == "L"
    finally:
        rec.close()
    assert not RecordingReader(path).truncated


def test_tee_forwards_and_isolates_failures():
    seen = []

    def bad(topic, msg, t):
        raise RuntimeError("boom")

    buf = io.BytesIO()
    with Recorder(buf, flush_interval_s=0) as rec:
        tee = Tee(rec, bad, lambda topic, msg, t: seen.append((topic, msg, t)))
        tee("/n", Note(text="a"), 5)
        tee("/n", Note(text="b"), 6)
    assert [s[1].text for s in seen] == ["a", "b"] and tee.errors[1] == 2
    assert RecordingReader(io.BytesIO(buf.getvalue())).message_counts == {"/n": 2}


def test_existing_file_is_not_overwritten(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"keep")
    with pytest.raises(FileExistsError):
        Recorder(p)
    assert p.read_bytes() == b"keep"


def test_nan_is_refused_and_a_legacy_null_reads_back_as_nan():
    """The recorder refuses a non-finite number (its schema says number, JSON has no NaN); a file
    written before that rule, with null there, still reads back as NaN."""
    from mcap.writer import Writer

    from chronos_py.recording.writer import schema_name

    class Est(BaseModel):
        model_config = ConfigDict(allow_inf_nan=True)
        r: float
        theta: list[float]

    buf = io.BytesIO()
    with Recorder(buf, flush_interval_s=0) as rec:
        assert not rec.write("/e", Est(r=float("nan"), theta=[1.0, 2.0]))
        assert not rec.write("/e", Est(r=1.0, theta=[1.0, float("inf")]))
    assert rec.non_finite["/e"] == 2 and rec.counts["/e"] == 0
    legacy = io.BytesIO()  # what older recorders wrote: pydantic's null for NaN / inf
    w = Writer(legacy)
    w.start()
    sid = w.register_schema(schema_name(Est), "jsonschema", json.dumps(Est.model_json_schema()).encode())
    cid = w.register_channel("/e", "json", sid)
    w.add_message(cid, 1, b'{"r":null,"theta":[1.0,null]}', 1)
    w.finish()
    r = RecordingReader(io.BytesIO(legacy.getvalue()), models=[Est])
    (m,) = list(r.messages())
    assert isinstance(m.message, Est) and math.isnan(m.message.r) and math.isnan(m.message.theta[1])
    assert not r.decode_errors


def test_concurrent_writers_and_the_flush_thread_lose_nothing(tmp_path):
    import threading
    path = tmp_path / "conc.mcap"
    n, k = 2000, 4
    with Recorder(path, flush_interval_s=0.01, chunk_size=4096) as rec:
        def run(w):
            for i in range(n):
                rec.write(f"/w{w % 2}", Sample(pid=w, seq=i, x=0.0))
        threads = [threading.Thread(target=run, args=(w,)) for w in range(k)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert rec.flushes > 0 and not rec.errors
    r = RecordingReader(path, models=[Sample])
    assert r.message_counts == {"/w0": 2 * n, "/w1": 2 * n}
    per = {}
    for m in r.messages():
        per.setdefault(m.message.pid, []).append(m.message.seq)
        assert m.sequence < 2 * n
    assert all(v == list(range(n)) for v in per.values())  # each writer's order kept
