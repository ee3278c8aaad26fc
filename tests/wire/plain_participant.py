"""A participant written from docs/wire-protocol.md and docs/wire-messages.md alone: plain ``zenoh``
and ``json``, nothing from chronos_py (tests/wire/test_conformance.py runs it as a subprocess against
a real server).

    python plain_participant.py ENDPOINT PID [SESSION]

Without SESSION it finds the one live session on the router (liveliness query ``chronos/*/server``).
It declares its presence token, answers clock pings, publishes a hand position at 40 Hz (its
own 0.64 Hz cosine), answers every questionnaire prompt with the prompt's first option (re-sent
every second until acknowledged), and ends on the ``end`` event. It prints one JSON object on
stdout: what it saw and sent.
"""

import json
import math
import random
import sys
import threading
import time

import zenoh


def main() -> int:
    endpoint, pid = sys.argv[1], int(sys.argv[2])
    session = sys.argv[3] if len(sys.argv) > 3 else None
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/timeout_ms", "30000")
    z = zenoh.open(cfg)
    t_start = time.monotonic()
    while session is None:   # the router is up; the server's token may not be yet
        ids = sorted({str(r.ok.key_expr).split("/")[1]
                      for r in z.liveliness().get("chronos/*/server", timeout=1.0) if r.ok is not None})
        if len(ids) > 1:
            print(json.dumps({"error": f"several sessions: {ids}"}))
            return 2
        if ids:
            session = ids[0]
        elif time.monotonic() - t_start > 30:
            print(json.dumps({"error": "no session"}))
            return 1
        else:
            time.sleep(0.5)
    base = f"chronos/{session}"
    instance = random.Random(pid).randrange(1, 2**53 - 1)
    lock = threading.Lock()
    seen = {"session": session, "instance": instance, "views": 0, "views_with_balls": 0, "states": [],
            "admissions": [], "prompts": {}, "acks": {}, "pings": 0, "bad": 0,
            "n_trials": set(), "ended": False}
    answers: dict[str, dict] = {}     # question_id -> {"choice", "next_send"}

    def now_ns() -> int:
        return time.monotonic_ns()

    def on_view(sample):
        v = json.loads(sample.payload.to_bytes())
        with lock:
            seen["views"] += 1
            seen["views_with_balls"] += bool(v["balls"])

    def on_control(sample):
        ev = json.loads(sample.payload.to_bytes())
        with lock:
            if not seen["states"] or seen["states"][-1] != ev["state"]:
                seen["states"].append(ev["state"])
            seen["n_trials"].add(ev["n_trials"])
            if ev["state"] == "end":
                seen["ended"] = True

    def on_status(sample):
        adm = json.loads(sample.payload.to_bytes())
        with lock:   # a status whose instance is set and not ours is about another client
            if adm.get("instance") in (None, instance):
                seen["admissions"].append([adm["status"], adm.get("instance")])

    def on_prompt(sample):
        p = json.loads(sample.payload.to_bytes())
        with lock:
            qid = p["question_id"]
            seen["prompts"][qid] = [o["value"] for o in p["options"]]
            if qid not in answers:    # the same prompt is re-sent each second: answer it once
                answers[qid] = {"choice": p["options"][0]["value"], "next_send": 0}

    def on_ack(sample):
        a = json.loads(sample.payload.to_bytes())
        with lock:
            seen["acks"][a["question_id"]] = {"accepted": a["accepted"], "choice": a.get("choice"),
                                             "reason": a.get("reason")}

    def on_ping(sample):
        t1 = now_ns()
        ping = json.loads(sample.payload.to_bytes())
        z.put(f"{base}/clock/pong/{pid}", json.dumps({
            "v": 1, "participant": pid, "seq": ping["seq"], "server_time_ns": ping["server_time_ns"],
            "client_receive_ns": t1, "client_send_ns": now_ns()}))
        with lock:
            seen["pings"] += 1

    def guarded(fn):
        def cb(sample):
            try:
                fn(sample)
            except (ValueError, KeyError, TypeError):
                with lock:
                    seen["bad"] += 1
        return cb

    subs = [z.declare_subscriber(f"{base}/view/{pid}", guarded(on_view)),
            z.declare_subscriber(f"{base}/control", guarded(on_control)),
            z.declare_subscriber(f"{base}/status/{pid}", guarded(on_status)),
            z.declare_subscriber(f"{base}/prompt/{pid}", guarded(on_prompt)),
            z.declare_subscriber(f"{base}/ack/{pid}", guarded(on_ack)),
            z.declare_subscriber(f"{base}/clock/ping/{pid}", guarded(on_ping))]
    hand = z.declare_publisher(f"{base}/hand/{pid}")
    token = z.liveliness().declare_token(f"{base}/presence/{pid}")
    seq, t0 = 0, now_ns()
    period = 25_000_000
    ended_at = None
    try:
        while True:
            deadline = t0 + seq * period
            time.sleep(max(0.0, (deadline - now_ns()) / 1e9))
            t = now_ns()
            x = round(3.0 * math.cos(4.0 * (t - t0) / 1e9), 5)
            hand.put(json.dumps({"v": 1, "participant": pid, "seq": seq, "client_time_ns": t, "x": x,
                                 "device": "other", "instance": instance}))
            seq += 1
            with lock:
                due = [(q, a) for q, a in answers.items()
                       if q not in seen["acks"] and a["next_send"] <= t]
                for _, a in due:
                    a["next_send"] = t + 1_000_000_000
                ended = seen["ended"]
            for qid, a in due:
                z.put(f"{base}/answer/{pid}", json.dumps({
                    "v": 1, "participant": pid, "question_id": qid, "choice": a["choice"],
                    "client_time_ns": now_ns()}))
            if ended and ended_at is None:
                ended_at = t
            if ended_at is not None and t - ended_at > 500_000_000:
                break
            if t - t0 > 300e9:
                break
    finally:
        token.undeclare()
        for s in subs:
            s.undeclare()
        z.close()
    with lock:
        seen["n_trials"] = sorted(seen["n_trials"], key=lambda v: (v is not None, v or 0))
        seen["sent"] = seq
        seen["answers"] = {q: a["choice"] for q, a in answers.items()}
        print(json.dumps(seen))
    return 0


if __name__ == "__main__":
    sys.exit(main())
