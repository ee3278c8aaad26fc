"""Conformance: a participant written from the wire protocol alone plays a whole demo session.

``plain_participant.py`` (plain ``zenoh`` + ``json``, no chronos_py import; checked here) is
participant 5 of ``chronos-server --protocol demo --synthetic 1-4`` on loopback. It is not told
the session id (it finds it on the router), answers every questionnaire prompt, and the test
reads the server's recording back: the session ran to its end with every trial, participant 5's
samples were accepted (none refused) and its admission named its instance, each of its answers
was recorded and acknowledged with the choice echoed, and every control event it received had
``n_trials`` set.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from chronos_py.wire.zconfig import free_tcp_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]

HERE = Path(__file__).parent
PARTICIPANT = HERE / "plain_participant.py"
BIN = Path(sys.executable).parent


def test_the_plain_participant_imports_nothing_of_chronos():
    tree = ast.parse(PARTICIPANT.read_text())
    imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert imported <= {"json", "math", "random", "sys", "threading", "time", "zenoh"}, imported


def test_plain_participant_plays_a_whole_demo_session(tmp_path):
    from chronos_py.recording.reader import RecordingReader

    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    rec_dir = tmp_path / "rec"
    server = subprocess.Popen(
        [str(BIN / "chronos-server"), "--protocol", "demo", "--record", str(rec_dir), "--listen", ep,
         "--synthetic", "1-4", "--synthetic-seed", "3", "--no-multicast-scouting"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        line = server.stdout.readline()
        while line and not line.startswith("LISTENING"):   # notes may come first
            line = server.stdout.readline()
        assert line.startswith("LISTENING"), line
        sid = server.stdout.readline().split()[1]           # "SESSION <id>" follows
        # no chronos_py on the participant's path: it runs from the test folder with a clean env
        part = subprocess.run([sys.executable, str(PARTICIPANT), ep, "5"], capture_output=True, text=True,
                              timeout=300, cwd=HERE, env={"PATH": "/usr/bin:/bin"})
        out, err = server.communicate(timeout=120)
    finally:
        if server.poll() is None:
            server.kill()
            server.wait(timeout=10)
    assert part.returncode == 0, part.stdout + part.stderr
    assert server.returncode == 0, out + err
    seen = json.loads(part.stdout.strip().splitlines()[-1])

    # -- what the participant saw
    assert seen["session"] == sid and seen["ended"] and seen["bad"] == 0
    assert seen["states"][-1] == "end" and "trial" in seen["states"] and "questionnaire" in seen["states"]
    assert seen["n_trials"] == [6], seen["n_trials"]           # never null once the protocol is known
    statuses = [st for st, _ in seen["admissions"]]
    assert "accepted" in statuses and "taken" not in statuses
    # accepted names the instance it admits once the first hand sample has arrived
    assert ["accepted", seen["instance"]] in seen["admissions"], seen["admissions"][:5]
    assert seen["views_with_balls"] > 0 and seen["pings"] > 0
    assert seen["prompts"] and set(seen["acks"]) == set(seen["prompts"])
    for qid, ack in seen["acks"].items():
        assert ack["accepted"], (qid, ack)
        assert ack["choice"] == seen["answers"][qid]           # the ack echoes the choice

    # -- what the server recorded
    files = sorted(rec_dir.glob("*.mcap"))
    assert len(files) == 1
    reader = RecordingReader(files[0], typed=False)
    assert reader.session_id == sid
    rec = reader.by_topic()
    hand5 = [m.message for m in rec["/hand"] if m.message["participant"] == 5]
    assert hand5 and {h["instance"] for h in hand5} == {seen["instance"]}
    seqs = [h["seq"] for h in hand5]
    assert seqs == sorted(seqs) and len(seqs) > 0.9 * (seqs[-1] - seqs[0] + 1)
    assert not [m for m in rec.get("/rejected", []) if "/hand/5" in json.dumps(m.message)]
    prompts5 = {m.message["question_id"] for m in rec["/prompt"] if m.message["participant"] == 5}
    assert prompts5 == set(seen["prompts"])
    answers5 = {m.message["question_id"]: m.message["choice"] for m in rec["/answer"]
                if m.message["participant"] == 5}
    assert answers5 == seen["answers"]
    acks5 = [m.message for m in rec["/ack"] if m.message["participant"] == 5]
    assert {a["question_id"] for a in acks5 if a["accepted"]} == prompts5
    ends = [m.message for m in rec["/trial"] if m.message["event"] in ("stopped", "aborted", "completed")]
    assert len({e["trial_index"] for e in ends}) == 6, ends
