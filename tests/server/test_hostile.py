"""A hostile publisher on the session's keys: rejected, counted, logged once per kind, harmless."""

import json
import logging
import threading
import time
from collections import Counter

import pytest
import zenoh

from chronos_py.clients.synth import SynthRunner
from chronos_py.clients.synth_model import default_humans
from chronos_py.server import Coordinator, TrialSpec
from chronos_py.wire import keys

from server_helpers import client_config, router_config, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("realtime")]


def hand(pid, seq, x=0.5, **kw):
    d = dict(v=1, participant=pid, seq=seq, client_time_ns=seq, x=x, device="other")
    d.update(kw)
    return json.dumps(d).encode()


def test_hostile_publisher_is_rejected_and_harmless(port, caplog):
    from chronos_py.server.rejections import FULL_PER_KIND

    caplog.set_level(logging.WARNING, logger="chronos.server.ingest")
    hand_count = Counter()
    rejected, summed = [], []

    def sink(topic, msg, t):
        if topic == "/hand":
            hand_count[msg.participant] += 1
        elif topic == "/rejected":
            rejected.append(msg)
        elif topic == "/rejected_counts":
            summed.append(msg)

    with Coordinator(session="t", zenoh_config=router_config(port), sink=sink, roster={1, 2, 3}) as coord:
        runner = SynthRunner(default_humans([1, 2], seed=1), client_config(port), session="t", seed=1,
                             duration_s=5.5)
        with runner:
            th = threading.Thread(target=runner.run)
            th.start()
            assert wait_for(lambda: coord.present() == {1, 2})
            coord.apply_trial(TrialSpec(participants=(1, 2, 3), graph="complete", trial_index=0))
            coord.set_state("trial", 0)
            time.sleep(0.3)
            # a quiet window first: the rates the attack must not reduce
            v_q, k_q, m_q, t_q = runner.views_received, coord.tick, coord.pacer.missed, time.monotonic()
            time.sleep(1.2)
            quiet = ((runner.views_received - v_q) / (time.monotonic() - t_q),
                     (coord.tick - k_q) / (time.monotonic() - t_q), coord.pacer.missed - m_q)
            views_before = runner.views_received
            ticks_before, t_before, missed_before = coord.tick, time.monotonic(), coord.pacer.missed
            hz = zenoh.open(client_config(port))
            try:
                k = lambda p: keys.hand("t", p)  # noqa: E731
                bad = [
                    (k(3), b"{this is not json"),                                   # malformed
                    (k(3), hand(3, 1, x="left")),                                   # wrong type
                    (k(3), hand(3, 2, seq_extra=1)),                                # unknown field
                    (k(3), b'{"v":1,"participant":3,"seq":3,"client_time_ns":0,"x":NaN}'),
                    (k(3), b'{"v":1,"participant":3,"seq":4,"client_time_ns":0,"x":-Infinity}'),
                    (k(3), hand(3, 5, x=12.0)),                                     # out of range
                    (k(3), hand(3, 6, v=7)),                                        # wrong version
                    (k(9), hand(9, 0)),                                             # unknown participant
                    (k(3), hand(2, 0)),                                             # id mismatch
                    ("chronos/t/hand/abc", hand(3, 0)),                             # bad key
                    (k(1), hand(1, 10**9, instance=4242)),                          # duplicate id
                    (k(3), hand(3, 50)), (k(3), hand(3, 50)), (k(3), hand(3, 20)),  # replay, out of order
                ]
                for key, payload in bad:
                    hz.put(key, payload)
                    time.sleep(0.01)
                # a 10x flood (400 samples/s for one second) as participant 3
                t0 = time.monotonic()
                for i in range(400):
                    hz.put(k(3), hand(3, 100 + i))
                    time.sleep(max(0.0, t0 + (i + 1) * 0.0025 - time.monotonic()))
                time.sleep(0.3)
                ticks_after, t_after, missed_after = coord.tick, time.monotonic(), coord.pacer.missed
                views_after = runner.views_received
            finally:
                hz.close()
            th.join()
        st = coord.stats()
    counts = st["rejected"]
    for kind in ("malformed_json", "invalid", "non_finite", "out_of_range", "wrong_version",
                 "unknown_participant", "participant_mismatch", "bad_key", "duplicate_participant",
                 "replayed_seq", "flood"):
        assert counts.get(kind, 0) >= 1, (kind, counts)
        logged = [r for r in caplog.records if f"rejected input ({kind})" in r.getMessage()]
        assert len(logged) == 1, (kind, len(logged))
    assert counts["non_finite"] == 2 and counts["replayed_seq"] == 2
    assert counts["flood"] >= 250  # 400 sent, ~80/s + a burst of 20 let through
    # every rejection is recorded: the first ones per participant and kind in full, the rest counted
    assert len(rejected) + sum(r.count for r in summed) == sum(counts.values())
    assert len([r for r in rejected if r.kind == "flood"]) == FULL_PER_KIND
    assert summed and all(r.kind == "flood" and r.participant == 3 for r in summed)
    # the legitimate participants lost nothing and kept receiving views at 40 Hz
    for pid in (1, 2):
        sent = runner.sent // 2
        assert hand_count[pid] >= sent - 2, (pid, hand_count[pid], sent)
    elapsed = t_after - t_before
    view_rate, tick_rate = (views_after - views_before) / elapsed, (ticks_after - ticks_before) / elapsed
    assert view_rate >= 0.9 * quiet[0] and view_rate >= 2 * 40 * 0.8, (view_rate, quiet)
    # the quiet window can read above 40 Hz when its start caught up skipped start-up deadlines
    # (skipped ticks are counted): compare with the nominal rate at most
    assert tick_rate >= 0.95 * min(quiet[1], 40.0), (tick_rate, quiet)
    # missed deadlines: what the quiet window missed, plus at most 5 % of the window's ticks (the
    # tick-rate bound above; a loaded 2-core machine misses a few whatever the input)
    assert missed_after - missed_before <= quiet[2] + max(2.0, 0.05 * 40 * elapsed), (
        missed_after - missed_before, quiet, elapsed)


