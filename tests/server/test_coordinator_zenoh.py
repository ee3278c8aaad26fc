"""The coordinator over real Zenoh on loopback (embedded router, multicast scouting off)."""

import json
import math
import threading
import time
from collections import defaultdict

import numpy as np
import pytest

from chronos_py.server import AvatarSpec, Coordinator, TrialSpec
from chronos_py.wire.viewbuf import X_RESOLUTION
from chronos_py.wire import AnswerAck, QuestionnaireAnswer, QuestionnairePrompt, decode, encode, keys

from server_helpers import ScriptedClient, router_config, run_clients, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("realtime")]


class ListSink:
    def __init__(self):
        self.by_topic = defaultdict(list)
        self.lock = threading.Lock()

    def __call__(self, topic, msg, t):
        with self.lock:
            self.by_topic[topic].append((t, msg))


def x_of(pid, t):
    return 3.0 * math.cos(2 * math.pi * 0.7 * t + pid)


def test_views_presence_latency_questionnaire(port, tmp_path):
    sink = ListSink()
    with Coordinator(session="t", zenoh_config=router_config(port), sink=sink, roster={1, 2, 3, 4}) as coord:
        clients = [ScriptedClient(port, p, instance=100 + p) for p in (1, 2, 3, 4)]
        try:
            for c in clients:
                c.join()
            assert wait_for(lambda: coord.present() == {1, 2, 3, 4})
            routing = coord.apply_trial(TrialSpec(participants=(1, 2, 3, 4), graph="ring", slot_seed=5,
                                                  trial_index=0, avatar=AvatarSpec(kind="naive")))
            coord.set_state("trial", 0, coord.now_ns() + 10**10)
            t_trial = time.monotonic_ns()
            # the samples actually sent (a loaded machine may stall the loop and send fewer in 1.5 s)
            n_sent = run_clients(clients, 1.5, x_of)
            # ---- views: ring neighbours + the avatar, anonymous slots, nothing else
            for c in clients:
                trial_views = [v for t, v in c.views if t > t_trial + 200_000_000 and v.state == "trial"]
                assert len(trial_views) > 30
                v = trial_views[-1]
                assert [b.slot for b in v.balls] == [1, 2, 3]
                raw = json.loads(c.raw_views[-1])
                assert set(raw) == {"v", "participant", "tick", "server_time_ns", "state", "trial_index",
                                    "balls", "instruction"}
                assert all(set(b) == {"slot", "x"} for b in raw["balls"])
                ids = coord.slot_identities(c.pid)
                assert sorted(ids) == sorted(["avatar"] + [f"p{(c.pid - 2) % 4 + 1}", f"p{c.pid % 4 + 1}"])
                # a neighbour's ball carries that neighbour's latest published x (within a few samples)
                for b in v.balls:
                    ident = ids[b.slot - 1]
                    if ident != "avatar":
                        j = int(ident[1:])
                        ts = np.arange(n_sent) * 0.025
                        assert np.min(np.abs(np.array([x_of(j, t) for t in ts[-12:]]) - b.x)) <= X_RESOLUTION / 2 + 1e-12
                ticks = [v.tick for _, v in c.views]
                assert len(set(ticks)) == len(ticks)  # one view per tick
            # ---- avatar stepped; estimates recorded
            assert len(sink.by_topic["/avatar"]) > 30 and sink.by_topic["/avatar"][-1][1].kind == "naive"
            ph = sink.by_topic["/phases"][-1][1]
            assert sorted(ph.participants) == [1, 2, 3, 4] and all(math.isfinite(t) for t in ph.theta)
            assert len(sink.by_topic["/hand"]) >= 4 * 55
            assert sink.by_topic["/slots"][-1][1].slots["1"] == {str(i + 1): s for i, s in
                                                                enumerate(routing.identity_strings(1))}
            r_net, r_tot = coord.live_order()
            assert 0.0 <= r_net <= 1.0 and 0.0 <= r_tot <= 1.0
            # ---- clock probes: RTT and offset measured continuously for everyone
            assert wait_for(lambda: all(v["rtt_ns"] is not None for v in coord.latency().values())
                            and len(coord.latency()) == 4)
            for v in coord.latency().values():
                assert 0 < v["rtt_ns"] < 200_000_000
            assert len(sink.by_topic["/latency"]) >= 4
            # ---- questionnaire: prompt, answer, ack; a bad choice is refused
            qid = coord.ask(2, 0, [1, 2, 3, 0], timeout_s=5)
            assert wait_for(lambda: any(k.endswith("prompt/2") for k, _ in clients[1].other))
            prompt = decode([b for k, b in clients[1].other if k.endswith("prompt/2")][0], QuestionnairePrompt)
            assert prompt.question_id == qid and [o.value for o in prompt.options] == [1, 2, 3, 0]
            bad = QuestionnaireAnswer(participant=2, question_id=qid, choice=9, client_time_ns=0)
            clients[1].z.put(keys.answer("t", 2), encode(bad))
            good = QuestionnaireAnswer(participant=2, question_id=qid, choice=3, client_time_ns=0)
            time.sleep(0.1)
            clients[1].z.put(keys.answer("t", 2), encode(good))
            assert wait_for(lambda: len([1 for k, _ in clients[1].other if k.endswith("ack/2")]) >= 2)
            acks = [decode(b, AnswerAck) for k, b in clients[1].other if k.endswith("ack/2")]
            assert [a.accepted for a in acks[:2]] == [False, True] and "not one of the options" in acks[0].reason
            assert coord.take_answers()[0][:3] == (2, 0, 3)
            # ---- leave and come back (a restarted client starts again at seq 0)
            clients[2].leave()
            assert wait_for(lambda: 3 not in coord.present(), timeout=2.0)
            clients[2].join()
            assert wait_for(lambda: 3 in coord.present(), timeout=2.0)
            acc = coord.gate.accepted
            for k in range(5):
                clients[2].send(1.0, seq=k)
                time.sleep(0.025)
            assert wait_for(lambda: coord.gate.accepted >= acc + 5)
            pres = [m for _, m in sink.by_topic["/presence"] if m.participant == 3]
            assert [m.present for m in pres] == [True, False, True]
            st = coord.stats()
            assert st["ticks"] > 60 and sum(st["rejected"].values()) == 0
        finally:
            for c in clients:
                c.close()


