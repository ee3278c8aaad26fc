"""Input devices: normalization to [-5, 5], mouse / keyboard from pygame events, recorded files
(round trip, interpolation, loop, bad files named by line), Leap Motion through a mocked ``leap``
module (the only thing outside this machine), and the clear message when the bindings are missing."""

from __future__ import annotations

import os
import sys
import types

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import numpy as np  # noqa: E402
import pygame  # noqa: E402
import pytest  # noqa: E402
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from chronos_py.clients.gui.input_devices import (InputDevice, InputDeviceUnavailable,  # noqa: E402
                                                  InputRecorder, KeyboardInput, LeapInput, MouseInput,
                                                  RecordedInput, make_device, normalize,
                                                  read_input_file, write_input_file)


@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6),
       st.floats(min_value=-1e3, max_value=1e3), st.floats(min_value=1e-3, max_value=1e3))
def test_normalize_maps_the_device_range_onto_minus5_plus5_clipped(v, lo, span):
    hi = lo + span
    out = normalize(v, lo, hi)
    assert -5.0 <= out <= 5.0
    expected = np.clip(10.0 * (v - lo) / (hi - lo) - 5.0, -5.0, 5.0)
    assert out == pytest.approx(expected, abs=1e-9)


def test_normalize_ends_and_bad_range():
    assert normalize(-150, -150, 150) == -5.0
    assert normalize(150, -150, 150) == 5.0
    assert normalize(0, -150, 150) == 0.0
    assert normalize(float("nan"), 0, 1) == 0.0
    with pytest.raises(ValueError, match="hi > lo"):
        normalize(0, 1, 1)


def test_mouse_follows_motion_events_over_the_track():
    m = MouseInput((100, 900))
    assert isinstance(m, InputDevice)
    assert m.position(0) == 0.0
    m.handle_event(pygame.event.Event(pygame.MOUSEMOTION, pos=(100, 50), rel=(0, 0), buttons=(0, 0, 0)))
    assert m.position(0) == -5.0
    m.handle_event(pygame.event.Event(pygame.MOUSEMOTION, pos=(700, 50), rel=(0, 0), buttons=(0, 0, 0)))
    assert m.position(0) == pytest.approx(2.5)
    m.handle_event(pygame.event.Event(pygame.MOUSEMOTION, pos=(2000, 50), rel=(0, 0), buttons=(0, 0, 0)))
    assert m.position(0) == 5.0  # beyond the track: clipped
    m.handle_event(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_LEFT, mod=0))  # ignored
    assert m.position(0) == 5.0
    m.set_track((0, 200))
    m.handle_event(pygame.event.Event(pygame.MOUSEBUTTONDOWN, pos=(50, 5), button=1))
    assert m.position(0) == pytest.approx(-2.5)


def test_keyboard_integrates_the_held_direction():
    now = [0]
    k = KeyboardInput(speed=10.0, clock_ns=lambda: now[0])
    k.handle_event(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT, mod=0))
    assert k.position(250_000_000) == pytest.approx(2.5)
    now[0] = 300_000_000
    k.handle_event(pygame.event.Event(pygame.KEYUP, key=pygame.K_RIGHT, mod=0))
    assert k.position(900_000_000) == pytest.approx(3.0)  # held still after release
    now[0] = 1_000_000_000
    k.handle_event(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_a, mod=0))
    assert k.position(1_400_000_000) == pytest.approx(-1.0)
    assert k.position(5_000_000_000) == -5.0  # clipped at the track's end
    with pytest.raises(ValueError):
        KeyboardInput(speed=0)


def test_recorded_file_round_trip_interpolation_and_loop(tmp_path):
    t = np.arange(5, dtype=np.int64) * 100_000_000 + 7  # any origin
    x = np.array([0.0, 1.0, 2.0, -1.0, 4.0])
    path = write_input_file(tmp_path / "in.csv", t, x)
    t2, x2 = read_input_file(path)
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_allclose(x2, x)
    dev = RecordedInput(path)
    start = 5_000_000_000
    assert dev.position(start) == 0.0  # playback starts at the first call
    assert dev.position(start + 150_000_000) == pytest.approx(1.5)
    assert dev.position(start + 400_000_000) == pytest.approx(4.0)
    # loop period = duration (0.4 s) + one sample interval (0.1 s)
    assert dev.position(start + 500_000_000 + 150_000_000) == pytest.approx(1.5)
    once = RecordedInput(path, loop=False)
    once.position(0)
    assert once.position(10_000_000_000) == 4.0


