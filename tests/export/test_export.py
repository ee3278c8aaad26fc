"""chronos-export on real recordings: a session killed and resumed over real Zenoh (two MCAP
files), exported to CSV and Parquet, read back with pandas and checked against the MCAP files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
pd = pytest.importorskip("pandas")

from chronos_py.export import TABLES, export_session  # noqa: E402
from chronos_py.export.spec import BEGIN, END, markdown  # noqa: E402
from chronos_py.recording import RecordingReader  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.slow]

ARROW = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string(),
         "json": pa.string()}
DOCS = Path(__file__).resolve().parents[2] / "docs" / "export.md"


def expected_rows(reader: RecordingReader) -> dict[str, int]:
    """Rows each table must have for one file, counted from the MCAP file itself."""
    counts = reader.message_counts
    want = {t.name: counts.get(t.topic, 0) for t in TABLES}
    want["phases"] = sum(len(m.message["participants"]) for m in reader.messages(["/phases"], typed=False))
    return want


@pytest.fixture(scope="module")
def exported(resumed_session, tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    res_pq = export_session(resumed_session, out / "pq", "parquet")
    res_csv = export_session(resumed_session, out / "csv", "csv")
    return res_pq, res_csv, out


def test_row_counts_equal_the_mcap_message_counts_per_file(resumed_session, exported):
    res, _, out = exported
    first, second = resumed_session
    readers = [RecordingReader(first, typed=False), RecordingReader(second, typed=False)]
    assert readers[0].truncated and not readers[1].truncated  # a real kill, a real resumption
    assert readers[0].session_id == readers[1].session_id == res.session_id
    per_file = [expected_rows(r) for r in readers]
    assert per_file[0]["hand_samples"] > 1000 and per_file[1]["hand_samples"] > 1000
    for t in TABLES:
        tab = pq.read_table(out / "pq" / f"{t.name}.parquet")
        parts = tab.column("part").to_pylist()
        for k in (0, 1):
            assert parts.count(k) == per_file[k][t.name], (t.name, k)
        assert tab.num_rows == res.rows[t.name] == per_file[0][t.name] + per_file[1][t.name]
    # the finished file's own summary agrees with the reader's counts
    from mcap.reader import make_reader
    with open(second, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert sum(readers[1].message_counts.values()) == stats.message_count
    assert res.truncated and not res.bad_values and not res.undecodable


def test_columns_are_typed_as_the_specs_say(exported):
    _, _, out = exported
    for t in TABLES:
        schema = pq.read_schema(out / "pq" / f"{t.name}.parquet")
        assert schema.names == [c.name for c in t.columns]
        for c in t.columns:
            assert schema.field(c.name).type == ARROW[c.type], (t.name, c.name)
    manifest = json.loads((out / "pq" / "tables.json").read_text())
    assert manifest["tables"]["hand_samples"]["columns"]["x"] == "float"
    assert [f["part"] for f in manifest["files"]] == [0, 1]
    assert manifest["files"][0]["truncated"] and not manifest["files"][1]["truncated"]


def test_pandas_reads_csv_and_parquet_alike(exported):
    _, _, out = exported
    for name in ("hand_samples", "order_parameters", "avatar", "questionnaire", "trials"):
        a = pd.read_parquet(out / "pq" / f"{name}.parquet")
        b = pd.read_csv(out / "csv" / f"{name}.csv")
        assert len(a) == len(b) > 0 and list(a.columns) == list(b.columns)
    h = pd.read_csv(out / "csv" / "hand_samples.csv")
    assert h.participant.dtype == np.int64 and h.seq.dtype == np.int64
    assert h.server_time_ns.dtype == np.int64 and h.x.dtype == np.float64
    assert h.x.between(-5, 5).all() and set(h.participant) == {1, 2, 3, 4, 5}
    hp = pd.read_parquet(out / "pq" / "hand_samples.parquet")
    np.testing.assert_array_equal(hp.x.to_numpy(), h.x.to_numpy())  # CSV floats round-trip exactly
    np.testing.assert_array_equal(hp.server_time_ns.to_numpy(), h.server_time_ns.to_numpy())
    assert (np.diff(h.server_time_ns.to_numpy()) >= 0).all()  # merged files ordered by time


def test_values_and_context_match_the_recording(resumed_session, exported):
    _, _, out = exported
    first, second = resumed_session
    r2 = RecordingReader(second)
    hp = pd.read_parquet(out / "pq" / "hand_samples.parquet")
    rec = [(m.log_time_ns, m.message.participant, m.message.seq, m.message.x)
           for m in r2.messages(["/hand"])]
    got = hp[hp.part == 1][["server_time_ns", "participant", "seq", "x"]]
    assert sorted(rec) == sorted(map(tuple, got.itertuples(index=False)))
    # every trial's hand samples carry the condition the coordinator applied
    cond = {m.message.trial_index: m.message.condition
            for f in (first, second) for m in RecordingReader(f).messages(["/trial_config"])}
    in_trial = hp[hp.state == "trial"]
    assert len(in_trial) > 1000
    assert (in_trial.condition == in_trial.trial_index.map(cond)).all()
    assert set(in_trial.condition) == {"Solo", "P", "CA", "NA", "CA-RC", "CA-RF"}
    # order parameters: online r in [0, 1] in trials; phases long table per participant
    r = pd.read_parquet(out / "pq" / "order_parameters.parquet")
    tr = r[r.state == "trial"]
    assert tr.r_net.between(0, 1).all() and tr.r_tot.between(0, 1).all()
    ph = pd.read_parquet(out / "pq" / "phases.parquet")
    assert ph.theta.dropna().between(-np.pi, np.pi).all()
    assert len(ph) == r.n_participants.sum()
    # trials: the one cut by the kill is in part 0 without a stop, and stopped in part 1
    t = pd.read_parquet(out / "pq" / "trials.parquet")
    stopped = t[t.event == "stopped"]
    assert sorted(stopped.trial_index) == list(range(6))
    cut = sorted(set(t[t.part == 0].trial_index) - set(t[(t.part == 0) & (t.event == "stopped")].trial_index))
    assert cut == [2] and set(t[(t.part == 1) & (t.trial_index == 2)].event) >= {"started", "stopped"}
    # questionnaire: chance = 1 / options, correctness as recorded
    q = pd.read_parquet(out / "pq" / "questionnaire.parquet")
    assert len(q) > 0 and np.allclose(q.chance_level, 1 / q.n_options)
    assert (q.options.map(lambda s: len(json.loads(s))) == q.n_options).all()
    av = pd.read_parquet(out / "pq" / "avatar.parquet")
    assert set(av.condition.dropna()) <= {"CA", "NA", "CA-RC", "CA-RF"} and len(av) > 0


def test_cli_exit_codes_and_summary(resumed_session, tmp_path):
    first, second = resumed_session
    cmd = [sys.executable, "-m", "chronos_py.cli.export"]
    ok = subprocess.run(cmd + [str(second), "--format", "csv", "--out", str(tmp_path / "a")],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert "hand_samples.csv" in ok.stdout and (tmp_path / "a" / "dictionary.md").exists()
    # a folder of the session's two files: one table set; the killed file is said to be truncated
    folder = subprocess.run(cmd + [str(first.parent), "--out", str(tmp_path / "b"), "-q"],
                            capture_output=True, text=True, timeout=120)
    assert folder.returncode == 0 and "truncated" in folder.stderr and folder.stdout == ""
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    bad = subprocess.run(cmd + [str(text), str(empty), "--out", str(tmp_path / "c")],
                         capture_output=True, text=True, timeout=60)
    lines = bad.stderr.strip().splitlines()
    assert bad.returncode == 2 and len(lines) == 2, bad.stderr
    assert "not an MCAP recording" in lines[0] and "truncated" not in bad.stderr
    assert "empty" in lines[1] and not (tmp_path / "c").exists()


def test_files_of_two_sessions_are_refused(resumed_session, tmp_path):
    from chronos_py.analysis.simulated_session import write_simulated_session
    from chronos_py.export import ExportError

    other = write_simulated_session(tmp_path / "other.mcap", seed=1, conditions=("P",), trial_s=0.5,
                                    rest_s=0.1)
    with pytest.raises(ExportError, match="2 sessions"):
        export_session([resumed_session[1], other], tmp_path / "out")


def test_a_value_of_the_wrong_type_becomes_null_and_is_counted(tmp_path):
    """A lab's recording with a field of another type: the row stays, the cell is null, counted."""
    from pydantic import BaseModel

    from chronos_py.recording import Recorder

    class LabHand(BaseModel):  # a lab's own model on the /hand topic
        participant: int
        seq: int
        client_time_ns: int
        x: float | str

    path = tmp_path / "lab.mcap"
    with Recorder(path, session_id="lab", flush_interval_s=0) as rec:
        for i in range(10):
            rec.write("/hand", LabHand(participant=1, seq=i, client_time_ns=i,
                                       x="far left" if i == 3 else 0.1 * i), 1000 + i)
    res = export_session([path], tmp_path / "out", "parquet")
    tab = pq.read_table(tmp_path / "out" / "hand_samples.parquet")
    assert res.rows["hand_samples"] == tab.num_rows == 10
    assert res.bad_values == {("hand_samples", "x"): 1}
    xs = tab.column("x").to_pylist()
    assert xs[3] is None and xs[4] == pytest.approx(0.4)


