import json

import pytest

from chronos_py.server.ingest import InputGate
from chronos_py.wire import WireError

KEY = "chronos/s/hand/2"


def sample(seq, pid=2, x=0.5, instance=None, **kw):
    d = dict(v=1, participant=pid, seq=seq, client_time_ns=seq, x=x, device="synthetic")
    if instance:
        d["instance"] = instance
    d.update(kw)
    return json.dumps(d).encode()


def kind_of(gate, key, payload, now):
    with pytest.raises(WireError) as ei:
        gate.check(key, payload, now)
    return ei.value.kind


def test_kinds_counted_and_logged_once(caplog):
    g = InputGate(roster={1, 2, 3})
    t = 10**9
    assert g.check(KEY, sample(0), t).seq == 0
    cases = [
        (KEY, b"{garbage", "malformed_json"),
        (KEY, sample(1, x="a"), "invalid"),
        (KEY, b'{"v":1,"participant":2,"seq":5,"client_time_ns":1,"x":NaN}', "non_finite"),
        (KEY, sample(1, x=7.0), "out_of_range"),
        ("chronos/s/hand/zz", sample(1), "bad_key"),
        (KEY, sample(1, pid=3), "participant_mismatch"),
        ("chronos/s/hand/8", sample(1, pid=8), "unknown_participant"),
        (KEY, sample(0), "replayed_seq"),
    ]
    for i, (key, payload, kind) in enumerate(cases):
        assert kind_of(g, key, payload, t + (i + 1) * 25_000_000) == kind
    assert kind_of(g, KEY, b"{garbage", t + 10**9) == "malformed_json"
    assert g.counts["malformed_json"] == 2
    assert sum("malformed_json" in r.getMessage() for r in caplog.records) == 1
    assert g.accepted == 1
    assert g.check(KEY, sample(3), t + 2 * 10**9).seq == 3  # gaps are fine, order is what counts


def test_flood_rate_limited_without_losing_the_nominal_stream():
    g = InputGate(rate_limit_hz=80, burst=20)  # explicit burst for the arithmetic
    t, ok, flood = 0, 0, 0
    for i in range(400):  # 10x flood: 400 samples/s for one second
        t = i * 2_500_000
        try:
            g.check(KEY, sample(i), t)
            ok += 1
        except WireError as e:
            assert e.kind == "flood"
            flood += 1
    assert 80 <= ok <= 20 + 81 and flood == 400 - ok
    # a nominal 40 Hz stream afterwards is never limited
    for j in range(80):
        g.check(KEY, sample(1000 + j), t + (j + 1) * 25_000_000)


def test_duplicate_instance_and_takeover():
    g = InputGate()
    g.check(KEY, sample(0, instance=111), 0)
    assert kind_of(g, KEY, sample(5, instance=222), 10_000_000) == "duplicate_participant"
    g.check(KEY, sample(1, instance=111), 25_000_000)
    # the first client goes silent > 1 s: a new instance may take over, starting at seq 0
    assert g.check(KEY, sample(0, instance=222), 2 * 10**9).seq == 0
    g.forget(2)
    assert g.check(KEY, sample(0, instance=333), 2 * 10**9 + 1).seq == 0