def test_cross_session_input_never_reaches_the_other_session(port):
    """Two sessions on one router, the same participant numbers and the same client instances
    in both (synthetic humans with one seed). A hostile client publishes a duplicate on the
    second session's keys, and puts / declares on wildcard keys that Zenoh delivers to every
    session (``chronos/*/hand/1``, ``chronos/**``, a ``chronos/*/presence/3`` token, an answer on
    ``chronos/*/answer/1``). The first session sees none of the second's input; every wildcard is
    refused as a bad key (counted) in each session, never taken as a participant's sample or
    presence; the legitimate participants of both sessions are accepted without one rejection."""
    recs = {"s1": {"hand": Counter(), "rejected": []}, "s2": {"hand": Counter(), "rejected": []}}

    def sink_of(name):
        def sink(topic, msg, t):
            if topic == "/hand":
                recs[name]["hand"][(msg.participant, msg.instance)] += 1
            elif topic == "/rejected":
                recs[name]["rejected"].append(msg.kind)
        return sink

    with Coordinator(session="s1", zenoh_config=router_config(port), sink=sink_of("s1"), roster={1, 2, 3}) as c1, \
            Coordinator(session="s2", zenoh_config=client_config(port), sink=sink_of("s2"), roster={1, 2, 3}) as c2:
        runners = [SynthRunner(default_humans([1, 2], seed=1), client_config(port), session=s, seed=1,
                               duration_s=4.0) for s in ("s1", "s2")]
        assert runners[0].instance == runners[1].instance   # the same instances in both sessions
        with runners[0], runners[1]:
            threads = [threading.Thread(target=r.run) for r in runners]
            for th in threads:
                th.start()
            assert wait_for(lambda: c1.present() == {1, 2} and c2.present() == {1, 2})
            for c in (c1, c2):
                c.apply_trial(TrialSpec(participants=(1, 2, 3), graph="complete", trial_index=0))
                c.set_state("trial", 0)
            time.sleep(0.5)
            hz = zenoh.open(client_config(port))
            try:
                token = hz.liveliness().declare_token("chronos/*/presence/3")
                for i in range(5):
                    hz.put(keys.hand("s2", 1), hand(1, 10**9 + i, instance=4242))   # s2's duplicate
                    hz.put("chronos/*/hand/1", hand(1, 2 * 10**9 + i, instance=4343))
                    hz.put("chronos/*/hand/3", hand(3, i, instance=4444))
                    hz.put("chronos/**", hand(3, 100 + i))
                    hz.put("chronos/*/answer/1", json.dumps(dict(v=1, participant=1, question_id="q",
                                                                 choice=1, client_time_ns=1)).encode())
                    time.sleep(0.05)
                time.sleep(0.8)
                present = (c1.present(), c2.present())
                token.undeclare()
            finally:
                hz.close()
            for th in threads:
                th.join()
        stats = (c1.stats(), c2.stats())
    legit = {(pid, runners[0].instance[pid]) for pid in (1, 2)}
    for name, st in zip(("s1", "s2"), stats):
        r = recs[name]
        assert set(r["hand"]) == legit, (name, r["hand"])           # no foreign instance recorded
        assert st["rejected"].get("bad_key", 0) >= 10, (name, st["rejected"])   # the wildcard puts
        assert 3 not in present[0] and 3 not in present[1]
    assert set(recs["s1"]["rejected"]) == {"bad_key"}                 # nothing of s2's reached s1
    assert recs["s2"]["rejected"].count("duplicate_participant") == 5
