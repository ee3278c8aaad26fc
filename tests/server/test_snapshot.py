"""The observers' snapshot (``Coordinator.latest_snapshot``), over real Zenoh on loopback: present
participants with their sample rate and amplitude, rejected inputs attributed to the participant
whose key they came on, the order parameters' history of the trial."""

import math

import pytest
import zenoh

from chronos_py.server import Coordinator, TrialSpec
from chronos_py.server.snapshot import CoordinatorSnapshot
from chronos_py.wire import keys

from server_helpers import ScriptedClient, client_config, router_config, run_clients, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("realtime")]  # asserts a 40 Hz rate


def _by_pid(snap: CoordinatorSnapshot) -> dict:
    return {p.pid: p for p in snap.participants}


def test_the_snapshot_shows_who_is_present_their_rates_and_their_rejections(port):
    with Coordinator(session="t", zenoh_config=router_config(port), roster={1, 2, 3}) as coord:
        clients = [ScriptedClient(port, p, instance=100 + p) for p in (1, 2, 3)]
        hostile = zenoh.open(client_config(port))
        try:
            for c in clients:
                c.join()
            assert wait_for(lambda: coord.present() == {1, 2, 3})
            assert wait_for(lambda: coord.latest_snapshot is not None
                            and all(p.present for p in coord.latest_snapshot.participants)
                            and len(coord.latest_snapshot.participants) == 3)
            coord.apply_trial(TrialSpec(participants=(1, 2, 3), graph="ring", trial_index=0))
            coord.set_state("trial", 0)
            clients[1].send(0.0, seq=10**6)  # participant 2 jumps ahead: its next samples are replays
            clients[1].seq = 0
            sent = run_clients(clients, 2.5, lambda pid, t: 2.0 * math.cos(2 * math.pi * 0.8 * t + pid))
            hostile.put(keys.hand("t", 3), b"{not json")
            hostile.put(keys.hand("t", 7), b'{"v":1,"participant":7,"seq":0,"client_time_ns":1,"x":0.5}')
            assert wait_for(lambda: coord.gate.rejected_total >= sent + 2)
            t_rejected = coord.now_ns()
            assert wait_for(lambda: coord.latest_snapshot.t_ns > t_rejected)
            snap = coord.latest_snapshot
        finally:
            hostile.close()
            for c in clients:
                c.close()
    assert snap.session == "t" and snap.state == "trial" and snap.trial_index == 0
    parts = _by_pid(snap)
    assert set(parts) == {1, 2, 3}  # participant 7 never had a row nor a presence
    for pid in (1, 3):
        p = parts[pid]
        assert p.present and p.present_since_ns > 0
        assert 30.0 <= p.samples_hz <= 45.0, p  # sent at 40 Hz for longer than the 2 s window
        assert 1.5 <= p.amplitude_2s <= 2.0, p  # half the peak-to-peak of 2 cos(...)
        assert p.instance == str(100 + pid) and p.device == "file"
        assert p.rtt_ms > 0 and not math.isnan(p.offset_ms)  # the clock pings were answered
    assert parts[1].rejected == 0 and parts[1].last_rejection is None
    assert parts[2].rejected >= sent - 1 and parts[2].last_rejection == "replayed_seq"
    assert parts[2].samples_hz < 5.0  # its replays are not accepted samples
    assert parts[3].rejected == 1 and parts[3].last_rejection == "malformed_json"
    assert snap.rejected_by_kind["replayed_seq"] >= sent - 1
    assert snap.rejected_by_kind["unknown_participant"] == 1  # counted, though no row shows it
    assert len(snap.r_history) >= 4 and all(t <= snap.t_ns for t, _, _ in snap.r_history)
    assert not math.isnan(snap.r_net) and 0.0 <= snap.r_net <= 1.0
