import json

import pytest
from hypothesis import given, strategies as st

from chronos_py.wire import (RECORD_MODELS, WIRE_MODELS, BallSlot, ControlEvent, HandSample, View,
                             WireError, decode, encode, keys)


def _hand(**kw):
    d = dict(v=1, participant=3, seq=7, client_time_ns=123, x=1.5, device="mouse")
    d.update(kw)
    return json.dumps(d).encode()


def test_roundtrip_hand_and_view():
    h = HandSample(participant=2, seq=0, client_time_ns=10**18, x=-4.9, device="synthetic")
    assert decode(encode(h), HandSample) == h
    v = View(participant=1, tick=5, server_time_ns=1, state="trial", trial_index=0,
             balls=[BallSlot(slot=1, x=0.5), BallSlot(slot=2, x=-0.5)])
    assert decode(encode(v), View) == v


@pytest.mark.parametrize("payload,kind,field", [
    (b"{not json", "malformed_json", None),
    (b"[1, 2]", "invalid", None),
    (_hand(x="1.0"), "invalid", "x"),
    (_hand(seq=1.5), "invalid", "seq"),
    (_hand(participant="3"), "invalid", "participant"),
    (_hand(x=True), "invalid", "x"),
    (b'{"v":1,"participant":3,"seq":7,"client_time_ns":1,"x":NaN}', "non_finite", "x"),
    (b'{"v":1,"participant":3,"seq":7,"client_time_ns":1,"x":Infinity}', "non_finite", "x"),
    (_hand(x=5.01), "out_of_range", "x"),
    (_hand(participant=0), "out_of_range", "participant"),
    (_hand(v=2), "wrong_version", "v"),
    (_hand(extra=1), "invalid", "extra"),
])
def test_bad_payloads_rejected_with_kind_and_location(payload, kind, field):
    with pytest.raises(WireError) as ei:
        decode(payload, HandSample, where="chronos/s/hand/3")
    assert ei.value.kind == kind
    assert "chronos/s/hand/3" in str(ei.value)
    if field:
        assert repr(field) in str(ei.value)


def test_models_are_frozen():
    h = HandSample(participant=2, seq=0, client_time_ns=0, x=0.0)
    with pytest.raises(Exception):
        h.x = 1.0


def test_json_schema_derivable_for_every_model():
    for m in WIRE_MODELS + RECORD_MODELS:
        s = m.model_json_schema()
        assert s["type"] == "object" and "properties" in s
        assert "v" in s["properties"]
    s = ControlEvent.model_json_schema()
    assert set(s["properties"]["state"]["enum"]) >= {"waiting", "countdown", "trial", "rest",
                                                      "questionnaire", "end"}


@given(st.floats(-5, 5), st.integers(0, 2**62), st.integers(1, 9999))
def test_hand_roundtrip_property(x, seq, pid):
    h = HandSample(participant=pid, seq=seq, client_time_ns=seq, x=x)
    assert decode(encode(h), HandSample) == h


def test_keys():
    assert keys.hand("s1", 3) == "chronos/s1/hand/3"
    assert keys.view("s1", 3) == "chronos/s1/view/3"
    assert keys.control("s1") == "chronos/s1/control"
    assert keys.answer("s1", 2) == "chronos/s1/answer/2"
    assert keys.ack("s1", 2) == "chronos/s1/ack/2"
    assert keys.presence("s1", 2) == "chronos/s1/presence/2"
    assert keys.clock_ping("s1", 2) == "chronos/s1/clock/ping/2"
    assert keys.hand_all("s1") == "chronos/s1/hand/*"
    assert keys.participant_of("chronos/s1/hand/12") == 12
    for bad in ("chronos/s1/hand/0", "chronos/s1/hand/x", "chronos/s1/hand/012"):
        with pytest.raises(ValueError):
            keys.participant_of(bad)
    with pytest.raises(ValueError):
        keys.hand("bad/session", 1)
    with pytest.raises(ValueError):
        keys.hand("s", 0)


def test_status_and_server_keys():
    assert keys.status("s1", 4) == "chronos/s1/status/4"
    assert keys.server_presence("s1") == "chronos/s1/server"