def test_data_dictionary_in_docs_is_current():
    text = DOCS.read_text(encoding="utf-8")
    assert text[text.index(BEGIN) + len(BEGIN):text.index(END)].strip() == markdown().strip()


def test_participant_information_and_operator_events(tmp_path):
    """The runner's /participant_info and /operator channels, written with their own models."""
    from chronos_py.protocol.records import OperatorRecord, ParticipantInfo, TrialEvent
    from chronos_py.recording import Recorder

    path = tmp_path / "desk.mcap"
    t0 = 1_800_000_000_000_000_000
    with Recorder(path, session_id="desk", flush_interval_s=0) as rec:
        for p in (1, 2, 3):
            rec.write("/participant_info", ParticipantInfo(
                session_id="desk", participant=p, subject_code=f"S{p:03d}",
                fields={"age": str(20 + p), "hand": "right"}, time_ns=t0 + p), t0 + p)
        rec.write("/trial", TrialEvent(session_id="desk", trial_index=0, n_trials=2, condition="P",
                                       event="countdown", time_ns=t0 + 10, block=0, repetition=0,
                                       planned_duration_s=4.0), t0 + 10)
        for k, action in enumerate(("pause", "resume", "repeat")):
            rec.write("/operator", OperatorRecord(
                session_id="desk", action=action, time_ns=t0 + 20 + k, requested_ns=t0 + 19 + k,
                source="console", reason="a participant asked" if action == "pause" else "",
                state="rest", trial_index=0, message=f"{action} applied"), t0 + 20 + k)
    res = export_session([path], tmp_path / "out", "csv")
    assert res.rows["participants"] == res.messages["/participant_info"] == 3
    assert res.rows["operator_events"] == res.messages["/operator"] == 3
    people = pd.read_csv(tmp_path / "out" / "participants.csv")
    assert list(people.subject_code) == ["S001", "S002", "S003"]
    assert json.loads(people.fields[1]) == {"age": "22", "hand": "right"}
    ops = pd.read_csv(tmp_path / "out" / "operator_events.csv")
    assert list(ops.action) == ["pause", "resume", "repeat"] and set(ops.condition) == {"P"}
    assert ops.time_ns.dtype == np.int64 and ops.reason[0] == "a participant asked"


