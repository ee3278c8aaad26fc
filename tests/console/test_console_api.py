"""The console's web layer on a real uvicorn server on a free loopback port, fed by hand-built
snapshots and a small desk: access, the JSON API, bad input, rate limits, the WebSocket push."""

from __future__ import annotations

import json
import time

import pytest
from console_helpers import T0, Desk, http, snapshot
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from chronos_py.console import ConsoleServer, is_loopback, parse_hostport


def _post(c, path, body=None, raw=None, token=True):
    return http(c.base + path, method="POST", body=body, raw=raw, token=c.token if token else None)


@pytest.mark.parametrize("path", ["/", "/static/console.js", "/static/console.css", "/api/state"])
def test_every_get_needs_the_token(console, path):
    status, body = http(console.base + path)
    assert status == 401 and "token" in body["error"]
    assert http(console.base + path, token="wrong-" + console.token)[0] == 401
    assert http(console.base + path + f"?token={console.token}x")[0] == 401
    assert http(console.base + path, token=console.token)[0] == 200
    assert http(console.base + path + f"?token={console.token}")[0] == 200


def test_every_post_and_the_websocket_need_the_token(console, desk):
    assert _post(console, "/api/control", {"action": "pause"}, token=False)[0] == 401
    assert _post(console, "/api/participants/1", {"subject_code": "S01"}, token=False)[0] == 401
    assert desk.requests == [] and desk.info == {}
    for url in (f"ws://127.0.0.1:{console.port}/ws", f"ws://127.0.0.1:{console.port}/ws?token=nope"):
        with pytest.raises(InvalidStatus) as e:
            connect(url, open_timeout=5)
        assert e.value.response.status_code == 401
    assert console.hub.counts["unauthorized"] >= 4


def test_state_has_the_documented_fields(console):
    status, s = http(console.base + "/api/state", token=console.token)
    assert status == 200
    assert {"session", "protocol", "state", "paused", "trial", "participants", "r_net", "r_tot"} <= set(s)
    assert s["session"] == "s1" and s["protocol"] == "five_conditions" and s["state"] == "trial"
    assert s["trial"] == {"index": 3, "of": 4, "condition": "CA", "elapsed_s": 12.0, "remaining_s": 18.0}
    assert [p["id"] for p in s["participants"]] == [1, 2, 3, 4, 5]
    p = s["participants"][0]
    assert {"id", "present", "rtt_ms", "offset_ms", "samples_hz", "rejected", "moving", "solo_omega",
            "answered"} <= set(p)
    assert p["present"] and p["moving"] and p["samples_hz"] == 40.0 and p["answered"] == "pending"
    assert p["solo_omega"] == pytest.approx(3.6) and p["rtt_ms"] == pytest.approx(2.5)
    assert s["r_net"] == pytest.approx(0.51) and s["r_tot"] == pytest.approx(0.62)
    assert [e["status"] for e in s["schedule"]] == ["done", "done", "running", "pending"]
    assert s["condition_means"]["P"] == {"r_net": 0.55, "r_tot": 0.56, "trials": 1}
    assert len(s["r_history"]) == 40 and s["participant_fields"] == ["age", "handedness"]


def test_a_control_is_passed_to_the_desk_and_logged(console, desk):
    status, body = _post(console, "/api/control", {"action": "pause", "reason": "fire alarm test"})
    assert status == 200 and body["ok"] and body["action"] == "pause"
    assert desk.requests == [("pause", "fire alarm test")]
    s = http(console.base + "/api/state", token=console.token)[1]
    assert s["paused"] is True
    assert s["events"][-1]["kind"] == "operator" and s["events"][-1]["reason"] == "fire alarm test"


