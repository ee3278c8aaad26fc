"""The README's demo session as a file (the shared ``demo_recording``): a finished, valid MCAP
whose summary agrees with its messages, every topic documented and decoded by its model, and the
session's metadata records present."""

import hashlib
import json

from mcap.reader import make_reader

from chronos_py.recording import RecordingReader
from chronos_py.recording.topics import TOPICS
from chronos_py.resources import data_dir
from chronos_py.policy import DEFAULT_CA_POLICY


def test_demo_recording_is_complete_and_every_record_decodes(demo_recording):
    r = RecordingReader(demo_recording)
    assert not r.truncated and not r.decode_errors
    with open(demo_recording, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == sum(r.message_counts.values()) > 0
    assert set(r.topics) <= set(TOPICS), set(r.topics) - set(TOPICS)  # all documented
    assert {"/hand", "/phases", "/view", "/avatar", "/trial", "/session"} <= set(r.topics)
    untyped = [m for m in r.messages() if isinstance(m.message, dict)]
    assert untyped == []  # every record decoded into its pydantic model


def test_demo_recording_metadata_names_the_files_it_ran(demo_recording):
    r = RecordingReader(demo_recording)
    for name in ("session", "protocol", "schedule", "roster", "policies", "software", "host"):
        assert name in r.metadata, name
    # the protocol text and the policy file are recorded with hashes of what was really run
    proto = data_dir("protocols") / "demo.yaml"
    assert r.metadata["protocol"]["yaml"] == proto.read_text()
    assert r.metadata["protocol"]["sha256"] == hashlib.sha256(proto.read_bytes()).hexdigest()
    policies = json.loads(r.metadata["policies"]["json"])
    assert policies["ca"]["file"] == DEFAULT_CA_POLICY
    shipped = data_dir("policies") / DEFAULT_CA_POLICY
    assert policies["ca"]["sha256"] == hashlib.sha256(shipped.read_bytes()).hexdigest()
    assert json.loads(r.metadata["roster"]["json"])["expected"] == [1, 2, 3, 4, 5]
