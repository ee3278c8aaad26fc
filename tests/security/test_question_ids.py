"""Questionnaire prompt ids cannot be guessed: random per prompt; an answer to a guessed id is
refused, over real Zenoh on loopback."""

from __future__ import annotations

import re
import time

import pytest
import zenoh

from chronos_py.server import Coordinator
from chronos_py.server.control import new_question_id
from chronos_py.wire import AnswerAck, QuestionnaireAnswer, decode, encode, keys
from chronos_py.wire.zconfig import free_tcp_port
from deploy_helpers import Collector, client_config, router_config
from server_helpers import wait_for

pytestmark = pytest.mark.integration


def test_ids_are_random_and_unrelated_to_trial_or_participant():
    ids = {new_question_id() for _ in range(10000)}
    assert len(ids) == 10000
    assert all(re.fullmatch(r"q-[A-Za-z0-9_-]{22}", q) for q in ids)


def test_a_guessed_question_id_is_refused():
    cfg, ep = router_config(free_tcp_port())
    with Coordinator(session="t", zenoh_config=cfg, sink=lambda *a: None, roster={1, 2}) as coord, \
            zenoh.open(client_config(ep)) as z:
        got = Collector()
        subs = [z.declare_subscriber(keys.prompt("t", 2), got), z.declare_subscriber(keys.ack("t", 2), got)]
        time.sleep(0.3)
        q1 = coord.ask(2, 0, [1, 0], timeout_s=5)
        q2 = coord.ask(2, 0, [1, 0], timeout_s=5)
        assert q1 != q2 and "p2" not in q1 and not q1.startswith("t0")
        for guess in ("t0-p2-1", "t0-p2-2", q1[:-1] + ("A" if q1[-1] != "A" else "B")):
            z.put(keys.answer("t", 2), encode(QuestionnaireAnswer(participant=2, question_id=guess, choice=1,
                                                                  client_time_ns=0)))
        z.put(keys.answer("t", 2), encode(QuestionnaireAnswer(participant=2, question_id=q1, choice=1,
                                                              client_time_ns=0)))
        assert wait_for(lambda: len([k for k, _ in got.items if k.endswith("ack/2")]) >= 4)
        acks = [decode(b, AnswerAck) for k, b in got.items if k.endswith("ack/2")]
        assert [a.accepted for a in acks] == [False, False, False, True]
        assert all("unknown question" in a.reason for a in acks[:3])
        assert [a[0] for a in coord.take_answers()] == [2]        # (participant, trial, choice, time)
        for s in subs:
            s.undeclare()


def test_a_flood_of_refused_answers_is_recorded_with_a_bound():
    """Every refused answer is acknowledged, but only the first ones per participant and kind are
    recorded (/answer, /ack); the rest are counted on /rejected_counts."""
    from collections import Counter

    from chronos_py.server.rejections import FULL_PER_KIND

    topics: Counter = Counter()
    summed = []

    def sink(topic, msg, t):
        topics[topic] += 1
        if topic == "/rejected_counts":
            summed.append(msg)

    cfg, ep = router_config(free_tcp_port())
    with Coordinator(session="t", zenoh_config=cfg, sink=sink, roster={1, 2}) as coord, \
            zenoh.open(client_config(ep)) as z:
        got = Collector()
        sub = z.declare_subscriber(keys.ack("t", 2), got)
        time.sleep(0.3)
        for i in range(300):
            z.put(keys.answer("t", 2), encode(QuestionnaireAnswer(participant=2, question_id=f"guess-{i}",
                                                                  choice=1, client_time_ns=0)))
        assert wait_for(lambda: len(got.items) >= 300, timeout=10)
        assert coord.counts["answer_unknown_question"] == 300
        sub.undeclare()
    assert topics["/answer"] == topics["/ack"] == FULL_PER_KIND
    assert sum(r.count for r in summed) == 300 - FULL_PER_KIND
    assert {(r.participant, r.kind) for r in summed} == {(2, "answer_unknown_question")}