@pytest.mark.parametrize("raw, status, words", [
    (b'{"action": "pause"', 400, "malformed JSON"),
    (b"\xff\xfe", 400, "malformed JSON"),
    (b'["pause"]', 400, "JSON object"),
    (b'{"action": "explode"}', 422, "unknown action"),
    (b'{"action": 3}', 422, "unknown action"),
    (b'{}', 422, "unknown action"),
    (b'{"action": "pause", "why": "x"}', 422, "unknown field"),
    (b'{"action": "pause", "reason": 5}', 422, "reason must be a string"),
    (json.dumps({"action": "pause", "reason": "x" * 501}).encode(), 422, "at most 500"),
    (b'{"action": "pause", "reason": "' + b"x" * 20000 + b'"}', 413, "over 16384 bytes"),
])
def test_bad_controls_are_refused_and_change_nothing(console, desk, raw, status, words):
    got, body = _post(console, "/api/control", raw=raw)
    assert got == status and words in body["error"], body
    assert desk.requests == [] and not desk.paused


def test_a_control_that_does_not_apply_now_is_409(console, desk):
    got, body = _post(console, "/api/control", {"action": "resume"})
    assert got == 409 and "not paused" in body["error"]
    assert _post(console, "/api/control", {"action": "end"})[0] == 200
    for action in ("pause", "resume", "skip", "end"):
        got, body = _post(console, "/api/control", {"action": action})
        assert got == 409 and "ended" in body["error"]
    assert desk.requests == [("end", "")]
    assert console.hub.counts["refused"] == 5


def test_participant_information(console, desk):
    got, body = _post(console, "/api/participants/2", {"subject_code": "S02", "fields": {"age": 31,
                                                                                        "handedness": "left"}})
    assert got == 200 and body["fields"] == {"age": "31", "handedness": "left"}
    s = http(console.base + "/api/state", token=console.token)[1]
    assert s["participants"][1]["info"] == {"subject_code": "S02", "age": "31", "handedness": "left"}
    bad = [
        ("/api/participants/2", {"subject_code": "S02", "fields": {"height": "180"}}, 422, "unknown field 'height'"),
        ("/api/participants/2", {"subject_code": "S02", "shoe": 1}, 422, "unknown field(s) ['shoe']"),
        ("/api/participants/2", {"subject_code": "S02", "fields": {"age": "old"}}, 422, "whole number"),
        ("/api/participants/2", {"subject_code": "S02", "fields": {"age": [1]}}, 422, "expected a string"),
        ("/api/participants/2", {"subject_code": 7}, 422, "subject_code must be a string"),
        ("/api/participants/9", {"subject_code": "S09"}, 422, "unknown participant 9"),
        ("/api/participants/x", {"subject_code": "S09"}, 404, "no participant 'x'"),
    ]
    for path, payload, status, words in bad:
        got, body = _post(console, path, payload)
        assert got == status and words in body["error"], (path, payload, body)
    assert _post(console, "/api/participants/2", raw=b"{nope")[0] == 400
    assert desk.info == {2: {"subject_code": "S02", "age": "31", "handedness": "left"}}
    desk.started = True
    got, body = _post(console, "/api/participants/3", {"subject_code": "S03"})
    assert got == 409 and "first trial" in body["error"] and 3 not in desk.info


def test_floods_are_rate_limited(desk):
    # slow refills, so that a loaded machine's slow requests cannot refill the bucket meanwhile
    snap = snapshot()

    def limited(**kw):
        return ConsoleServer(snapshot=lambda: snap, desk=desk, now_ns=lambda: T0, port=0, **kw)

    with limited(rate_hz=0.5, burst=10.0) as c:
        base = f"http://127.0.0.1:{c.port}"
        codes = [http(base + "/api/state", token=c.token)[0] for _ in range(30)]
        assert codes[:10] == [200] * 10 and codes.count(429) >= 15, codes
        got, body = http(base + "/api/state", token=c.token)
        assert got == 429 and "too many requests" in body["error"]
        time.sleep(2.5)  # the bucket refills
        assert http(base + "/api/state", token=c.token)[0] == 200
        # unauthenticated floods are limited too (a token cannot be guessed at full speed)
        codes = [http(base + "/api/state", token="guess")[0] for _ in range(10)]
        assert set(codes) == {429}
    with limited(post_rate_hz=0.2, post_burst=3.0) as c:
        # POSTs have their own, smaller bucket; a refused one changes nothing
        base = f"http://127.0.0.1:{c.port}"
        codes = [http(base + "/api/control", method="POST", body={"action": "skip"}, token=c.token)[0]
                 for _ in range(8)]
        assert codes[:3] == [200] * 3 and codes.count(429) >= 4, codes
        assert len(desk.requests) == codes.count(200)
        assert http(base + "/api/state", token=c.token)[0] == 200  # GETs are not held back
        assert c.hub.console_info()["rate_limited"] >= 4