@pytest.mark.parametrize("content, where", [
    ("t,x\n0,1\n1,2\n", "first line must be the header"),
    ("time_ns,x\n0,1\nabc,2\n", "line 3"),
    ("time_ns,x\n0,1\n5,7.5\n", "line 3: x=7.5 outside"),
    ("time_ns,x\n0,1\n5,nan\n", "line 3"),
    ("time_ns,x\n10,1\n5,2\n", "line 3: time_ns 5 not after 10"),
    ("time_ns,x\n0,1\n", "at least 2 samples"),
    ("time_ns,x\n0,1,3\n1,1\n", "line 2: expected 2 columns"),
])
def test_bad_recorded_files_are_named_with_the_line(tmp_path, content, where):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(InputDeviceUnavailable, match="bad.csv") as err:
        RecordedInput(p)
    assert where in str(err.value)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(InputDeviceUnavailable, match="cannot read"):
        make_device(f"file:{tmp_path / 'nope.csv'}")
    with pytest.raises(InputDeviceUnavailable, match="needs a path"):
        make_device("file:")
    with pytest.raises(InputDeviceUnavailable, match="unknown input 'joystick'"):
        make_device("joystick")


def test_recorder_writes_a_file_the_recorded_device_plays(tmp_path):
    path = tmp_path / "saved.csv"
    with InputRecorder(path) as rec:
        for i in range(10):
            rec.write(1_000 + i * 25_000_000, np.sin(i / 3) * 4)
    dev = RecordedInput(path)
    assert dev.position(0) == pytest.approx(0.0)
    assert dev.position(25_000_000 * 3) == pytest.approx(np.sin(1.0) * 4, abs=1e-6)


def test_make_device_kinds():
    assert make_device("mouse").kind == "mouse"
    assert make_device("keyboard", keyboard_speed=5).speed == 5


# --------------------------------------------------------------------------- Leap Motion (mocked)
class _Vec:
    def __init__(self, x):
        self.x, self.y, self.z = x, 200.0, 0.0


class _Hand:
    def __init__(self, kind, x_mm):
        self.type = f"HandType.{kind}"
        bone = types.SimpleNamespace(next_joint=_Vec(x_mm))
        self.index = types.SimpleNamespace(distal=bone)


def _fake_leap_module(fail_open=False):
    mod = types.ModuleType("leap")
    state = {"listeners": [], "opened": 0, "closed": 0, "mode": None}

    class Listener:
        def on_tracking_event(self, event):
            pass

    class _Opened:
        def __enter__(self):
            if fail_open:
                raise RuntimeError("LeapC: service not running")
            state["opened"] += 1
            return self

        def __exit__(self, *exc):
            state["closed"] += 1

    class Connection:
        def add_listener(self, listener):
            state["listeners"].append(listener)

        def open(self):
            return _Opened()

        def set_tracking_mode(self, mode):
            state["mode"] = mode

    mod.Listener = Listener
    mod.Connection = Connection
    mod.TrackingMode = types.SimpleNamespace(Desktop="desktop")
    mod._state = state
    return mod


def test_leap_missing_bindings_give_a_clear_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "leap", None)  # import leap -> ImportError
    with pytest.raises(InputDeviceUnavailable) as err:
        make_device("leap")
    msg = str(err.value)
    assert "Ultraleap" in msg and "leapc-python-bindings" in msg and "--input mouse" in msg


def test_leap_service_down_gives_a_clear_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "leap", _fake_leap_module(fail_open=True))
    with pytest.raises(InputDeviceUnavailable, match="service not running"):
        LeapInput()


def test_leap_index_fingertip_is_normalized_and_hand_chosen(monkeypatch):
    fake = _fake_leap_module()
    monkeypatch.setitem(sys.modules, "leap", fake)
    with LeapInput(x_range_mm=(-100, 100), hand="right") as dev:
        assert fake._state["opened"] == 1 and fake._state["mode"] == "desktop"
        (listener,) = fake._state["listeners"]
        assert not dev.tracking
        listener.on_tracking_event(types.SimpleNamespace(hands=[_Hand("Left", -100.0), _Hand("Right", 50.0)]))
        assert dev.tracking and dev.position(0) == pytest.approx(2.5)
        listener.on_tracking_event(types.SimpleNamespace(hands=[_Hand("Right", 400.0)]))
        assert dev.position(0) == 5.0  # beyond the range: clipped
        listener.on_tracking_event(types.SimpleNamespace(hands=[_Hand("Left", 0.0)]))
        assert not dev.tracking and dev.position(0) == 5.0  # no right hand: last position held
        listener.on_tracking_event(types.SimpleNamespace(hands=[_Hand("Right", float("nan"))]))
        assert dev.errors == 1 and dev.position(0) == 5.0
        assert dev.frames == 4
    assert fake._state["closed"] == 1
    with pytest.raises(ValueError):
        LeapInput(hand="both")
