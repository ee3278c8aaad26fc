"""docs/schemas/ is what the models generate (stale files fail here); the schema files accept what
the models write; integers are accepted where floats are, as JavaScript writes them."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from chronos_py.wire import (WIRE_MODELS, Admission, AnswerAck, BallSlot, ClockPing, ClockPong,
                             ControlEvent, HandSample, Presence, QuestionnaireAnswer, QuestionnairePrompt,
                             QuestionOption, View, WireError, decode, encode)
from chronos_py.wire.schemas import expected_files, file_name, main, stale, write

DOCS = Path(__file__).resolve().parents[2] / "docs" / "schemas"
T = 1_765_537_200_000_000_000

EXAMPLES = [
    HandSample(participant=3, seq=7, client_time_ns=123, x=-2.5, device="mouse", instance=80331251),
    View(participant=3, tick=5, server_time_ns=T, state="trial", trial_index=0,
         balls=[BallSlot(slot=1, x=0.5), BallSlot(slot=2, x=-5.0)]),
    ControlEvent(state="waiting", server_time_ns=T, n_trials=6, present=[1, 2], expected=5,
                 message="Waiting for participants (2/5 present)"),
    Admission(participant=3, status="taken", instance=12, server_time_ns=T, message="taken"),
    QuestionnairePrompt(participant=3, question_id="q", trial_index=1, text="?", server_time_ns=T,
                        deadline_ns=T + 1, options=[QuestionOption(value=0, label="none"),
                                                    QuestionOption(value=1, label="ball 1")]),
    QuestionnaireAnswer(participant=3, question_id="q", choice=1, client_time_ns=5),
    AnswerAck(participant=3, question_id="q", choice=1, accepted=False, reason="the question timed out",
              server_time_ns=T),
    ClockPing(participant=3, seq=1, server_time_ns=T),
    ClockPong(participant=3, seq=1, server_time_ns=T, client_receive_ns=1, client_send_ns=2),
    Presence(participant=3, present=True, server_time_ns=T),
]


def test_docs_schemas_are_current():
    bad = stale(DOCS)
    assert not bad, f"stale schema files {bad}: run python -m chronos_py.wire.schemas --out docs/schemas"


def test_the_check_fails_on_a_stale_folder_and_write_repairs_it(tmp_path, capsys):
    write(tmp_path)
    assert main(["--out", str(tmp_path), "--check"]) == 0
    (tmp_path / "View.schema.json").write_text("{}")
    (tmp_path / "Old.schema.json").write_text("{}")
    assert main(["--out", str(tmp_path), "--check"]) == 1
    assert "View.schema.json" in capsys.readouterr().err
    assert sorted(write(tmp_path)) == ["Old.schema.json", "View.schema.json"]
    assert stale(tmp_path) == [] and not (tmp_path / "Old.schema.json").exists()


def test_one_schema_per_message_with_its_key():
    files = expected_files()
    assert sorted(files) == sorted([file_name(m) for m in WIRE_MODELS] + ["index.json"])
    for m in WIRE_MODELS:
        s = json.loads(files[file_name(m)])
        jsonschema.Draft202012Validator.check_schema(s)
        assert s["title"] == m.__name__ and s["x-chronos"]["key"].startswith("chronos/<session>/")
        assert s["additionalProperties"] is False


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: type(m).__name__)
def test_what_the_models_write_validates_against_the_schema_files(msg):
    schema = json.loads((DOCS / file_name(type(msg))).read_text())
    jsonschema.validate(json.loads(encode(msg)), schema)
    bad = dict(json.loads(encode(msg)), unknown_field=1)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: type(m).__name__)
def test_integers_are_accepted_where_floats_are(msg):
    """JavaScript writes 2.0 as 2: every float field (x, ball x) takes an integer."""
    obj = json.loads(encode(msg))

    def ints(o):
        if isinstance(o, dict):
            return {k: (int(v) if isinstance(v, float) and v == int(v) else ints(v)) for k, v in o.items()}
        if isinstance(o, list):
            return [ints(v) for v in o]
        return o

    as_int = json.dumps(ints(obj)).encode()
    assert decode(as_int, type(msg)) == msg
    jsonschema.validate(json.loads(as_int), json.loads((DOCS / file_name(type(msg))).read_text()))


def test_integer_fields_refuse_a_fraction():
    with pytest.raises(WireError, match="client_time_ns"):
        decode(b'{"v":1,"participant":3,"seq":0,"client_time_ns":5.5,"x":2}', HandSample)
    with pytest.raises(WireError, match="seq"):
        decode(b'{"v":1,"participant":3,"seq":1.0,"client_time_ns":5,"x":2}', HandSample)


def test_the_new_fields_are_optional_for_older_servers():
    """AnswerAck without choice and Admission without instance still decode (defaults null)."""
    ack = decode(b'{"v":1,"participant":3,"question_id":"q","accepted":true,"reason":null,'
                 b'"server_time_ns":1}', AnswerAck)
    assert ack.choice is None
    adm = decode(b'{"v":1,"participant":3,"status":"accepted","server_time_ns":1}', Admission)
    assert adm.instance is None
