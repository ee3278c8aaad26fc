"""build_state: the console's JSON from a snapshot and a status (pure)."""

import json
import math

from console_helpers import T0, Desk, participant, snapshot

from chronos_py.console.view import MOVING_THRESHOLD, build_state
from chronos_py.core.phase_estimation import PhaseEstimatorParams
from chronos_py.server.snapshot import CoordinatorSnapshot


def test_nan_becomes_null_and_the_json_is_strict():
    snap = CoordinatorSnapshot(t_ns=T0, session="s", state="waiting", trial_index=None, tick=0,
                               missed_deadlines=0, r_net=math.nan, r_tot=math.inf, r_history=(),
                               participants=(participant(1, samples_hz=math.nan, amplitude=math.nan),))
    s = build_state(snap, None, T0)
    json.dumps(s, allow_nan=False)
    assert s["r_net"] is None and s["r_tot"] is None
    p = s["participants"][0]
    assert p["samples_hz"] is None and p["amplitude"] is None and p["moving"] is False
    assert s["trial"]["index"] is None and s["protocol"] is None and s["state"] == "waiting"


def test_moving_threshold_sits_above_the_amplitude_floor():
    floor = PhaseEstimatorParams().amplitude_floor
    assert floor < MOVING_THRESHOLD < 2.5  # above Algorithm 1's floor, below deliberate movement
    parts = (participant(1, amplitude=MOVING_THRESHOLD + 0.01), participant(2, amplitude=MOVING_THRESHOLD),
             participant(3, amplitude=floor), participant(4, present=False, amplitude=3.0))
    snap = CoordinatorSnapshot(t_ns=T0, session="s", state="trial", trial_index=0, tick=1,
                               missed_deadlines=0, r_net=0.5, r_tot=0.5, r_history=(), participants=parts)
    moving = {p["id"]: p["moving"] for p in build_state(snap, None, T0)["participants"]}
    assert moving == {1: True, 2: False, 3: False, 4: False}
    assert build_state(snap, None, T0, threshold=0.1)["participants"][2]["moving"] is True


def test_status_only_and_neither():
    d = Desk(n=3)
    d.info[2] = {"subject_code": "S2"}
    s = build_state(None, d.status(), T0 + 40 * 10**9)
    assert [p["id"] for p in s["participants"]] == [1, 2, 3]
    assert all(not p["present"] for p in s["participants"])
    assert s["participants"][1]["info"] == {"subject_code": "S2"}
    assert s["trial"]["remaining_s"] == 0.0 and s["trial"]["elapsed_s"] == 40.0
    empty = build_state(None, None, T0)
    assert empty["state"] == "starting" and empty["participants"] == [] and empty["events"] == []


def test_history_is_relative_to_the_trial_and_events_capped():
    d = Desk()
    from chronos_py.protocol.operator import OperatorEvent
    d.events = [OperatorEvent(T0 + i, "join", f"e{i}", pid=1) for i in range(500)]
    s = build_state(snapshot(), d.status(), T0)
    assert s["r_history"][0][0] == 0.0 and s["r_history"][1][0] == 0.25
    assert len(s["events"]) == 200 and s["events"][-1]["text"] == "e499"
