"""CoordinatorFeed: passes every record on, collects /phases while a trial runs, and turns refused
admissions and each new kind of rejected input into notices with the participant id."""

from __future__ import annotations

from chronos_py.protocol.feed import CoordinatorFeed
from chronos_py.wire import keys
from chronos_py.wire.messages import Admission
from chronos_py.wire.records import PhaseEstimates, RejectedInput


def _rejected(key, kind, n):
    return RejectedInput(server_time_ns=n, key=key, kind=kind, detail="bad", payload="{", count=n)


def test_feed_forwards_and_reports():
    got = []
    feed = CoordinatorFeed(lambda topic, msg, t: got.append((topic, t)))
    ph = PhaseEstimates(tick=1, server_time_ns=5, participants=[1], x=[2.0], theta=[0.3], amp_pos=[1.0],
                        amp_neg=[1.0], fresh=[True], r_net=1.0, r_tot=1.0)
    feed.phase_log.start()
    feed(keys.TOPIC_PHASES, ph, 5)
    feed(keys.TOPIC_ADMISSION, Admission(participant=1, status="accepted", server_time_ns=6), 6)
    feed(keys.TOPIC_ADMISSION, Admission(participant=7, status="unknown_participant", server_time_ns=7), 7)
    feed(keys.TOPIC_REJECTED, _rejected("chronos/s/hand/2", "schema", 8), 8)
    feed(keys.TOPIC_REJECTED, _rejected("chronos/s/hand/2", "schema", 9), 9)  # same kind: once
    feed(keys.TOPIC_REJECTED, _rejected("chronos/s/hand/2", "too_large", 10), 10)
    feed(keys.TOPIC_REJECTED, _rejected("chronos/s/other", "schema", 11), 11)
    assert [t for _, t in got] == [5, 6, 7, 8, 9, 10, 11]  # everything passed on, in order
    notices = feed.take_notices()
    assert [(n.kind, n.pid) for n in notices] == [("refused", 7), ("rejected", 2), ("rejected", 2),
                                                  ("rejected", None)]
    assert "unknown_participant" in notices[0].text and "too_large" in notices[2].text
    assert feed.take_notices() == []
    series = feed.phase_log.take(0, 10)
    assert list(series[1].x) == [2.0] and series[1].position_range == 0.0


def test_feed_without_a_recorder():
    feed = CoordinatorFeed(None)
    assert feed(keys.TOPIC_HAND, object(), 1) is True
