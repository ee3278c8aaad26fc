"""The tick thread's pause after its last view (``post_view_pause_ms``), over real Zenoh: the
views go out first, the pause follows, then Algorithm 1, the avatar and the records. Only lower
bounds on time are asserted (a sleep lasts at least as long as asked), never speed."""

import time

import pytest

import chronos_py.server.participants as mod
from chronos_py.server import AvatarSpec, Coordinator, TrialSpec

from server_helpers import ScriptedClient, router_config, run_clients, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("realtime")]


def test_the_pause_follows_the_views_and_precedes_the_rest_of_the_tick(port, monkeypatch):
    pause_ms = 8.0
    marks = []  # per tick: (views handed to Zenoh, the estimator's step starts), monotonic ns
    with Coordinator(session="t", zenoh_config=router_config(port), post_view_pause_ms=pause_ms) as coord:
        coord.pause_within_ns = 10**12  # pause at every tick, however slowly this machine runs the views
        publish, estimate = coord.views.publish, mod.estimator_step

        def spy_publish(*a, **kw):
            out = publish(*a, **kw)
            marks.append([time.monotonic_ns(), None])
            return out

        def spy_estimate(*a, **kw):
            if marks and marks[-1][1] is None:
                marks[-1][1] = time.monotonic_ns()
            return estimate(*a, **kw)

        coord.views.publish = spy_publish
        monkeypatch.setattr(mod, "estimator_step", spy_estimate)
        clients = [ScriptedClient(port, p) for p in (1, 2, 3)]
        try:
            for c in clients:
                c.join()
            assert wait_for(lambda: coord.present() == {1, 2, 3})
            coord.apply_trial(TrialSpec(participants=(1, 2, 3), graph="ring", trial_index=0,
                                        avatar=AvatarSpec(kind="naive")))
            coord.set_state("trial", 0)
            run_clients(clients, 1.0, lambda pid, t: 0.1 * pid)
            n0 = len(clients[0].views)
            assert wait_for(lambda: len(clients[0].views) > n0 + 5)
        finally:
            for c in clients:
                c.close()
    gaps = [b - a for a, b in marks if b is not None]
    assert len(gaps) > 20
    assert min(gaps) >= pause_ms * 1e6  # every tick paused after its views, before the estimator