def test_late_join_gets_admission_and_no_balls_until_next_trial(port):
    with Coordinator(session="t", zenoh_config=router_config(port), roster={1, 2, 3}) as coord:
        a, b = ScriptedClient(port, 1), ScriptedClient(port, 2)
        late = ScriptedClient(port, 3)
        try:
            a.join(), b.join()
            assert wait_for(lambda: coord.present() == {1, 2})
            coord.apply_trial(TrialSpec(participants=(1, 2), graph="complete", trial_index=0))
            coord.set_state("trial", 0)
            run_clients([a, b], 0.3, x_of)
            late.join()
            run_clients([a, b, late], 0.5, x_of)
            status = [json.loads(p) for k, p in late.other if k.endswith("status/3")]
            assert status and status[0]["status"] == "late_join"
            assert all(v.balls == [] for _, v in list(late.views)[-5:])
            coord.apply_trial(TrialSpec(participants=(1, 2, 3), graph="complete", trial_index=1))
            coord.set_state("trial", 1)
            run_clients([a, b, late], 0.4, x_of)
            assert len(late.views[-1][1].balls) == 2
        finally:
            for c in (a, b, late):
                c.close()


def test_slow_sink_does_not_hold_the_tick(port):
    """A recorder that takes 20 ms per record (far slower than the records come) delays only
    itself: the tick keeps its 40 Hz."""
    calls = []

    def slow_sink(topic, msg, t):
        calls.append(topic)
        time.sleep(0.02)

    with Coordinator(session="t", zenoh_config=router_config(port), sink=slow_sink) as coord:
        c = ScriptedClient(port, 1)
        try:
            c.join()
            assert wait_for(lambda: coord.present() == {1})
            coord.apply_trial(TrialSpec(participants=(1,), graph="solo", trial_index=0))
            coord.set_state("trial", 0)
            k0, t0, n0 = coord.tick, time.monotonic(), len(calls)
            run_clients([c], 1.5, x_of)
            ticks = coord.tick - k0
            elapsed = time.monotonic() - t0
            done = len(calls) - n0
        finally:
            c.close()
    assert ticks >= 40 * elapsed * 0.9
    assert done <= elapsed / 0.02 + 5 < 3 * 40 * elapsed  # the sink fell behind 3 records/tick ...
    # ... and the tick did not care: held by the sink it would run at a third of its rate and miss
    # most deadlines; a few are the shared machine's scheduling
    assert coord.stats()["missed_deadlines"] <= 0.05 * ticks


def test_replaced_participant_rests_and_neighbours_see_the_avatar(port):
    with Coordinator(session="t", zenoh_config=router_config(port)) as coord:
        clients = [ScriptedClient(port, p) for p in (1, 2, 3, 4)]
        try:
            for c in clients:
                c.join()
            assert wait_for(lambda: coord.present() == {1, 2, 3, 4})
            coord.apply_trial(TrialSpec(participants=(1, 2, 3, 4), graph="ring", trial_index=2, slot_seed=3,
                                        avatar=AvatarSpec(kind="fixed", fixed_omega=4.0, replaces=3)))
            coord.set_state("trial", 2)
            run_clients(clients, 0.6, x_of)
            v3 = clients[2].views[-1][1]
            assert v3.instruction == "rest" and v3.balls == []
            for c in (clients[1], clients[3]):  # 2 and 4 saw participant 3: now the avatar, same count
                v = c.views[-1][1]
                assert v.instruction == "move" and len(v.balls) == 2
                assert "avatar" in coord.slot_identities(c.pid) and "p3" not in coord.slot_identities(c.pid)
            assert "avatar" not in coord.slot_identities(1)
        finally:
            for c in clients:
                c.close()