def test_websocket_pushes_at_least_4_hz(console):
    with connect(f"ws://127.0.0.1:{console.port}/ws?token={console.token}", open_timeout=5) as ws:
        first = json.loads(ws.recv(timeout=5))
        assert first["state"] == "trial" and len(first["participants"]) == 5
        t0, n = time.monotonic(), 0
        while time.monotonic() - t0 < 3.0:
            ws.recv(timeout=2)
            n += 1
        rate = n / (time.monotonic() - t0)
    assert rate >= 4.0, rate


def test_too_many_consoles_are_refused(desk):
    snap = snapshot()
    with ConsoleServer(snapshot=lambda: snap, desk=desk, now_ns=lambda: T0, port=0, max_clients=2) as c:
        url = f"ws://127.0.0.1:{c.port}/ws?token={c.token}"
        with connect(url, open_timeout=5) as a, connect(url, open_timeout=5) as b:
            a.recv(timeout=5), b.recv(timeout=5)
            with pytest.raises(InvalidStatus) as e:
                connect(url, open_timeout=5)
            assert e.value.response.status_code == 503


def test_addresses_and_the_banner():
    assert parse_hostport("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert parse_hostport(":9000") == ("127.0.0.1", 9000)
    assert parse_hostport("9000") == ("127.0.0.1", 9000)
    assert parse_hostport("[::1]:8081") == ("::1", 8081)
    assert parse_hostport("0.0.0.0:8080") == ("0.0.0.0", 8080)
    for bad in ("localhost", "1.2.3.4:http", "1.2.3.4:70000", "[::1]8080"):
        with pytest.raises(ValueError, match="--console"):
            parse_hostport(bad)
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4")
    c = ConsoleServer(snapshot=lambda: None, now_ns=time.time_ns, host="0.0.0.0", port=0, token="t" * 32)
    assert c.banner().startswith("CONSOLE http://0.0.0.0:0/?token=" + "t" * 32)
    assert c.warning().startswith("WARNING: the console listens on 0.0.0.0, not loopback")
    c2 = ConsoleServer(snapshot=lambda: None, now_ns=time.time_ns, port=0)
    assert c2.warning() is None and len(c2.token) >= 32 and c2.token != c.token


def test_a_taken_port_is_a_clear_error(console):
    other = ConsoleServer(snapshot=lambda: None, now_ns=time.time_ns, port=console.port)
    with pytest.raises(OSError, match=f"console: cannot listen on 127.0.0.1:{console.port}.*--no-console"):
        other.start()


def test_without_a_desk_controls_are_409_and_the_state_still_served():
    snap = snapshot(3)
    with ConsoleServer(snapshot=lambda: snap, now_ns=lambda: T0, port=0) as c:
        base = f"http://127.0.0.1:{c.port}"
        s = http(base + "/api/state", token=c.token)[1]
        assert s["state"] == "trial" and s["protocol"] is None and len(s["participants"]) == 3
        got, body = http(base + "/api/control", method="POST", body={"action": "pause"}, token=c.token)
        assert got == 409 and "no operator desk" in body["error"]
