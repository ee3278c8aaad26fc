"""Views prepared before the deadline, then patched with what arrived after: over real Zenoh.

The coordinator runs without its tick thread (``tick_thread=False``) so the test decides when the
views are prepared and when the tick runs, and publishes samples in between.
"""

import math
import re

import pytest

from chronos_py.server import AvatarSpec, Coordinator, TrialSpec
from chronos_py.wire.viewbuf import X_RESOLUTION, X_WIDTH
from chronos_py.wire import View

from server_helpers import ScriptedClient, router_config, wait_for

pytestmark = pytest.mark.integration


def _tick_views(coord, clients):
    """Run one tick; each client's view of it, as raw bytes."""
    before = {c.pid: len(c.raw_views) for c in clients}
    coord.manual_tick()
    assert wait_for(lambda: all(len(c.raw_views) > before[c.pid] for c in clients))
    return {c.pid: c.raw_views[-1] for c in clients}


def _x_texts_are_fixed_width(raw: bytes) -> bool:
    texts = re.findall(rb'"x":([^}]*)}', raw)
    return len(texts) == len(View.model_validate_json(raw).balls) and all(len(t) == X_WIDTH for t in texts)


def _balls(coord, raw, pid):
    """{identity: x} of a view, through the server's slot map."""
    view = View.model_validate_json(raw)
    ids = coord.slot_identities(pid)
    return {ids[b.slot - 1]: b.x for b in view.balls}


def test_late_samples_and_late_joiners_reach_the_views_of_their_tick(port):
    with Coordinator(session="t", zenoh_config=router_config(port), tick_thread=False) as coord:
        clients = [ScriptedClient(port, p) for p in (1, 2, 3, 4)]
        try:
            for c in clients:
                c.join()

            def present():
                coord.manual_prepare()  # handles the presence events
                return coord.present() == {1, 2, 3, 4}

            assert wait_for(present)
            coord.apply_trial(TrialSpec(participants=(1, 2, 3, 4), graph="complete", slot_seed=3,
                                        trial_index=0, avatar=AvatarSpec(kind="fixed", fixed_omega=4.0)))
            coord.set_state("trial", 0)
            coord.manual_tick()  # installs the trial

            def send(pids, xs):
                n0 = coord.gate.accepted
                for c in clients:
                    if c.pid in pids:
                        c.send(xs[c.pid])
                assert wait_for(lambda: coord.gate.accepted == n0 + len(pids))

            first = {1: 0.5, 2: -1.25, 3: 2.0, 4: 0.0}
            send({1, 2, 3}, first)  # participant 4 has sent nothing yet: not shown
            coord.manual_prepare()
            late = {1: 1.5, 2: -0.75, 4: -3.125}
            send({1, 2, 4}, late)  # after the preparation, before the tick
            views = _tick_views(coord, clients)
            latest = {1: 1.5, 2: -0.75, 3: 2.0, 4: -3.125}
            for c in clients:
                balls = _balls(coord, views[c.pid], c.pid)
                others = {f"p{q}": latest[q] for q in latest if q != c.pid}
                assert {k: v for k, v in balls.items() if k != "avatar"} == others
                assert math.isfinite(balls["avatar"])
                # the patched payload is written like the others: every x in 8 characters
                assert _x_texts_are_fixed_width(views[c.pid])
            assert coord.counts["views_patched"] >= 4

            # a tick with nothing late: the prepared views go out as prepared
            patched = coord.counts["views_patched"]
            send({1, 2, 3, 4}, {1: 0.25, 2: 0.25, 3: 0.25, 4: 0.25})
            coord.manual_prepare()
            views = _tick_views(coord, clients)
            assert coord.counts["views_patched"] == patched
            for c in clients:
                assert {k: v for k, v in _balls(coord, views[c.pid], c.pid).items() if k != "avatar"} == \
                    {f"p{q}": 0.25 for q in (1, 2, 3, 4) if q != c.pid}
        finally:
            for c in clients:
                c.close()


def test_the_view_shows_the_avatar_state_that_the_record_of_its_tick_holds(port):
    """The avatar's ball at tick k is its state at k (stepped during tick k-1); /avatar records it."""
    records = []
    with Coordinator(session="t", zenoh_config=router_config(port), tick_thread=False,
                     sink=lambda topic, msg, t: records.append((topic, msg))) as coord:
        clients = [ScriptedClient(port, p) for p in (1, 2)]
        try:
            for c in clients:
                c.join()

            def present():
                coord.manual_prepare()
                return coord.present() == {1, 2}

            assert wait_for(present)
            coord.apply_trial(TrialSpec(participants=(1, 2), graph="complete", slot_seed=1, trial_index=0,
                                        avatar=AvatarSpec(kind="fixed", fixed_omega=4.0, initial_theta=0.0,
                                                          coupling=0.0)))
            coord.set_state("trial", 0)
            xs = []
            for i in range(4):
                for c in clients:
                    c.send(1.0)
                coord.manual_prepare()
                views = _tick_views(coord, clients)
                xs.append(_balls(coord, views[1], 1)["avatar"])
            assert wait_for(lambda: sum(1 for t, _ in records if t == "/avatar") >= 4)
            av = [m for t, m in records if t == "/avatar"][-4:]
            assert [a.x for a in av] == pytest.approx(xs, abs=X_RESOLUTION / 2 + 1e-12)
            # the first ball tick shows the initial phase; each later one 4 rad/s x 25 ms further
            assert av[0].theta == pytest.approx(0.0) and av[0].substeps == 0
            assert [b.theta - a.theta for a, b in zip(av, av[1:])] == pytest.approx([0.1] * 3)
        finally:
            for c in clients:
                c.close()


def test_views_built_ahead_carry_their_tick_and_its_scheduled_time(port):
    """Payloads built at the preparation for the planned tick go out as built (tick index, the
    deadline's server time); a view with a late sample is rebuilt around the same head."""
    with Coordinator(session="t", zenoh_config=router_config(port), tick_thread=False) as coord:
        clients = [ScriptedClient(port, p) for p in (1, 2, 3)]
        try:
            for c in clients:
                c.join()

            def present():
                coord.manual_prepare()
                return coord.present() == {1, 2, 3}

            assert wait_for(present)
            coord.apply_trial(TrialSpec(participants=(1, 2, 3), graph="path", slot_seed=2, trial_index=0))
            coord.set_state("trial", 0)
            coord.manual_tick()
            n0 = coord.gate.accepted
            for c in clients:
                c.send(0.5 * c.pid)
            assert wait_for(lambda: coord.gate.accepted == n0 + 3)
            coord.manual_prepare()
            k = coord.pacer.k
            clients[0].send(-2.0)  # late: shown by participant 2 only (a path 1-2-3)
            assert wait_for(lambda: coord.gate.accepted == n0 + 4)
            patched = coord.counts["views_patched"]
            views = _tick_views(coord, clients)
            assert coord.counts["views_patched"] == patched + 1
            for c in clients:
                view = View.model_validate_json(views[c.pid])
                assert view.tick == k
                assert view.server_time_ns == coord.clock.to_server(coord.pacer.deadline(k))
                assert _x_texts_are_fixed_width(views[c.pid])
            assert _balls(coord, views[2], 2) == {"p1": -2.0, "p3": 1.5}
            assert _balls(coord, views[1], 1) == {"p2": 1.0}
            assert _balls(coord, views[3], 3) == {"p2": 1.0}
        finally:
            for c in clients:
                c.close()