def test_a_corrupt_chunk_ends_the_export_there_and_says_so(tmp_path):
    from mcap.reader import make_reader

    from chronos_py.analysis.simulated_session import write_simulated_session

    good = write_simulated_session(tmp_path / "s.mcap", seed=4, conditions=("P", "CA"), trial_s=1.0,
                                   rest_s=0.2)
    data = bytearray(good.read_bytes())
    with open(good, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    c = chunks[len(chunks) // 2]
    data[c.chunk_start_offset + c.chunk_length - 40] ^= 0xFF  # inside the compressed records
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    full = export_session([good], tmp_path / "a", "parquet")
    cut = export_session([bad], tmp_path / "b", "parquet")
    assert not full.truncated and cut.truncated and cut.files[0].truncation_reason
    assert 0 < cut.rows["hand_samples"] < full.rows["hand_samples"]
    assert cut.rows["hand_samples"] == cut.messages["/hand"]  # every message read is a row


def test_the_shared_demo_recording_exports_every_message(demo_recording, tmp_path):
    """The README's demo session (tests/conftest.py): per table, rows = the MCAP summary's
    message count of its channel (phases: one row per participant of each message)."""
    from mcap.reader import make_reader

    with open(demo_recording, "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {summary.channels[cid].topic: n
                for cid, n in summary.statistics.channel_message_counts.items()}
    res = export_session([demo_recording], tmp_path / "out", "parquet")
    want = expected_rows(RecordingReader(demo_recording, typed=False))
    for t in TABLES:
        assert res.messages.get(t.topic, 0) == by_topic.get(t.topic, 0), t.topic
        assert res.rows[t.name] == want[t.name], t.name
    assert res.rows["hand_samples"] == by_topic["/hand"] > 1000 and not res.truncated
    h = pd.read_parquet(tmp_path / "out" / "hand_samples.parquet")
    trial = h[h.state == "trial"]
    assert set(trial.condition) == {"Solo", "P", "CA", "NA", "CA-RC", "CA-RF"}
    assert (trial.device == "synthetic").all()
